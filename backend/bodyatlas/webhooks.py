"""Webhook events: what a finished job or dataset tells its owner's subscriptions, and how it is signed.

Events (`type`): `job.completed` (a job reached SUCCESS, FAILURE or REVOKED; `data.job`
holds its state, kind, ids and error) and `dataset.completed` (every body of a dataset
has finished; `data.dataset` holds the counts by state). The worker makes them after each
task (`worker/webhooks.py`), one delivery per subscription and event (an event's `id` is
unique: a dataset completed again after more uploads is a new event), and POSTs the JSON
body with

    X-BodyAtlas-Event: job.completed
    X-BodyAtlas-Delivery: <delivery id>
    X-BodyAtlas-Signature: sha256=<hex HMAC-SHA256 of the exact body bytes, keyed by the subscription's secret>

A receiver recomputes the HMAC over the raw body with its secret and compares in
constant time (`verify`); the body's `created_at` lets it refuse old replays.

Destinations (server-side request forgery): a delivery goes only to a public address, one
for which `ipaddress` says `is_global`, or to one inside `BODYATLAS_WEBHOOK_ALLOWED_NETWORKS`
(CIDRs an operator opens, e.g. a PLM on `10.20.0.0/16`). A URL naming a refused address or a
loopback name is refused when it is registered (`check_url`); every delivery resolves the
host again and connects only to an address `address_allowed` passes (a name that later
resolves inside is refused then: DNS rebinding). Redirects are not followed.
"""

from __future__ import annotations

import hashlib
import hmac
import ipaddress
import json
from collections.abc import Iterable
from urllib.parse import urlsplit

from bodyatlas.errors import InputError

from bodyatlas.store.models import Job, utcnow
from bodyatlas.store.repositories import TERMINAL_BODY_STATES, TERMINAL_JOB_STATES, DatasetRepository

EVENTS = ("job.completed", "dataset.completed")
SIGNATURE_HEADER = "X-BodyAtlas-Signature"
API = "/api/v1"


def body_bytes(payload: dict) -> bytes:
    """The exact bytes POSTed (and signed): compact, keys sorted, so every attempt sends the same."""
    return json.dumps(payload, sort_keys=True, separators=(",", ":")).encode()


def sign(secret: str, body: bytes) -> str:
    """`sha256=<hex>`: HMAC-SHA256(key = secret, message = body)."""
    return "sha256=" + hmac.new(secret.encode(), body, hashlib.sha256).hexdigest()


def verify(secret: str, body: bytes, signature: str) -> bool:
    return hmac.compare_digest(sign(secret, body), signature or "")


def _event(event: str, event_id: str, data: dict) -> tuple[str, str, dict]:
    return event, event_id, {"id": event_id, "type": event, "created_at": utcnow().isoformat(), "data": data}


def job_owner(s, job: Job) -> str | None:
    """Whose subscriptions hear of the job: its dataset's owner, else its body's."""
    from bodyatlas.store.models import Body, Dataset

    if job.dataset_id:
        ds = s.get(Dataset, job.dataset_id)
        return ds.owner if ds is not None else None
    body = s.get(Body, job.body_id) if job.body_id else None
    return body.owner if body is not None else None


def job_events(s, job: Job) -> list[tuple[str, str, dict]]:
    """The events a job's state makes now: none while it runs; job.completed, and dataset.completed when it
    was the dataset's last unfinished body."""
    if job.state not in TERMINAL_JOB_STATES:
        return []
    out = [_event("job.completed", f"job.completed:{job.id}", {
        "job": {"id": job.id, "kind": job.kind, "state": job.state, "error": job.error, "dataset_id": job.dataset_id,
                "body_id": job.body_id, "analysis_id": job.analysis_id, "chart_id": job.chart_id,
                "result": job.result if job.kind in ("optimize_chart",) else None},
        "links": {"job": f"{API}/jobs/{job.id}"}})]
    if job.dataset_id and job.body_id:
        counts = DatasetRepository(s).body_counts(job.dataset_id)
        n = sum(counts.values())
        if n and all(state in TERMINAL_BODY_STATES for state in counts):
            out.append(_event("dataset.completed", f"dataset.completed:{job.dataset_id}:{n}", {
                "dataset": {"id": job.dataset_id, "n_bodies": n, "bodies": counts},
                "links": {"dataset": f"{API}/datasets/{job.dataset_id}"}}))
    return out


def retry_delay(attempt: int, base_s: float, max_s: float = 3600.0) -> float:
    """Exponential backoff: base, 2 base, 4 base, ... seconds after attempts 1, 2, 3, ..., at most `max_s`."""
    return min(max_s, base_s * 2 ** max(0, attempt - 1))


LOOPBACK_NAMES = ("localhost", "localhost.localdomain", "ip6-localhost", "ip6-loopback")


def networks(cidrs: Iterable[str]) -> list[ipaddress.IPv4Network | ipaddress.IPv6Network]:
    """The operator's allowed networks, parsed (`10.0.0.0/8`, `fd00::/8`, a bare address = one host); the
    settings checked them when they were read."""
    return [ipaddress.ip_network(c.strip(), strict=False) for c in cidrs]


def address_allowed(address: str, allowed: Iterable = ()) -> bool:
    """True when a delivery may connect to `address`: a global unicast address, or one in `allowed`.

    IPv4-mapped IPv6 (`::ffff:127.0.0.1`) is judged as the IPv4 address it maps."""
    try:
        ip = ipaddress.ip_address(address.split("%", 1)[0])
    except ValueError:
        return False
    if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped is not None:
        ip = ip.ipv4_mapped
    if any(ip.version == net.version and ip in net for net in allowed):
        return True
    return ip.is_global and not ip.is_multicast


def check_url(url: str, allowed: Iterable = ()) -> None:
    """Refuse (InputError) a webhook URL that is not http(s) with a host, holds credentials, or names a
    loopback host or an address `address_allowed` refuses. Names are not resolved here (deliveries do)."""
    parts = urlsplit(url)
    if parts.scheme not in ("http", "https") or not parts.hostname:
        raise InputError(f"the webhook URL must be an http or https URL with a host, got {url!r}")
    if parts.username or parts.password:
        raise InputError("the webhook URL must not hold credentials: the signature authenticates the sender")
    host = parts.hostname.rstrip(".").lower()
    try:
        ipaddress.ip_address(host.split("%", 1)[0])
        literal = True
    except ValueError:
        literal = False
    allowed = list(allowed)
    if (literal and not address_allowed(host, allowed)) or (
            not literal and (host in LOOPBACK_NAMES or host.endswith(".localhost"))
            and not address_allowed("127.0.0.1", allowed)):
        raise InputError(f"the webhook URL's host {parts.hostname!r} is not a public address: deliveries go only "
                         "to public addresses unless the operator allows the network "
                         "(BODYATLAS_WEBHOOK_ALLOWED_NETWORKS)")
