"""One router per resource; `errors(...)` is what each operation documents besides its success.

Every operation answers the middleware's statuses (400 malformed Content-Length or Host,
429 rate limit, 504 timeout); a keyed one 401 (no or bad key) and 403 (open server off
loopback, a cross-site write); one with a request body 413. The rest a route adds itself:
404 when it looks an id up, 409 when a state conflicts, 410 when it reads a stored blob,
422 when it takes parameters, 503 when it queues work or needs a core part not built.
"""

from __future__ import annotations

from fastapi import Path, Query

from bodyatlas.api.schemas import ErrorOut, Timestamp
from bodyatlas.body.export import MEDIA_TYPES, MESH_FORMATS

API_PREFIX = "/api/v1"
# An enum in OpenAPI; checked by the route, so another format stays a 404 (no such file), not a 422.
MESH_FORMAT = Path(description="glb (Y up, m, feet on the floor), ply or obj (Z up, mm)",
                   json_schema_extra={"enum": list(MESH_FORMATS)})
# List filters, enums in OpenAPI (another value matches nothing: an empty page, as before)
BODY_STATE = Query(None, json_schema_extra={"enum": ["PENDING", "RUNNING", "SUCCESS", "FAILURE", "CANCELLED"]})
BODY_SOURCE = Query(None, json_schema_extra={"enum": ["demo", "scan", "row", "enriched", "representative"]})
JOB_STATE = Query(None, json_schema_extra={"enum": ["PENDING", "STARTED", "SUCCESS", "FAILURE", "REVOKED"]})
JOB_KIND = Query(None, json_schema_extra={"enum": ["body_pipeline", "analysis", "optimize_chart", "size_curve", "fit_models",
                                                    "enrich", "generate_demo_body"]})

# Incremental sync: only what changed at or after this time (inclusive: a change at exactly that time comes again)
UPDATED_SINCE = Query(None, description=(
    "RFC 3339 date-time with an offset (`2026-12-17T09:30:00Z`, `2026-12-17T10:30:00%2B01:00`): only the items "
    "created or changed at or after it, in the list's usual order and pages. Poll with the time your previous "
    "poll started (by the server's clock: its `Date` header) less a few seconds. Deleted items are not listed; "
    "a naive time, a date alone or a Unix number is a 422."),
    json_schema_extra={"format": "date-time", "example": "2026-12-17T09:30:00Z"})
OptionalTimestamp = Timestamp | None


class ValidationErrorOut(ErrorOut):
    errors: list[dict] | None = None  # pydantic's error list: loc, msg, type


DESCRIPTIONS = {
    400: "a malformed Content-Length or a Host header not allowed",
    401: "no API key, or one that is not valid or revoked",
    403: "a keyless request off loopback to an open server, or a browser's cross-site write",
    404: "no such resource for this key (another key's answers the same)",
    409: "the resource is not in a state for this (not finished yet, a built-in, already ended)",
    410: "a stored file of this resource is missing from the blob store",
    412: "If-Match names a version that is no longer current: nothing was written",
    413: "the request body is over the limit",
    422: "invalid input, with the reason",
    429: "rate limit exceeded (Retry-After says when to retry)",
    503: "the task queue is unreachable, or a part of the core this needs is not built",
    504: "the request took longer than the request timeout",
}
MIDDLEWARE = (400, 429, 504)
KEYED = (*MIDDLEWARE, 401, 403)


def errors(*codes: int, body: bool = False, keyed: bool = True) -> dict:
    """The `responses=` of one operation: the middleware's statuses, the key's, 413 with a body, and `codes`."""
    every = {*(KEYED if keyed else MIDDLEWARE), *codes, *((413,) if body else ())}
    return {c: {"model": ValidationErrorOut if c == 422 else ErrorOut, "description": DESCRIPTIONS[c]}
            for c in sorted(every)}


_HEADER = {"schema": {"type": "string"}}
ETAG_HEADER = {"ETag": {**_HEADER, "description": "the representation's version: send it in If-None-Match (304) "
                                                   "or, for a chart, If-Match (412 when stale)"}}
NOT_MODIFIED = {304: {"description": "If-None-Match names the current ETag: no body", "headers": ETAG_HEADER}}
ACCEPTED = {202: {"description": "queued", "headers": {
    "Location": {**_HEADER, "description": "the job (or resource) to poll for progress"},
    "Retry-After": {**_HEADER, "description": "seconds to wait before polling it"}}}}


def conditional(*media_types: str, examples: dict | None = None, **extra) -> dict:
    """The `responses=` of a GET with an ETag: 200 (of `media_types`, if not JSON) with the header, and 304."""
    content = {m: ({"example": examples[m]} if examples and m in examples else {}) for m in media_types}
    ok = {"headers": ETAG_HEADER, **({"content": content} if media_types else {}), **extra}
    return {200: ok, **NOT_MODIFIED}


MESH_MEDIA_TYPES = tuple(dict.fromkeys(MEDIA_TYPES[f] for f in MESH_FORMATS))  # each format's, documented
OBJ_EXAMPLE = "# https://github.com/mikedh/trimesh\nv -34.178 -136.393 700.165\nv -30.050 -137.112 700.350\n...\nf 1 2 3\n"
MESH_RESPONSES = conditional(*MESH_MEDIA_TYPES, examples={MEDIA_TYPES["obj"]: OBJ_EXAMPLE})
