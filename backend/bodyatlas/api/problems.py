"""Errors as RFC 9457 problem details: `application/problem+json` with a stable `code` per kind.

Every error the API answers (a route's, a service's, the middleware's) is one object

    {"type": "/api/v1/problems/not_found", "title": "Not found", "status": 404,
     "detail": "no dataset 1f2e...", "instance": "/api/v1/datasets/1f2e...", "code": "not_found"}

`detail` is the sentence clients have always read (kept from the `{"detail"}` bodies);
`code` is the machine-readable kind (snake_case, stable: a client branches on it, never
on the sentence); `type` is a URI reference to that kind's description, which
`GET /api/v1/problems/{code}` serves; `instance` is the request's path. A request
validation error adds `errors` (pydantic's loc, msg, type).
"""

from __future__ import annotations

import json

from starlette.exceptions import HTTPException

PROBLEM_JSON = "application/problem+json"
TYPE_PREFIX = "/api/v1/problems/"

# code -> (status, title, when). The codes are a contract: add new ones, never rename one.
CODES: dict[str, tuple[int, str, str]] = {
    "bad_request": (400, "Bad request", "a request the service cannot act on"),
    "bad_content_length": (400, "Bad Content-Length", "the Content-Length header is not a number"),
    "host_not_allowed": (400, "Host not allowed", "the Host header is not one of BODYATLAS_ALLOWED_HOSTS"),
    "api_key_required": (401, "API key required", "this request needs an API key (X-API-Key or Bearer)"),
    "api_key_invalid": (401, "API key invalid", "the API key is not valid or has been revoked"),
    "open_server_loopback_only": (403, "Loopback only", "a keyless request off loopback to a server that needs no key"),
    "cross_site_refused": (403, "Cross-site request refused", "a browser's write from another site"),
    "not_found": (404, "Not found", "no such resource for this key (another key's answers the same)"),
    "method_not_allowed": (405, "Method not allowed", "the resource does not answer this HTTP method"),
    "conflict": (409, "Conflict", "the resource is not in a state for this (not finished, a built-in, ended)"),
    "idempotency_key_in_use": (409, "Idempotency key in use",
                               "a request with this Idempotency-Key is still running: retry later"),
    "blob_missing": (410, "Stored file missing", "a stored file of this resource is missing from the blob store"),
    "precondition_failed": (412, "Precondition failed", "If-Match names a version that is no longer current"),
    "payload_too_large": (413, "Payload too large", "the request body is over the limit"),
    "invalid_input": (422, "Invalid input", "the input was read but the service rejects it, with the reason"),
    "validation_error": (422, "Validation error", "the request does not match the schema; `errors` lists where"),
    "idempotency_key_reused": (422, "Idempotency key reused",
                               "this Idempotency-Key was used with a different request (method, path or body)"),
    "rate_limited": (429, "Too many requests", "rate limit exceeded: Retry-After says when to retry"),
    "internal_error": (500, "Internal error", "a fault of the service (logged with its traceback), not the input"),
    "unavailable": (503, "Service unavailable", "the task queue is unreachable, or a part of the core is not built"),
    "not_ready": (503, "Not ready", "the store or the task broker does not answer: `checks` says which and why"),
    "request_timeout": (504, "Request timeout", "the request took longer than the request timeout"),
}

# The code of a ServiceError or HTTPException that names none, by status: the first code of that status above.
DEFAULT_CODE: dict[int, str] = {status: code for code, (status, _title, _when) in reversed(CODES.items())}


def code_for(status: int, code: str | None = None) -> str:
    if code in CODES:
        return code
    return DEFAULT_CODE.get(status, "bad_request" if status < 500 else "internal_error")


def problem(status: int, detail: str, code: str | None = None, instance: str | None = None, **extra) -> dict:
    """The problem-details object of one error (RFC 9457 members, then `code`, then extensions)."""
    code = code_for(status, code)
    body = {"type": TYPE_PREFIX + code, "title": CODES[code][1], "status": status, "detail": detail}
    if instance:
        body["instance"] = instance
    body["code"] = code
    body.update(extra)
    return body


def problem_bytes(status: int, detail: str, code: str | None = None, instance: str | None = None, **extra) -> bytes:
    return json.dumps(problem(status, detail, code, instance, **extra)).encode()


def problem_response(status: int, detail: str, code: str | None = None, instance: str | None = None,
                     headers: dict | None = None, **extra):
    from fastapi.responses import JSONResponse

    return JSONResponse(problem(status, detail, code, instance, **extra), status_code=status, headers=headers,
                        media_type=PROBLEM_JSON)


async def send_problem(send, status: int, detail: str, code: str | None = None, scope=None,
                       headers: list | None = None) -> None:
    """Answer a problem from pure ASGI middleware (before or outside the app's exception handlers)."""
    body = problem_bytes(status, detail, code, (scope or {}).get("path"))
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", PROBLEM_JSON.encode()), (b"content-length", str(len(body)).encode()),
                            *(headers or [])]})
    await send({"type": "http.response.body", "body": body})


class HTTPProblem(HTTPException):
    """An HTTPException with its problem code, raised by routes and dependencies (auth, preconditions)."""

    def __init__(self, status: int, detail: str, code: str, headers: dict | None = None):
        super().__init__(status, detail, headers)
        self.code = code


class ProblemTrustedHost:
    """Starlette's TrustedHostMiddleware, answering its refusal (a plain-text 400) as a problem."""

    def __init__(self, app, allowed_hosts):
        from starlette.middleware.trustedhost import TrustedHostMiddleware

        async def passed(scope, receive, send):
            scope["bodyatlas.host_ok"] = True
            await app(scope, receive, send)

        self.inner = TrustedHostMiddleware(passed, allowed_hosts=allowed_hosts)

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.inner(scope, receive, send)
        replaced = False

        async def guarded_send(message):
            nonlocal replaced
            if replaced:
                return
            if message["type"] == "http.response.start" and not scope.get("bodyatlas.host_ok") \
                    and message["status"] == 400:
                replaced = True
                return await send_problem(send, 400, "the Host header is not allowed by BODYATLAS_ALLOWED_HOSTS",
                                          "host_not_allowed", scope)
            await send(message)

        await self.inner(scope, receive, guarded_send)
