"""Webhook subscriptions of a tenant: register a URL (with a new signing secret), list, show, delete."""

from __future__ import annotations

import secrets
from urllib.parse import urlsplit

from sqlalchemy.orm import Session

from bodyatlas.api.schemas import WebhookCreate
from bodyatlas.api.services import found
from bodyatlas.errors import InputError
from bodyatlas.store.models import WebhookSubscription
from bodyatlas.store.repositories import Tenant, WebhookRepository


def create(s: Session, req: WebhookCreate, tenant: Tenant) -> WebhookSubscription:
    parts = urlsplit(req.url)
    if parts.scheme not in ("http", "https") or not parts.hostname:
        raise InputError(f"the webhook URL must be an http or https URL with a host, got {req.url!r}")
    if parts.username or parts.password:
        raise InputError("the webhook URL must not hold credentials: the signature authenticates the sender")
    return WebhookRepository(s).create(owner=tenant.key_id, url=req.url, events=sorted(set(req.events)),
                                       secret="whsec_" + secrets.token_urlsafe(32))


def get(s: Session, sub_id: str, tenant: Tenant) -> WebhookSubscription:
    return found(WebhookRepository(s).get(sub_id, tenant), "webhook", sub_id)


def delete(s: Session, sub_id: str, tenant: Tenant) -> None:
    WebhookRepository(s).delete(get(s, sub_id, tenant).id)
