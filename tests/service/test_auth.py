"""API keys: `bodyatlas keys create|list|revoke`; writes need a key when configured, reads when configured."""

import json
import subprocess
import sys

import pytest
from fastapi.testclient import TestClient

from .conftest import REPO


def _cli(env, *args):
    out = subprocess.run([sys.executable, "-m", "bodyatlas.cli", "keys", *args, "--json"], env=env, cwd=REPO,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


@pytest.fixture()
def keyed(tmp_path, monkeypatch):
    import os

    env = dict(os.environ, BODYATLAS_DATA_DIR=str(tmp_path), BODYATLAS_DEMO_ON_START="0",
               BODYATLAS_WRITE_REQUIRES_KEY="1", BODYATLAS_BROKER_URL="memory://",
               BODYATLAS_RESULT_BACKEND="cache+memory://")
    env.pop("BODYATLAS_DATABASE_URL", None)
    for k, v in env.items():
        if k.startswith("BODYATLAS_"):
            monkeypatch.setenv(k, v)
    monkeypatch.delenv("BODYATLAS_DATABASE_URL", raising=False)
    from bodyatlas.settings import get_settings

    get_settings.cache_clear()
    from bodyatlas.api.app import create_app

    client = TestClient(create_app(), base_url="http://127.0.0.1", client=("127.0.0.1", 50000))
    yield client, env
    get_settings.cache_clear()


def test_keys_are_stored_hashed_and_required_for_writes(keyed, tmp_path):
    client, env = keyed
    created = _cli(env, "create", "--name", "ci")
    token = created["token"]
    assert token.startswith(f"ba_{created['id']}_") and len(token) > 40
    import hashlib
    import sqlite3

    with sqlite3.connect(tmp_path / "bodyatlas.db") as con:
        rows = con.execute("SELECT * FROM api_keys").fetchall()
    assert len(rows) == 1 and token not in [str(v) for v in rows[0]], "the token must not be stored, only its hash"
    assert hashlib.sha256(token.encode()).hexdigest() in rows[0]
    listed = _cli(env, "list")["keys"]
    assert [k["id"] for k in listed] == [created["id"]] and "token" not in listed[0]

    body = {"name": "d", "kind": "measurements"}
    r = client.post("/api/v1/datasets", json=body)
    assert r.status_code == 401 and "API key" in r.json()["detail"]
    r = client.post("/api/v1/datasets", json=body, headers={"X-API-Key": token[:-1] + "x"})
    assert r.status_code == 401
    r = client.post("/api/v1/datasets", json=body, headers={"X-API-Key": token})
    assert r.status_code == 201, r.text
    r = client.post("/api/v1/datasets", json=body, headers={"Authorization": f"Bearer {token}"})
    assert r.status_code == 201
    assert client.get("/api/v1/datasets").status_code == 200  # reads stay open unless configured
    assert client.get("/api/v1/health").json()["write_requires_key"] is True
    # a recommendation computes without changing anything: it counts as a read
    r = client.post("/api/v1/size-charts/brand-b/recommend",
                    json={"measurements": {"chest_girth": 100, "waist_girth": 85}, "unit": "cm"})
    assert r.status_code == 200 and r.json()["size"] == "M"

    other = _cli(env, "create", "--name", "to revoke")
    revoked = _cli(env, "revoke", other["id"])
    assert revoked["revoked_at"]
    r = client.post("/api/v1/datasets", json=body, headers={"X-API-Key": other["token"]})
    assert r.status_code == 401 and "revoked" in r.json()["detail"]
    out = subprocess.run([sys.executable, "-m", "bodyatlas.cli", "keys", "revoke", "nope"], env=env, cwd=REPO,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 1 and "no API key" in out.stderr


def test_reads_need_a_key_when_configured(keyed, monkeypatch):
    _client, env = keyed
    monkeypatch.setenv("BODYATLAS_READ_REQUIRES_KEY", "1")
    from bodyatlas.settings import get_settings

    get_settings.cache_clear()
    from bodyatlas.api.app import create_app

    client = TestClient(create_app(), base_url="http://127.0.0.1", client=("127.0.0.1", 50000))
    token = _cli(env, "create", "--name", "reader")["token"]
    assert client.get("/api/v1/datasets").status_code == 401
    assert client.get("/api/v1/datasets", headers={"X-API-Key": token}).status_code == 200
    assert client.get("/api/v1/health").status_code == 200  # health checks stay open
