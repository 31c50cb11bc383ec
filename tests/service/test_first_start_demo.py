"""The first-start demo, end to end on the embedded default (`bodyatlas serve`, no external service).

A fresh data folder, the demo switched on with a small N: the server creates "Demo
population", its worker synthesises, measures and takes the spectra of every body, the
chord runs the analysis (Sammon map, Ward clusters per gender), and Brand B's report is
evaluated on it. A second start on the same folder does not queue a second demo.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from .conftest import free_port

pytestmark = pytest.mark.service
REPO = Path(__file__).resolve().parents[2]
N = 24


def get(base: str, path: str, body: dict | None = None):
    data = json.dumps(body).encode() if body is not None else None
    req = urllib.request.Request(base + "/api/v1" + path, data=data, method="POST" if data else "GET",
                                 headers={"Content-Type": "application/json"} if data else {})
    with urllib.request.urlopen(req, timeout=60) as r:
        return json.loads(r.read())


def start(data_dir: Path, port: int) -> subprocess.Popen:
    env = dict(os.environ, BODYATLAS_DATA_DIR=str(data_dir), BODYATLAS_DEMO_ON_START="1",
               BODYATLAS_DEMO_N=str(N), BODYATLAS_DEMO_SPECTRUM_K="20", BODYATLAS_WORKER_CONCURRENCY="1")
    for k in ("BODYATLAS_BROKER_URL", "BODYATLAS_RESULT_BACKEND", "BODYATLAS_DATABASE_URL"):
        env.pop(k, None)  # the embedded default
    log = open(data_dir / f"server-{port}.log", "wb")
    proc = subprocess.Popen([sys.executable, "-m", "bodyatlas.cli", "serve", "--port", str(port)],
                            env=env, cwd=REPO, stdout=log, stderr=subprocess.STDOUT)
    base = f"http://127.0.0.1:{port}"
    deadline = time.time() + 120
    while time.time() < deadline:
        try:
            get(base, "/health")
            return proc
        except OSError:
            assert proc.poll() is None, (data_dir / f"server-{port}.log").read_text(errors="replace")[-3000:]
            time.sleep(0.5)
    proc.kill()
    raise AssertionError("the embedded server did not answer in 120 s")


def stop(proc: subprocess.Popen) -> None:
    proc.terminate()
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()


def test_first_start_demo_is_synthesised_analysed_and_reported(tmp_path):
    port = free_port()
    proc = start(tmp_path, port)
    base = f"http://127.0.0.1:{port}"
    try:
        demo = None
        deadline = time.time() + 900
        while time.time() < deadline:
            items = get(base, "/datasets")["items"]
            demo = next((d for d in items if d["name"] == "Demo population"), None)
            if demo and demo.get("latest_analysis_id"):
                break
            time.sleep(2)
        assert demo and demo.get("latest_analysis_id"), f"demo not analysed in 900 s: {demo}"
        assert len(items) == 1 and demo["n_bodies"] == N
        assert demo["bodies"].get("SUCCESS") == N and demo["progress"] == pytest.approx(1.0)
        every = get(base, f"/datasets/{demo['id']}/bodies?limit=100")["items"]
        bodies = [b for b in every if b["source"] != "representative"]
        assert len(bodies) == N
        assert {b["gender"] for b in bodies} == {"male", "female"}
        assert all(1400 < b["measurements"]["stature"] < 2100 for b in bodies)
        analysis = get(base, f"/analyses/{demo['latest_analysis_id']}")
        assert len(analysis["points"]) == N
        assert {p["body_id"] for p in analysis["points"]} == {b["id"] for b in bodies}
        clusters = analysis["clusters"]
        assert sum(c["size"] for c in clusters) == N and len(clusters) == 12  # six per gender
        reps = {b["id"] for b in every if b["source"] == "representative"}
        assert {c["representative_body_id"] for c in clusters} <= reps and len(reps) == 12
        report = get(base, "/size-charts/brand-b/evaluate", {"dataset_id": demo["id"]})
        assert report["n"] == N and 0.0 < report["fit"] < 1.0
        assert set(report["by_gender"]) == {"male", "female"}
    finally:
        stop(proc)
    # a second start on the same store queues no second demo
    port = free_port()
    proc = start(tmp_path, port)
    try:
        time.sleep(3)
        assert [d["name"] for d in get(base.rsplit(":", 1)[0] + f":{port}", "/datasets")["items"]] == ["Demo population"]
    finally:
        stop(proc)
