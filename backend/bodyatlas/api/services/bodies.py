"""Bodies: metadata, measurements, fit report, mesh, spectrum; enrichment makes a new body."""

from __future__ import annotations

import json

import numpy as np
from sqlalchemy.orm import Session

from bodyatlas.api.schemas import EnrichRequest, MeasurementLoopsOut, MeasurementsOut, SpectrumOut, TapeLoop
from bodyatlas.api.services import Conflict, NotFound, found
from bodyatlas.api.services.datasets import queue
from bodyatlas.body.export import load_body_vertices
from bodyatlas.body.measurements import measurement_loops as body_measurement_loops
from bodyatlas.body.names import CANONICAL_MEASUREMENTS
from bodyatlas.body.template import load_template
from bodyatlas.jobs import new_derived_body
from bodyatlas.store.blobs import FolderBlobStore
from bodyatlas.store.models import Body, Job
from bodyatlas.store.repositories import BodyRepository, Tenant
from bodyatlas.units import MM_PER_UNIT
from bodyatlas.errors import InputError

TAPE_LOOPS = ("chest_girth", "waist_girth", "hip_girth", "neck_girth")  # the girths the viewer draws


def get_body(s: Session, body_id: str, tenant: Tenant) -> Body:
    """The body if `tenant` may see it (its dataset's, or its own without one), else 404."""
    return found(BodyRepository(s).get_visible(body_id, tenant), "body", body_id)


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
        raise InputError(f"inertia is written into GLB only (mesh.glb?inertia=true), not into {fmt}")
    if body.mesh_key is None:
        raise Conflict(f"body {body.id} has no mesh yet (state {body.state})")
    data = blobs.get(body.mesh_key)
    if fmt == "ply" and options in (None, NATIVE):
        return data  # stored as PLY already (template order, mm, Z up)
    template = load_template()
    vertices = load_body_vertices(data, template.n_vertices)
    extras = glb_extras(body, vertices, inertia_density, blobs) if inertia_density is not None else None
    return export_mesh(vertices, template.faces, fmt, extras=extras, options=options)


def measurement_loops(body: Body, blobs: FolderBlobStore, names: tuple[str, ...] = TAPE_LOOPS) -> MeasurementLoopsOut:
    """Each girth's plane and tape loop on the body's mesh, as `body.measurements.measure` takes it."""
    if body.mesh_key is None:
        raise Conflict(f"body {body.id} has no mesh yet (state {body.state})")
    vertices = load_body_vertices(blobs.get(body.mesh_key), load_template().n_vertices)
    loops = {n: TapeLoop(origin=np.round(x["origin"], 3).tolist(), normal=np.round(x["normal"], 6).tolist(),
                         points=np.round(x["loop"], 3).tolist(), length=round(x["length"], 2))
             for n, x in body_measurement_loops(vertices, names).items()}
    return MeasurementLoopsOut(body_id=body.id, loops=loops)


def spectrum(body: Body, blobs: FolderBlobStore) -> SpectrumOut:
    if body.spectrum_key is None:
        raise Conflict(f"body {body.id} has no spectrum yet (state {body.state}, stage {body.stage})")
    spec = json.loads(blobs.get(body.spectrum_key))
    extra = {k: v for k, v in spec.items() if k not in ("operator", "k", "eigenvalues")}
    return SpectrumOut(body_id=body.id, operator=spec["operator"], k=spec["k"], eigenvalues=spec["eigenvalues"],
                       extra=extra)


def enrich(s: Session, body: Body, req: EnrichRequest) -> tuple[Body, Job]:
    """A new body: `body` moved along the population's measurement directions by `deltas`."""
    unknown = [k for k in req.deltas if k not in CANONICAL_MEASUREMENTS]
    if unknown:
        raise InputError(f"unknown measurement {unknown[0]!r}: use {', '.join(CANONICAL_MEASUREMENTS)}")
    if body.mesh_key is None:
        raise Conflict(f"body {body.id} has no mesh yet (state {body.state})")
    f = MM_PER_UNIT[req.unit]
    new, job = new_derived_body(s, body, "enriched", "enrich", gender=body.gender,
                                name=f"{body.name or body.id} enriched",
                                target={k: float(v) * f for k, v in req.deltas.items()})
    s.commit()
    queue([(new.id, job.id, "enriched")])  # a broker that is down: 503, and the reaper publishes it later
    return new, job
