"""Real services for the service tests: Redis (broker + results), API and Celery worker processes,
the store on SQLite or on the PostgreSQL server that runs here.

Each test session uses Redis database 11 (flushed when a set of services starts) and
temporary data folders, so it never touches a developer's data; PostgreSQL gets a
fresh database per session, dropped at the end. Bodies are kept cheap: small scans
(20k vertices) and spectra of k = 20, so the whole folder runs in a few minutes on
two shared cores.
"""

from __future__ import annotations

import csv
import io
import json
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
import uuid
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
REDIS_URL = os.environ.get("BODYATLAS_TEST_REDIS", "redis://127.0.0.1:6379/11")
PG_ADMIN_URL = os.environ.get("BODYATLAS_TEST_POSTGRES", "postgresql+psycopg2://postgres@127.0.0.1:5432/postgres")
SPECTRUM_K = 20


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_http(url: str, proc: subprocess.Popen, timeout: float = 120) -> None:
    deadline = time.time() + timeout
    while time.time() < deadline:
        try:
            urllib.request.urlopen(url, timeout=2)
            return
        except OSError:
            if proc.poll() is not None:
                raise RuntimeError(f"process exited with {proc.returncode}")
            time.sleep(0.3)
    raise RuntimeError(f"{url} did not answer in {timeout} s")


class Services:
    """Starts and stops the API and worker processes against one environment; a small HTTP client."""

    def __init__(self, env: dict[str, str], log_dir: Path):
        self.env = env
        self.log_dir = log_dir
        self.api: subprocess.Popen | None = None
        self.workers: list[subprocess.Popen] = []
        self.port = free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        self.api_base = self.base + "/api/v1"
        self.headers: dict[str, str] = {}  # sent with every request (an X-API-Key), a call's own headers win

    def _spawn(self, args: list[str], name: str) -> subprocess.Popen:
        log = open(self.log_dir / f"{name}.log", "ab")
        # own process group: `kill -9` of a worker takes its pool children with it
        return subprocess.Popen([sys.executable, "-m", "bodyatlas.cli", *args], env=self.env, cwd=REPO,
                                stdout=log, stderr=subprocess.STDOUT, start_new_session=True)

    def start_api(self) -> None:
        self.api = self._spawn(["serve", "--no-worker", "--port", str(self.port)], "api")
        wait_http(self.base + "/api/v1/health", self.api)

    def start_worker(self, concurrency: int = 1) -> subprocess.Popen:
        w = self._spawn(["worker", "--concurrency", str(concurrency)], f"worker{len(self.workers)}")
        self.workers.append(w)
        return w

    def kill_worker(self, w: subprocess.Popen) -> None:
        os.killpg(w.pid, signal.SIGKILL)
        w.wait(timeout=10)

    def stop(self) -> None:
        for p in [self.api, *self.workers]:
            if p is not None and p.poll() is None:
                p.terminate()
        for p in [self.api, *self.workers]:
            if p is not None:
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    os.killpg(p.pid, signal.SIGKILL)

    # ---- HTTP
    def call(self, method: str, path: str, body=None, data: bytes | None = None, ctype: str | None = None,
             headers: dict | None = None, timeout: float = 60):
        """(status, parsed JSON or bytes)."""
        h = {**self.headers, **(headers or {})}
        if body is not None:
            data, ctype = json.dumps(body).encode(), "application/json"
        if ctype:
            h["Content-Type"] = ctype
        req = urllib.request.Request(self.api_base + path, data=data, method=method, headers=h)
        try:
            with urllib.request.urlopen(req, timeout=timeout) as r:
                raw, status, rtype = r.read(), r.status, r.headers.get("content-type", "")
        except urllib.error.HTTPError as e:
            raw, status, rtype = e.read(), e.code, e.headers.get("content-type", "")
        is_json = rtype.startswith(("application/json", "application/problem+json"))  # errors: RFC 9457 problems
        return status, (json.loads(raw) if raw and is_json else raw)

    def ok(self, method: str, path: str, expect: int = 200, **kw):
        status, out = self.call(method, path, **kw)
        assert status == expect, f"{method} {path} -> {status}: {out}"
        return out

    def upload(self, path: str, files: list[tuple[str, bytes]], fields: dict | None = None):
        """multipart/form-data POST of `files` (field name `files`)."""
        boundary = uuid.uuid4().hex
        parts = []
        for k, v in (fields or {}).items():
            parts.append(f'--{boundary}\r\nContent-Disposition: form-data; name="{k}"\r\n\r\n{v}\r\n'.encode())
        for name, content in files:
            parts.append(f'--{boundary}\r\nContent-Disposition: form-data; name="files"; filename="{name}"\r\n'
                         f"Content-Type: application/octet-stream\r\n\r\n".encode() + content + b"\r\n")
        parts.append(f"--{boundary}--\r\n".encode())
        return self.call("POST", path, data=b"".join(parts), ctype=f"multipart/form-data; boundary={boundary}",
                         timeout=120)

    def wait_bodies(self, dataset_id: str, n: int, timeout: float) -> dict:
        deadline = time.time() + timeout
        while time.time() < deadline:
            ds = self.ok("GET", f"/datasets/{dataset_id}")
            done = sum(v for k, v in ds["bodies"].items() if k in ("SUCCESS", "FAILURE", "CANCELLED"))
            if ds["n_bodies"] >= n and done == ds["n_bodies"]:
                return ds
            time.sleep(1.0)
        raise AssertionError(f"dataset {dataset_id} not finished in {timeout} s: {ds['bodies']}")

    def wait_job(self, job_id: str, timeout: float, states=("SUCCESS", "FAILURE", "REVOKED")) -> dict:
        deadline = time.time() + timeout
        while time.time() < deadline:
            job = self.ok("GET", f"/jobs/{job_id}")
            if job["state"] in states:
                return job
            time.sleep(0.5)
        raise AssertionError(f"job {job_id} did not reach {states} in {timeout} s: {job}")


def create_key(env: dict[str, str], name: str, *flags: str) -> dict:
    """`bodyatlas keys create --name NAME [--admin] --json` against the services' store: {"id", "token", ...}."""
    out = subprocess.run([sys.executable, "-m", "bodyatlas.cli", "keys", "create", "--name", name, *flags, "--json"],
                         env=env, cwd=REPO, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def service_env(data: Path, database_url: str | None, **extra) -> dict[str, str]:
    env = dict(os.environ, BODYATLAS_DATA_DIR=str(data), BODYATLAS_BROKER_URL=REDIS_URL,
               BODYATLAS_RESULT_BACKEND=REDIS_URL, BODYATLAS_BLOB_DIR=str(data / "blobs"),
               BODYATLAS_DEMO_ON_START="0", BODYATLAS_SPECTRUM_K=str(SPECTRUM_K), OMP_NUM_THREADS="1",
               BODYATLAS_SYNTH_BATCH="25")
    env.pop("BODYATLAS_DATABASE_URL", None)
    if database_url:
        env["BODYATLAS_DATABASE_URL"] = database_url
    env.update({k: str(v) for k, v in extra.items()})
    return env


@pytest.fixture(scope="session")
def redis_url() -> str:
    import redis

    client = redis.Redis.from_url(REDIS_URL)
    try:
        client.ping()
    except redis.ConnectionError:
        pytest.fail(f"Redis is not reachable at {REDIS_URL}: start it (.ci/run does)")
    client.flushdb()
    return REDIS_URL


def _flush_redis() -> None:
    import redis

    redis.Redis.from_url(REDIS_URL).flushdb()


@pytest.fixture(scope="session")
def postgres_url():
    """A fresh PostgreSQL database for this session (dropped afterwards)."""
    from sqlalchemy import create_engine, text

    name = f"bodyatlas_test_{uuid.uuid4().hex[:8]}"
    admin = create_engine(PG_ADMIN_URL, isolation_level="AUTOCOMMIT")
    try:
        with admin.connect() as c:
            c.execute(text(f'CREATE DATABASE "{name}"'))
    except Exception as exc:  # noqa: BLE001
        pytest.fail(f"PostgreSQL is not reachable at {PG_ADMIN_URL} ({exc}): start it (.ci/run does)")
    url = PG_ADMIN_URL.rsplit("/", 1)[0] + f"/{name}"
    yield url
    with admin.connect() as c:
        c.execute(text(f"SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE datname = '{name}'"))
        c.execute(text(f'DROP DATABASE IF EXISTS "{name}"'))
    admin.dispose()


# Service fixtures are module-scoped and every module uses one of them: two sets of
# workers on one Redis database would take each other's tasks.
@pytest.fixture(scope="module")
def services(redis_url, tmp_path_factory):
    """API + one worker (2 processes) on Redis, store on SQLite."""
    data = tmp_path_factory.mktemp("service-data")
    _flush_redis()
    svc = Services(service_env(data, None), data)
    svc.start_api()
    svc.start_worker(concurrency=2)
    yield svc
    svc.stop()


@pytest.fixture(scope="module", params=["sqlite", "postgres"])
def stack(request, redis_url, tmp_path_factory):
    """The same services on each store backend in turn."""
    data = tmp_path_factory.mktemp(f"stack-{request.param}")
    url = request.getfixturevalue("postgres_url") if request.param == "postgres" else None
    _flush_redis()
    svc = Services(service_env(data, url), data)
    svc.backend = request.param
    svc.start_api()
    svc.start_worker(concurrency=2)
    yield svc
    svc.stop()


# ---- inputs ---------------------------------------------------------------------------
@pytest.fixture(scope="session")
def scan_files(tmp_path_factory) -> dict[str, bytes]:
    """Three small scan-like meshes from the fitting benchmark's generator, as PLY bytes."""
    sys.path.insert(0, str(REPO / "benchmarks"))
    from make_scans import make_scan  # noqa: PLC0415

    from bodyatlas.body.measurements import measure  # noqa: PLC0415
    from bodyatlas.body.names import MEASUREMENTS  # noqa: PLC0415  (what the measure stage stores)

    out = {}
    for seed in (11, 12, 13):
        scan, truth, _meta = make_scan(seed, n_vertices=20_000)
        out[f"scan_{seed}.ply"] = scan.export(file_type="ply")
        # the generating body's own measurements (mm), kept so the fitted body can be held to them
        SCAN_TRUTH[f"scan_{seed}.ply"] = {k: float(v) for k, v in measure(truth, names=MEASUREMENTS).items()
                                           if v is not None}
    return out


SCAN_TRUTH: dict[str, dict[str, float]] = {}  # filled by `scan_files`


@pytest.fixture(scope="session")
def measurement_csv(ansur_dir) -> bytes:
    """20 real ANSUR II rows (10 men, 10 women) with canonical names in mm, plus one implausible row."""
    from bodyatlas.body.names import CANONICAL_MEASUREMENTS
    from bodyatlas.body.tables import read_population_table

    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["id", "gender", *CANONICAL_MEASUREMENTS, "unit"])
    for f, g in (("MALE", "male"), ("FEMALE", "female")):
        t = read_population_table(ansur_dir / f"ANSUR_II_{f}_train.csv")
        for i in range(0, 200, 20):  # spread over the file, not its first rows
            w.writerow([t.ids[i], g, *[round(float(t.values[n][i]), 1) for n in CANONICAL_MEASUREMENTS], "mm"])
    w.writerow(["implausible", "male", *[5 for _ in CANONICAL_MEASUREMENTS], "mm"])
    return buf.getvalue().encode()
