"""Analyses: the map coordinates, cluster labels and sizes, representative bodies of a dataset."""

from fastapi import APIRouter, Depends
from sqlalchemy.orm import Session

from bodyatlas.api.auth import tenant
from bodyatlas.api.deps import db_session
from bodyatlas.api.routes import errors
from bodyatlas.api.schemas import AnalysisOut
from bodyatlas.api.services import analyses as service
from bodyatlas.store.repositories import Tenant

router = APIRouter(prefix="/analyses", tags=["analyses"])


@router.get("/{analysis_id}", response_model=AnalysisOut, responses=errors(404))
def get_analysis(analysis_id: str, s: Session = Depends(db_session), t: Tenant = Depends(tenant)):
    """State and, once done, the result (queue one with POST /datasets/{id}/analyses)."""
    return service.analysis_out(s, service.get_analysis(s, analysis_id, t))
