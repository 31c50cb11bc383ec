"""Webhook deliveries from the worker: after every task, the events its job made are queued, one delivery
per subscription, and POSTed signed by `deliver_webhook`, retried with exponential backoff.

The check runs on Celery's `task_postrun` signal (any task with a `job_id` argument), so
the tasks themselves know nothing of webhooks; a delivery is a row (`webhook_deliveries`,
unique per subscription and event), so an event is queued once however many tasks see it.
A 2xx answer delivers it; anything else (a status, a refused connection, a timeout) is
retried `BODYATLAS_WEBHOOK_MAX_ATTEMPTS` times in all, after `BODYATLAS_WEBHOOK_RETRY_BASE_S`
x 1, 2, 4, ... seconds (capped at an hour), then the delivery ends FAILED with the last error.
Jobs that end outside the worker (the reaper's, a broker outage's) send no event.
A delivery connects only to an address `bodyatlas.webhooks.address_allowed` passes, resolved at
delivery time; one whose host resolves to no such address ends FAILED at once (no retries), and
redirects are not followed (a 3xx is a failed attempt).
"""

from __future__ import annotations

import functools
import http.client
import inspect
import logging
import socket
import urllib.error
import urllib.request

from celery.signals import task_postrun

from bodyatlas import __version__
from bodyatlas.settings import get_settings
from bodyatlas.store.models import Job, WebhookSubscription, utcnow
from bodyatlas.store.repositories import WebhookRepository
from bodyatlas.webhooks import address_allowed, body_bytes, job_events, job_owner, networks, retry_delay, sign
from bodyatlas.worker.app import celery_app
from bodyatlas.worker.context import store

log = logging.getLogger("bodyatlas.webhooks")
DELIVER = "bodyatlas.light.deliver_webhook"


def queue_job_events(job_id: str) -> int:
    """Make the job's events into deliveries and queue them; the number queued."""
    queued = []
    with store() as s:
        job = s.get(Job, job_id)
        if job is None:
            return 0
        events = job_events(s, job)
        if not events:
            return 0
        repo = WebhookRepository(s)
        owner = job_owner(s, job)
        for event, event_id, payload in events:
            for sub in repo.subscribed(owner, event):
                delivery_id = repo.add_delivery(sub, event_id, event, payload)
                if delivery_id is not None:
                    queued.append(delivery_id)
    for delivery_id in queued:
        celery_app.send_task(DELIVER, args=[delivery_id])
    return len(queued)


class DestinationRefused(Exception):
    """The receiver's host resolves to no address a delivery may connect to (not an OSError: not retried)."""


def _guarded_connection(address, timeout, source_address=None, *, allowed=()):
    """`socket.create_connection`, but only to resolved addresses `address_allowed` passes."""
    host, port = address
    last, refused = None, []
    for family, type_, proto, _name, sockaddr in socket.getaddrinfo(host, port, type=socket.SOCK_STREAM):
        if not address_allowed(sockaddr[0], allowed):
            refused.append(sockaddr[0])
            continue
        sock = socket.socket(family, type_, proto)
        try:
            if timeout is not socket._GLOBAL_DEFAULT_TIMEOUT:  # noqa: SLF001 - the stdlib's sentinel
                sock.settimeout(timeout)
            if source_address:
                sock.bind(source_address)
            sock.connect(sockaddr)
            return sock
        except OSError as exc:
            sock.close()
            last = exc
    if last is not None:
        raise last
    raise DestinationRefused(f"{host} resolves to {', '.join(sorted(set(refused))) or 'nothing'}: not a public "
                             "address and not in BODYATLAS_WEBHOOK_ALLOWED_NETWORKS")


class _Guarded:
    """A connection that connects only through `_guarded_connection` to `allowed` networks, or a handler
    that opens such connections (a handler only reads `allowed`)."""

    def __init__(self, *args, allowed=(), **kwargs):
        super().__init__(*args, **kwargs)
        self.allowed = allowed
        self._create_connection = functools.partial(_guarded_connection, allowed=allowed)


class _GuardedHTTP(_Guarded, http.client.HTTPConnection):
    pass


class _GuardedHTTPS(_Guarded, http.client.HTTPSConnection):
    pass


class _GuardedHTTPHandler(_Guarded, urllib.request.HTTPHandler):
    def http_open(self, req):
        return self.do_open(functools.partial(_GuardedHTTP, allowed=self.allowed), req)


class _GuardedHTTPSHandler(_Guarded, urllib.request.HTTPSHandler):
    def https_open(self, req):
        return self.do_open(functools.partial(_GuardedHTTPS, allowed=self.allowed), req, context=self._context)


class _NoRedirects(urllib.request.HTTPRedirectHandler):
    def redirect_request(self, *_args, **_kwargs):
        return None  # the 3xx surfaces as an HTTPError: a redirect could point inside


def post(url: str, body: bytes, headers: dict, timeout_s: float, allowed=()) -> tuple[int | None, str | None, bool]:
    """POST `body` to `url` through the destination guard: (status or None, error or None, refused)."""
    opener = urllib.request.build_opener(urllib.request.ProxyHandler({}), _GuardedHTTPHandler(allowed=allowed),
                                         _GuardedHTTPSHandler(allowed=allowed), _NoRedirects())
    request = urllib.request.Request(url, data=body, method="POST", headers=headers)
    try:
        with opener.open(request, timeout=timeout_s) as r:
            return r.status, None, False
    except DestinationRefused as exc:
        return None, f"destination refused: {exc}"[:500], True
    except urllib.error.HTTPError as exc:
        note = " (redirects are not followed)" if 300 <= exc.code < 400 else ""
        return exc.code, f"HTTP {exc.code}{note}", False
    except (OSError, ValueError, http.client.HTTPException) as exc:  # refused, unreachable, timed out
        return None, f"{type(exc).__name__}: {exc}"[:500], False


def _job_id(task, args, kwargs) -> str | None:
    try:
        bound = inspect.signature(task.run).bind_partial(*(args or ()), **(kwargs or {}))
    except (TypeError, ValueError):
        return None
    job_id = bound.arguments.get("job_id")
    return job_id if isinstance(job_id, str) else None


@task_postrun.connect
def _after_task(sender=None, task=None, args=None, kwargs=None, **_extra) -> None:
    task = task or sender
    if task is None or getattr(task, "name", "") == DELIVER:
        return
    job_id = _job_id(task, args, kwargs)
    if job_id is None:
        return
    try:
        queue_job_events(job_id)
    except Exception:  # noqa: BLE001 - a webhook never fails the work it reports on
        log.exception("webhook events of job %s could not be queued", job_id)


@celery_app.task(name=DELIVER, bind=True, max_retries=None)
def deliver_webhook(self, delivery_id: str) -> dict:
    """POST one delivery, signed; retried with backoff until a 2xx or the attempts run out."""
    settings = get_settings()
    with store() as s:
        repo = WebhookRepository(s)
        d = repo.delivery(delivery_id)
        if d is None or d.state != "PENDING":
            return {"state": d.state if d else "GONE"}
        sub = s.get(WebhookSubscription, d.subscription_id)
        if sub is None:
            return {"state": "GONE"}
        body, attempt = body_bytes(d.payload), d.attempts + 1
        status, error, refused = post(sub.url, body, {
            "Content-Type": "application/json", "User-Agent": f"BodyAtlas-Webhooks/{__version__}",
            "X-BodyAtlas-Event": d.event, "X-BodyAtlas-Delivery": d.id,
            "X-BodyAtlas-Signature": sign(sub.secret, body)},
            settings.webhook_timeout_s, networks(settings.webhook_allowed_networks))
        if status is not None and 200 <= status < 300:
            repo.update_delivery(d.id, state="DELIVERED", attempts=attempt, last_status=status, last_error=None,
                                 delivered_at=utcnow())
            return {"state": "DELIVERED", "attempts": attempt}
        done = refused or attempt >= settings.webhook_max_attempts
        repo.update_delivery(d.id, attempts=attempt, last_status=status, last_error=error,
                             state="FAILED" if done else "PENDING")
    if done:
        log.warning("webhook delivery %s failed after %d attempts: %s", delivery_id, attempt, error)
        return {"state": "FAILED", "attempts": attempt}
    raise self.retry(countdown=retry_delay(attempt, settings.webhook_retry_base_s))
