"""The service layer: what routes call. Routes validate HTTP; services persist and queue; the core computes.

Services raise `ServiceError`s (mapped to HTTP statuses by the app) or the core's
`ValueError`s (mapped to 422 with their message).
"""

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
