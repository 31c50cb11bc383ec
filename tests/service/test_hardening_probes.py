"""Issue 21's probes on the real server: an API process and a Celery worker on Redis, as a user meets them.

The unit tests (tests/unit/test_api_parsing.py, test_api_exposure.py, test_api_erasure.py,
test_api_errors.py, test_api_jobs.py) pin each fix on the app in-process; here the same probes
reach a running `bodyatlas serve` over TCP: a whitespace bomb in a chart CSV, a foreign Host,
a cross-site text/plain POST, unbounded analysis parameters, a 140,000-character CSV cell,
formula labels in a chart export, NaN enrichment deltas, a rate limit keyed on the verified key,
a key revoked by another process, a scan that is not a body (its error without internals), a
delete that must erase the worker's meshes and spectra from disk, and an upload while the broker
is really down (a Redis port nobody listens on, started later: the outbox and reaper publish).
"""

from __future__ import annotations

import csv
import io
import json
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from .conftest import REPO, Services, _flush_redis, create_key, free_port, service_env

pytestmark = pytest.mark.service

CHART_CSV = b"# unit: in\ndim,S,M\nchest (min),30,34\nchest (max),34,38\n"


def _key(env, name):
    return create_key(env, name)


def _blob_files(root: Path) -> set[str]:
    return {p.name for p in root.rglob("*") if p.is_file()}


@pytest.fixture(scope="module")
def probed(redis_url, tmp_path_factory):
    """Writes need a key (every request of `svc` carries one: what it makes is that key's)."""
    data = tmp_path_factory.mktemp("probes")
    _flush_redis()
    env = service_env(data, None, BODYATLAS_WRITE_REQUIRES_KEY="1")
    svc = Services(env, data)
    svc.start_api()
    svc.start_worker(concurrency=1)
    key = _key(env, "probe")
    svc.headers = {"X-API-Key": key["token"]}
    yield svc, env, data, svc.headers
    svc.stop()


def _raw(svc: Services, method: str, path: str, data: bytes | None = None, headers: dict | None = None):
    req = urllib.request.Request(svc.base + path, data=data, method=method, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=60) as r:
            return r.status, r.headers, r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.headers, e.read()


def test_a_whitespace_bomb_in_a_chart_csv_leaves_the_server_answering(probed):
    svc, _env, _data, auth = probed
    bomb = b"# unit: in\ndim,S,M\nchest" + b" " * 100_000 + b"x,1,2\n"  # cubic for the old regex: hours
    answer = {}

    def post():
        t0 = time.perf_counter()
        answer["status"], answer["body"] = svc.call("POST", "/size-charts/csv", data=bomb, ctype="text/csv",
                                                    headers=auth)
        answer["s"] = time.perf_counter() - t0

    thread = threading.Thread(target=post)
    thread.start()
    health = []
    while thread.is_alive() and len(health) < 50:
        t0 = time.perf_counter()
        assert svc.call("GET", "/health")[0] == 200
        health.append(time.perf_counter() - t0)
    thread.join(60)
    assert answer["status"] == 422 and "unknown dim" in answer["body"]["detail"], answer
    assert answer["s"] < 10 and max(health) < 2.0, (answer["s"], health)
    big = b"# unit: in\ndim,S,M\nchest (min)," + b"1" * 140_000 + b",2\nchest (max),3,4\n"
    status, out = svc.call("POST", "/size-charts/csv", data=big, ctype="text/csv", headers=auth)
    assert status == 422 and "cannot be read" in out["detail"], out


def test_foreign_hosts_and_cross_site_writes_are_refused_as_problems(probed):
    svc, *_ = probed
    status, headers, body = _raw(svc, "GET", "/api/v1/health", headers={"Host": "rebound.attacker.example"})
    assert status == 400 and headers["content-type"].startswith("application/problem+json"), body
    assert json.loads(body)["code"] == "host_not_allowed"
    for path, body in (("/api/v1/size-charts/csv", CHART_CSV), ("/api/v1/bodies/demo", b"{}")):
        status, headers, out = _raw(svc, "POST", path, data=body, headers={
            "Content-Type": "text/plain", "Origin": "https://evil.example"})
        assert status == 403 and "cross-site" in json.loads(out)["detail"], (path, out)


def test_unbounded_analysis_parameters_and_bad_deltas_are_refused(probed):
    svc, _env, _data, auth = probed
    ds = svc.ok("POST", "/datasets", 201, body={"name": "params", "kind": "measurements"}, headers=auth)
    for method, params, why in (("sammon", {"max_iter": 1e9}, "max_iter must be between"),
                                ("metric_mds", {"n_init": 1_000_000}, "n_init must be between"),
                                ("isomap", {"n_jobs": -1}, "does not take the parameter 'n_jobs'")):
        status, out = svc.call("POST", f"/datasets/{ds['id']}/analyses", body={"method": method, "params": params},
                               headers=auth)
        assert status == 422 and why in out["detail"], (params, out)
    for raw, why in ((b'{"deltas": {"waist_girth": NaN}}', "finite number"),
                     (b'{"deltas": {"waist_girth": 1e308}}', "at most 1000 mm")):
        status, out = svc.call("POST", "/bodies/any/enrich", data=raw, ctype="application/json", headers=auth)
        assert status == 422 and why in out["detail"], out


def test_a_chart_export_carries_no_formulas_and_no_bare_lines(probed):
    svc, _env, _data, auth = probed
    chart = {"name": "brand\n=cmd|' /C calc'!A0", "unit": "cm", "dims": ["chest_girth"], "sizes": [
        {"label": "=HYPERLINK(\"http://x\")", "ranges": {"chest_girth": [80, 90]}},
        {"label": "@SUM(A1)", "ranges": {"chest_girth": [90, 100]}}]}
    made = svc.ok("POST", "/size-charts", 201, body=chart, headers=auth)
    status, _h, text = _raw(svc, "GET", f"/api/v1/size-charts/{made['id']}/chart.csv", headers=auth)
    assert status == 200
    rows = list(csv.reader(io.StringIO(text.decode())))
    cells = [c for row in rows for c in row]
    assert cells and not [c for c in cells if c.lstrip().startswith(("=", "+", "-", "@"))], text
    # the newline in the name made no bare line: name, unit, header, min and max rows
    assert len(text.decode().splitlines()) == 5 and rows[0][0].startswith("# name: brand "), text


def test_the_rate_limit_counts_the_verified_key_and_a_revoked_key_stops_at_once(probed):
    probe, env, data, _auth = probed
    svc = Services(dict(env, BODYATLAS_RATE_LIMIT="40/minute"), data)  # a second API process on the same store
    svc.start_api()
    try:
        _limited_and_revoked(svc, env)
    finally:
        svc.stop()


def _limited_and_revoked(svc: Services, env: dict) -> None:
    first, second = _key(env, "limited"), _key(env, "other")
    codes = [svc.call("GET", "/datasets", headers={"X-API-Key": first["token"]})[0] for _ in range(42)]
    assert codes[:40] == [200] * 40 and codes[40:] == [429, 429], codes  # 40/minute for this key
    assert svc.call("GET", "/datasets", headers={"X-API-Key": second["token"]})[0] == 200  # its own window
    assert svc.call("GET", "/datasets")[0] == 200  # loopback without a key: not limited (the local user)
    out = subprocess.run([sys.executable, "-m", "bodyatlas.cli", "keys", "revoke", second["id"]], env=env, cwd=REPO,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    status, body = svc.call("POST", "/datasets", body={"name": "x", "kind": "scans"},
                            headers={"X-API-Key": second["token"]})
    assert status == 401 and "revoked" in body["detail"], body


def test_a_failed_scan_says_why_without_internals_and_a_delete_erases_the_workers_files(probed, measurement_csv):
    svc, _env, data, auth = probed
    before = _blob_files(data / "blobs")
    rows = svc.ok("POST", "/datasets", 201, body={"name": "erase", "kind": "measurements"})
    lines = measurement_csv.decode().splitlines()
    svc.ok("POST", f"/datasets/{rows['id']}/measurements", 202, data="\n".join(lines[:2]).encode(), ctype="text/csv")
    scans = svc.ok("POST", "/datasets", 201, body={"name": "not a body", "kind": "scans"})
    status, up = svc.upload(f"/datasets/{scans['id']}/scans", [("garbage.ply", b"\x00\x01not a mesh" * 300)])
    assert status == 202, up
    assert svc.wait_bodies(rows["id"], 1, timeout=600)["bodies"] == {"SUCCESS": 1}
    assert svc.wait_bodies(scans["id"], 1, timeout=600)["bodies"] == {"FAILURE": 1}
    failed = svc.ok("GET", f"/datasets/{scans['id']}/bodies")["items"][0]
    job = svc.ok("GET", f"/jobs/{failed['job_id']}")
    assert "garbage.ply" in job["error"] and "Traceback" not in job["error"], job["error"]
    assert str(data) not in job["error"] and "/tmp" not in job["error"], job["error"]  # no server paths
    body = svc.ok("GET", f"/datasets/{rows['id']}/bodies")["items"][0]
    made = _blob_files(data / "blobs") - before
    assert len(made) >= 3, made  # the garbage scan, the synthesised mesh and its spectrum at least
    for ds in (rows, scans):
        svc.ok("DELETE", f"/datasets/{ds['id']}", 204)
    assert not (made & _blob_files(data / "blobs")), "files of a deleted dataset are still on disk"
    assert svc.call("GET", f"/bodies/{body['id']}")[0] == 404


def test_an_upload_while_the_broker_is_down_is_published_once_it_is_back(tmp_path, measurement_csv):
    """A Redis port nobody listens on: the rows are stored (503 says so); Redis starts; the reaper publishes."""
    port = free_port()
    url = f"redis://127.0.0.1:{port}/0"
    env = service_env(tmp_path, None, BODYATLAS_BROKER_URL=url, BODYATLAS_RESULT_BACKEND=url,
                      BODYATLAS_REAPER_INTERVAL_S="1", BODYATLAS_REAPER_GRACE_S="2")
    svc = Services(env, tmp_path)
    redis_proc = None
    try:
        svc.start_api()
        ds = svc.ok("POST", "/datasets", 201, body={"name": "outbox", "kind": "measurements"})
        rows = "\n".join(measurement_csv.decode().splitlines()[:2]).encode()
        t0 = time.perf_counter()
        status, out = svc.call("POST", f"/datasets/{ds['id']}/measurements", data=rows, ctype="text/csv")
        assert status == 503 and "will be queued once it is back" in out["detail"], out
        assert time.perf_counter() - t0 < 30, "publishing to a dead broker must fail fast"
        assert svc.ok("GET", f"/datasets/{ds['id']}")["bodies"] == {"PENDING": 1}
        redis_proc = subprocess.Popen(["redis-server", "--port", str(port), "--bind", "127.0.0.1", "--save", "",
                                       "--appendonly", "no"], stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
        svc.start_worker(concurrency=1)
        done = svc.wait_bodies(ds["id"], 1, timeout=600)
        assert done["bodies"] == {"SUCCESS": 1}, done
        body = svc.ok("GET", f"/datasets/{ds['id']}/bodies")["items"][0]
        assert svc.ok("GET", f"/jobs/{body['job_id']}")["state"] == "SUCCESS"
    finally:
        svc.stop()
        if redis_proc is not None:
            redis_proc.terminate()
            redis_proc.wait(10)
