"""Bodies: metadata, measurements, fit report, mesh, spectrum; enrichment makes a new body."""

from __future__ import annotations

import json

from sqlalchemy.orm import Session

from bodyatlas.api.schemas import EnrichRequest, MeasurementsOut, SpectrumOut
from bodyatlas.api.services import Conflict, NotFound, require_core
from bodyatlas.store.blobs import FolderBlobStore
from bodyatlas.store.models import Body, Job
from bodyatlas.store.repositories import BodyRepository, Tenant
from bodyatlas.units import MM_PER_UNIT


def get_body(s: Session, body_id: str, tenant: Tenant) -> Body:
    """The body if `tenant` may see it (its dataset's, or its own without one), else 404."""
    body = BodyRepository(s).get_visible(body_id, tenant)
    if body is None:
        raise NotFound(f"no body {body_id!r}")
    return body


def measurements(body: Body, unit: str) -> MeasurementsOut:
    if body.measurements is None:
        raise Conflict(f"body {body.id} has no measurements yet (state {body.state}, stage {body.stage})")
    f = MM_PER_UNIT[unit]
    conv = lambda d: {k: round(float(v) / f, 3) for k, v in d.items()}  # noqa: E731
    return MeasurementsOut(body_id=body.id, unit=unit, measurements=conv(body.measurements),
                           target=conv(body.target) if body.target else None)


def report(body: Body) -> dict:
    if body.report is None:
        raise Conflict(f"body {body.id} has no report yet (state {body.state})")
    return body.report


def mesh_bytes(body: Body, fmt: str, blobs: FolderBlobStore, inertia_density: str | None = None,
               options=None) -> bytes:
    """The mesh in `fmt` and export `options` (body.export.ExportOptions, the format's default if None);
    with `inertia_density`, a GLB whose scene extras hold the body's inertial model."""
    from bodyatlas.api.services.inertia import glb_extras
    from bodyatlas.body.export import MESH_FORMATS, NATIVE, export_mesh, load_body_vertices
    from bodyatlas.body.template import load_template

    if fmt not in MESH_FORMATS:
        raise NotFound(f"unknown mesh format {fmt!r}: use one of {', '.join(MESH_FORMATS)}")
    if inertia_density is not None and fmt != "glb":
        raise ValueError(f"inertia is written into GLB only (mesh.glb?inertia=true), not into {fmt}")
    if body.mesh_key is None:
        raise Conflict(f"body {body.id} has no mesh yet (state {body.state})")
    data = blobs.get(body.mesh_key)
    if fmt == "ply" and options in (None, NATIVE):
        return data  # stored as PLY already (template order, mm, Z up)
    template = load_template()
    vertices = load_body_vertices(data, template.n_vertices)
    extras = glb_extras(body, vertices, inertia_density, blobs) if inertia_density is not None else None
    return export_mesh(vertices, template.faces, fmt, extras=extras, options=options)


def spectrum(body: Body, blobs: FolderBlobStore) -> SpectrumOut:
    if body.spectrum_key is None:
        raise Conflict(f"body {body.id} has no spectrum yet (state {body.state}, stage {body.stage})")
    spec = json.loads(blobs.get(body.spectrum_key))
    extra = {k: v for k, v in spec.items() if k not in ("operator", "k", "eigenvalues")}
    return SpectrumOut(body_id=body.id, operator=spec["operator"], k=spec["k"], eigenvalues=spec["eigenvalues"],
                       extra=extra)


def enrich(s: Session, body: Body, req: EnrichRequest) -> tuple[Body, Job]:
    """A new body: `body` moved along the population's measurement directions by `deltas`."""
    from bodyatlas.body.names import CANONICAL_MEASUREMENTS
    from bodyatlas.api.services.datasets import queue
    from bodyatlas.worker.tasks import pipeline_task_ids

    require_core("bodyatlas.population", "shape enrichment", 6)
    unknown = [k for k in req.deltas if k not in CANONICAL_MEASUREMENTS]
    if unknown:
        raise ValueError(f"unknown measurement {unknown[0]!r}: use {', '.join(CANONICAL_MEASUREMENTS)}")
    if body.mesh_key is None:
        raise Conflict(f"body {body.id} has no mesh yet (state {body.state})")
    f = MM_PER_UNIT[req.unit]
    new = Body(dataset_id=body.dataset_id, source="enriched", parent_id=body.id, gender=body.gender,
               name=f"{body.name or body.id} enriched", state="PENDING",
               target={k: float(v) * f for k, v in req.deltas.items()})
    s.add(new)
    s.flush()
    job = Job(kind="enrich", body_id=new.id, dataset_id=body.dataset_id, state="PENDING", stage="queued")
    s.add(job)
    s.flush()
    job.task_ids = pipeline_task_ids(job.id, "enriched")
    new.job_id = job.id
    s.commit()
    queue([(new.id, job.id, "enriched")])  # a broker that is down: 503, and the reaper publishes it later
    return new, job
