"""Datasets: create, list (paginated), show (bodies by state), delete; their bodies, jobs and analyses."""

from fastapi import APIRouter, Depends, Query, Response
from sqlalchemy.orm import Session

from bodyatlas.api.auth import tenant
from bodyatlas.api.conditional import accepted
from bodyatlas.api.deps import PageParams, blob_store, db_session, page_params, settings_dep
from bodyatlas.api.routes import (ACCEPTED, API_PREFIX, BODY_SOURCE, BODY_STATE, JOB_KIND, JOB_STATE, UPDATED_SINCE,
                                  OptionalTimestamp, errors)
from bodyatlas.api.schemas import (AnalysisCreate, AnalysisOut, BodyOut, DatasetCreate, DatasetOut, JobOut,
                                   Page)
from bodyatlas.api.services import analyses as analysis_service
from bodyatlas.api.services import datasets as service
from bodyatlas.settings import Settings
from bodyatlas.store.blobs import FolderBlobStore
from bodyatlas.store.repositories import AnalysisRepository, BodyRepository, DatasetRepository, JobRepository, Tenant

router = APIRouter(prefix="/datasets", tags=["datasets"])


@router.post("", response_model=DatasetOut, status_code=201, responses=errors(422, body=True))
def create_dataset(req: DatasetCreate, s: Session = Depends(db_session), settings: Settings = Depends(settings_dep),
                   t: Tenant = Depends(tenant)):
    """A new, empty dataset of scans, measurement rows or synthetic bodies (the key's own)."""
    return service.dataset_out(s, service.create_dataset(s, req, settings, owner=t.key_id))


@router.get("", response_model=Page[DatasetOut], responses=errors(422))
def list_datasets(page: PageParams = Depends(page_params), updated_since: OptionalTimestamp = UPDATED_SINCE,
                  s: Session = Depends(db_session), t: Tenant = Depends(tenant)):
    """The key's datasets (an admin key's: all), newest first; with `updated_since`, those created since or
    whose bodies, jobs or analyses changed since."""
    items, total = DatasetRepository(s).page(page.limit, page.offset, tenant=t, updated_since=updated_since)
    return Page(items=[service.dataset_out(s, d) for d in items], total=total, limit=page.limit, offset=page.offset)


@router.get("/{dataset_id}", response_model=DatasetOut, responses=errors(404))
def get_dataset(dataset_id: str, s: Session = Depends(db_session), t: Tenant = Depends(tenant)):
    """The dataset with its bodies counted by state and the share finished."""
    return service.dataset_out(s, service.get_dataset(s, dataset_id, t))


@router.delete("/{dataset_id}", status_code=204, response_class=Response, responses=errors(404))
def delete_dataset(dataset_id: str, s: Session = Depends(db_session), blobs: FolderBlobStore = Depends(blob_store),
                   t: Tenant = Depends(tenant)):
    """Delete the dataset, its bodies, jobs and analyses, and erase its scans, meshes and spectra (those no
    other body shares: blobs are content-addressed); unfinished jobs are revoked."""
    service.delete_dataset(s, dataset_id, t, blobs)
    return Response(status_code=204)


@router.get("/{dataset_id}/bodies", response_model=Page[BodyOut], responses=errors(404, 422))
def dataset_bodies(dataset_id: str, state: str | None = BODY_STATE, source: str | None = BODY_SOURCE,
                   updated_since: OptionalTimestamp = UPDATED_SINCE, page: PageParams = Depends(page_params),
                   s: Session = Depends(db_session), t: Tenant = Depends(tenant)):
    service.get_dataset(s, dataset_id, t)
    items, total = BodyRepository(s).page(dataset_id, state=state, source=source, limit=page.limit,
                                          offset=page.offset, updated_since=updated_since)
    return Page(items=[BodyOut.of(b) for b in items], total=total, limit=page.limit, offset=page.offset)


@router.get("/{dataset_id}/jobs", response_model=Page[JobOut], responses=errors(404, 422))
def dataset_jobs(dataset_id: str, state: str | None = JOB_STATE, kind: str | None = JOB_KIND,
                 updated_since: OptionalTimestamp = UPDATED_SINCE, page: PageParams = Depends(page_params),
                 s: Session = Depends(db_session), t: Tenant = Depends(tenant)):
    """The dataset's jobs, newest first (the progress of every body)."""
    service.get_dataset(s, dataset_id, t)
    items, total = JobRepository(s).page(dataset_id, state=state, kind=kind, limit=page.limit, offset=page.offset,
                                         updated_since=updated_since)
    return Page(items=items, total=total, limit=page.limit, offset=page.offset)


@router.post("/{dataset_id}/analyses", response_model=AnalysisOut, status_code=202,
             responses={**ACCEPTED, **errors(404, 409, 422, 503, body=True)})
def create_analysis(dataset_id: str, response: Response, req: AnalysisCreate | None = None,
                    s: Session = Depends(db_session), t: Tenant = Depends(tenant)):
    """Queue the analysis (map, clusters, representative bodies); it starts once every body has finished."""
    ds = service.get_dataset(s, dataset_id, t)
    out = analysis_service.create_analysis(s, ds, req or AnalysisCreate())
    accepted(response, f"{API_PREFIX}/analyses/{out.id}")
    return out


@router.get("/{dataset_id}/analyses", response_model=Page[AnalysisOut], responses=errors(404, 422))
def list_analyses(dataset_id: str, page: PageParams = Depends(page_params), s: Session = Depends(db_session),
                  t: Tenant = Depends(tenant)):
    service.get_dataset(s, dataset_id, t)
    items, total = AnalysisRepository(s).page(dataset_id, page.limit, page.offset)
    return Page(items=[analysis_service.analysis_out(s, a) for a in items], total=total, limit=page.limit,
                offset=page.offset)
