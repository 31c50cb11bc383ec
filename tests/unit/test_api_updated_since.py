"""`updated_since` on the lists a PLM polls (datasets, bodies, jobs, size charts): RFC 3339 in, only what
changed at or after it out, pages kept; a timestamp that is not RFC 3339 with an offset is a 422 problem."""

from __future__ import annotations

from datetime import datetime, timedelta, timezone

import pytest

from .api_client import client

OLD = datetime(2026, 1, 1, tzinfo=timezone.utc)
SINCE = "2026-06-01T00:00:00Z"


def _session():
    from bodyatlas.settings import get_settings
    from bodyatlas.store.db import session_factory

    return session_factory(get_settings().resolved_database_url)()


@pytest.fixture()
def polled(app_with):
    """An app with two datasets made long ago; since then, one body and one job of the first have changed."""
    from bodyatlas.store.repositories import BodyRepository, DatasetRepository, JobRepository

    app = app_with()
    s = _session()
    try:
        changed = DatasetRepository(s).create(name="changed", kind="measurements", created_at=OLD)
        quiet = DatasetRepository(s).create(name="quiet", kind="measurements", created_at=OLD - timedelta(days=1))
        bodies = [BodyRepository(s).create(dataset_id=ds.id, source="row", created_at=OLD + timedelta(minutes=i),
                                           updated_at=OLD + timedelta(minutes=i))
                  for i, ds in enumerate([changed, changed, changed, quiet])]
        jobs = [JobRepository(s).create("body_pipeline", dataset_id=ds.id, created_at=OLD, updated_at=OLD)
                for ds in (changed, quiet)]
        BodyRepository(s).update(bodies[0].id, state="SUCCESS", stage="done")  # an ORM write: updated_at is now
        BodyRepository(s).update(bodies[2].id, state="FAILURE")
        JobRepository(s).update(jobs[0].id, progress=0.5)
        ids = {"changed": changed.id, "quiet": quiet.id, "bodies": [b.id for b in bodies], "jobs": [j.id for j in jobs]}
    finally:
        s.close()
    return client(app), ids


def test_bodies_jobs_and_datasets_changed_since_are_listed_with_their_pages(polled):
    c, ids = polled
    everything = c.get("/api/v1/bodies").json()
    assert everything["total"] == 4
    r = c.get("/api/v1/bodies", params={"updated_since": SINCE})
    assert r.status_code == 200, r.text
    page = r.json()
    assert page["total"] == 2 and [b["id"] for b in page["items"]] == [ids["bodies"][0], ids["bodies"][2]]
    assert all(datetime.fromisoformat(b["updated_at"]) > datetime(2026, 6, 1, tzinfo=timezone.utc)
               for b in page["items"])
    second = c.get("/api/v1/bodies", params={"updated_since": SINCE, "limit": 1, "offset": 1}).json()
    assert second["total"] == 2 and [b["id"] for b in second["items"]] == [ids["bodies"][2]]  # the pages kept
    in_ds = c.get(f"/api/v1/datasets/{ids['changed']}/bodies", params={"updated_since": SINCE}).json()
    assert in_ds["total"] == 2
    assert c.get(f"/api/v1/datasets/{ids['quiet']}/bodies", params={"updated_since": SINCE}).json()["total"] == 0

    jobs = c.get("/api/v1/jobs", params={"updated_since": SINCE}).json()
    assert [j["id"] for j in jobs["items"]] == [ids["jobs"][0]] and jobs["total"] == 1
    assert c.get("/api/v1/jobs").json()["total"] == 2
    assert c.get(f"/api/v1/datasets/{ids['quiet']}/jobs", params={"updated_since": SINCE}).json()["total"] == 0

    datasets = c.get("/api/v1/datasets", params={"updated_since": SINCE}).json()
    assert [d["id"] for d in datasets["items"]] == [ids["changed"]] and datasets["total"] == 1
    assert c.get("/api/v1/datasets").json()["total"] == 2
    # the bound is inclusive (OLD is the changed one's creation, the quiet one's job's last change)
    assert c.get("/api/v1/datasets", params={"updated_since": "2026-01-01T00:00:00Z"}).json()["total"] == 2
    # an offset is honoured: 00:02-01:00 is 01:02 UTC, after the quiet dataset's body (00:03 UTC) last changed
    assert c.get("/api/v1/datasets", params={"updated_since": "2026-01-01T00:02:00-01:00"}).json()["total"] == 1
    # 01:02+01:00 is 00:02 UTC: bodies 2 (created then) and 3 (00:03) as well as the two changed today
    assert c.get("/api/v1/bodies", params={"updated_since": "2026-01-01T01:02:00+01:00"}).json()["total"] == 3
    future = (datetime.now(timezone.utc) + timedelta(hours=1)).isoformat()
    assert c.get("/api/v1/bodies", params={"updated_since": future}).json() == {
        "items": [], "total": 0, "limit": 50, "offset": 0}


def test_a_plus_sent_unencoded_reads_as_an_offset(polled):
    c, _ = polled
    r = c.get("/api/v1/jobs?updated_since=2026-06-01T02:00:00+02:00")  # "+" arrives as a space
    assert r.status_code == 200 and r.json()["total"] == 1, r.text


def test_size_charts_changed_since_are_the_stored_ones_created_or_replaced(app_with):
    c = client(app_with())
    chart = {"name": "c", "unit": "cm", "dims": ["chest_girth"],
             "sizes": [{"label": "S", "ranges": {"chest_girth": [84, 92]}}]}
    before = datetime.now(timezone.utc) - timedelta(seconds=1)
    made = c.post("/api/v1/size-charts", json=chart).json()
    listed = c.get("/api/v1/size-charts", params={"updated_since": before.isoformat()}).json()
    assert [x["id"] for x in listed["items"]] == [made["id"]] and listed["total"] == 1  # no built-ins
    assert c.get("/api/v1/size-charts").json()["total"] == 3  # brand-a, brand-b and it
    later = datetime.now(timezone.utc) + timedelta(seconds=1)
    assert c.get("/api/v1/size-charts", params={"updated_since": later.isoformat()}).json()["total"] == 0


@pytest.mark.parametrize("bad", ["yesterday", "2026-12-17T09:30:00", "2026-12-17", "1700000000",
                                 "2026-13-01T00:00:00Z", "2026-02-30T00:00:00Z", "2026-12-17T25:00:00Z",
                                 "2026-12-17T09:30:00+1", "", "2026-12-17T09:30:00Z" + "0" * 100])
@pytest.mark.parametrize("path", ["/api/v1/datasets", "/api/v1/bodies", "/api/v1/jobs", "/api/v1/size-charts",
                                  "/api/v1/datasets/0123456789abcdef0123456789abcdef/jobs"])
def test_a_timestamp_that_is_not_rfc_3339_with_an_offset_is_a_422_problem(app_with, bad, path):
    r = client(app_with()).get(path, params={"updated_since": bad})
    assert r.status_code == 422, (bad, r.status_code, r.text)
    body = r.json()
    assert r.headers["content-type"] == "application/problem+json" and body["code"] == "validation_error"
    assert "updated_since" in body["detail"] and "RFC 3339" in body["detail"], body
    assert body["errors"][0]["loc"] == ["query", "updated_since"]


def test_the_parameter_is_documented_on_the_polled_lists(app_with):
    doc = client(app_with()).get("/openapi.json").json()
    for path in ("/api/v1/datasets", "/api/v1/bodies", "/api/v1/jobs", "/api/v1/size-charts",
                 "/api/v1/datasets/{dataset_id}/bodies", "/api/v1/datasets/{dataset_id}/jobs"):
        op = doc["paths"][path]["get"]
        p = next(p for p in op["parameters"] if p["name"] == "updated_since")
        assert p["in"] == "query" and not p.get("required") and "RFC 3339" in p["description"], path
        assert "date-time" in str(p["schema"]) and "2026-12-17T09:30:00Z" in str(p), path
        assert "422" in op["responses"], path
