"""Fit models: the representative body of each size of a chart on a dataset (a job), its result, its meshes.

A size's fit model is the vertex mean of its people's bodies in template topology (stored as a
body with `source = "representative"`, measured) and their medoid (a real person), as for
clusters; the worker task (`worker/tasks/sizing.py: fit_models`) computes them.
"""

from __future__ import annotations

from urllib.parse import quote

from sqlalchemy.orm import Session

from bodyatlas.api.schemas import FitModelsRequest
from bodyatlas.api.services import Conflict, NotFound
from bodyatlas.api.services.bodies import get_body
from bodyatlas.api.services.charts import load_chart
from bodyatlas.api.services.datasets import get_dataset
from bodyatlas.jobs import meshed_population, new_chart_job, queue_fit_models
from bodyatlas.store.models import Body, Job
from bodyatlas.store.repositories import JobRepository, Tenant
from bodyatlas.errors import InputError

KIND = "fit_models"
WHICH = ("average", "medoid")


def queue(s: Session, req: FitModelsRequest, tenant: Tenant) -> Job:
    """Queue the fit models of `req.chart_id` on `req.dataset_id` (the dataset owner's job)."""
    get_dataset(s, req.dataset_id, tenant)
    chart, _ = load_chart(s, req.chart_id, tenant)
    meshed_population(s, req.dataset_id, chart.dims, req.gender)  # 409 now rather than a failed job later
    job = new_chart_job(s, req.dataset_id, kind=KIND)
    job.chart_id = req.chart_id
    s.commit()
    queue_fit_models(job.id, {**req.model_dump(), "chart": chart.to_dict()})  # the chart as it is now
    return job


def get_job(s: Session, job_id: str, tenant: Tenant) -> Job:
    job = JobRepository(s).get_visible(job_id, tenant)
    if job is None or job.kind != KIND:
        raise NotFound(f"no fit models {job_id!r}")
    return job


def fit_models_out(s: Session, job_id: str, tenant: Tenant, prefix: str) -> dict:
    """The job's state and, once done, per size: people, representative and medoid bodies, measurements, GLB."""
    job = get_job(s, job_id, tenant)
    out = {"id": job.id, "state": job.state, "progress": job.progress, "message": job.message, "error": job.error,
           "chart_id": job.chart_id, "dataset_id": job.dataset_id}
    if job.state == "SUCCESS" and job.result:
        out.update(job.result)
        for row in out.get("sizes", []):
            if row.get("representative_body_id"):
                # quoted, "/" kept: the route takes the label as a path ("S/M" is a size label)
                row["glb"] = f"{prefix}/fit-models/{job.id}/sizes/{quote(row['label'], safe='/')}/mesh.glb"
    return out


def size_body(s: Session, job_id: str, label: str, which: str, tenant: Tenant) -> Body:
    """The body of one size's fit model: its vertex mean (`average`) or its medoid."""
    if which not in WHICH:
        raise InputError(f"unknown fit-model body {which!r}: use average or medoid")
    job = get_job(s, job_id, tenant)
    if job.state != "SUCCESS" or not job.result:
        raise Conflict(f"the fit models {job_id} are not done yet (state {job.state})")
    row = next((r for r in job.result.get("sizes", []) if r["label"] == label), None)
    if row is None:
        raise NotFound(f"chart {job.chart_id} has no size {label!r}")
    body_id = row.get("representative_body_id" if which == "average" else "medoid_body_id")
    if body_id is None:
        raise Conflict(f"size {label} of chart {job.chart_id} fits nobody in dataset {job.dataset_id}: "
                       "it has no fit model")
    return get_body(s, body_id, tenant)
