"""Faults: Redis dies and comes back in the middle of a pipeline; the API restarts.

A second redis-server, on its own port and folder with append-only persistence
(`appendfsync always`), is the broker here: it is killed with SIGKILL while bodies
are queued and running, and restarted from its AOF. Nothing queued may be lost: every
body of the dataset must still reach SUCCESS. Then the API process is restarted and
every job state and result must read back the same.
"""

import os
import shutil
import signal
import subprocess
import time

import pytest

from .conftest import Services, free_port, service_env

pytestmark = pytest.mark.service

N_BODIES = 6


class RedisServer:
    def __init__(self, folder):
        self.folder = folder
        self.port = free_port()
        self.proc: subprocess.Popen | None = None

    @property
    def url(self) -> str:
        return f"redis://127.0.0.1:{self.port}/0"

    def start(self) -> None:
        self.proc = subprocess.Popen(
            [shutil.which("redis-server"), "--port", str(self.port), "--bind", "127.0.0.1", "--dir", str(self.folder),
             "--appendonly", "yes", "--appendfsync", "always", "--save", ""],
            stdout=open(self.folder / "redis.log", "ab"), stderr=subprocess.STDOUT)
        deadline = time.time() + 20
        while time.time() < deadline:
            if subprocess.run(["redis-cli", "-p", str(self.port), "ping"], capture_output=True,
                              text=True).stdout.strip() == "PONG":
                return
            time.sleep(0.1)
        raise RuntimeError("the test redis-server did not start")

    def kill(self) -> None:
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(timeout=10)

    def queued(self) -> int:
        out = subprocess.run(["redis-cli", "-p", str(self.port), "llen", "heavy"], capture_output=True, text=True)
        return int(out.stdout.strip() or 0)


def test_queued_work_survives_a_redis_crash_and_results_survive_an_api_restart(tmp_path):
    if shutil.which("redis-server") is None:
        pytest.fail("redis-server is not installed")
    redis_dir = tmp_path / "redis"
    redis_dir.mkdir()
    broker = RedisServer(redis_dir)
    broker.start()
    env = service_env(tmp_path, None, BODYATLAS_VISIBILITY_TIMEOUT=10)
    env.update(BODYATLAS_BROKER_URL=broker.url, BODYATLAS_RESULT_BACKEND=broker.url, BODYATLAS_SYNTH_BATCH="1")
    svc = Services(env, tmp_path)
    svc.start_api()
    try:
        ds = svc.ok("POST", "/datasets", 201, body={"name": "faults", "kind": "synthetic"})
        up = svc.ok("POST", f"/datasets/{ds['id']}/synthetic", 202, body={"n": N_BODIES, "seed": 5})
        assert broker.queued() >= 1, "nothing reached the broker"
        svc.start_worker(concurrency=1)

        # Let the pipeline get going, then crash the broker with work both running and queued.
        deadline = time.time() + 240
        while time.time() < deadline:
            states = svc.ok("GET", f"/datasets/{ds['id']}")["bodies"]
            if states.get("SUCCESS", 0) >= 1:
                break
            time.sleep(0.5)
        else:
            pytest.fail(f"no body finished before the crash: {states}")
        before = svc.ok("GET", f"/datasets/{ds['id']}")["bodies"]
        queued_before = broker.queued()  # 2 in the runs seen here (6 bodies, one worker slot)
        broker.kill()
        time.sleep(3)
        broker.start()  # from its append-only file
        survived_queue = broker.queued()
        # the queued messages are back (the reconnecting worker may already have taken one or two)
        assert survived_queue >= queued_before - 2, (queued_before, survived_queue)
        assert queued_before == 0 or survived_queue >= 1, (queued_before, survived_queue)

        final = svc.wait_bodies(ds["id"], N_BODIES, timeout=600)
        assert final["bodies"].get("SUCCESS", 0) == N_BODIES, final["bodies"]
        print(f"redis crash: before={before} queued {queued_before} -> {survived_queue} after restart, "
              f"final={final['bodies']}")

        # Restart the API: job states and results read back unchanged.
        jobs_before = {j: svc.ok("GET", f"/jobs/{j}")["state"] for j in up["job_ids"]}
        meas_before = {b: svc.ok("GET", f"/bodies/{b}")["measurements"] for b in up["body_ids"]}
        svc.api.send_signal(signal.SIGKILL)
        svc.api.wait(timeout=10)
        svc.start_api()
        assert {j: svc.ok("GET", f"/jobs/{j}")["state"] for j in up["job_ids"]} == jobs_before
        assert {b: svc.ok("GET", f"/bodies/{b}")["measurements"] for b in up["body_ids"]} == meas_before
        status, glb = svc.call("GET", f"/bodies/{up['body_ids'][0]}/mesh.glb")
        assert status == 200 and glb[:4] == b"glTF"
    finally:
        svc.stop()
        if broker.proc and broker.proc.poll() is None:
            broker.kill()
