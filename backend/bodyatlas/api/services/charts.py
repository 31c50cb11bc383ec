"""Size charts: built-in and stored charts, CRUD, evaluation on a dataset, optimisation, recommendation.

Charts are compiled once (`SizeChart`) and cached per process, keyed by id and
version, so a recommendation costs a few array operations and no queue.
"""

from __future__ import annotations

import threading
import time

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from bodyatlas.api.schemas import CurveRequest, EvaluateRequest, OptimizeRequest, RecommendRequest, SizeChartOut
from bodyatlas.api.services import Conflict, NotFound, PreconditionFailed
from bodyatlas.api.services.datasets import get_dataset
from bodyatlas.body.names import CANONICAL_MEASUREMENTS
from bodyatlas.jobs import (curve_population, measured_population, measured_values, new_chart_job,
                            queue_chart_optimisation, queue_size_curve)
from bodyatlas.sizing.designation import with_designations
from bodyatlas.sizing.evaluate import evaluate_chart
from bodyatlas.sizing.grading import grading_table
from bodyatlas.sizing.io import BUILTIN_CHARTS, builtin_chart, chart_from_csv, chart_from_dict, chart_to_csv
from bodyatlas.sizing.recommend import recommend as recommend_size
from bodyatlas.store.models import Job, SizeChartRow, utcnow
from bodyatlas.store.repositories import SizeChartRepository, Tenant
from bodyatlas.units import MM_PER_UNIT
from bodyatlas.errors import InputError

_CACHE_SECONDS = 2.0  # another process's edit of a chart is seen within this
_cache: dict[str, tuple[float, int, object]] = {}
_lock = threading.Lock()


def builtin_names() -> tuple[str, ...]:
    return tuple(BUILTIN_CHARTS)


def chart_out(chart_id: str, chart, row: SizeChartRow | None = None) -> SizeChartOut:
    try:
        width = {d: round(float(w), 4) for d, w in chart.effective_width.items()}
    except Exception:  # noqa: BLE001 - a display extra, never a reason to fail
        width = None
    spec = with_designations(chart.to_dict(), chart)  # EN 13402-3, additive to the JSON contract
    return SizeChartOut(id=chart_id, builtin=row is None, **spec,
                        effective_width={"unit": chart.unit, **width} if width else None,
                        dataset_id=row.dataset_id if row else None, version=row.version if row else 1,
                        created_at=row.created_at if row else None, updated_at=row.updated_at if row else None)


def load_chart(s: Session, chart_id: str, tenant: Tenant):
    """(compiled SizeChart, row or None for a built-in). Built-ins are everyone's; a stored chart is its owner's."""
    if chart_id in builtin_names():
        return builtin_chart(chart_id), None
    row = SizeChartRepository(s).get_visible(chart_id, tenant)
    if row is None:
        raise NotFound(f"no size chart {chart_id!r} (built-in: {', '.join(builtin_names())})")
    try:
        return chart_from_dict(row.spec), row
    except ValueError as exc:  # a stored row, not this request's input: an internal error (500), not a 422
        raise RuntimeError(f"the stored size chart {chart_id} does not parse: {exc}") from exc


def cached_chart(s_factory, chart_id: str, tenant: Tenant):
    """The compiled chart, from the process cache when fresh (for the recommend path).

    Cached per chart with its owner: a hit is served only to a tenant that owns that owner's rows.
    """
    now = time.monotonic()
    with _lock:
        hit = _cache.get(chart_id)
    if hit and hit[0] > now and (tenant.admin or hit[3] == ("", None) or hit[3] == ("key", tenant.key_id)):
        return hit[2]
    s = s_factory()
    try:
        chart, row = load_chart(s, chart_id, tenant)
        owner = ("", None) if row is None else ("key", _effective_owner(s, row))
    finally:
        s.close()
    with _lock:
        _cache[chart_id] = (now + _CACHE_SECONDS, row.version if row else 0, chart, owner)
    return chart


def _effective_owner(s: Session, row: SizeChartRow) -> str | None:
    from bodyatlas.store.repositories import chart_owner

    return s.scalar(select(chart_owner()).where(SizeChartRow.id == row.id))


def _forget(chart_id: str) -> None:
    with _lock:
        _cache.pop(chart_id, None)


def list_charts(s: Session, limit: int, offset: int, tenant: Tenant,
                updated_since=None) -> tuple[list[SizeChartOut], int]:
    builtins = [] if updated_since is not None else [chart_out(n, builtin_chart(n)) for n in builtin_names()]
    rows, total = SizeChartRepository(s).page(limit=10**6, offset=0, tenant=tenant, updated_since=updated_since)
    stored = [chart_out(r.id, chart_from_dict(r.spec), r) for r in rows]
    everything = builtins + stored
    return everything[offset: offset + limit], len(everything)


def create_chart(s: Session, spec: dict, dataset_id: str | None = None, owner: str | None = None) -> SizeChartOut:
    chart = chart_from_dict(spec)  # validates: ValueError -> 422 with the reason
    row = SizeChartRepository(s).create(name=chart.name, spec=chart.to_dict(), dataset_id=dataset_id, owner=owner)
    return chart_out(row.id, chart, row)


def create_chart_csv(s: Session, text: str, unit: str | None, name: str | None,
                     owner: str | None = None) -> SizeChartOut:
    chart = chart_from_csv(text, unit=unit, name=name)
    row = SizeChartRepository(s).create(name=chart.name, spec=chart.to_dict(), owner=owner)
    return chart_out(row.id, chart, row)


def chart_etag(chart_id: str, version: int) -> str:
    """The ETag of a chart's representation: its id and version (a PUT makes the next version)."""
    return f'"{chart_id}-v{version}"'


_STALE = "the chart has changed since the ETag in If-Match (now {}): GET it again and apply the change to that"


def _writable(s: Session, chart_id: str, tenant: Tenant, if_match, refusal: str):
    """The stored chart a PUT or DELETE may change: not a built-in (Conflict: "{chart_id} is a built-in chart
    and cannot be " + refusal), and `if_match(etag)` holding for its current ETag when given (else 412)."""
    if chart_id in builtin_names():
        raise Conflict(f"{chart_id} is a built-in chart and cannot be {refusal}")
    _, row = load_chart(s, chart_id, tenant)
    current = chart_etag(chart_id, row.version)
    if if_match is not None and not if_match(current):
        raise PreconditionFailed(_STALE.format(current))
    return row


def replace_chart(s: Session, chart_id: str, spec: dict, tenant: Tenant, if_match=None) -> SizeChartOut:
    """Replace a stored chart; `if_match(etag) -> bool` (the request's If-Match) must hold for its current ETag,
    and the write is a compare-and-set on the version, so of two PUTs with the same ETag one gets 412."""
    row = _writable(s, chart_id, tenant, if_match, "changed: create a copy instead")
    chart = chart_from_dict(spec)
    if not SizeChartRepository(s).update_at_version(chart_id, row.version, name=chart.name, spec=chart.to_dict(),
                                                    version=row.version + 1, updated_at=utcnow()):
        raise PreconditionFailed(_STALE.format("a newer version"))
    _forget(chart_id)
    s.expire_all()
    return chart_out(chart_id, chart, SizeChartRepository(s).get(chart_id))


def delete_chart(s: Session, chart_id: str, tenant: Tenant, if_match=None) -> None:
    row = _writable(s, chart_id, tenant, if_match, "deleted")
    if not SizeChartRepository(s).delete(chart_id, row.version if if_match is not None else None) \
            and if_match is not None:
        raise PreconditionFailed(_STALE.format("a newer version"))
    _forget(chart_id)


def chart_csv(s: Session, chart_id: str, unit: str | None, tenant: Tenant) -> str:
    chart, _ = load_chart(s, chart_id, tenant)
    return chart_to_csv(chart, unit=unit)


def evaluate(s: Session, chart_id: str, req: EvaluateRequest, tenant: Tenant) -> dict:
    get_dataset(s, req.dataset_id, tenant)
    chart, _ = load_chart(s, chart_id, tenant)
    ids, X, genders = measured_population(s, req.dataset_id, chart.dims, req.gender)
    ev = evaluate_chart(chart, X, strict=req.strict, genders=genders)
    out = ev.to_dict()
    labels = chart.labels
    out.update(chart_id=chart_id, dataset_id=req.dataset_id, unit=chart.unit,
               bodies=[{"body_id": i, "size": labels[a] if a >= 0 else None, "nearest": labels[n]}
                       for i, a, n in zip(ids, ev.assignment.tolist(), ev.nearest.tolist())])
    return out


def _check_dims_widths(req) -> None:
    unknown = [d for d in req.dims if d not in CANONICAL_MEASUREMENTS]
    if unknown:
        raise InputError(f"unknown dim {unknown[0]!r}: use {', '.join(CANONICAL_MEASUREMENTS)}")
    if len(req.width) != len(req.dims):
        raise InputError(f"give one width per dim: {len(req.dims)} dims, {len(req.width)} widths")
    if not all(np.isfinite(w) and w > 0 for w in req.width):  # NaN passes a `<= 0` test
        raise InputError("every effective width must be a positive, finite number")
    if len(set(req.dims)) != len(req.dims):
        raise InputError("give each dim once")


def queue_optimize(s: Session, req: OptimizeRequest, tenant: Tenant) -> Job:
    """The job (and the chart it stores) is the dataset's owner's."""
    get_dataset(s, req.dataset_id, tenant)
    _check_dims_widths(req)
    measured_population(s, req.dataset_id, req.dims, req.gender)  # 409 now rather than a failed job later
    job = new_chart_job(s, req.dataset_id)
    s.commit()
    queue_chart_optimisation(job.id, req.model_dump())
    return job


CURVE_MIN_PEOPLE = 10


def queue_curve(s: Session, req: CurveRequest, tenant: Tenant) -> Job:
    """Queue the coverage-sizes curve K = 1 .. max_sizes on a dataset (the job's result holds its rows)."""
    get_dataset(s, req.dataset_id, tenant)
    _check_dims_widths(req)
    # 409 (no such bodies) or 422 (a market they cannot reach) now, not a failed job later
    ids, _, weights = curve_population(s, req.model_dump())
    if len(ids) < CURVE_MIN_PEOPLE:
        raise Conflict(f"the curve needs at least {CURVE_MIN_PEOPLE} measured people with {', '.join(req.dims)}; "
                       f"dataset {req.dataset_id} has {len(ids)}")
    if weights is not None and np.count_nonzero(weights) < CURVE_MIN_PEOPLE:
        raise Conflict(f"only {np.count_nonzero(weights)} of the {len(ids)} people fall inside the market's bands; "
                       f"the curve needs at least {CURVE_MIN_PEOPLE}")
    job = new_chart_job(s, req.dataset_id, kind="size_curve")
    s.commit()
    queue_size_curve(job.id, req.model_dump())  # a broker that is down: the job ends FAILURE, 503
    return job


def grading(s: Session, chart_id: str, dataset_id: str, tenant: Tenant) -> dict:
    """The chart's grading table over the dataset's measured bodies: every measurement they all have, in mm."""
    get_dataset(s, dataset_id, tenant)
    chart, _ = load_chart(s, chart_id, tenant)
    ids, values = measured_values(s, dataset_id, chart.dims)
    out = grading_table(chart, values)
    out.update(chart_id=chart_id, dataset_id=dataset_id, n_bodies=len(ids))
    return out


def recommend(s_factory, chart_id: str, req: RecommendRequest, tenant: Tenant) -> dict:
    chart = cached_chart(s_factory, chart_id, tenant)
    if (req.measurements is None) == (req.body_id is None):
        raise InputError("give either measurements (with a unit) or a body_id")
    if req.body_id is not None:
        s = s_factory()
        try:
            from bodyatlas.store.repositories import BodyRepository

            body = BodyRepository(s).get_visible(req.body_id, tenant)
        finally:
            s.close()
        if body is None:
            raise NotFound(f"no body {req.body_id!r}")
        if not body.measurements:
            raise Conflict(f"body {body.id} has no measurements yet (state {body.state})")
        f = MM_PER_UNIT[req.unit]
        values = {d: float(v) / f for d, v in body.measurements.items()}
    else:
        values = req.measurements
    out = recommend_size(chart, values, unit=req.unit, strict=req.strict)
    out["chart_id"] = chart_id
    return out


# ------------------------------------------------------------------------- spec sheets (CSV, XLSX)
IMPORT_FORMATS = ("json", "csv", "xlsx")


def chart_spec_csv(s: Session, chart_id: str, unit: str | None, delimiter: str, decimal: str, layout: str,
                   tenant: Tenant) -> str:
    from bodyatlas.sizing.spec import chart_to_spec_csv

    chart, _ = load_chart(s, chart_id, tenant)
    return chart_to_spec_csv(chart, delimiter=delimiter, decimal=decimal, unit=unit, layout=layout)


def chart_xlsx(s: Session, chart_id: str, unit: str | None, layout: str, tenant: Tenant,
               dataset_id: str | None = None) -> bytes:
    """The spec-sheet workbook; with `dataset_id`, a second worksheet with the chart's grading on that dataset."""
    from bodyatlas.sizing.spec import chart_to_xlsx

    chart, _ = load_chart(s, chart_id, tenant)
    table = grading(s, chart_id, dataset_id, tenant) if dataset_id else None
    return chart_to_xlsx(chart, unit=unit, layout=layout, grading=table)


def grading_csv(s: Session, chart_id: str, dataset_id: str, unit: str | None, delimiter: str, decimal: str,
                tenant: Tenant) -> str:
    """The chart's grading table on a dataset as CSV, in `unit` (the chart's by default)."""
    from bodyatlas.sizing.spec import grading_to_csv

    table = grading(s, chart_id, dataset_id, tenant)
    chart, _ = load_chart(s, chart_id, tenant)
    return grading_to_csv(table, unit or chart.unit, chart.name, delimiter=delimiter, decimal=decimal)


def import_format(data: bytes, fmt: str | None, filename: str | None) -> str:
    """The format of an uploaded chart: as given, else by the file's suffix, else by its first bytes."""
    if fmt:
        return fmt
    suffix = (filename or "").rsplit(".", 1)[-1].lower() if filename and "." in filename else ""
    if suffix in IMPORT_FORMATS:
        return suffix
    if data[:4] == b"PK\x03\x04":
        return "xlsx"
    return "json" if data.lstrip()[:1] == b"{" else "csv"


def import_chart(s: Session, data: bytes, fmt: str, unit: str | None, name: str | None, delimiter: str | None,
                 decimal: str | None, owner: str | None = None) -> SizeChartOut:
    """Store a chart from JSON, a CSV (the seed's layout or a spec sheet) or an XLSX spec sheet."""
    import json

    from bodyatlas.sizing.spec import chart_from_spec_csv, chart_from_xlsx, is_spec_sheet

    if fmt == "xlsx":
        chart = chart_from_xlsx(data, unit=unit, name=name)
    else:
        text = data.decode("utf-8-sig", errors="replace")
        if not text.strip():
            raise InputError(f"the chart {fmt.upper()} is empty")
        if fmt == "json":
            try:
                spec = json.loads(text)
            except json.JSONDecodeError as exc:
                raise InputError(f"the chart is not valid JSON (line {exc.lineno}: {exc.msg})") from None
            if isinstance(spec, dict) and not spec.get("name"):
                spec = {**spec, "name": name or "chart"}
            chart = chart_from_dict(_checked_contract(spec))
        elif delimiter or decimal or is_spec_sheet(text):
            chart = chart_from_spec_csv(text, delimiter=delimiter, decimal=decimal, unit=unit, name=name)
        else:
            chart = chart_from_csv(text, unit=unit, name=name)
    row = SizeChartRepository(s).create(name=chart.name, spec=chart.to_dict(), owner=owner)
    return chart_out(row.id, chart, row)


def _checked_contract(spec) -> dict:
    """A JSON chart checked against the contract's schema first (as POST /size-charts does), in a sentence."""
    from pydantic import ValidationError

    from bodyatlas.api.schemas import SizeChartIn

    try:
        SizeChartIn.model_validate(spec)  # the types; the dict itself goes on (its description and meta too)
        return spec
    except ValidationError as exc:
        e = exc.errors()[0]
        where = ".".join(str(x) for x in e.get("loc", ())) or "the chart"
        raise InputError(f"the chart JSON does not follow the contract: {where}: {e.get('msg')}") from None
