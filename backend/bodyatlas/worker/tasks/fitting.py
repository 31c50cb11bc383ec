"""The tasks that make a body's mesh: fit a scan, synthesise rows (batched), enrich a body, the demo body."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
from sqlalchemy import or_, select, update

from bodyatlas.body.model import random_phenotype, rest_vertices
from bodyatlas.body.synthesis import synthesize
from bodyatlas.fitting import fit_scan
from bodyatlas.fitting.io import load_scan
from bodyatlas.population import enrich
from bodyatlas.population.enrichment import KEY_MEASUREMENTS
from bodyatlas.settings import get_settings
from bodyatlas.store.models import Body, utcnow
from bodyatlas.store.repositories import BodyRepository, JobRepository
from bodyatlas.worker.app import celery_app
from bodyatlas.worker.context import JobReporter, blobs, bodies_repo, body_vertices, jsonable, store, store_mesh
from bodyatlas.worker.meshcheck import check_scan_file
from bodyatlas.worker.tasks.base import (CLAIM_TIMEOUT, BodyAtlasTask, RetryLater, aware, in_flight, run_stage,
                                         stage_range)
from bodyatlas.errors import InputError


# ---- fit ------------------------------------------------------------------------------
@celery_app.task(name="bodyatlas.heavy.fit", base=BodyAtlasTask, bind=True, stage="fit")
def fit_body(self, body_id: str, job_id: str) -> dict:
    return run_stage(self, "fit", body_id, job_id, _fit)


def _fit(body: Body, progress) -> dict:
    options = body.params or {}
    progress(0.02, "reading the scan")
    suffix = "." + (body.input_format or "ply")
    with tempfile.TemporaryDirectory(prefix="bodyatlas-fit-") as tmp:
        path = Path(tmp) / f"{(body.name and Path(body.name).stem) or 'scan'}{suffix}"
        path.write_bytes(blobs().get(body.input_key))
        settings = get_settings()
        check_scan_file(path, body.input_format or "ply", settings.max_vertices, settings.max_text_mesh_mb)
        scan = load_scan(path, max_mb=settings.max_upload_mb)
    # the fit's own progress (model iterations, refinement solves) fills 0.05-0.95 of the stage
    result = fit_scan(scan, landmarks=options.get("landmarks"), gender=body.gender, unit=options.get("unit", "auto"),
                      max_vertices=settings.max_vertices, max_file_mb=settings.max_upload_mb,
                      progress=lambda fraction, message: progress(0.05 + 0.9 * fraction, message))
    vertices = np.asarray(result.vertices, dtype=np.float64)
    progress(0.95, "storing the registered body")
    report = jsonable(result.report)
    mesh_key = store_mesh(vertices)
    if isinstance(report, dict) and report.get("quality") == "failed":
        with store() as s:  # keep the report and the attempt: the user sees why
            BodyRepository(s).update(body.id, report=report, mesh_key=None)
        reasons = "; ".join(report.get("quality_reasons") or []) or "residuals too high to trust"
        raise InputError(f"the scan could not be fitted: {reasons}")
    return {"mesh_key": mesh_key, "report": report}


# ---- synthesise (batched across the rows of a dataset) --------------------------------
@celery_app.task(name="bodyatlas.heavy.synthesise", base=BodyAtlasTask, bind=True, stage="synthesise")
def synthesise_body(self, body_id: str, job_id: str) -> dict:
    return run_stage(self, "synthesise", body_id, job_id, lambda body, progress: _synthesise(self, body, progress))


def _claim(s, body: Body, claimer: str) -> list[Body] | None:
    """Claim this body and up to `synth_batch - 1` other unsynthesised rows of its dataset.

    Rows already claimed by `claimer` are taken again: a batch task redelivered after its worker died
    (same task id) resumes its batch instead of leaving those rows to wait out CLAIM_TIMEOUT."""
    now = utcnow()
    stale = now - CLAIM_TIMEOUT
    mine = body.claimed_by == claimer
    if body.claimed_by and not mine and aware(body.claimed_at) > stale:
        return None  # another task synthesises it right now
    claimed = [body]
    s.execute(update(Body).where(Body.id == body.id).values(claimed_by=claimer, claimed_at=now))
    if body.dataset_id:
        n = max(0, get_settings().synth_batch - 1)
        q = (select(Body.id).where(Body.dataset_id == body.dataset_id, Body.source == body.source,
                                   Body.mesh_key.is_(None), Body.id != body.id,
                                   # its own rows are RUNNING once their tasks wait for it
                                   or_(Body.state == "PENDING", Body.claimed_by == claimer),
                                   or_(Body.claimed_by.is_(None), Body.claimed_by == claimer, Body.claimed_at < stale))
             .order_by(Body.created_at, Body.id).limit(n))
        for other_id in list(s.scalars(q)):
            r = s.execute(update(Body).where(Body.id == other_id, Body.mesh_key.is_(None),
                                             or_(Body.claimed_by.is_(None), Body.claimed_by == claimer, Body.claimed_at < stale))
                          .values(claimed_by=claimer, claimed_at=now))
            if r.rowcount == 1:
                claimed.append(s.get(Body, other_id))
    s.commit()
    return claimed


def _synthesise(task, body: Body, progress) -> dict | None:
    claimer = task.request.id or body.id
    with store() as s:
        body = s.get(Body, body.id)
        if body.mesh_key is not None:  # another task's batch synthesised it meanwhile: nothing left to do
            return None
        batch = _claim(s, body, claimer)
        if batch is None:
            raise RetryLater(5)
        batch = [b for b in batch if b.mesh_key is None and b.target]
        if not batch:
            raise InputError("the row has no target measurements to synthesise from")
    names = sorted(set.intersection(*[set(b.target) for b in batch]))
    same = [b for b in batch if set(b.target) == set(names)] or [body]
    others = [b for b in batch if b not in same]
    if others:  # a batch needs one set of targets: give the rest back
        with store() as s:
            s.execute(update(Body).where(Body.id.in_([b.id for b in others])).values(claimed_by=None))
            s.commit()
    targets = {n: np.array([b.target[n] for b in same], dtype=float) for n in names}
    genders = [b.gender for b in same]
    progress(0.05, f"synthesising {len(same)} bodies together")
    t0 = time.perf_counter()
    # the optimiser's own progress (steps, measuring rounds) fills 0.05-0.95 of the stage
    result = synthesize(targets, genders, progress=lambda fraction, message: progress(0.05 + 0.9 * fraction, message))
    seconds = time.perf_counter() - t0
    vertices = np.asarray(result.vertices, dtype=np.float64)
    own: dict | None = None
    with store() as s:
        for i, b in enumerate(same):
            fields = {"mesh_key": store_mesh(vertices[i]), "params": jsonable(result.params[i]), "claimed_by": None,
                      "report": {"achieved": {k: float(v[i]) for k, v in result.achieved.items()},
                                 "within_tolerance": bool(result.success[i]),
                                 "synthesis_seconds_per_body": round(seconds / len(same), 3),
                                 "batch_size": len(same)}}
            if b.id == body.id:
                own = fields
            else:
                BodyRepository(s).update(b.id, **fields)
                if b.job_id:
                    lo, hi, _ = stage_range(b.source, "synthesise")
                    JobRepository(s).update(b.job_id, progress=hi, message="synthesise: done (batched)")
                    JobRepository(s).add_timing(b.job_id, "synthesise", seconds / len(same))
    return own


# ---- enrich ---------------------------------------------------------------------------
@celery_app.task(name="bodyatlas.light.enrich", base=BodyAtlasTask, bind=True, stage="enrich")
def enrich_body(self, body_id: str, job_id: str) -> dict:
    return run_stage(self, "enrich", body_id, job_id, _enrich)


def _enrich(body: Body, progress) -> dict:
    with store() as s:
        source = s.get(Body, body.parent_id)
        if source is None or source.mesh_key is None:
            raise InputError("the body to enrich has no mesh")
        members = [b for b in BodyRepository(s).of_dataset(source.dataset_id, state="SUCCESS")
                   if b.mesh_key] if source.dataset_id else []
    progress(0.1, f"loading {len(members)} bodies of the population")
    if len(members) < 3:
        raise InputError("shape enrichment learns its directions from the body's population: its dataset needs "
                         "at least 3 finished bodies")
    population_vertices = np.stack([body_vertices(b) for b in members])
    measured = None
    if all(b.measurements and all(k in b.measurements for k in KEY_MEASUREMENTS) for b in members):
        measured = {k: np.array([b.measurements[k] for b in members]) for k in KEY_MEASUREMENTS}
    progress(0.5, "moving the body along the measurement directions")
    out = enrich(body_vertices(source), body.target or {}, population=population_vertices,
                 population_measurements=measured, n_neighbors=min(40, len(members) - 1))
    report = jsonable({"target": out.target, "achieved": out.achieved, "original": out.original,
                       "change": out.change, "iterations": out.iterations, "requested": body.target})
    return {"mesh_key": store_mesh(np.asarray(out.vertices)), "report": report}


# ---- the demo body of the walking skeleton -------------------------------------------
@celery_app.task(name="bodyatlas.heavy.generate_demo_body", base=BodyAtlasTask, bind=True, stage="generate")
def generate_demo_body(self, job_id: str, body_id: str, seed: int) -> dict:
    """Generate one plausible adult body with the body model and store it as a PLY blob.

    A failure propagates (the task's result is FAILURE); `BodyAtlasTask.on_failure` ends the body and the job.
    """
    job = JobReporter(job_id)
    job.update(state="STARTED", stage="generate", progress=0.05, message="loading the body model",
               attempts=self.request.retries + 1)
    with in_flight(job_id, "generate"):
        phenotype = random_phenotype(np.random.default_rng(seed))
        job.progress(0.4, "generating the body")
        vertices = rest_vertices(phenotype)
        job.progress(0.8, "storing the mesh")
        key = store_mesh(vertices)
        with store() as s:
            bodies_repo(s).update(body_id, mesh_key=key, state="SUCCESS", stage="done", params={"phenotype": phenotype},
                                  gender="female" if phenotype["gender"] >= 0.5 else "male")  # Anny: 0 = male, 1 = female
        job.update(state="SUCCESS", progress=1.0, stage="done", message="done")
    return {"body_id": body_id, "mesh_key": key}
