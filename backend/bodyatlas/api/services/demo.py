"""The first-start demo: on an empty embedded store, a demo population is synthesised and analysed.

Switch: `BODYATLAS_DEMO_ON_START` (default on for the embedded default, off elsewhere);
size `BODYATLAS_DEMO_N` (240), seed `BODYATLAS_DEMO_SEED`, spectrum size
`BODYATLAS_DEMO_SPECTRUM_K` (50: enough for the map, ~2 s a body on one core).
Progress shows in the dataset (`GET /datasets/{id}`) and its jobs.
"""

from __future__ import annotations

import logging

from bodyatlas.api.schemas import DatasetCreate
from bodyatlas.settings import Settings
from bodyatlas.store.db import session_factory
from bodyatlas.store.repositories import DatasetRepository

log = logging.getLogger("bodyatlas.demo")
DEMO_NAME = "Demo population"


def start_demo_if_first_start(settings: Settings) -> str | None:
    """Create and queue the demo dataset unless the store already has datasets. Returns its id."""
    from bodyatlas.api.services import Unavailable
    from bodyatlas.api.services.datasets import create_dataset
    from bodyatlas.api.services.uploads import upload_synthetic

    s = session_factory(settings.resolved_database_url)()
    try:
        repo = DatasetRepository(s)
        if repo.find_demo() is not None or repo.page(limit=1)[1] > 0:
            return None
        ds = create_dataset(s, DatasetCreate(
            name=DEMO_NAME, kind="synthetic",
            description=f"{settings.demo_n} adults drawn from the demo distribution (seed {settings.demo_seed}), "
                        "synthesised, measured, spectra, mapped and clustered on first start.",
            spectrum_k=settings.demo_spectrum_k), settings, is_demo=True)
        try:
            upload_synthetic(s, ds, settings.demo_n, settings.demo_seed, analyse=True,
                             analysis_params={"method": "sammon", "clusters": 6, "by_gender": True})
        except Unavailable as exc:
            DatasetRepository(s).update(ds.id, description=f"The demo could not start: {exc.detail}")
            log.warning("bodyatlas: demo dataset not queued: %s", exc.detail)
            return ds.id
        log.warning("bodyatlas: first start: queued the demo population (%d bodies) as dataset %s",
                    settings.demo_n, ds.id)
        return ds.id
    finally:
        s.close()
