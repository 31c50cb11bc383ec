"""The FastAPI application: routers under /api/v1, the built frontend at /.

Errors are always RFC 9457 problems (`api/problems.py`: `application/problem+json` with
type, title, status, detail, instance and a stable `code`): a service's NotFound/Conflict/... keep their
status, an `InputError` (`bodyatlas.errors`: bad input BodyAtlas's validation rejected,
with a sentence) becomes 422 with its message, any other error (a library's or a
builtin's ValueError, a KeyError, a stored row that no longer parses) is a 500 "internal
error" naming only the error's kind, with its traceback in the log, and nothing the user
sends gives a 500.
"""

from __future__ import annotations

import contextlib
import logging
from pathlib import Path

from fastapi import Depends, FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.middleware.cors import CORSMiddleware
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException as StarletteHTTPException

from bodyatlas import __version__
from bodyatlas.api.auth import authorize
from bodyatlas.api.docs import install_docs
from bodyatlas.api.idempotency import Idempotency
from bodyatlas.api.limits import BodySizeLimit, CrossSiteGuard, RateLimit, RequestTimeout
from bodyatlas.api.problems import PROBLEM_JSON, ProblemTrustedHost, problem_response
from bodyatlas.api.routes import API_PREFIX, ValidationErrorOut  # noqa: F401 - documented by the routes
from bodyatlas.api.routes import (analyses, bodies, datasets, fit_models, health, jobs, problems, size_charts,
                                  template, uploads, webhooks)
from bodyatlas.api.metrics import Metrics, RequestContext
from bodyatlas.api.metrics import router as metrics_router
from bodyatlas.api.services import ServiceError
from bodyatlas.errors import InputError
from bodyatlas.settings import Settings, get_settings
from bodyatlas.store.db import upgrade

log = logging.getLogger("bodyatlas.api")

# The response headers a browser client on a CORS origin may read (CORS shows it only the safelisted ones
# otherwise): the conditional-request and 202 headers, the replay mark, the request id, the download name.
EXPOSED_HEADERS = ("ETag", "Location", "Retry-After", "Idempotent-Replayed", "X-Request-ID", "Content-Disposition")


def _validation_message(exc: RequestValidationError) -> str:
    parts = []
    for e in exc.errors()[:5]:
        where = ".".join(str(x) for x in e.get("loc", ()) if x not in ("body",))
        parts.append(f"{where}: {e.get('msg')}" if where else str(e.get("msg")))
    return "; ".join(parts) or "invalid request"


def install_error_handlers(app: FastAPI) -> None:
    """Every error as an RFC 9457 problem (`api/problems.py`), with its stable `code`: here, in one place."""

    def answer(req: Request, status: int, detail: str, code: str | None = None, headers=None, **extra):
        return problem_response(status, detail, code, req.url.path, headers=headers, **extra)

    @app.exception_handler(ServiceError)
    async def _service_error(req: Request, exc: ServiceError):
        headers = {"Retry-After": "5"} if exc.status == 503 else None  # the queue: worth a retry soon
        return answer(req, exc.status, exc.detail, getattr(exc, "code", None), headers)

    @app.exception_handler(StarletteHTTPException)
    async def _http_error(req: Request, exc: StarletteHTTPException):  # routing's 404/405, auth's 401/403
        return answer(req, exc.status_code, str(exc.detail), getattr(exc, "code", None), exc.headers)

    @app.exception_handler(InputError)
    async def _input_error(req: Request, exc: InputError):
        return answer(req, 422, str(exc) or "invalid input", getattr(exc, "code", None) or "invalid_input")

    @app.exception_handler(ValueError)
    async def _value_error(req: Request, exc: ValueError):  # numpy, scipy, a driver...: a fault, not the input
        log.error("unexpected error", exc_info=exc)
        return answer(req, 500, f"internal error ({type(exc).__name__}); see the server log", "internal_error")

    @app.exception_handler(FileNotFoundError)
    async def _missing_blob(req: Request, exc: FileNotFoundError):
        log.error("a stored file is missing: %s", exc)
        return answer(req, 410, "a stored file of this resource is missing from the blob store", "blob_missing")

    @app.exception_handler(Exception)
    async def _unexpected(req: Request, exc: Exception):  # a problem too, and logged with its traceback
        log.exception("unexpected error")
        return answer(req, 500, f"internal error ({type(exc).__name__}); see the server log", "internal_error")

    @app.exception_handler(RequestValidationError)
    async def _validation(req: Request, exc: RequestValidationError):
        return answer(req, 422, _validation_message(exc), "validation_error", errors=jsonable_errors(exc))


def jsonable_errors(exc: RequestValidationError) -> list:
    from fastapi.encoders import jsonable_encoder

    return jsonable_encoder([{k: v for k, v in e.items() if k in ("loc", "msg", "type")} for e in exc.errors()])


ROUTERS = (health.router, problems.router, template.router, datasets.router, uploads.router, bodies.router, jobs.router,
           analyses.router, size_charts.router, fit_models.router, webhooks.router)
OPEN_ROUTERS = 2


def _document_only_declared_422(app: FastAPI) -> None:
    """FastAPI documents a 422 on every operation with a parameter, a bare string path id included,
    which cannot fail validation; the routes say themselves when they can answer 422 (`routes.errors`)."""
    from fastapi.routing import APIRoute

    declared = {(m, API_PREFIX + r.path_format): 422 in r.responses
                for router in ROUTERS for r in router.routes if isinstance(r, APIRoute) for m in r.methods}
    build = app.openapi

    def openapi() -> dict:
        if app.openapi_schema is None:
            schema = build()
            for path, ops in schema.get("paths", {}).items():
                for method, op in ops.items():
                    if not declared.get((method.upper(), path), True):
                        op.get("responses", {}).pop("422", None)
                    for status, resp in op.get("responses", {}).items():  # errors are problem+json
                        content = resp.get("content") or {}
                        if status[:1] in "45" and "application/json" in content:
                            content[PROBLEM_JSON] = content.pop("application/json")
        return app.openapi_schema

    app.openapi = openapi


def _singular(tag: str) -> str:
    return tag[:-3] + "y" if tag.endswith("ies") else tag[:-2] + "is" if tag.endswith("ses") else tag.removesuffix("s")


def operation_id(route) -> str:
    """A stable OpenAPI operationId: `<tag>_<function>` without the function's own resource prefix
    (`bodies_mesh`, `template_mesh`, `size_charts_recommend`, `datasets_create_dataset`), not FastAPI's
    path-derived default (`body_mesh_api_v1_bodies__body_id__mesh__fmt__get`); client generators name
    their methods by it, so a route function's name is part of the API."""
    if not route.tags:
        return route.name
    tag = route.tags[0].replace("-", "_")
    name = route.name
    for prefix in (tag, _singular(tag)):
        if name == prefix:
            return tag
        name = name.removeprefix(prefix + "_")
    return f"{tag}_{name}"


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or get_settings()
    upgrade(settings.resolved_database_url)  # alembic upgrade head, under a lock

    @contextlib.asynccontextmanager
    async def lifespan(_app: FastAPI):
        if settings.resolved_demo_on_start:
            from bodyatlas.api.services.demo import start_demo_if_first_start

            try:
                start_demo_if_first_start(settings)
            except Exception as exc:  # noqa: BLE001 - the demo is a convenience: never keep the API down
                log.warning("bodyatlas: the first-start demo could not be queued: %s", exc)
        reaper = None
        if settings.reaper_interval_s > 0:
            from bodyatlas.worker.reaper import Reaper

            reaper = Reaper(settings).start()
        yield
        if reaper is not None:
            reaper.stop()

    app = FastAPI(title="BodyAtlas", version=__version__, lifespan=lifespan, docs_url=None, redoc_url=None,
                  generate_unique_id_function=operation_id,
                  description="Anthropometric population analysis: bodies in one template topology, "
                              "spectra, the shape manifold, clusters and size charts. Lengths are millimetres "
                              "unless a `unit` says otherwise; lists are pages `{items, total, limit, offset}`; "
                              "errors are RFC 9457 problem details (`application/problem+json`: type, title, status, "
                              "detail, instance and a stable `code`, described at `/api/v1/problems`).")
    install_error_handlers(app)
    # Added innermost first: Idempotency-Key replays (after every refusal), the timeout; outermost the Host check,
    # CORS inside it (its headers on refusals and replays too),
    # then size and rate are refused before any work.
    app.add_middleware(Idempotency, settings=settings)  # innermost: after every limit, around the routes
    app.add_middleware(RequestTimeout, seconds=settings.request_timeout_s)
    app.add_middleware(CrossSiteGuard, origins=settings.cors_origins)
    app.add_middleware(RateLimit, rate=settings.rate_limit, storage=settings.rate_limit_storage,
                       limit_loopback=settings.rate_limit_loopback, settings=settings)
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_upload_mb * 1_000_000 + 1_000_000)  # + multipart framing
    if settings.cors_origins:  # outside the refusals and the replays: a 429, a 413 or a replay is readable too
        app.add_middleware(CORSMiddleware, allow_origins=settings.cors_origins, allow_methods=["*"],
                           allow_headers=["*"], expose_headers=list(EXPOSED_HEADERS))
    app.add_middleware(ProblemTrustedHost, allowed_hosts=settings.resolved_allowed_hosts)
    app.state.metrics = Metrics(settings)  # outermost: every request gets its id and is counted, refusals too
    app.add_middleware(RequestContext, metrics=app.state.metrics)
    app.include_router(metrics_router)  # GET /metrics: loopback or an admin key
    for r in ROUTERS[:OPEN_ROUTERS]:  # no key: health (liveness, readiness) and the problem kinds
        app.include_router(r, prefix=API_PREFIX)
    for r in ROUTERS[OPEN_ROUTERS:]:
        app.include_router(r, prefix=API_PREFIX, dependencies=[Depends(authorize)])

    _document_only_declared_422(app)

    dist = settings.resolved_frontend_dir
    install_docs(app, dist if dist and dist.exists() else None)  # before the "/" mount, which serves their assets
    if dist and dist.exists():
        app.mount("/", StaticFiles(directory=dist, html=True), name="frontend")
    else:
        @app.get("/", include_in_schema=False)
        def no_frontend() -> HTMLResponse:
            return HTMLResponse("<h1>BodyAtlas</h1><p>The frontend is not built: run <code>make run</code>.</p>"
                                "<p>API docs: <a href='/docs'>/docs</a></p>")
    return app
