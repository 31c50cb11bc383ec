"""The service layer: what routes call. Routes validate HTTP; services persist and queue; the core computes.

Services raise `ServiceError`s (mapped to HTTP statuses by the app) or `InputError`s, theirs
and the core's (mapped to 422 with their message); any other ValueError is a 500. Creating bodies and jobs and queueing
their work is `bodyatlas.jobs`, shared with the worker's reaper.
"""

from __future__ import annotations

from typing import TypeVar

from bodyatlas.errors import Conflict, NotFound, PreconditionFailed, ServiceError, Unavailable

__all__ = ["Conflict", "NotFound", "PreconditionFailed", "ServiceError", "Unavailable", "found"]

Row = TypeVar("Row")


def found(row: Row | None, what: str, id_: str) -> Row:
    """`row`, or NotFound ("no WHAT 'ID'", a 404) when the lookup gave None.

    Lookups are by tenant, so another key's row answers like a missing one (no existence leak)."""
    if row is None:
        raise NotFound(f"no {what} {id_!r}")
    return row
