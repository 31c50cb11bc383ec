"""Jobs: state, progress (0-1), error and timings; list by dataset; cancel."""

from fastapi import APIRouter, Depends, Query
from sqlalchemy.orm import Session

from bodyatlas.api.auth import tenant
from bodyatlas.api.deps import PageParams, db_session, page_params
from bodyatlas.api.routes import JOB_KIND, JOB_STATE, UPDATED_SINCE, OptionalTimestamp, errors
from bodyatlas.api.schemas import JobOut, Page
from bodyatlas.api.services import jobs as service
from bodyatlas.store.repositories import JobRepository, Tenant

router = APIRouter(prefix="/jobs", tags=["jobs"])


@router.get("", response_model=Page[JobOut], responses=errors(422))
def list_jobs(dataset_id: str | None = Query(None), state: str | None = JOB_STATE, kind: str | None = JOB_KIND,
              updated_since: OptionalTimestamp = UPDATED_SINCE, page: PageParams = Depends(page_params),
              s: Session = Depends(db_session), t: Tenant = Depends(tenant)):
    """The key's jobs (an admin key's: all), newest first, optionally of one dataset, state or kind, or only
    those changed (progress, state, result) since `updated_since`."""
    items, total = JobRepository(s).page(dataset_id, state=state, kind=kind, limit=page.limit, offset=page.offset,
                                         tenant=t, updated_since=updated_since)
    return Page(items=items, total=total, limit=page.limit, offset=page.offset)


@router.get("/{job_id}", response_model=JobOut, responses=errors(404))
def get_job(job_id: str, s: Session = Depends(db_session), t: Tenant = Depends(tenant)):
    return service.get_job(s, job_id, t)


@router.post("/{job_id}/cancel", response_model=JobOut, responses=errors(404, 409))
def cancel_job(job_id: str, s: Session = Depends(db_session), t: Tenant = Depends(tenant)):
    """Cancel a job: queued stages are revoked, a running stage's result is discarded."""
    return service.cancel_job(s, job_id, t)
