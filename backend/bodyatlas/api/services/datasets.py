"""Datasets: create, list, show (bodies by state), delete; queue the bodies' pipelines."""

from __future__ import annotations

import logging

from sqlalchemy.orm import Session

from bodyatlas import jobs
from bodyatlas.api.schemas import DatasetCreate, DatasetOut
from bodyatlas.api.services import Conflict, Unavailable, found
from bodyatlas.settings import Settings, get_settings
from bodyatlas.store.blobs import FolderBlobStore
from bodyatlas.store.models import Dataset
from bodyatlas.store.repositories import (TERMINAL_BODY_STATES, AnalysisRepository, BodyRepository,
                                          DatasetRepository, JobRepository, Tenant, erase_unreferenced)
from bodyatlas.worker.app import celery_app

log = logging.getLogger("bodyatlas.api")


def get_dataset(s: Session, dataset_id: str, tenant: Tenant) -> Dataset:
    """The dataset if `tenant` may see it; another key's answers 404 like a missing one (no existence leak)."""
    return found(DatasetRepository(s).get_visible(dataset_id, tenant), "dataset", dataset_id)


def dataset_out(s: Session, ds: Dataset) -> DatasetOut:
    counts = DatasetRepository(s).body_counts(ds.id)
    n = sum(counts.values())
    done = sum(v for k, v in counts.items() if k in TERMINAL_BODY_STATES)
    latest = AnalysisRepository(s).latest_success(ds.id)
    out = DatasetOut.model_validate(ds)
    out.bodies, out.n_bodies = counts, n
    out.progress = done / n if n else 0.0
    out.latest_analysis_id = latest.id if latest else None
    return out


def create_dataset(s: Session, req: DatasetCreate, settings: Settings, is_demo: bool = False,
                   owner: str | None = None) -> Dataset:
    return DatasetRepository(s).create(owner=owner,
        name=req.name.strip(), kind=req.kind, description=req.description,
        spectrum_operator=req.spectrum_operator or settings.spectrum_operator,
        spectrum_k=req.spectrum_k or settings.spectrum_k, is_demo=is_demo)


def require_kind(ds: Dataset, kind: str) -> None:
    if ds.kind != kind:
        raise Conflict(f"dataset {ds.id} holds {ds.kind}; create a dataset of kind {kind!r} for this upload")


def delete_dataset(s: Session, dataset_id: str, tenant: Tenant, blobs=None) -> int:
    """Delete the dataset's rows, then erase every blob (scan, mesh, spectrum) no other row uses.

    Returns the number of blobs erased. A task of the dataset still running when it is
    deleted erases what it stores itself (`worker.tasks.run_stage`).
    """
    get_dataset(s, dataset_id, tenant)
    jobs = JobRepository(s).revoke_dataset(dataset_id)
    _revoke_tasks(jobs)
    keys = BodyRepository(s).blob_keys(dataset_id)
    DatasetRepository(s).delete(dataset_id)
    if blobs is None:
        blobs = FolderBlobStore(get_settings().resolved_blob_dir)
    return erase_unreferenced(s, keys, blobs)


def _revoke_tasks(jobs) -> None:
    ids = [t for j in jobs for t in (j.task_ids or [])]
    if not ids:
        return
    try:
        celery_app.control.revoke(ids)
    except Exception:  # noqa: BLE001 - revocation is best effort; tasks also check the job state
        pass


def queue(items: list[tuple[str, str, str]], analysis: tuple[str, str] | None = None) -> None:
    """Queue (body_id, job_id, source) chains after the rows are committed; a broker that is down: 503."""
    try:
        jobs.queue_pipelines(items, analysis)
    except Exception as exc:  # noqa: BLE001 - kombu raises many kinds when the broker is down
        log.error("the task queue is unreachable: %s", exc)
        raise Unavailable(f"the task queue is unreachable: {len(items)} bodies are stored and will be queued "
                          "once it is back (the reaper publishes them)") from None
