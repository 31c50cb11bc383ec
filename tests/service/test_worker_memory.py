"""A per-task memory cap (BODYATLAS_TASK_MAX_MEMORY_MB, RLIMIT_DATA of each pool process): a task that
allocates past it ends FAILURE and the same pool process takes the next task; a cap a body fits in
does not get in the way (torch and the body model run under it)."""

from pathlib import Path

import pytest

from .conftest import Services, _flush_redis, service_env

ROW = b"id,gender,stature,chest_girth,waist_girth,unit\na,male,1750,980,850,mm\n"


def _pool_pids(worker_pid: int) -> set[int]:
    children = set()
    for task in Path(f"/proc/{worker_pid}/task").iterdir():
        children |= {int(p) for p in (task / "children").read_text().split()}
    return children


def _rlimit_data(pid: int) -> str:
    line = next(x for x in Path(f"/proc/{pid}/limits").read_text().splitlines() if x.startswith("Max data size"))
    return line.split()[3]


@pytest.fixture(scope="module")
def capped(redis_url, tmp_path_factory):
    data = tmp_path_factory.mktemp("memory-data")
    _flush_redis()
    # 700 MB: synthesising a measurement row needs 0.7-1 GB of data (by hand: fails at 700, passes at 1000)
    svc = Services(service_env(data, None, BODYATLAS_TASK_MAX_MEMORY_MB="700"), data)
    svc.start_api()
    yield svc
    svc.stop()


def _synthesise_a_row(svc) -> dict:
    ds = svc.ok("POST", "/datasets", 201, body={"name": "row", "kind": "measurements"})["id"]
    assert svc.ok("POST", f"/datasets/{ds}/measurements", 202, data=ROW, ctype="text/csv")["accepted"] == 1
    job_id = svc.ok("GET", f"/datasets/{ds}/bodies")["items"][0]["job_id"]
    return svc.wait_job(job_id, timeout=600)


def test_a_task_over_the_memory_cap_fails_and_its_process_takes_the_next_task(capped):
    svc = capped
    worker = svc.start_worker(concurrency=1)
    ended = []
    for _ in range(2):
        job = _synthesise_a_row(svc)
        assert job["state"] == "FAILURE", job
        # a sentence naming the cap, not a dead worker
        assert "more than the 700 MB a task may use" in job["error"] and "died" not in job["error"], job["error"]
        pools = _pool_pids(worker.pid)
        ended.append(pools)
        assert worker.poll() is None and len(pools) == 1
        assert _rlimit_data(next(iter(pools))) == str(700 * 2**20)
    assert ended[0] == ended[1], "the pool process was replaced: it should have lived through the failure"
    log = (svc.log_dir / "worker0.log").read_text(errors="replace")
    assert "can't allocate memory" in log or "MemoryError" in log, log[-3000:]

    svc.kill_worker(worker)
    svc.env["BODYATLAS_TASK_MAX_MEMORY_MB"] = "2048"
    svc.start_worker(concurrency=1)
    job = _synthesise_a_row(svc)
    assert job["state"] == "SUCCESS", job
