"""Webhook subscriptions of a tenant: register a URL (with a new signing secret), list, show, delete."""

from __future__ import annotations

import secrets

from sqlalchemy.orm import Session

from bodyatlas.api.schemas import WebhookCreate
from bodyatlas.api.services import found
from bodyatlas.settings import get_settings
from bodyatlas.store.models import WebhookSubscription
from bodyatlas.store.repositories import Tenant, WebhookRepository
from bodyatlas.webhooks import check_url, networks


def create(s: Session, req: WebhookCreate, tenant: Tenant) -> WebhookSubscription:
    check_url(req.url, networks(get_settings().webhook_allowed_networks))
    return WebhookRepository(s).create(owner=tenant.key_id, url=req.url, events=sorted(set(req.events)),
                                       secret="whsec_" + secrets.token_urlsafe(32))


def get(s: Session, sub_id: str, tenant: Tenant) -> WebhookSubscription:
    return found(WebhookRepository(s).get(sub_id, tenant), "webhook", sub_id)


def delete(s: Session, sub_id: str, tenant: Tenant) -> None:
    WebhookRepository(s).delete(get(s, sub_id, tenant).id)
