"""Parsing never stalls the API: linear-time chart CSV parsing, off the event loop, bad cells are 422s."""

import asyncio
import time

import httpx
import pytest

from bodyatlas.sizing.io import chart_from_csv, split_min_max


def _client(app) -> httpx.AsyncClient:
    return httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://127.0.0.1")


@pytest.mark.parametrize("label, expected", [
    ("chest (min)", ("chest", "min")), ("Chest [Max]", ("Chest", "max")), ("waist_max", ("waist", "max")),
    ("hip min", ("hip", "min")), ("neck( max )", ("neck", "max")), ("sleeve_length", ("sleeve_length", "both")),
    ("max", ("max", "both")), ("chest   x", ("chest   x", "both")),
])
def test_min_max_labels_split_as_before(label, expected):
    assert split_min_max(label) == expected


def test_a_row_label_full_of_whitespace_parses_in_linear_time():
    # The old regex backtracked over three nested whitespace runs: 400 spaces took minutes.
    for n in (400, 100_000):
        text = "# unit: in\ndim,S,M\nchest" + " " * n + "x,1,2\n"
        t0 = time.perf_counter()
        with pytest.raises(ValueError, match="unknown dim"):
            chart_from_csv(text)
        assert time.perf_counter() - t0 < 0.5, n


def test_a_cell_over_the_csv_field_limit_is_a_clear_error():
    text = "# unit: in\ndim,S,M\nchest (min)," + "1" * 140_000 + ",2\nchest (max),3,4\n"
    with pytest.raises(ValueError, match="cannot be read"):
        chart_from_csv(text)


def test_chart_csv_import_runs_off_the_event_loop_and_huge_cells_are_422(app_with, monkeypatch):
    app = app_with()
    from bodyatlas.sizing import io as sizing_io

    real = sizing_io.chart_from_csv

    def slow(*a, **kw):  # a parse that takes a second, whatever makes it slow
        time.sleep(1.0)
        return real(*a, **kw)

    monkeypatch.setattr(sizing_io, "chart_from_csv", slow)
    csv_text = b"# unit: in\ndim,S,M\nchest (min),30,34\nchest (max),34,38\n"

    async def go():
        async with _client(app) as c:
            async def health_while_parsing():
                await asyncio.sleep(0.2)  # the import has started
                t0 = time.perf_counter()
                r = await c.get("/api/v1/health")
                return r.status_code, time.perf_counter() - t0

            imported, (status, waited) = await asyncio.gather(
                c.post("/api/v1/size-charts/csv", content=csv_text, headers={"content-type": "text/csv"}),
                health_while_parsing())
            assert imported.status_code == 201, imported.text
            assert status == 200 and waited < 0.5, waited  # the loop was free while the CSV was parsed
            monkeypatch.setattr(sizing_io, "chart_from_csv", real)
            big = b"# unit: in\ndim,S,M\nchest (min)," + b"1" * 140_000 + b",2\nchest (max),3,4\n"
            r = await c.post("/api/v1/size-charts/csv", content=big, headers={"content-type": "text/csv"})
            assert r.status_code == 422 and "cannot be read" in r.json()["detail"]
            r = await c.post("/api/v1/size-charts/csv", content=b"x" * 1_100_000, headers={"content-type": "text/csv"})
            assert r.status_code == 422 and "a size chart is a few kB" in r.json()["detail"]
            # the measurement CSV reader has the same field limit
            ds = (await c.post("/api/v1/datasets", json={"name": "m", "kind": "measurements"})).json()["id"]
            rows = b"id,gender,stature,unit\n" + b"a" * 140_000 + b",male,1700,mm\n"
            r = await c.post(f"/api/v1/datasets/{ds}/measurements", content=rows, headers={"content-type": "text/csv"})
            assert r.status_code == 422 and "cannot be read" in r.json()["detail"], r.text

    asyncio.run(go())


def test_json_bodies_are_held_to_2_mb_before_the_event_loop_parses_them(app_with):
    app = app_with()
    big = b'{"name": "' + b"x" * 3_000_000 + b'", "unit": "in", "dims": [], "sizes": []}'

    async def go():
        async with _client(app) as c:
            t0 = time.perf_counter()
            r = await c.post("/api/v1/size-charts", content=big, headers={"content-type": "application/json"})
            assert r.status_code == 413 and "2 MB limit" in r.json()["detail"], r.text
            assert time.perf_counter() - t0 < 1.0

            async def chunks():  # no Content-Length: cut as the bytes arrive
                for i in range(0, len(big), 100_000):
                    yield big[i:i + 100_000]

            r = await c.post("/api/v1/size-charts", content=chunks(), headers={"content-type": "application/json"})
            assert r.status_code == 413
            r = await c.post("/api/v1/size-charts/csv", content=b"# unit: in\ndim,S\nchest,30\n" + b"#" * 1_500_000,
                             headers={"content-type": "text/csv"})
            assert r.status_code == 422  # not JSON: the CSV route's own 1 MB limit answers

    asyncio.run(go())
