"""Fit models: per size of a chart on a dataset, the representative body of its people (queued), its GLB."""

import re
from typing import Literal

from fastapi import APIRouter, Depends, Query, Request, Response
from sqlalchemy.orm import Session

from bodyatlas.api import examples
from bodyatlas.api.auth import tenant
from bodyatlas.api.conditional import accepted
from bodyatlas.api.deps import blob_store, db_session
from bodyatlas.api.examples import json_example
from bodyatlas.api.mesh_options import mesh_export_options
from bodyatlas.api.routes import ACCEPTED, API_PREFIX, MESH_FORMAT, MESH_RESPONSES, errors
from bodyatlas.api.routes.bodies import mesh_response
from bodyatlas.api.schemas import FitModelsRequest, JobOut
from bodyatlas.api.services import fit_models as service
from bodyatlas.body.export import ExportOptions
from bodyatlas.store.blobs import FolderBlobStore
from bodyatlas.store.repositories import Tenant

router = APIRouter(prefix="/fit-models", tags=["fit-models"])


@router.post("", response_model=JobOut, status_code=202, responses={**ACCEPTED, **errors(404, 409, 422, 503, body=True)})
def queue(req: FitModelsRequest, response: Response, s: Session = Depends(db_session), t: Tenant = Depends(tenant)):
    """Queue the fit model of every size of a chart on a dataset's bodies: the vertex mean of the people each
    size fits (first size that fits, as in evaluate), measured, and their medoid. Poll GET /fit-models/{job_id}."""
    job = service.queue(s, req, t)
    accepted(response, f"{API_PREFIX}/fit-models/{job.id}")
    return job


@router.get("/{job_id}", responses={**json_example(examples.FIT_MODELS), **errors(404)})
def result(job_id: str, s: Session = Depends(db_session), t: Tenant = Depends(tenant)) -> dict:
    """The job's state and, once done, per size: its people (`n`, `body_ids`), the vertex-mean body
    (`representative_body_id`, its `measurements` in mm and whether each chart dim is `inside` the size's
    bracket), the medoid (`medoid_body_id`, `medoid_measurements`), the members' mean and the GLB's URL."""
    return service.fit_models_out(s, job_id, t, API_PREFIX)


@router.get("/{job_id}/sizes/{label:path}/mesh.{fmt}", response_class=Response,
            responses={**MESH_RESPONSES, **errors(404, 409, 410, 422)})
def mesh(job_id: str, label: str, request: Request, fmt: str = MESH_FORMAT,
         body: Literal["average", "medoid"] = Query("average", description="the vertex mean of the size's people, "
                                                                             "or their medoid (a real person)"),
         options: ExportOptions | None = Depends(mesh_export_options), s: Session = Depends(db_session),
         blobs: FolderBlobStore = Depends(blob_store), t: Tenant = Depends(tenant)) -> Response:
    """One size's fit model as a mesh: glb (Y up, m, feet on the floor), ply or obj (Z up, mm), with an ETag."""
    return mesh_response(request, service.size_body(s, job_id, label, body, t), fmt, blobs, options,
                         filename=f"fit-model-{re.sub(r'[^A-Za-z0-9._-]+', '_', label)}-{body}")
