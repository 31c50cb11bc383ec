"""Jobs: show, list, cancel."""

from __future__ import annotations

from sqlalchemy.orm import Session

from bodyatlas.api.services import Conflict, found
from bodyatlas.store.models import Job
from bodyatlas.store.repositories import TERMINAL_JOB_STATES, BodyRepository, JobRepository, Tenant


def get_job(s: Session, job_id: str, tenant: Tenant) -> Job:
    return found(JobRepository(s).get_visible(job_id, tenant), "job", job_id)


def cancel_job(s: Session, job_id: str, tenant: Tenant) -> Job:
    """Mark the job REVOKED, revoke its queued tasks; a running stage stops at its next check."""
    job = get_job(s, job_id, tenant)
    if job.state in TERMINAL_JOB_STATES:
        raise Conflict(f"job {job_id} has already finished ({job.state})")
    JobRepository(s).update(job_id, state="REVOKED", message="cancelled")
    if job.body_id:
        body = BodyRepository(s).get(job.body_id)
        if body is not None and body.state not in ("SUCCESS", "FAILURE"):
            BodyRepository(s).update(job.body_id, state="CANCELLED", error="cancelled by request")
    if job.analysis_id:
        from bodyatlas.store.repositories import AnalysisRepository

        AnalysisRepository(s).update(job.analysis_id, state="REVOKED", error="cancelled by request")
    try:
        from bodyatlas.worker.app import celery_app

        celery_app.control.revoke(list(job.task_ids or []))
    except Exception:  # noqa: BLE001 - best effort; the tasks check the job state when they start
        pass
    s.refresh(job)
    return job
