"""Request limits of the API: upload size while streaming, per-key rate limit, request timeout."""

import asyncio

import httpx
from fastapi import FastAPI

from bodyatlas.api.limits import BodySizeLimit, RateLimit, RequestTimeout


def _client(app) -> httpx.AsyncClient:
    return httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://127.0.0.1")


def test_an_oversized_upload_is_refused_before_it_is_read(app_with, tmp_path):
    app = app_with(max_upload_mb=1)

    async def go():
        async with _client(app) as c:
            created = await c.post("/api/v1/datasets", json={"name": "d", "kind": "scans"})
            assert created.status_code == 201
            ds = created.json()["id"]
            big = b"x" * 3_000_000
            r = await c.post(f"/api/v1/datasets/{ds}/scans", files={"files": ("big.ply", big)})
            assert r.status_code == 413 and "MB limit" in r.json()["detail"]

            async def chunks():  # no Content-Length: the limit is counted as the bytes arrive
                yield (b'--zz\r\nContent-Disposition: form-data; name="files"; filename="big.ply"\r\n'
                       b"Content-Type: application/octet-stream\r\n\r\n")
                for _ in range(40):
                    yield b"y" * 100_000

            r = await c.post(f"/api/v1/datasets/{ds}/scans", content=chunks(),
                             headers={"content-type": "multipart/form-data; boundary=zz"})
            assert r.status_code == 413
            # nothing was stored, the dataset is untouched
            assert (await c.get(f"/api/v1/datasets/{ds}")).json()["n_bodies"] == 0

    asyncio.run(go())
    blobs = tmp_path / "blobs"
    assert not blobs.exists() or not any(p.is_file() and not p.name.startswith(".") for p in blobs.rglob("*"))


def test_rate_limit_is_per_client_and_says_when_to_retry():
    async def ok_app(scope, receive, send):
        await send({"type": "http.response.start", "status": 200, "headers": []})
        await send({"type": "http.response.body", "body": b"ok"})

    limited = RateLimit(ok_app, rate="5/minute")  # no settings: keys are not verified, clients are addresses

    async def go():
        remote = httpx.AsyncClient(transport=httpx.ASGITransport(app=limited, client=("10.0.0.7", 1)),
                                   base_url="http://127.0.0.1")
        other = httpx.AsyncClient(transport=httpx.ASGITransport(app=limited, client=("10.0.0.8", 1)),
                                  base_url="http://127.0.0.1")
        async with remote, other:
            codes = [(await remote.get("/api/v1/x", headers={"X-API-Key": f"made-up-{i}"})).status_code
                     for i in range(7)]
            assert codes[:5] == [200] * 5 and codes[5:] == [429, 429]  # made-up keys share the address's window
            r = await remote.get("/api/v1/x")
            assert r.status_code == 429 and "rate limit" in r.json()["detail"]
            assert 1 <= int(r.headers["retry-after"]) <= 60
            assert (await other.get("/api/v1/x")).status_code == 200  # another client
            assert (await remote.get("/index.html")).status_code == 200  # the static app is not limited
        async with _client(limited) as local:  # loopback without a key: the local user is not limited
            assert {(await local.get("/api/v1/x")).status_code for _ in range(8)} == {200}

    asyncio.run(go())


def test_a_slow_request_gets_504_and_a_fast_one_passes():
    app = FastAPI()

    @app.get("/slow")
    async def slow():
        await asyncio.sleep(2)
        return {"ok": True}

    @app.get("/fast")
    async def fast():
        return {"ok": True}

    timed = RequestTimeout(app, seconds=0.3)

    async def go():
        async with _client(timed) as c:
            r = await c.get("/slow")
            assert r.status_code == 504 and "longer than" in r.json()["detail"]
            assert (await c.get("/fast")).status_code == 200

    asyncio.run(go())


def test_body_size_limit_leaves_small_requests_alone():
    seen = []

    async def echo(scope, receive, send):
        msg = await receive()
        seen.append(msg.get("body", b""))
        await send({"type": "http.response.start", "status": 200, "headers": []})
        await send({"type": "http.response.body", "body": b"ok"})

    async def go():
        async with _client(BodySizeLimit(echo, max_bytes=100)) as c:
            assert (await c.post("/", content=b"a" * 50)).status_code == 200
            assert (await c.post("/", content=b"a" * 101)).status_code == 413

    asyncio.run(go())
    assert seen == [b"a" * 50]
