"""Request ids and log lines: one id per HTTP request, carried into the Celery tasks it queues.

- `request_id_var` holds the id of the request (or task) being served; the API's middleware
  sets it from a sane `X-Request-ID` or a new one (`accept_request_id`), the worker from the
  task's `bodyatlas_request_id` header (`task_prerun`), with the task's `job_id`.
- `before_task_publish` copies the current id into every task message's headers, so a chain
  link the worker publishes (measure after synthesise) carries the request's id on.
- `ContextFilter` puts `request_id` and `job_id` on every log record; `JsonFormatter` writes
  one JSON object a line (time, level, logger, message, request_id, job_id, exc_info);
  `uvicorn_log_config` installs both for the API's root logger, and Celery's logger signals on
  the worker's handlers (`BODYATLAS_LOG_FORMAT`: json in the Docker image, text by default).
"""

from __future__ import annotations

import contextvars
import datetime as _dt
import inspect
import json
import logging
import re
import uuid

from celery.signals import after_setup_logger, after_setup_task_logger, before_task_publish, task_postrun, task_prerun

from bodyatlas.errors import ConfigError

request_id_var: contextvars.ContextVar[str | None] = contextvars.ContextVar("bodyatlas_request_id", default=None)
job_id_var: contextvars.ContextVar[str | None] = contextvars.ContextVar("bodyatlas_job_id", default=None)

HEADER = "bodyatlas_request_id"
_SANE_ID = re.compile(r"[A-Za-z0-9._:/+=-]{1,128}")
TEXT_FORMAT = "%(asctime)s %(levelname)s %(name)s [req=%(request_id)s job=%(job_id)s] %(message)s"
log = logging.getLogger("bodyatlas.observability")
_TASK_TOKENS: dict[str, tuple] = {}  # task id -> the context tokens task_prerun set, reset at task_postrun


def accept_request_id(value: str | None) -> str:
    """The client's `X-Request-ID` when it is 1-128 visible characters of [A-Za-z0-9._:/+=-], else a new uuid4 hex."""
    if value and _SANE_ID.fullmatch(value):
        return value
    return uuid.uuid4().hex


class ContextFilter(logging.Filter):
    """Adds `request_id` and `job_id` (None when unknown) to every record that passes a handler."""

    def filter(self, record: logging.LogRecord) -> bool:
        if getattr(record, "request_id", None) is None:
            record.request_id = request_id_var.get()
        if getattr(record, "job_id", None) is None:
            record.job_id = job_id_var.get()
        return True


class JsonFormatter(logging.Formatter):
    """One JSON object per line: time (UTC ISO 8601, ms), level, logger, message, request_id, job_id."""

    def format(self, record: logging.LogRecord) -> str:
        out = {
            "time": _dt.datetime.fromtimestamp(record.created, _dt.timezone.utc).isoformat(timespec="milliseconds"),
            "level": record.levelname,
            "logger": record.name,
            "message": record.getMessage(),
            "request_id": getattr(record, "request_id", None),
            "job_id": getattr(record, "job_id", None),
        }
        if record.exc_info:
            out["exc_info"] = self.formatException(record.exc_info)
        return json.dumps(out, ensure_ascii=False, default=str)


def formatter(fmt: str) -> logging.Formatter:
    if fmt == "json":
        return JsonFormatter()
    if fmt == "text":
        return logging.Formatter(TEXT_FORMAT)
    raise ConfigError(f"unknown log format {fmt!r}: use json or text")


def _install(handler: logging.Handler, fmt: str) -> None:
    handler.setFormatter(formatter(fmt))
    if not any(isinstance(f, ContextFilter) for f in handler.filters):
        handler.addFilter(ContextFilter())


def uvicorn_log_config(fmt: str) -> dict:
    """A dictConfig for uvicorn.run: its loggers through one stderr handler with our formatter and filter."""
    return {
        "version": 1,
        "disable_existing_loggers": False,
        "filters": {"context": {"()": ContextFilter}},
        "formatters": {"main": {"()": JsonFormatter} if fmt == "json" else {"format": TEXT_FORMAT}},
        "handlers": {"stderr": {"class": "logging.StreamHandler", "formatter": "main", "filters": ["context"]}},
        "root": {"handlers": ["stderr"], "level": "INFO"},
        "loggers": {**{name: {"handlers": [], "propagate": True} for name in ("uvicorn", "uvicorn.error", "uvicorn.access")},
                    "alembic.runtime.plugins": {"level": "WARNING"}},  # seven lines a start-up, of no use in a log
    }


# ---- Celery ------------------------------------------------------------------------------
@before_task_publish.connect
def _stamp_request_id(headers=None, **_kw) -> None:
    rid = request_id_var.get()
    if rid is not None and headers is not None and not headers.get(HEADER):
        headers[HEADER] = rid


def _job_id_of(task, args, kwargs) -> str | None:
    """The task's `job_id` argument, by name in the task function's signature."""
    if kwargs and "job_id" in kwargs:
        return str(kwargs["job_id"])
    try:
        params = [p for p in inspect.signature(task.run).parameters if p != "self"]
    except (TypeError, ValueError):
        return None
    if "job_id" in params and args is not None and params.index("job_id") < len(args):
        return str(args[params.index("job_id")])
    return None


@task_prerun.connect
def _enter_task(task_id=None, task=None, args=None, kwargs=None, **_kw) -> None:
    """A task's log lines carry the request id its message was published with, and its job id."""
    request = getattr(task, "request", None)
    rid = getattr(request, HEADER, None)
    if rid is None:
        rid = (getattr(request, "headers", None) or {}).get(HEADER)
    tokens = (request_id_var.set(rid if isinstance(rid, str) and _SANE_ID.fullmatch(rid) else None),
              job_id_var.set(_job_id_of(task, args, kwargs) if task is not None else None))
    if task_id is not None:
        _TASK_TOKENS[task_id] = tokens
    log.info("task %s started", getattr(task, "name", "?"))


@task_postrun.connect
def _leave_task(task_id=None, **_kw) -> None:
    """The ids go back to what they were: a task run in its caller (eager, tests) must not leave its job id
    on the caller's later log lines."""
    tokens = _TASK_TOKENS.pop(task_id, None)
    if tokens is None:
        return
    for var, token in zip((request_id_var, job_id_var), tokens):
        try:
            var.reset(token)
        except ValueError:  # set in another context (a thread the task moved to): clear instead
            var.set(None)


def _celery_logger_ready(logger=None, **_kw) -> None:
    from bodyatlas.settings import get_settings

    fmt = get_settings().log_format
    for h in (logger.handlers if logger is not None else []):
        _install(h, fmt)


after_setup_logger.connect(_celery_logger_ready, weak=False)
after_setup_task_logger.connect(_celery_logger_ready, weak=False)
