"""Size charts: CRUD (JSON, CSV, XLSX spec sheets), evaluate on a dataset, optimise from one, recommend a size."""

from typing import Literal

from fastapi import APIRouter, Depends, Query, Request, Response
from fastapi.responses import JSONResponse
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool

from bodyatlas.api import examples
from bodyatlas.api.auth import read_only, tenant
from bodyatlas.api.conditional import accepted, if_match_satisfied, not_modified, not_modified_response
from bodyatlas.api.examples import json_example
from bodyatlas.api.deps import PageParams, db_session, page_params, session_maker
from bodyatlas.api.routes import (ACCEPTED, API_PREFIX, ETAG_HEADER, UPDATED_SINCE, OptionalTimestamp, conditional,
                                  errors)
from bodyatlas.api.schemas import (CurveRequest, EvaluateRequest, JobOut, OptimizeRequest, Page, RecommendRequest,
                                   SizeChartIn, SizeChartOut, Unit)
from bodyatlas.api.services import charts as service
from bodyatlas.store.repositories import Tenant
from bodyatlas.errors import InputError

CHART_CSV_MAX_BYTES = 1_000_000
CHART_IMPORT_MAX_BYTES = 2_100_000  # an XLSX spec sheet (sizing/spec.py: XLSX_MAX_BYTES) and a multipart envelope
XLSX_MEDIA_TYPE = "application/vnd.openxmlformats-officedocument.spreadsheetml.sheet"

router = APIRouter(prefix="/size-charts", tags=["size-charts"])


@router.get("", response_model=Page[SizeChartOut], responses=errors(422))
def list_charts(page: PageParams = Depends(page_params), updated_since: OptionalTimestamp = UPDATED_SINCE,
                s: Session = Depends(db_session), t: Tenant = Depends(tenant)):
    """Built-in charts (brand-a, brand-b: the seed's Tables 4 and 5) first, then the key's stored ones; with
    `updated_since`, only the stored charts created or replaced (PUT) since (the built-ins never change)."""
    items, total = service.list_charts(s, page.limit, page.offset, t, updated_since=updated_since)
    return Page(items=items, total=total, limit=page.limit, offset=page.offset)


@router.post("", response_model=SizeChartOut, status_code=201, responses=errors(422, body=True))
def create_chart(chart: SizeChartIn, s: Session = Depends(db_session), t: Tenant = Depends(tenant)):
    """Store a chart given as the JSON contract (validated: overlapping labels, min > max, unknown dims...)."""
    return service.create_chart(s, chart.model_dump(exclude_none=True), owner=t.key_id)


@router.post("/csv", response_model=SizeChartOut, status_code=201, responses=errors(422, body=True),
             openapi_extra={"requestBody": {"content": {"text/csv": {"schema": {"type": "string"},
                                                                      "example": examples.CHART_CSV}}}})
async def import_chart_csv(request: Request, unit: Unit | None = None, name: str | None = None,
                           s: Session = Depends(db_session), t: Tenant = Depends(tenant)):
    """Store a chart from CSV in the layout of the seed's Tables 4-6 (rows: dims' min and max; columns: sizes)."""
    buf = bytearray()
    async for chunk in request.stream():  # a chart is a few kB: refuse a large body while it arrives
        buf += chunk
        if len(buf) > CHART_CSV_MAX_BYTES:
            raise InputError(f"the chart CSV is over {CHART_CSV_MAX_BYTES // 1000} kB: a size chart is a few kB")
    text = bytes(buf).decode("utf-8-sig", errors="replace")
    if not text.strip():
        raise InputError("the chart CSV is empty")
    # parsing and the store write run in a thread: the event loop keeps serving other requests
    return await run_in_threadpool(service.create_chart_csv, s, text, unit, name, t.key_id)


@router.get("/{chart_id}", response_model=SizeChartOut, responses={**conditional(), **errors(404)})
def get_chart(chart_id: str, request: Request, response: Response, s: Session = Depends(db_session),
              t: Tenant = Depends(tenant)):
    """The chart, with its version's ETag (send it back in If-Match to PUT or DELETE it safely)."""
    chart, row = service.load_chart(s, chart_id, t)
    etag = service.chart_etag(chart_id, row.version if row else 1)
    if not_modified(request, etag):
        return not_modified_response(etag, "private, no-cache")
    response.headers["ETag"] = etag
    return service.chart_out(chart_id, chart, row)


@router.get("/{chart_id}/chart.csv", response_class=Response,
            responses={200: {"content": {"text/csv": {"example": examples.CHART_CSV}}}, **errors(404, 422)})
def get_chart_csv(chart_id: str, unit: Unit | None = None, s: Session = Depends(db_session),
                  t: Tenant = Depends(tenant)):
    return Response(service.chart_csv(s, chart_id, unit, t), media_type="text/csv",
                    headers={"Content-Disposition": f'attachment; filename="{chart_id}.csv"'})


@router.get("/{chart_id}/spec.csv", response_class=Response,
            responses={200: {"content": {"text/csv": {"example": examples.SPEC_CSV}}}, **errors(404, 422)})
def get_chart_spec_csv(chart_id: str, unit: Unit | None = None, delimiter: Literal[",", ";", "tab"] = ",",
                       decimal: Literal[".", ","] = ".", layout: Literal["values", "grades"] = "values",
                       s: Session = Depends(db_session), t: Tenant = Depends(tenant)):
    """The chart as a PLM spec-sheet CSV: a row per point of measure (POM code, POM, type, unit, Tol -, Tol +,
    ease), a column per size; `delimiter` and `decimal` for spreadsheets set to a decimal comma."""
    return Response(service.chart_spec_csv(s, chart_id, unit, delimiter, decimal, layout, t), media_type="text/csv",
                    headers={"Content-Disposition": f'attachment; filename="{chart_id}-spec.csv"'})


@router.get("/{chart_id}/chart.xlsx", response_class=Response,
            responses={200: {"content": {XLSX_MEDIA_TYPE: {}}}, **errors(404, 409, 422)})
def get_chart_xlsx(chart_id: str, unit: Unit | None = None, layout: Literal["values", "grades"] = "values",
                   dataset_id: str | None = Query(None, description="add a Grading worksheet: the chart's grading "
                                                                      "table on this dataset's measured bodies"),
                   s: Session = Depends(db_session), t: Tenant = Depends(tenant)):
    """The chart as an XLSX spec sheet (the layout of spec.csv, numbers as numbers); with `dataset_id`, a second
    worksheet "Grading": per size the people and each measurement's mean, SD and grade on that dataset."""
    return Response(service.chart_xlsx(s, chart_id, unit, layout, t, dataset_id=dataset_id),
                    media_type=XLSX_MEDIA_TYPE,
                    headers={"Content-Disposition": f'attachment; filename="{chart_id}.xlsx"'})


@router.get("/{chart_id}/grading.csv", response_class=Response,
            responses={200: {"content": {"text/csv": {"example": examples.GRADING_CSV}}}, **errors(404, 409, 422)})
def get_grading_csv(chart_id: str, dataset_id: str, unit: Unit | None = None,
                    delimiter: Literal[",", ";", "tab"] = ",", decimal: Literal[".", ","] = ".",
                    s: Session = Depends(db_session), t: Tenant = Depends(tenant)):
    """The chart's grading table on a dataset as CSV (a PLM spec sheet's grading): the people per size, then per
    measurement its mean, SD and grade per size, in `unit` (the chart's by default)."""
    return Response(service.grading_csv(s, chart_id, dataset_id, unit, delimiter, decimal, t), media_type="text/csv",
                    headers={"Content-Disposition": f'attachment; filename="{chart_id}-grading.csv"'})


@router.post("/import", response_model=SizeChartOut, status_code=201, responses=errors(422, body=True),
             openapi_extra={"requestBody": {"content": {
                 "multipart/form-data": {"schema": {"type": "object", "properties": {
                     "file": {"type": "string", "format": "binary"}}}},
                 XLSX_MEDIA_TYPE: {"schema": {"type": "string", "format": "binary"}},
                 "text/csv": {"schema": {"type": "string"}, "example": examples.SPEC_CSV}}}})
async def import_chart(request: Request, format: Literal["json", "csv", "xlsx"] | None = None,
                       unit: Unit | None = None, name: str | None = Query(default=None, max_length=200),
                       delimiter: Literal[",", ";", "tab"] | None = None, decimal: Literal[".", ","] | None = None,
                       s: Session = Depends(db_session), t: Tenant = Depends(tenant)):
    """Store a chart from a file: JSON, CSV (the seed's layout, or a spec sheet with `,` or `;`, a decimal
    point or comma, inch fractions) or XLSX (a spec sheet). The file is the body, or a multipart `file` field;
    `format` is taken from the file name or its first bytes when not given."""
    buf = bytearray()
    async for chunk in request.stream():  # bounded while it arrives
        buf += chunk
        if len(buf) > CHART_IMPORT_MAX_BYTES:
            raise InputError(f"the chart file is over {CHART_IMPORT_MAX_BYTES // 1_000_000} MB: a size chart is "
                             "a few kB (an XLSX tens of kB)")
    data, filename = bytes(buf), None
    if request.headers.get("content-type", "").lower().startswith("multipart/form-data"):
        data, filename = await _multipart_file(request, data)
    if not data.strip():
        raise InputError("the chart file is empty")
    fmt = service.import_format(data, format, filename)
    # parsing (openpyxl, the CSV scans) and the store write run in a thread, off the event loop
    return await run_in_threadpool(service.import_chart, s, data, fmt, unit, name,
                                   {"tab": "\t"}.get(delimiter, delimiter), decimal, t.key_id)


async def _multipart_file(request: Request, body: bytes) -> tuple[bytes, str | None]:
    """The `file` field of a multipart body already read (and bounded) into `body`."""
    sent = False

    async def replay():
        nonlocal sent
        if sent:
            return {"type": "http.disconnect"}
        sent = True
        return {"type": "http.request", "body": body, "more_body": False}

    try:
        form = await Request(request.scope, replay).form()
    except Exception as exc:  # a malformed multipart body (python-multipart raises its own kinds)
        raise InputError(f"the multipart body cannot be read ({type(exc).__name__})") from None
    f = form.get("file")
    if f is None or isinstance(f, str):
        raise InputError("the multipart body has no 'file' field with the chart")
    data = await f.read()
    await form.close()
    return data, f.filename


def _if_match(request: Request):
    return (lambda etag: if_match_satisfied(request, etag)) if request.headers.get("if-match") else None


@router.put("/{chart_id}", response_model=SizeChartOut,
            responses={200: {"headers": ETAG_HEADER}, **errors(404, 409, 412, 422, body=True)})
def replace_chart(chart_id: str, chart: SizeChartIn, request: Request, response: Response,
                  s: Session = Depends(db_session), t: Tenant = Depends(tenant)):
    """Replace a stored chart (a new version). With `If-Match: <ETag>` it is written only if the chart is still at
    that version, else 412 and nothing changes; the answer carries the new version's ETag."""
    out = service.replace_chart(s, chart_id, chart.model_dump(exclude_none=True), t, if_match=_if_match(request))
    response.headers["ETag"] = service.chart_etag(chart_id, out.version)
    return out


@router.delete("/{chart_id}", status_code=204, response_class=Response, responses=errors(404, 409, 412))
def delete_chart(chart_id: str, request: Request, s: Session = Depends(db_session), t: Tenant = Depends(tenant)):
    """Delete a stored chart; with `If-Match`, only if it is still at that version (else 412)."""
    service.delete_chart(s, chart_id, t, if_match=_if_match(request))
    return Response(status_code=204)


@router.post("/{chart_id}/evaluate", responses={**json_example(examples.EVALUATE), **errors(404, 409, 422, body=True)})
@read_only
def evaluate_chart(chart_id: str, req: EvaluateRequest, s: Session = Depends(db_session),
                   t: Tenant = Depends(tenant)) -> dict:
    """Fit of the chart on a dataset's measured bodies: fit %, outliers %, people per size, which dims kept
    outliers out, and the size of every body."""
    return service.evaluate(s, chart_id, req, t)


@router.post("/optimize", response_model=JobOut, status_code=202,
             responses={**ACCEPTED, **errors(404, 409, 422, 503, body=True)})
def optimize_chart(req: OptimizeRequest, response: Response, s: Session = Depends(db_session),
                   t: Tenant = Depends(tenant)):
    """Queue the optimisation of K sizes with the given effective widths on a dataset; the job's result names
    the new chart."""
    job = service.queue_optimize(s, req, t)
    accepted(response, f"{API_PREFIX}/jobs/{job.id}")
    return job


@router.post("/curve", response_model=JobOut, status_code=202,
             responses={**ACCEPTED, **errors(404, 409, 422, 503, body=True)})
def size_curve(req: CurveRequest, response: Response, s: Session = Depends(db_session), t: Tenant = Depends(tenant)):
    """Queue the coverage-sizes curve: for K = 1 .. max_sizes, the held-out fit (with a 95 % interval) of the
    best K sizes placed on 70 % of the dataset's people; the job's result holds one row per K."""
    job = service.queue_curve(s, req, t)
    accepted(response, f"{API_PREFIX}/jobs/{job.id}")
    return job


@router.get("/{chart_id}/grading", responses={**json_example(examples.GRADING), **errors(404, 409, 422)})
def grading(chart_id: str, dataset_id: str, s: Session = Depends(db_session), t: Tenant = Depends(tenant)) -> dict:
    """The chart's grading table on a dataset's measured bodies: per size, the people and each measurement's
    mean, SD and grade (the step from the size below), in mm."""
    return service.grading(s, chart_id, dataset_id, t)


@router.post("/{chart_id}/recommend", response_class=JSONResponse,
             responses={**json_example(examples.RECOMMEND, description="{chart, rule, fits, size, nearest, unit, dims: "
                                       "{dim: {value, lower, max, below, above, margin, out_by}}, also_fits}"),
                        **errors(404, 409, 422, body=True)})
@read_only
async def recommend(chart_id: str, req: RecommendRequest, sessions=Depends(session_maker),
                    t: Tenant = Depends(tenant)):
    """The size for one person's measurements (or a body), with the margin on each dim; answered at once.

    Runs on the event loop (no thread hop) from a per-process cache of the compiled chart:
    a few array operations per request.
    """
    if req.body_id is not None:  # a store read: off the event loop
        from starlette.concurrency import run_in_threadpool

        return JSONResponse(await run_in_threadpool(service.recommend, sessions, chart_id, req, t))
    return JSONResponse(service.recommend(sessions, chart_id, req, t))
