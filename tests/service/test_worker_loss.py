"""`kill -9` of the worker in the middle of a fit: the task is redelivered and the job completes.

Tasks acknowledge late, so a task whose worker dies stays unacknowledged in Redis and
comes back once its visibility timeout has passed (8 s here, an hour in production);
the stage is idempotent, so the new worker simply fits the scan again.
"""

import time

import pytest

from .conftest import Services, _flush_redis, service_env

pytestmark = pytest.mark.service


@pytest.fixture(scope="module")
def fragile(redis_url, tmp_path_factory):
    data = tmp_path_factory.mktemp("worker-loss")
    _flush_redis()
    svc = Services(service_env(data, None, BODYATLAS_VISIBILITY_TIMEOUT=8), data)
    svc.start_api()
    yield svc
    svc.stop()


def test_job_completes_after_the_worker_is_killed_during_a_fit(fragile, scan_files):
    worker = fragile.start_worker(concurrency=1)
    ds = fragile.ok("POST", "/datasets", 201, body={"name": "fragile", "kind": "scans"})
    name = sorted(scan_files)[0]
    status, up = fragile.upload(f"/datasets/{ds['id']}/scans", [(name, scan_files[name])])
    assert status == 202, up
    job_id = up["files"][0]["job_id"]

    deadline = time.time() + 120
    while time.time() < deadline:  # wait until the fit is running
        job = fragile.ok("GET", f"/jobs/{job_id}")
        if job["state"] == "STARTED" and job["stage"] == "fit":
            break
        time.sleep(0.2)
    else:
        pytest.fail(f"the fit never started: {job}")
    time.sleep(1.0)
    fragile.kill_worker(worker)  # SIGKILL to the worker and its pool process
    time.sleep(2.0)
    job = fragile.ok("GET", f"/jobs/{job_id}")
    assert job["state"] == "STARTED" and job["stage"] == "fit", f"the fit had already finished: {job}"

    fragile.start_worker(concurrency=1)
    job = fragile.wait_job(job_id, timeout=240)
    assert job["state"] == "SUCCESS", job
    assert job["attempts"] >= 4, job  # fit twice, then measure and spectrum
    body = fragile.ok("GET", f"/bodies/{up['files'][0]['body_id']}")
    assert body["state"] == "SUCCESS" and body["has_mesh"] and body["measurements"]


def _wait_fit_start(svc, job_id: str, after_attempts: int, timeout: float = 150) -> dict:
    """Wait until the job's fit has started more than `after_attempts` times in all."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        job = svc.ok("GET", f"/jobs/{job_id}")
        if job["state"] == "STARTED" and job["stage"] == "fit" and job["attempts"] > after_attempts:
            return job
        if job["state"] in ("SUCCESS", "FAILURE"):
            pytest.fail(f"the job ended before its fit was started again: {job}")
        time.sleep(0.2)
    pytest.fail(f"the fit was not started again in {timeout} s: {job}")


def _embedded_env(data, **extra):
    """The embedded default's broker and results (kombu's filesystem transport, SQLite): no Redis."""
    env = service_env(data, None, **extra)
    env.pop("BODYATLAS_BROKER_URL")
    env.pop("BODYATLAS_RESULT_BACKEND")
    return env


@pytest.fixture()
def embedded(tmp_path_factory):
    made = []

    def make(**extra):
        data = tmp_path_factory.mktemp("embedded")
        svc = Services(_embedded_env(data, BODYATLAS_REAPER_INTERVAL_S=1, BODYATLAS_REAPER_GRACE_S=2, **extra), data)
        made.append(svc)
        svc.start_api()
        return svc

    yield make
    for svc in made:
        svc.stop()


def test_on_the_embedded_broker_a_fit_lost_with_its_worker_is_queued_again_by_the_reaper(embedded, scan_files):
    """kombu's filesystem transport deletes a message when a worker receives it: a killed worker
    loses its task. The reaper queues the stage again once it has been silent for longer than the
    hard time limit + grace (50 + 2 s here; 1,860 + 120 s by default)."""
    svc = embedded(BODYATLAS_TASK_SOFT_TIME_LIMIT_S=45, BODYATLAS_TASK_TIME_LIMIT_S=50)
    worker = svc.start_worker(concurrency=1)
    ds = svc.ok("POST", "/datasets", 201, body={"name": "embedded", "kind": "scans"})
    name = sorted(scan_files)[2]
    status, up = svc.upload(f"/datasets/{ds['id']}/scans", [(name, scan_files[name])])
    assert status == 202, up
    job_id = up["files"][0]["job_id"]
    _wait_fit_start(svc, job_id, 0)
    time.sleep(0.5)
    svc.kill_worker(worker)
    t_kill = time.time()
    svc.start_worker(concurrency=1)
    job = _wait_fit_start(svc, job_id, 1, timeout=120)  # queued again, not lost
    assert time.time() - t_kill >= 45, "queued again before the hard time limit had passed"
    job = svc.wait_job(job_id, timeout=180)
    assert job["state"] == "SUCCESS", job
    body = svc.ok("GET", f"/bodies/{up['files'][0]['body_id']}")
    assert body["state"] == "SUCCESS" and body["measurements"]


def test_a_task_past_its_time_limit_ends_with_the_reason(embedded, scan_files):
    svc = embedded(BODYATLAS_TASK_SOFT_TIME_LIMIT_S=1, BODYATLAS_TASK_TIME_LIMIT_S=3)
    svc.start_worker(concurrency=1)
    ds = svc.ok("POST", "/datasets", 201, body={"name": "slow", "kind": "scans"})
    name = sorted(scan_files)[0]
    status, up = svc.upload(f"/datasets/{ds['id']}/scans", [(name, scan_files[name])])
    assert status == 202, up
    job = svc.wait_job(up["files"][0]["job_id"], timeout=120)
    assert job["state"] == "FAILURE" and "time limit" in job["error"], job  # a fit takes ~5 s here
    assert "Traceback" not in (job["message"] or "") and "/" not in job["error"], job


def test_a_stage_whose_process_dies_each_time_ends_after_three_deliveries(embedded, scan_files):
    """A task that kills its worker process is not redelivered forever. The fit's pool process is
    SIGKILLed each time the fit starts (as a scan that crashes or exhausts memory would do); the
    worker requeues the message (reject_on_worker_lost) and the start after the third death ends
    the job FAILURE instead of running the fit a fourth time. Embedded broker."""
    import psutil

    svc = embedded()
    worker = svc.start_worker(concurrency=1)
    ds = svc.ok("POST", "/datasets", 201, body={"name": "poison", "kind": "scans"})
    name = sorted(scan_files)[1]
    status, up = svc.upload(f"/datasets/{ds['id']}/scans", [(name, scan_files[name])])
    assert status == 202, up
    job_id = up["files"][0]["job_id"]
    attempts = 0
    for _ in range(3):
        attempts = _wait_fit_start(svc, job_id, attempts)["attempts"]
        for child in psutil.Process(worker.pid).children(recursive=True):  # the pool process running the fit
            child.kill()
    job = svc.wait_job(job_id, timeout=120)
    assert job["state"] == "FAILURE" and "died 3 times" in job["error"], job
    assert job["attempts"] == 3, job  # three starts, no fourth
    body = svc.ok("GET", f"/bodies/{up['files'][0]['body_id']}")
    assert body["state"] == "FAILURE" and "died 3 times" in body["error"]
    assert worker.poll() is None, "the worker itself lives on"
