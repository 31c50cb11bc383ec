"""Bodies: metadata, measurements, fit report, mesh (GLB, PLY, OBJ), spectrum, inertia (JSON, MJCF); enrichment."""

from fastapi import APIRouter, Depends, Query, Request, Response
from sqlalchemy.orm import Session

from bodyatlas.api.auth import tenant
from bodyatlas.api.conditional import accepted, derived_etag, not_modified, not_modified_response
from bodyatlas.api.deps import PageParams, blob_store, db_session, page_params
from bodyatlas.api.mesh_options import mesh_export_options
from bodyatlas.api import examples
from bodyatlas.api.examples import json_example
from bodyatlas.api.routes import (ACCEPTED, API_PREFIX, BODY_SOURCE, BODY_STATE, MESH_FORMAT, MESH_RESPONSES,
                                  UPDATED_SINCE, OptionalTimestamp, conditional, errors)
from bodyatlas.api.schemas import (BodyOut, DemoBodyRequest, EnrichRequest, InertiaOut, MeasurementLoopsOut,
                                   MeasurementsOut, Page, QueuedBody, SpectrumOut, Unit)
from bodyatlas.api.services import bodies as service
from bodyatlas.api.services import inertia as inertia_service
from bodyatlas.body.export import MEDIA_TYPES, ExportOptions
from bodyatlas.store.blobs import FolderBlobStore
from bodyatlas.store.repositories import BodyRepository, JobRepository, Tenant

router = APIRouter(prefix="/bodies", tags=["bodies"])

# the default is inertia.inertia.DEFAULT_DENSITY (not imported here: it pulls trimesh in; a test ties the two)
DEFAULT_DENSITY = "living"
Density = Query(DEFAULT_DENSITY, max_length=40, description=(
    "`living` (Dempster's 1955 tissue densities, the trunk less the lungs' air at rest: the ERS 1993 "
    "functional residual capacity from the body's stature and gender, age 30), `dempster` (Dempster's "
    "cadaver density per segment, after Winter 2009) or one whole-body density in kg/m^3 (500-2000), "
    f"e.g. `1000`. Default `{DEFAULT_DENSITY}`."))


@router.get("", response_model=Page[BodyOut], responses=errors(422))
def list_bodies(dataset_id: str | None = None, state: str | None = BODY_STATE, source: str | None = BODY_SOURCE,
                updated_since: OptionalTimestamp = UPDATED_SINCE, page: PageParams = Depends(page_params),
                s: Session = Depends(db_session), t: Tenant = Depends(tenant)):
    """The key's bodies (an admin key's: all), optionally of one dataset, state or source, or only those
    changed (state, stage, measurements, mesh) since `updated_since`."""
    items, total = BodyRepository(s).page(dataset_id, state=state, source=source, limit=page.limit,
                                          offset=page.offset, tenant=t, updated_since=updated_since)
    return Page(items=[BodyOut.of(b) for b in items], total=total, limit=page.limit, offset=page.offset)


@router.post("/demo", response_model=QueuedBody, status_code=202,
             responses={**ACCEPTED, **errors(422, 503, body=True)})
def queue_demo_body(response: Response, req: DemoBodyRequest | None = None, s: Session = Depends(db_session),
                    t: Tenant = Depends(tenant)):
    """Queue the generation of one plausible adult body with the body model."""
    from bodyatlas.jobs import queue_demo_generation

    req = req or DemoBodyRequest()
    body = BodyRepository(s).create(source="demo", state="PENDING", owner=t.key_id)
    job = JobRepository(s).create("generate_demo_body", body_id=body.id, task_ids=None)
    JobRepository(s).update(job.id, task_ids=[job.id])
    queue_demo_generation(job.id, body.id, req.seed)
    accepted(response, f"{API_PREFIX}/jobs/{job.id}")
    return QueuedBody(job=job, body=BodyOut.of(body))


@router.get("/{body_id}", response_model=BodyOut, responses=errors(404))
def get_body(body_id: str, s: Session = Depends(db_session), t: Tenant = Depends(tenant)):
    return BodyOut.of(service.get_body(s, body_id, t))


@router.get("/{body_id}/measurements", response_model=MeasurementsOut, responses=errors(404, 409, 422))
def body_measurements(body_id: str, unit: Unit = "mm", s: Session = Depends(db_session), t: Tenant = Depends(tenant)):
    """The body's canonical measurements (and the row's targets, for a synthesised body)."""
    return service.measurements(service.get_body(s, body_id, t), unit)


@router.get("/{body_id}/measurement-loops", response_model=MeasurementLoopsOut, responses=errors(404, 409, 410))
def body_measurement_loops(body_id: str, s: Session = Depends(db_session), blobs: FolderBlobStore = Depends(blob_store),
                           t: Tenant = Depends(tenant)):
    """The chest, waist, hip and neck girths' planes and tape loops on the body (mm, Z up), as measured."""
    return service.measurement_loops(service.get_body(s, body_id, t), blobs)


@router.get("/{body_id}/report", responses={**json_example(examples.REPORT), **errors(404, 409)})
def body_report(body_id: str, s: Session = Depends(db_session), t: Tenant = Depends(tenant)) -> dict:
    """The fit report of a scan (residuals in mm, coverage, quality flag), or the synthesis check of a row."""
    return service.report(service.get_body(s, body_id, t))


@router.get("/{body_id}/mesh.{fmt}", response_class=Response,
            responses={**MESH_RESPONSES, **errors(404, 409, 410, 422)})
def body_mesh(body_id: str, request: Request, fmt: str = MESH_FORMAT,
              inertia: bool = Query(False, description="GLB only: add the inertial model"),
              density: str = Density, options: ExportOptions | None = Depends(mesh_export_options),
              s: Session = Depends(db_session),
              blobs: FolderBlobStore = Depends(blob_store), t: Tenant = Depends(tenant)) -> Response:
    """The body in template topology: glb (Y up, m, feet on the floor), ply or obj (Z up, mm, as stored).

    Export options (`preset=blender|clo|unity|native`, or `up`, `unit`, `floor`, `normals`,
    `skin_only`) set the frame and content; the GLB's scene extras carry the frame
    (`bodyatlas_export`) and the humanoid bone map (Unity / Mixamo names).

    With `inertia=true` (GLB only) the glTF scene's `extras` hold `bodyatlas_inertia`: the
    body's mass, centre of mass and inertia tensor and those of its 14 segments, in the
    GLB's own frame (Y up, metres, tensors in kg m^2 about each centre of mass); three.js
    shows them as `gltf.scene.userData`. The first such request computes the inertia
    (about a second); without `inertia` the GLB is as fast as before.
    """
    return mesh_response(request, service.get_body(s, body_id, t), fmt, blobs, options,
                         density=density if inertia else None)


def mesh_response(request: Request, body, fmt: str, blobs: FolderBlobStore, options: ExportOptions | None,
                  density: str | None = None, filename: str | None = None) -> Response:
    """A body's mesh download with its ETag (304 when If-None-Match names it); the fit models' too."""
    cache = "private, max-age=3600"
    # the stored mesh's SHA-256 key and what the export does to it decide the bytes: 304 without building them
    etag = derived_etag("mesh", body.mesh_key, fmt, options, density) if body.mesh_key else None
    if etag and not_modified(request, etag):
        return not_modified_response(etag, cache)
    data = service.mesh_bytes(body, fmt, blobs, inertia_density=density, options=options)
    headers = {"Content-Disposition": f'attachment; filename="{filename or body.id}.{fmt}"', "Cache-Control": cache}
    if etag:
        headers["ETag"] = etag
    return Response(data, media_type=MEDIA_TYPES[fmt], headers=headers)


@router.get("/{body_id}/spectrum", response_model=SpectrumOut, responses=errors(404, 409, 410))
def body_spectrum(body_id: str, s: Session = Depends(db_session), blobs: FolderBlobStore = Depends(blob_store),
                  t: Tenant = Depends(tenant)):
    return service.spectrum(service.get_body(s, body_id, t), blobs)


@router.get("/{body_id}/inertia", response_model=InertiaOut, responses=errors(404, 409, 410, 422))
def body_inertia(body_id: str, density: str = Density, unit: Unit = "mm", s: Session = Depends(db_session),
                 blobs: FolderBlobStore = Depends(blob_store), t: Tenant = Depends(tenant)):
    """Segment masses, centres of mass and inertia tensors of the body's 14 segments, and of the whole body.

    Lengths (`com_<unit>`, frame origins, joint centres) in `unit` (default mm), body frame
    Z up; masses kg, volumes l, inertia tensors kg m^2 about each centre of mass. Computed
    from the mesh on the first request (about a second), then served from the blob store.
    409 while the body has no mesh; 422 for a bad density or a mesh that cannot be segmented.
    """
    return inertia_service.inertia(service.get_body(s, body_id, t), density, unit, blobs)


@router.get("/{body_id}/inertia.xml", response_class=Response,
            responses={**conditional("application/xml", description="a MuJoCo MJCF file",
                                     content={"application/xml": {"example": examples.MJCF}}),
                       **errors(404, 409, 410, 422)})
def body_inertia_mjcf(body_id: str, request: Request, density: str = Density, s: Session = Depends(db_session),
                      blobs: FolderBlobStore = Depends(blob_store), t: Tenant = Depends(tenant)) -> Response:
    """The body as a MuJoCo model (MJCF): the 14 segments as a kinematic tree (trunk free; at each joint centre
    one limited hinge per anatomical motion, AAOS ranges of motion) with their masses and full inertia
    tensors; metres, Z up."""
    body = service.get_body(s, body_id, t)
    etag = derived_etag("mjcf", "hinges-aaos", body.mesh_key, density) if body.mesh_key else None
    if etag and not_modified(request, etag):
        return not_modified_response(etag, "private, no-cache")
    xml = inertia_service.mjcf(body, density, blobs)
    headers = {"Content-Disposition": f'attachment; filename="{body_id}.mjcf.xml"'}
    if etag:
        headers.update({"ETag": etag, "Cache-Control": "private, no-cache"})
    return Response(xml, media_type="application/xml", headers=headers)


@router.post("/{body_id}/enrich", response_model=QueuedBody, status_code=202,
             responses={**ACCEPTED, **errors(404, 409, 422, 503, body=True)})
def enrich_body(body_id: str, req: EnrichRequest, response: Response, s: Session = Depends(db_session),
                t: Tenant = Depends(tenant)):
    """A new body: this one moved along its population's measurement directions (e.g. waist +50 mm)."""
    new, job = service.enrich(s, service.get_body(s, body_id, t), req)
    accepted(response, f"{API_PREFIX}/jobs/{job.id}")
    return QueuedBody(job=job, body=BodyOut.of(new))
