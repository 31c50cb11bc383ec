"""Closed by default: open access only on loopback, a Host check, no cross-site writes, a rate limit keyed
on the verified key (shared through Redis), revocation with the next request, and shipped configurations
(Docker image, compose) that require keys, limit rates, check hosts and put Flower behind a password."""

import asyncio
import os
import subprocess
import sys
import uuid
from pathlib import Path

import httpx
import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
REDIS = os.environ.get("BODYATLAS_TEST_REDIS", "redis://127.0.0.1:6379/11")


def _client(app, host="127.0.0.1", base="http://127.0.0.1"):
    return httpx.AsyncClient(transport=httpx.ASGITransport(app=app, client=(host, 40000)), base_url=base)


def _key(name="k"):
    from bodyatlas.api.auth import create_key
    from bodyatlas.settings import get_settings
    from bodyatlas.store.db import session_factory

    s = session_factory(get_settings().resolved_database_url)()
    try:
        key, token = create_key(s, name)
        return key.id, token
    finally:
        s.close()


def test_an_open_server_answers_only_loopback_and_a_keyed_one_answers_anyone_with_a_key(app_with):
    open_app = app_with()

    async def go_open():
        async with _client(open_app) as local, _client(open_app, host="192.168.1.20") as remote:
            assert (await local.get("/api/v1/datasets")).status_code == 200
            for r in (await remote.get("/api/v1/datasets"),
                      await remote.post("/api/v1/datasets", json={"name": "x", "kind": "scans"})):
                assert r.status_code == 403 and "only on loopback" in r.json()["detail"], r.text
            assert (await remote.get("/api/v1/health")).status_code == 200  # health checks stay open

    asyncio.run(go_open())
    keyed_app = app_with(write_requires_key="true", read_requires_key="true")
    _, token = _key()

    async def go_keyed():
        async with _client(keyed_app, host="192.168.1.20") as remote:
            assert (await remote.get("/api/v1/datasets")).status_code == 401
            assert (await remote.get("/api/v1/datasets", headers={"X-API-Key": token})).status_code == 200

    asyncio.run(go_keyed())


def test_unknown_host_names_are_refused_and_configured_ones_answered(app_with):
    app = app_with(allowed_hosts='["atlas.example.org"]')

    async def go():
        async with _client(app, base="http://rebound.attacker.example") as c:  # DNS rebinding: a foreign name
            assert (await c.get("/api/v1/health")).status_code == 400
        for base in ("http://127.0.0.1:8000", "http://localhost:8000", "http://atlas.example.org"):
            async with _client(app, base=base) as c:
                assert (await c.get("/api/v1/health")).status_code == 200, base

    asyncio.run(go())


def test_cross_site_writes_from_a_browser_are_refused(app_with):
    app = app_with()
    csv_text = b"# unit: in\ndim,S,M\nchest (min),30,34\nchest (max),34,38\n"

    async def go():
        async with _client(app, base="http://127.0.0.1:8000") as c:
            for headers in ({"Origin": "https://evil.example"}, {"Origin": "null"}, {"Sec-Fetch-Site": "cross-site"}):
                for path, body in (("/api/v1/size-charts/csv", csv_text), ("/api/v1/bodies/demo", b"{}")):
                    r = await c.post(path, content=body, headers={"content-type": "text/plain", **headers})
                    assert r.status_code == 403 and "cross-site" in r.json()["detail"], (path, headers, r.text)
            r = await c.post("/api/v1/size-charts/csv", content=csv_text,  # the app's own page: same origin
                             headers={"content-type": "text/csv", "Origin": "http://127.0.0.1:8000"})
            assert r.status_code == 201, r.text
            r = await c.post("/api/v1/size-charts/csv", content=csv_text, headers={"content-type": "text/csv"})
            assert r.status_code == 201  # not a browser: no Origin
            r = await c.post("/api/v1/size-charts/csv", content=csv_text,  # the Vite dev server on this machine
                             headers={"content-type": "text/csv", "Origin": "http://localhost:5173"})
            assert r.status_code == 201, r.text

    asyncio.run(go())


def test_the_rate_limit_is_keyed_on_the_verified_key_and_shared_through_redis(app_with):
    import redis

    try:
        redis.Redis.from_url(REDIS).ping()
    except redis.ConnectionError:
        pytest.fail(f"Redis is not reachable at {REDIS}")
    prefix = uuid.uuid4().hex[:6]
    addr = f"10.{uuid.uuid4().int % 250}.{uuid.uuid4().int % 250}.1"  # a fresh window: Redis keeps one a minute
    settings = dict(write_requires_key="true", read_requires_key="true", rate_limit="4/minute",
                    rate_limit_storage=REDIS)
    first, second = app_with(**settings), app_with(**settings)  # two API processes sharing one Redis
    key_id, token = _key(prefix)
    other_id, other = _key(prefix + "b")

    async def go():
        async with _client(first, host=addr) as a, _client(second, host="10.251.2.2") as b:
            h = {"X-API-Key": token}
            codes = [(await a.get("/api/v1/datasets", headers=h)).status_code for _ in range(2)]
            codes += [(await b.get("/api/v1/datasets", headers=h)).status_code for _ in range(3)]
            assert codes == [200, 200, 200, 200, 429], codes  # one window for the key, across processes and addresses
            assert (await a.get("/api/v1/datasets", headers={"X-API-Key": other})).status_code == 200
            # made-up keys count against the address, not against a key
            made_up = [(await a.get("/api/v1/datasets", headers={"X-API-Key": f"ba_{i}_x"})).status_code
                       for i in range(6)]
            assert made_up[:4] == [401] * 4 and made_up[4:] == [429, 429], made_up

    asyncio.run(go())


def test_a_revoked_key_stops_working_with_the_next_request(app_with):
    from bodyatlas.api.auth import revoke_key
    from bodyatlas.settings import get_settings
    from bodyatlas.store.db import session_factory

    app = app_with(write_requires_key="true", read_requires_key="true")
    key_id, token = _key()

    async def go():
        async with _client(app) as c:
            assert (await c.get("/api/v1/datasets", headers={"X-API-Key": token})).status_code == 200
            s = session_factory(get_settings().resolved_database_url)()
            revoke_key(s, key_id)  # as `bodyatlas keys revoke` does from another process
            s.close()
            r = await c.get("/api/v1/datasets", headers={"X-API-Key": token})
            assert r.status_code == 401 and "revoked" in r.json()["detail"]

    asyncio.run(go())


def test_the_shipped_docker_configurations_are_closed():
    compose = yaml.safe_load((REPO / "docker-compose.yml").read_text())
    env = compose["x-bodyatlas-env"]
    assert env["BODYATLAS_WRITE_REQUIRES_KEY"] == "true" and env["BODYATLAS_READ_REQUIRES_KEY"] == "true"
    assert env["BODYATLAS_RATE_LIMIT"] not in ("", "0") and env["BODYATLAS_RATE_LIMIT_STORAGE"].startswith("redis://")
    assert "*" not in env["BODYATLAS_ALLOWED_HOSTS"]
    flower = compose["services"]["flower"]
    assert any(a.startswith("--basic-auth=") for a in flower["command"]), flower["command"]
    assert all(p.startswith("127.0.0.1:") for p in flower["ports"]), flower["ports"]
    for name, svc in compose["services"].items():
        for port in svc.get("ports", []):
            assert name == "api" or port.startswith("127.0.0.1:"), (name, port)  # only the keyed API is public
    dockerfile = (REPO / "Dockerfile").read_text()
    for setting in ("BODYATLAS_WRITE_REQUIRES_KEY=true", "BODYATLAS_READ_REQUIRES_KEY=true"):
        assert setting in dockerfile, setting
    # the image's settings, as the API would read them: every request off loopback needs a key
    env_lines = [line for line in dockerfile.splitlines() if line.startswith(("ENV", " "))]
    image_env = dict(part.split("=", 1) for line in env_lines
                     for part in line.replace("ENV ", "").replace("\\", "").split() if "=" in part)
    out = subprocess.run([sys.executable, "-c", "from bodyatlas.settings import Settings; s = Settings(); "
                          "print(s.write_requires_key, s.read_requires_key, s.allow_open_remote, s.rate_limit)"],
                         env={**{k: v for k, v in os.environ.items() if not k.startswith("BODYATLAS_")}, **image_env},
                         capture_output=True, text=True, timeout=60)
    assert out.stdout.split()[:3] == ["True", "True", "False"], out.stdout + out.stderr
