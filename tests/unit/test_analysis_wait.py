"""An analysis queued before its dataset's bodies finished waits for them, for a bounded time, then ends FAILURE
with a sentence (it ended "internal error (MaxRetriesExceededError)" after 15 s: Task.retry(max_retries=None) means
the task's default of 3). The task runs eagerly here (Celery's apply: each retry runs at once, in order)."""

from __future__ import annotations

from .api_client import client as _client

API = "/api/v1"


def _queued_analysis(app):
    from bodyatlas.settings import get_settings
    from bodyatlas.store.db import session_factory
    from bodyatlas.store.models import Analysis
    from bodyatlas.store.repositories import BodyRepository, JobRepository

    ds = _client(app).post(f"{API}/datasets", json={"name": "w", "kind": "measurements"}).json()["id"]
    s = session_factory(get_settings().resolved_database_url)()
    body = BodyRepository(s).create(dataset_id=ds, source="row", state="RUNNING")
    job = JobRepository(s).create("analysis", dataset_id=ds)
    analysis = Analysis(dataset_id=ds, params={"method": "pca"}, job_id=job.id)
    s.add(analysis)
    s.commit()
    ids = analysis.id, job.id, body.id
    s.close()
    return ids


def test_an_analysis_waits_a_bounded_time_for_unfinished_bodies_then_says_so(app_with):
    from bodyatlas.worker.context import store
    from bodyatlas.store.models import Analysis, Job
    from bodyatlas.worker.tasks.analysis import WAIT_POLL_S, run_analysis

    app = app_with(analysis_wait_s=str(3 * WAIT_POLL_S))  # three looks, then the end
    analysis_id, job_id, _body = _queued_analysis(app)
    out = run_analysis.apply(args=[analysis_id, job_id]).get()
    assert out == {"analysis_id": analysis_id, "ok": False}
    with store() as s:
        job, analysis = s.get(Job, job_id), s.get(Analysis, analysis_id)
        assert job.state == "FAILURE" and analysis.state == "FAILURE"
        assert "1 bodies of the dataset had not finished after 15 s" in job.error, job.error
        assert "internal error" not in job.error and analysis.error == job.error
