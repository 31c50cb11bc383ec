"""Errors the service answers with an HTTP status (the API maps them; the worker keeps them on a job)."""

from __future__ import annotations


class ServiceError(Exception):
    status = 400

    def __init__(self, detail: str):
        super().__init__(detail)
        self.detail = detail


class NotFound(ServiceError):
    status = 404


class Conflict(ServiceError):
    status = 409


class Unavailable(ServiceError):
    """A service this request needs (the task queue) cannot be reached now: 503, the client may retry."""

    status = 503


class PreconditionFailed(ServiceError):
    """A conditional write (If-Match) names a version that is no longer current: 412, nothing written."""

    status = 412


class InputError(ValueError):
    """Bad input, said in a sentence the user may read (what is wrong and what to do).

    Raised by BodyAtlas's own validation (the core and the services). The API answers it with 422
    and its sentence; a job shows its sentence. Any other ValueError (numpy's, scipy's, a driver's,
    a builtin's) is not about the request's input: 500 with no internals, the traceback in the log.
    A subclass of ValueError, so `except ValueError` in callers and tests still catches it.
    """


class ConfigError(ValueError):
    """A setting or option that names nothing known (a log format, ...): the deployment's mistake, not a request's.

    Not an InputError: the API never answers it as a 422, a task never shows it as the user's fault;
    it stops the start-up (or is a 500) with its sentence. A ValueError, as the settings' own checks are.
    """
