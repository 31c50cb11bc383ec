"""Jobs end: bounded analysis parameters, a cap on the deliveries of a stage whose worker died,
the reaper, and job errors that carry no traceback or server path. (A real worker: tests/service.)"""

import asyncio
from datetime import timedelta

import httpx
import numpy as np
import pytest


@pytest.fixture()
def env(tmp_path, monkeypatch):
    """Settings on a temporary store (SQLite), the schema upgraded."""
    from bodyatlas import settings as settings_mod
    from bodyatlas.store.db import upgrade

    monkeypatch.setenv("BODYATLAS_DATA_DIR", str(tmp_path))
    monkeypatch.setenv("BODYATLAS_DEMO_ON_START", "false")
    settings_mod.get_settings.cache_clear()
    upgrade(settings_mod.get_settings().resolved_database_url)
    yield settings_mod.get_settings()
    settings_mod.get_settings.cache_clear()


def _body_with_job(state="STARTED", stage="fit", deliveries=None, heartbeat_age_s=0.0):
    from bodyatlas.store.models import Body, Job, utcnow
    from bodyatlas.worker.context import store

    with store() as s:
        body = Body(source="scan", state="RUNNING", stage=stage, input_key="0" * 64, input_format="ply")
        s.add(body)
        s.flush()
        job = Job(kind="body_pipeline", body_id=body.id, state=state, stage=stage, deliveries=deliveries,
                  heartbeat_at=utcnow() - timedelta(seconds=heartbeat_age_s))
        s.add(job)
        s.flush()
        body.job_id = job.id
        s.commit()
        return body.id, job.id


def _job(job_id):
    from bodyatlas.store.models import Job
    from bodyatlas.worker.context import store

    with store() as s:
        j = s.get(Job, job_id)
        s.expunge(j)
        return j


class _Task:  # what run_stage reads of a Celery task
    max_retries = 0

    class request:
        retries = 0
        id = "t"


def test_analysis_parameters_are_whitelisted_and_bounded(env):
    from bodyatlas.api.app import create_app

    app = create_app()

    async def go():
        async with httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://127.0.0.1") as c:
            ds = (await c.post("/api/v1/datasets", json={"name": "a", "kind": "measurements"})).json()["id"]
            for method, params, why in (
                    ("sammon", {"max_iter": 1e9}, "max_iter must be between"),
                    ("metric_mds", {"n_init": 1_000_000}, "n_init must be between"),
                    ("isomap", {"n_jobs": -1}, "does not take the parameter 'n_jobs'"),
                    ("tsne", {"verbose": 3}, "does not take the parameter 'verbose'"),
                    ("isomap", {"n_neighbors": 2.5}, "must be an integer")):
                r = await c.post(f"/api/v1/datasets/{ds}/analyses", json={"method": method, "params": params})
                assert r.status_code == 422 and why in r.json()["detail"], (params, r.text)
            r = await c.post(f"/api/v1/datasets/{ds}/analyses", content=b'{"method": "tsne", "params": '
                             b'{"perplexity": NaN}}', headers={"content-type": "application/json"})
            assert r.status_code == 422 and "perplexity must be between" in r.json()["detail"], r.text
            # within bounds: the parameters pass, and the empty dataset is what is refused
            r = await c.post(f"/api/v1/datasets/{ds}/analyses",
                             json={"method": "isomap", "params": {"n_neighbors": 10}})
            assert r.status_code == 409 and "no bodies" in r.json()["detail"], r.text

    asyncio.run(go())


def test_job_errors_carry_no_traceback_and_no_server_path(env):
    from bodyatlas.errors import InputError
    from bodyatlas.worker.tasks import run_stage

    def broken(body, progress):
        raise KeyError("/srv/bodyatlas/var/blobs/ab/cdef is missing")

    def bad_input(body, progress):
        raise InputError("could not read /tmp/bodyatlas-fit-x1/scan.ply: not a PLY")

    def numpy_fails(body, progress):  # a library's ValueError is not a sentence about the input
        np.linalg.solve(np.zeros((2, 3)), np.ones(2))

    for work, expected in ((broken, "fit: internal error (KeyError); the worker's log has the details"),
                           (bad_input, "fit: could not read scan.ply: not a PLY"),
                           (numpy_fails, "fit: internal error (LinAlgError); the worker's log has the details")):
        body_id, job_id = _body_with_job(state="PENDING", stage="queued")
        assert run_stage(_Task(), "fit", body_id, job_id, work)["ok"] is False
        job = _job(job_id)
        assert job.state == "FAILURE" and job.error == expected, job.error
        assert "Traceback" not in (job.message or "") and "/srv" not in (job.message or "")
        assert job.deliveries == {"fit": 0}  # an orderly exit clears the in-flight mark


def test_a_stage_whose_worker_keeps_dying_is_not_started_again(env):
    from bodyatlas.worker.tasks import in_flight, run_stage

    body_id, job_id = _body_with_job(state="PENDING", stage="queued")
    dead = [in_flight(job_id, "fit") for _ in range(2)]  # kept: a collected one would run its exit
    for start in dead:  # two starts that never exit: what kill -9 or OOM leave behind
        start.__enter__()
    with pytest.raises(SystemExit):  # the hard time limit's SIGTERM unwinds as SystemExit: not an orderly exit
        with in_flight(job_id, "fit"):
            raise SystemExit(1)
    assert _job(job_id).deliveries == {"fit": 3}
    ran = []
    out = run_stage(_Task(), "fit", body_id, job_id, lambda body, progress: ran.append(1))
    assert out["ok"] is False and ran == []
    job = _job(job_id)
    assert job.state == "FAILURE" and "died 3 times" in job.error, job.error


def test_the_reaper_requeues_a_stage_whose_worker_is_gone_and_ends_one_out_of_deliveries(env, monkeypatch):
    from bodyatlas.worker import reaper

    requeued = []
    monkeypatch.setattr(reaper, "_requeue_body_chain", lambda job, body, stage: requeued.append((job.id, stage)))
    stale = env.stale_after_s + 5
    lost = _body_with_job(deliveries={"fit": 1}, heartbeat_age_s=stale)[1]  # in flight, silent too long
    exhausted = _body_with_job(deliveries={"fit": 3}, heartbeat_age_s=stale)[1]
    queued = _body_with_job(stage="measure", deliveries={"fit": 0}, heartbeat_age_s=stale)[1]  # between stages
    running = _body_with_job(deliveries={"fit": 1}, heartbeat_age_s=10)[1]  # within the hard limit
    out = reaper.reap(env)
    assert out == {"requeued": [lost], "ended": [exhausted]}
    assert requeued == [(lost, "fit")]
    assert "queued again" in _job(lost).message
    assert _job(exhausted).state == "FAILURE" and "died 3 times" in _job(exhausted).error
    assert _job(queued).state == "STARTED" and _job(running).state == "STARTED"
    assert reaper.reap(env) == {"requeued": [], "ended": []}  # the requeued job is fresh again


def test_bodies_stored_while_the_broker_is_down_are_published_by_the_reaper(env, monkeypatch):
    """An outbox: commit, publish, then mark published; what was never marked is published later."""
    from bodyatlas.api.app import create_app
    from bodyatlas import jobs
    from bodyatlas.worker import reaper

    def broker_down(*a, **kw):
        raise ConnectionRefusedError(111, "Connection refused")

    monkeypatch.setattr(jobs, "queue_pipelines", broker_down)
    app = create_app()
    rows = b"id,gender,stature,chest_girth,waist_girth,unit\na,male,1750,980,850,mm\nb,female,1650,900,760,mm\n"

    async def go():
        async with httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://127.0.0.1") as c:
            ds = (await c.post("/api/v1/datasets", json={"name": "m", "kind": "measurements"})).json()["id"]
            r = await c.post(f"/api/v1/datasets/{ds}/measurements", content=rows, headers={"content-type": "text/csv"})
            assert r.status_code == 503 and "will be queued once it is back" in r.json()["detail"], r.text
            bodies = (await c.get(f"/api/v1/datasets/{ds}/bodies")).json()["items"]
            assert len(bodies) == 2 and {b["state"] for b in bodies} == {"PENDING"}
            return [b["job_id"] for b in bodies]

    job_ids = asyncio.run(go())
    published = []
    monkeypatch.setattr(reaper, "_requeue_body_chain", lambda job, body, stage: published.append((job.id, stage)))
    assert reaper.reap(env) == {"requeued": [], "ended": []}  # within the grace: the API may still publish them
    env.reaper_grace_s = 0.0
    out = reaper.reap(env)
    assert sorted(out["requeued"]) == sorted(job_ids)
    assert sorted(published) == sorted((j, "synthesise") for j in job_ids)
    assert reaper.reap(env) == {"requeued": [], "ended": []}  # published once


def test_a_demo_body_or_chart_optimisation_asked_while_the_broker_is_down_is_a_503_and_its_job_ends(env, monkeypatch):
    """They have no outbox: their job must end FAILURE with the reason, and the answer is a 503 (not a 500)."""
    from bodyatlas import jobs
    from bodyatlas.api.app import create_app

    class Unreachable:
        def apply_async(self, *a, **kw):
            raise ConnectionRefusedError(111, "Connection refused")

    monkeypatch.setattr(jobs.celery_app, "signature", lambda *a, **kw: Unreachable())
    app = create_app()

    async def go():
        async with httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://127.0.0.1") as c:
            r = await c.post("/api/v1/bodies/demo", json={"seed": 3})
            assert r.status_code == 503 and "task queue is unreachable" in r.json()["detail"], r.text
            bodies = (await c.get("/api/v1/bodies", params={"source": "demo"})).json()["items"]
            assert [b["state"] for b in bodies] == ["FAILURE"]
            listed = (await c.get("/api/v1/jobs")).json()["items"]
            job = next(j for j in listed if j.get("body_id") == bodies[0]["id"])
            assert job["state"] == "FAILURE" and "unreachable" in job["error"], job

            ds = (await c.post("/api/v1/datasets", json={"name": "m", "kind": "measurements"})).json()["id"]
            with store() as s:
                for i in range(12):
                    s.add(Body(dataset_id=ds, source="row", state="SUCCESS", gender="male",
                               measurements={"chest_girth": 900.0 + 10 * i, "waist_girth": 800.0 + 9 * i}))
                s.commit()
            r = await c.post("/api/v1/size-charts/optimize", json={"dataset_id": ds, "dims": ["chest_girth", "waist_girth"],
                                                                   "width": [4, 4], "unit": "in", "sizes": 2})
            assert r.status_code == 503 and "task queue is unreachable" in r.json()["detail"], r.text
            chart_jobs = [j for j in (await c.get("/api/v1/jobs")).json()["items"] if j["kind"] == "optimize_chart"]
            assert [j["state"] for j in chart_jobs] == ["FAILURE"]

    from bodyatlas.store.models import Body
    from bodyatlas.worker.context import store

    asyncio.run(go())


def _flaky_task(name: str, errors: list):
    """A task on the real Celery app with the service's base class, its stage's work raising `errors` in turn."""
    from bodyatlas.worker.app import celery_app
    from bodyatlas.worker.tasks import BodyAtlasTask, run_stage

    calls = []

    def work(body, progress):
        calls.append(1)
        if errors:
            raise errors.pop(0)
        return {"spectrum_key": "0" * 64}

    @celery_app.task(name=f"bodyatlas.heavy.test_{name}", base=BodyAtlasTask, bind=True, stage="spectrum",
                     max_retries=2, retry_backoff_max=1)
    def flaky(self, body_id: str, job_id: str) -> dict:  # spectrum: the last stage of a scan's chain
        return run_stage(self, "spectrum", body_id, job_id, work)

    return flaky, calls


def test_a_transient_error_is_retried_by_the_base_task_and_the_last_one_ends_the_job(env):
    from sqlalchemy.exc import OperationalError

    # twice transient, then the work succeeds: the stage is done on its third attempt
    flaky, calls = _flaky_task("recovers", [OSError("disk busy"), OperationalError("x", {}, Exception("db gone"))])
    body_id, job_id = _body_with_job(state="PENDING", stage="queued")
    out = flaky.apply(args=[body_id, job_id]).get()
    assert len(calls) == 3 and out["ok"] is True, out
    assert _job(job_id).state == "SUCCESS"

    # transient every time: after max_retries (2) the job ends FAILURE, saying so, and the task returns normally
    flaky, calls = _flaky_task("gives_up", [OSError("/srv/x/y is busy")] * 5)
    body_id, job_id = _body_with_job(state="PENDING", stage="queued")
    result = flaky.apply(args=[body_id, job_id])
    assert result.successful() and result.get()["ok"] is False
    assert len(calls) == 3
    job = _job(job_id)
    assert job.state == "FAILURE" and job.error == "spectrum failed after 2 retries: internal error (OSError); " \
                                                  "the worker's log has the details", job.error
    assert job.deliveries == {"spectrum": 0}


def test_the_base_tasks_on_failure_ends_the_job_of_an_error_no_stage_caught(env):
    from bodyatlas.errors import InputError
    from bodyatlas.store.models import Body
    from bodyatlas.worker.app import celery_app
    from bodyatlas.worker.context import store
    from bodyatlas.worker.tasks import BodyAtlasTask

    @celery_app.task(name="bodyatlas.light.test_unhandled", base=BodyAtlasTask, bind=True, stage="generate")
    def unhandled(self, job_id: str, body_id: str) -> dict:
        raise InputError("the seed /srv/secret/seed.txt is not a number")

    body_id, job_id = _body_with_job(state="PENDING", stage="queued")
    result = unhandled.apply(args=[job_id, body_id])
    assert result.failed()
    job = _job(job_id)
    assert job.state == "FAILURE" and job.error == "generate: the seed seed.txt is not a number", job.error
    with store() as s:
        assert s.get(Body, body_id).state == "FAILURE"


def test_the_synthesise_stage_reports_the_optimisers_progress_not_a_jump(env, template):
    """The core's progress callback reaches the job: many rising fractions between 0.05 and 0.95, not 0.05 -> done."""
    from bodyatlas.body.measurements import measure
    from bodyatlas.body.names import CANONICAL_MEASUREMENTS
    from bodyatlas.store.models import Body, Job
    from bodyatlas.worker.context import store
    from bodyatlas.worker.tasks import run_stage
    from bodyatlas.worker.tasks.fitting import _synthesise

    measured = measure(template.vertices)
    with store() as s:  # a row with no dataset: its task synthesises it alone
        body = Body(source="row", state="PENDING", stage="queued", gender="male",
                    target={m: float(measured[m]) for m in CANONICAL_MEASUREMENTS})
        s.add(body)
        s.flush()
        job = Job(kind="body_pipeline", body_id=body.id, state="PENDING", stage="queued")
        s.add(job)
        s.flush()
        body.job_id = job.id
        s.commit()
        body_id, job_id = body.id, job.id
    told, seen = [], []

    def work(body, progress):
        def recorded(fraction, message=None):
            told.append(fraction)
            progress(fraction, message)
            seen.append(_job(job_id).progress)  # what a client polling the job reads
        return _synthesise(_Task(), body, recorded)

    assert run_stage(_Task(), "synthesise", body_id, job_id, work)["ok"] is True
    assert told == sorted(told) and told[0] == 0.05 and told[-1] == pytest.approx(0.95)
    assert len([f for f in told if 0.05 < f < 0.95]) >= 10
    assert seen == sorted(seen) and 0.0 < seen[len(seen) // 2] < 0.5  # the row's synthesise share is 0-0.5 of its job
