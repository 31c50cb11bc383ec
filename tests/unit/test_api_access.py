"""Access rules that need no worker: CORS only for configured origins; blob keys never leave the blob folder."""

import asyncio

import httpx
import pytest

from bodyatlas.store.blobs import FolderBlobStore, check_key


@pytest.fixture()
def app_with(tmp_path, monkeypatch):
    from bodyatlas import settings as settings_mod
    from bodyatlas.api.app import create_app

    def make(**env):
        monkeypatch.setenv("BODYATLAS_DATA_DIR", str(tmp_path))
        monkeypatch.setenv("BODYATLAS_DEMO_ON_START", "false")
        for k, v in env.items():
            monkeypatch.setenv(f"BODYATLAS_{k.upper()}", v)
        settings_mod.get_settings.cache_clear()
        return create_app()

    yield make
    settings_mod.get_settings.cache_clear()


def test_cors_answers_only_configured_origins(app_with):
    app = app_with(cors_origins='["https://plm.example.com"]')

    async def go():
        async with httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://127.0.0.1") as c:
            pre = {"Access-Control-Request-Method": "POST"}
            good = await c.options("/api/v1/datasets", headers={"Origin": "https://plm.example.com", **pre})
            bad = await c.options("/api/v1/datasets", headers={"Origin": "https://evil.example.net", **pre})
            get_bad = await c.get("/api/v1/health", headers={"Origin": "https://evil.example.net"})
            return good, bad, get_bad

    good, bad, get_bad = asyncio.run(go())
    assert good.headers.get("access-control-allow-origin") == "https://plm.example.com"
    assert bad.status_code == 400 and "access-control-allow-origin" not in bad.headers
    assert "access-control-allow-origin" not in get_bad.headers


def test_no_cors_headers_without_configured_origins(app_with):
    app = app_with()

    async def go():
        async with httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://127.0.0.1") as c:
            return await c.get("/api/v1/health", headers={"Origin": "https://plm.example.com"})

    assert "access-control-allow-origin" not in asyncio.run(go()).headers


@pytest.mark.parametrize("key", ["../../etc/passwd", "/etc/passwd", "ab/../../x", "A" * 64, "0" * 63, "0" * 64 + "/",
                                 "..", "", "0" * 32 + "/../" + "0" * 28])
def test_blob_keys_that_are_not_sha256_digests_are_refused(tmp_path, key):
    store = FolderBlobStore(tmp_path / "blobs")
    with pytest.raises(KeyError):
        check_key(key)
    with pytest.raises(KeyError):
        store.get(key)
    with pytest.raises(KeyError):
        store.path(key)


def test_blobs_are_content_addressed_inside_their_folder(tmp_path):
    store = FolderBlobStore(tmp_path / "blobs")
    key = store.put(b"mesh bytes")
    assert store.path(key).resolve().is_relative_to((tmp_path / "blobs").resolve())
    assert store.get(key) == b"mesh bytes" and store.put(b"mesh bytes") == key


def test_a_cross_origin_client_may_read_the_headers_the_api_sets(app_with):
    """ETag, Retry-After, Idempotent-Replayed, X-Request-ID... are not CORS-safelisted: a browser on a CORS origin
    reads them only when Access-Control-Expose-Headers names them, on every answer: a replay and a 429 too."""
    from bodyatlas.api.app import EXPOSED_HEADERS

    from .api_client import new_key

    app = app_with(cors_origins='["https://plm.example.com"]', rate_limit="3/minute", rate_limit_storage="memory://")
    token = new_key("browser")
    origin = {"Origin": "https://plm.example.com", "X-API-Key": token}

    def exposed(r) -> set[str]:
        assert r.headers.get("access-control-allow-origin") == "https://plm.example.com", (r.status_code, r.headers)
        return {h.strip().lower() for h in r.headers.get("access-control-expose-headers", "").split(",")}

    async def go():
        async with httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://127.0.0.1") as c:
            chart = await c.get("/api/v1/size-charts/brand-a", headers=origin)
            body = {"name": "d", "kind": "measurements"}
            first = await c.post("/api/v1/datasets", json=body, headers={**origin, "Idempotency-Key": "k-1"})
            again = await c.post("/api/v1/datasets", json=body, headers={**origin, "Idempotency-Key": "k-1"})
            limited = await c.get("/api/v1/size-charts", headers=origin)  # the key's 4th request this minute
            return chart, first, again, limited

    chart, first, again, limited = asyncio.run(go())
    wanted = {h.lower() for h in EXPOSED_HEADERS}
    assert {"etag", "location", "retry-after", "idempotent-replayed", "x-request-id"} <= wanted
    assert chart.status_code == 200 and chart.headers["etag"] and exposed(chart) >= wanted
    assert first.status_code == 201 and exposed(first) >= wanted
    assert again.status_code == 201 and again.headers["idempotent-replayed"] == "true" and exposed(again) >= wanted
    assert again.json()["id"] == first.json()["id"]
    assert limited.status_code == 429 and limited.headers["retry-after"] and exposed(limited) >= wanted
