from fastapi import APIRouter, Depends

from bodyatlas import __version__
from bodyatlas.api.deps import settings_dep
from bodyatlas.api.routes import errors
from bodyatlas.api.schemas import Health
from bodyatlas.settings import Settings

router = APIRouter(tags=["health"])


@router.get("/health", response_model=Health, responses=errors(keyed=False))
def health(settings: Settings = Depends(settings_dep)) -> Health:
    return Health(status="ok", version=__version__, embedded=settings.embedded,
                  write_requires_key=settings.write_requires_key, read_requires_key=settings.read_requires_key)
