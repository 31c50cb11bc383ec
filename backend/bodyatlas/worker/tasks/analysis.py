"""The per-dataset analysis task: waits until no body of the dataset is unfinished, then analyses it."""

from __future__ import annotations

import time

from sqlalchemy import update

from bodyatlas.settings import get_settings
from bodyatlas.store.models import Analysis, Job, utcnow
from bodyatlas.store.repositories import BodyRepository, JobRepository
from bodyatlas.worker import analysis as analysis_mod
from bodyatlas.worker.app import celery_app
from bodyatlas.worker.context import JobReporter, jsonable, store
from bodyatlas.worker.tasks.base import BodyAtlasTask, DeliveriesExhausted, end_job, guarded, in_flight


WAIT_POLL_S = 5.0  # an analysis queued before its dataset's bodies finished looks again this often


@celery_app.task(name="bodyatlas.heavy.analysis", base=BodyAtlasTask, bind=True, stage="analysis")
def run_analysis(self, analysis_id: str, job_id: str) -> dict:
    t_task = time.perf_counter()
    job = JobReporter(job_id)
    with store() as s:
        a = s.get(Analysis, analysis_id)
        j = s.get(Job, job_id)
        if a is None or j is None:
            return {"analysis_id": analysis_id, "skipped": "deleted"}
        if j.state in ("REVOKED", "FAILURE") or a.state in ("SUCCESS", "FAILURE"):
            return {"analysis_id": analysis_id, "skipped": a.state.lower()}
        waiting = BodyRepository(s).n_unfinished(a.dataset_id)
        dataset_id, params = a.dataset_id, dict(a.params)

    def failed(message: str) -> dict:
        end_job(job_id, message, analysis_id=analysis_id)
        return {"analysis_id": analysis_id, "ok": False}

    if waiting:
        wait_s = get_settings().analysis_wait_s
        waits = max(1, int(wait_s // WAIT_POLL_S))
        if (self.request.retries or 0) >= waits:
            return failed(f"analysis: {waiting} bodies of the dataset had not finished after {wait_s:g} s of waiting "
                          "(BODYATLAS_ANALYSIS_WAIT_S); start the analysis again once they have")
        job.update(state="STARTED", stage="waiting", message=f"waiting for {waiting} bodies to finish")
        # an explicit bound: max_retries=None in Task.retry means the task's default (3: 15 s of waiting)
        raise self.retry(countdown=WAIT_POLL_S, max_retries=waits + 1)

    try:
        with in_flight(job_id, "analysis"):
            return guarded(self, job_id, "analysis", lambda: _run_analysis(self, analysis_id, job_id, dataset_id, params),
                           failed, t_task)
    except DeliveriesExhausted as exc:
        return failed(str(exc))


def _run_analysis(task, analysis_id: str, job_id: str, dataset_id: str, params: dict) -> dict:
    job = JobReporter(job_id)
    job.update(state="STARTED", stage="analysis", progress=0.05, message="loading the population",
               attempts=(task.request.retries or 0) + 1)
    with store() as s:
        s.execute(update(Analysis).where(Analysis.id == analysis_id).values(state="RUNNING"))
        s.commit()
    t0 = time.perf_counter()
    result = analysis_mod.analyse_dataset(dataset_id, analysis_id, params, job.progress)
    seconds = time.perf_counter() - t0
    with store() as s:
        s.execute(update(Analysis).where(Analysis.id == analysis_id)
                  .values(state="SUCCESS", result=jsonable(result), finished_at=utcnow(), error=None))
        s.commit()
        JobRepository(s).add_timing(job_id, "analysis", seconds)
        JobRepository(s).update(job_id, state="SUCCESS", progress=1.0, stage="done", message="done",
                                result={"analysis_id": analysis_id, "n_bodies": len(result.get("points", []))})
    return {"analysis_id": analysis_id, "ok": True}
