"""What a task needs from the service side: a store session, the blob store, job progress, meshes."""

from __future__ import annotations

import contextlib

import numpy as np

from bodyatlas.body.export import export_mesh, load_body_vertices
from bodyatlas.body.template import load_template

from bodyatlas.settings import get_settings
from bodyatlas.store.blobs import FolderBlobStore
from bodyatlas.store.db import session_factory, upgrade
from bodyatlas.store.models import Body
from bodyatlas.store.repositories import BodyRepository, JobRepository


def session():
    url = get_settings().resolved_database_url
    upgrade(url)  # once per process: a worker started before the API still finds the schema
    return session_factory(url)()


@contextlib.contextmanager
def store():
    s = session()
    try:
        yield s
    finally:
        s.close()


def blobs() -> FolderBlobStore:
    return FolderBlobStore(get_settings().resolved_blob_dir)


class JobReporter:
    """Writes a job's state and progress (0-1) to the store as the task runs."""

    def __init__(self, job_id: str | None):
        self.job_id = job_id

    def update(self, **fields) -> None:
        if not self.job_id:
            return
        with store() as s:
            JobRepository(s).update(self.job_id, **fields)

    def progress(self, fraction: float, message: str | None = None) -> None:
        self.update(progress=float(max(0.0, min(1.0, fraction))), message=message)


def bodies_repo(s) -> BodyRepository:
    return BodyRepository(s)


def template():
    return load_template()


def body_vertices(body: Body) -> np.ndarray:
    return load_body_vertices(blobs().get(body.mesh_key), template().n_vertices)


def store_mesh(vertices: np.ndarray) -> str:
    return blobs().put(export_mesh(np.asarray(vertices, dtype=np.float64), template().faces, "ply"))


def jsonable(x):
    """numpy scalars/arrays and dataclasses -> plain JSON values."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if np.isfinite(v) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    if hasattr(x, "__dataclass_fields__"):
        return jsonable({k: getattr(x, k) for k in x.__dataclass_fields__})
    if hasattr(x, "to_dict"):
        return jsonable(x.to_dict())
    return x
