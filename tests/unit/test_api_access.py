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
