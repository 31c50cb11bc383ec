"""Bodies, jobs and the queueing of their work: the one place the API (and the reaper) start work.

Per body, a chain of immutable stage tasks tracked by one Job (`STAGES` gives each stage's
share of the job's 0-1 progress); per dataset, an analysis after the bodies' chains (a chord).
Tasks are addressed by name, so this module imports neither the worker's tasks nor the core:
importing it (the API does) stays light, and the worker -> API direction never appears.
Outbox: the rows are committed before publishing; once the broker has taken the messages the
jobs are marked published (`heartbeat_at`), and the reaper publishes what was never marked.
"""

from __future__ import annotations

import numpy as np
from celery import chain, chord, group
from sqlalchemy import select, update
from sqlalchemy.orm import Session

from bodyatlas.errors import Conflict, Unavailable
from bodyatlas.sizing.market import market_weights
from bodyatlas.store.models import Analysis, Body, Dataset, Job, new_id, utcnow
from bodyatlas.store.repositories import BodyRepository, JobRepository
from bodyatlas.worker.app import celery_app
from bodyatlas.worker.context import store

# Progress share of each stage, per body source: (stage, start, end) on the job's 0-1 scale.
STAGES = {
    "scan": [("fit", 0.0, 0.7), ("measure", 0.7, 0.75), ("spectrum", 0.75, 1.0)],
    "row": [("synthesise", 0.0, 0.5), ("measure", 0.5, 0.6), ("spectrum", 0.6, 1.0)],
    "demo": [("synthesise", 0.0, 0.5), ("measure", 0.5, 0.6), ("spectrum", 0.6, 1.0)],
    "enriched": [("enrich", 0.0, 0.8), ("measure", 0.8, 1.0)],
}
TASK_OF_STAGE = {
    "fit": "bodyatlas.heavy.fit", "synthesise": "bodyatlas.heavy.synthesise", "enrich": "bodyatlas.light.enrich",
    "measure": "bodyatlas.light.measure", "spectrum": "bodyatlas.heavy.spectrum",
}
ANALYSIS_TASK = "bodyatlas.heavy.analysis"
OPTIMIZE_CHART_TASK = "bodyatlas.light.optimize_chart"
SIZE_CURVE_TASK = "bodyatlas.light.size_curve"
FIT_MODELS_TASK = "bodyatlas.heavy.fit_models"  # reads every fitting body's mesh
DEMO_BODY_TASK = "bodyatlas.heavy.generate_demo_body"


def stage_task_id(job_id: str, stage: str) -> str:
    return f"{job_id}-{stage}"


def pipeline_task_ids(job_id: str, source: str) -> list[str]:
    return [stage_task_id(job_id, stage) for stage, _, _ in STAGES[source]]


def pipeline_signature(body_id: str, job_id: str, source: str, first_stage: str | None = None):
    """The chain of stages of one body (from `first_stage` on); task ids derive from the job id (cancel revokes them)."""
    names = [stage for stage, _, _ in STAGES[source]]
    names = names[names.index(first_stage):] if first_stage else names
    return chain(*[celery_app.signature(TASK_OF_STAGE[stage], args=(body_id, job_id), immutable=True,
                                        task_id=stage_task_id(job_id, stage)) for stage in names])


def analysis_signature(analysis_id: str, job_id: str):
    return celery_app.signature(ANALYSIS_TASK, args=(analysis_id, job_id), immutable=True,
                                task_id=stage_task_id(job_id, "analysis"))


# ------------------------------------------------------------------------------ rows
def new_body_with_job(s: Session, ds: Dataset, source: str, **fields) -> tuple[Body, str]:
    """A PENDING body and its pipeline job (not yet queued). Returns (body, job_id)."""
    # ids given here, not by a flush per row: one flush at commit for a whole upload (1,000 rows: 5 s less)
    body_id, job_id = new_id(), new_id()
    body = Body(id=body_id, dataset_id=ds.id, source=source, state="PENDING", job_id=job_id, **fields)
    job = JobRepository(s).model(id=job_id, kind="body_pipeline", body_id=body_id, dataset_id=ds.id, state="PENDING",
                                 stage="queued", task_ids=pipeline_task_ids(job_id, source))
    s.add_all([body, job])
    return body, job_id


def new_derived_body(s: Session, parent: Body, source: str, kind: str, **fields) -> tuple[Body, Job]:
    """A PENDING body made from `parent` (e.g. enriched) and its job of `kind` (not yet queued)."""
    body = Body(dataset_id=parent.dataset_id, source=source, parent_id=parent.id, state="PENDING", **fields)
    s.add(body)
    s.flush()
    job = Job(kind=kind, body_id=body.id, dataset_id=parent.dataset_id, state="PENDING", stage="queued")
    s.add(job)
    s.flush()
    job.task_ids = pipeline_task_ids(job.id, source)
    body.job_id = job.id
    return body, job


def new_analysis_with_job(s: Session, ds: Dataset, params: dict) -> tuple[str, str]:
    """An analysis of the dataset and its job (not yet queued): (analysis_id, job_id)."""
    a = Analysis(dataset_id=ds.id, state="PENDING", params=params)
    s.add(a)
    s.flush()
    job = Job(kind="analysis", dataset_id=ds.id, analysis_id=a.id, state="PENDING", stage="queued",
              message="queued: starts once every body of the dataset has finished")
    s.add(job)
    s.flush()
    job.task_ids = [stage_task_id(job.id, "analysis")]
    a.job_id = job.id
    return a.id, job.id


def new_chart_job(s: Session, dataset_id: str, kind: str = "optimize_chart") -> Job:
    """The job of a chart optimisation or a size curve (its one task's id is the job's; an optimised chart's too)."""
    job = Job(kind=kind, dataset_id=dataset_id, state="PENDING", stage="queued")
    s.add(job)
    s.flush()
    job.task_ids = [job.id]
    return job


def measured_population(s: Session, dataset_id: str, dims, gender: str | None = None):
    """(body ids, (n, len(dims)) mm matrix, genders) of a dataset's measured bodies: a chart's population."""
    rows = _measured_bodies(s, dataset_id, dims, gender)
    X = np.array([[float(b.measurements[d]) for d in dims] for b in rows])
    return [b.id for b in rows], X, [b.gender for b in rows]


def measured_values(s: Session, dataset_id: str, dims, gender: str | None = None):
    """(body ids, {measurement: (n,) mm, NaN where a body lacks it}) over the bodies with all `dims`."""
    rows = _measured_bodies(s, dataset_id, dims, gender)
    names = sorted({m for b in rows for m in b.measurements})
    values = {m: np.array([float(b.measurements.get(m, np.nan)) for b in rows]) for m in names}
    return [b.id for b in rows], values


def curve_population(s: Session, request: dict):
    """(body ids, (n, len(dims)) mm matrix, weights or None) for a curve request: with a `market`, the
    raking weights of its marginals over the bodies' values (`sizing.market.market_weights`)."""
    ids, X, _genders = measured_population(s, request["dataset_id"], request["dims"], request.get("gender"))
    market = request.get("market")
    if not market:
        return ids, X, None
    _, values = measured_values(s, request["dataset_id"], request["dims"], request.get("gender"))
    return ids, X, market_weights(values, market)


def meshed_population(s: Session, dataset_id: str, dims, gender: str | None = None):
    """(bodies, (n, len(dims)) mm matrix) of a dataset's measured bodies that have a mesh (a fit model's people)."""
    rows = [b for b in _measured_bodies(s, dataset_id, dims, gender) if b.mesh_key]
    if not rows:
        raise Conflict(f"dataset {dataset_id} has no measured bodies with a mesh yet: a fit model averages meshes")
    return rows, np.array([[float(b.measurements[d]) for d in dims] for b in rows])


def _measured_bodies(s: Session, dataset_id: str, dims, gender: str | None):
    q = select(Body).where(Body.dataset_id == dataset_id, Body.measurements.is_not(None),
                           Body.source.in_(("scan", "row", "demo"))).order_by(Body.created_at, Body.id)
    bodies = [b for b in s.scalars(q) if gender is None or b.gender == gender]
    rows = [b for b in bodies if all(d in b.measurements for d in dims)]
    if not rows:
        missing = "" if not bodies else f" with {', '.join(dims)}"
        raise Conflict(f"dataset {dataset_id} has no measured bodies{missing} yet"
                       + (f" (gender {gender})" if gender else ""))
    return rows


# ------------------------------------------------------------------------------ queueing
def queue_pipelines(items: list[tuple[str, str, str]], analysis: tuple[str, str] | None = None) -> None:
    """Queue the chains of (body_id, job_id, source); with `analysis` = (analysis_id, job_id), as a chord."""
    sigs = [pipeline_signature(b, j, src) for b, j, src in items]
    if analysis is not None:
        callback = analysis_signature(*analysis)
        if sigs:
            chord(group(sigs), callback).apply_async()
        else:
            callback.apply_async()
    else:
        for sig in sigs:
            sig.apply_async()
    mark_published([j for _, j, _ in items] + ([analysis[1]] if analysis else []))


def queue_chart_optimisation(job_id: str, request: dict) -> None:
    _publish_or_fail(job_id, lambda: celery_app.signature(OPTIMIZE_CHART_TASK, args=[job_id, request])
                     .apply_async(task_id=job_id))


def queue_size_curve(job_id: str, request: dict) -> None:
    _publish_or_fail(job_id, lambda: celery_app.signature(SIZE_CURVE_TASK, args=[job_id, request])
                     .apply_async(task_id=job_id))


def queue_fit_models(job_id: str, request: dict) -> None:
    _publish_or_fail(job_id, lambda: celery_app.signature(FIT_MODELS_TASK, args=[job_id, request])
                     .apply_async(task_id=job_id))


def requeue_body_chain(body_id: str, job_id: str, source: str, stage: str) -> None:
    """Publish a body's chain again from `stage` on (the reaper: a lost task, an unpublished job)."""
    pipeline_signature(body_id, job_id, source, first_stage=stage).apply_async()


def requeue_analysis(analysis_id: str, job_id: str) -> None:
    analysis_signature(analysis_id, job_id).apply_async()


def queue_demo_generation(job_id: str, body_id: str, seed: int) -> None:
    _publish_or_fail(job_id, lambda: celery_app.signature(DEMO_BODY_TASK, args=[job_id, body_id, seed])
                     .apply_async(task_id=job_id), body_id=body_id)


def _publish_or_fail(job_id: str, publish, body_id: str | None = None) -> None:
    """Publish one task; a broker that is down ends its (committed) job FAILURE and answers 503: no job waits forever."""
    try:
        publish()
    except Exception as exc:  # noqa: BLE001 - kombu raises many kinds when the broker is down
        message = "the task queue was unreachable: nothing was queued; send the request again"
        with store() as s:
            JobRepository(s).update(job_id, state="FAILURE", error=message)
            if body_id is not None:
                BodyRepository(s).update(body_id, state="FAILURE", error=message)
        raise Unavailable(f"the task queue is unreachable ({type(exc).__name__}): nothing was queued; "
                          "try again") from None


def mark_published(job_ids: list[str]) -> None:
    if not job_ids:
        return
    with store() as s:
        s.execute(update(Job).where(Job.id.in_(job_ids), Job.heartbeat_at.is_(None)).values(heartbeat_at=utcnow()))
        s.commit()
