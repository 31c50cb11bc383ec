"""What an integrator's client relies on, on the real app and store: RFC 9457 problems with stable codes,
Idempotency-Key replays, ETag / If-None-Match on meshes, If-Match on chart edits, Location and Retry-After
on 202s."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from .api_client import client as _client
from .api_client import new_key as _key

API = "/api/v1"
PROBLEM_MEMBERS = {"type", "title", "status", "detail", "instance", "code"}
CHART = {"name": "c", "unit": "in", "dims": ["chest_girth"],
         "sizes": [{"label": "S", "ranges": {"chest_girth": [30, 34]}},
                   {"label": "M", "ranges": {"chest_girth": [34, 38]}}]}


def _n_datasets():
    from bodyatlas.settings import get_settings
    from bodyatlas.store.db import session_factory
    from bodyatlas.store.models import Dataset

    s = session_factory(get_settings().resolved_database_url)()
    try:
        return s.query(Dataset).count()
    finally:
        s.close()


def _is_problem(r, status, code):
    assert r.status_code == status, (r.status_code, r.text)
    assert r.headers["content-type"] == "application/problem+json", r.headers
    body = r.json()
    assert PROBLEM_MEMBERS <= set(body), body
    assert body["status"] == status and body["code"] == code and body["type"] == f"{API}/problems/{code}", body
    assert isinstance(body["detail"], str) and body["detail"], body
    return body


# ---- RFC 9457 problems -----------------------------------------------------------------------------------

def test_every_kind_of_error_is_a_problem_with_its_code(app_with):
    c = _client(app_with())
    body = _is_problem(c.get(f"{API}/datasets/{'0' * 32}"), 404, "not_found")
    assert body["instance"] == f"{API}/datasets/{'0' * 32}" and "no dataset" in body["detail"]
    assert _is_problem(c.get(f"{API}/no-such-route"), 404, "not_found")["detail"] == "Not Found"  # the frontend's
    _is_problem(c.delete(f"{API}/datasets"), 405, "method_not_allowed")
    body = _is_problem(c.post(f"{API}/datasets", json={"name": 1}), 422, "validation_error")
    assert {tuple(e["loc"]) for e in body["errors"]} == {("body", "name"), ("body", "kind")}, body
    bad = dict(CHART, sizes=[{"label": "S", "ranges": {"chest_girth": [40, 30]}}])
    assert "above max" in _is_problem(c.post(f"{API}/size-charts", json=bad), 422, "invalid_input")["detail"]
    _is_problem(c.put(f"{API}/size-charts/brand-a", json=CHART), 409, "conflict")
    _is_problem(c.post(f"{API}/datasets", content=b"{}", headers={"content-type": "application/json",
                                                                    "content-length": "x"}), 400,
                "bad_content_length")
    _is_problem(c.get(f"{API}/health", headers={"host": "evil.example"}), 400, "host_not_allowed")
    _is_problem(c.post(f"{API}/datasets", json={"name": "x", "kind": "scans"},
                       headers={"Origin": "https://evil.example"}), 403, "cross_site_refused")
    _is_problem(_client(app_with(), host="192.168.1.9").get(f"{API}/datasets"), 403, "open_server_loopback_only")

    keyed = app_with(write_requires_key="true", read_requires_key="true", max_upload_mb="1")
    r = _client(keyed).get(f"{API}/datasets")
    _is_problem(r, 401, "api_key_required")
    assert r.headers["www-authenticate"] == "Bearer"
    _is_problem(_client(keyed, "ba_0000_nope").get(f"{API}/datasets"), 401, "api_key_invalid")
    big = _client(keyed, _key("big")).post(f"{API}/size-charts/csv", content=b"x" * 2_100_000,
                                           headers={"content-type": "text/csv"})
    _is_problem(big, 413, "payload_too_large")


def test_a_library_error_is_an_internal_error_problem(app_with, monkeypatch):
    from bodyatlas.api.services import datasets as datasets_service

    def broken(*_a, **_k):
        return int("not a number")  # a builtin's ValueError: a fault, not the request's input

    monkeypatch.setattr(datasets_service, "dataset_out", broken)
    c = TestClient(app_with(), base_url="http://127.0.0.1", client=("127.0.0.1", 5000), raise_server_exceptions=False)
    body = _is_problem(c.post(f"{API}/datasets", json={"name": "d", "kind": "scans"}), 500, "internal_error")
    assert "not a number" not in body["detail"]  # no internals in the answer


def test_the_problem_codes_are_served_and_consistent(app_with):
    from bodyatlas.api.problems import CODES, DEFAULT_CODE

    c = _client(app_with())
    kinds = c.get(f"{API}/problems").json()
    assert [k["code"] for k in kinds] == list(CODES) and len(kinds) >= 20
    for k in kinds:
        assert k["code"].islower() and " " not in k["code"] and k["type"] == f"{API}/problems/{k['code']}"
        assert c.get(k["type"]).json() == k  # a problem's `type` resolves to its kind's description
    for status, code in DEFAULT_CODE.items():
        assert CODES[code][0] == status, (status, code)
    # a status with several codes defaults to its first one in CODES
    assert {s: DEFAULT_CODE[s] for s in (400, 401, 403, 409, 422, 503)} == {
        400: "bad_request", 401: "api_key_required", 403: "open_server_loopback_only", 409: "conflict",
        422: "invalid_input", 503: "unavailable"}
    assert set(DEFAULT_CODE) == {status for status, _title, _when in CODES.values()}
    _is_problem(c.get(f"{API}/problems/nope"), 404, "not_found")


# ---- Idempotency-Key ---------------------------------------------------------------------------------------

def test_a_repeated_post_with_the_same_key_returns_the_first_answer_and_creates_nothing(app_with):
    c = _client(app_with())
    key = {"Idempotency-Key": "3f0c6a52-create-dataset"}
    first = c.post(f"{API}/datasets", json={"name": "once", "kind": "measurements"}, headers=key)
    assert first.status_code == 201 and "idempotent-replayed" not in first.headers
    again = c.post(f"{API}/datasets", json={"name": "once", "kind": "measurements"}, headers=key)
    assert again.status_code == 201 and again.content == first.content, (again.text, first.text)
    assert again.headers["idempotent-replayed"] == "true"
    assert _n_datasets() == 1
    other = c.post(f"{API}/datasets", json={"name": "twice", "kind": "measurements"}, headers=key)
    body = _is_problem(other, 422, "idempotency_key_reused")
    assert "different request" in body["detail"] and _n_datasets() == 1
    # the same key on another path is another request too
    _is_problem(c.post(f"{API}/size-charts", json=CHART, headers=key), 422, "idempotency_key_reused")
    # without a key, or with another, a POST creates again
    assert c.post(f"{API}/datasets", json={"name": "once", "kind": "measurements"}).status_code == 201
    assert c.post(f"{API}/datasets", json={"name": "once", "kind": "measurements"},
                  headers={"Idempotency-Key": "another"}).status_code == 201
    assert _n_datasets() == 3
    _is_problem(c.post(f"{API}/datasets", json={}, headers={"Idempotency-Key": "x" * 256}), 400, "bad_request")


def test_an_error_answer_is_not_kept_so_the_corrected_retry_runs(app_with):
    c = _client(app_with())
    key = {"Idempotency-Key": "retry-after-422"}
    bad = dict(CHART, sizes=[{"label": "S", "ranges": {"chest_girth": [40, 30]}}])
    _is_problem(c.post(f"{API}/size-charts", json=bad, headers=key), 422, "invalid_input")
    ok = c.post(f"{API}/size-charts", json=CHART, headers=key)
    assert ok.status_code == 201, ok.text
    assert c.post(f"{API}/size-charts", json=CHART, headers=key).json()["id"] == ok.json()["id"]
    assert c.get(f"{API}/size-charts").json()["total"] == 3  # brand-a, brand-b and this one, once


def test_keys_are_scoped_per_api_key(app_with):
    app = app_with(write_requires_key="true", read_requires_key="true")
    a, b = _client(app, _key("a")), _client(app, _key("b"))
    key = {"Idempotency-Key": "same-key-two-tenants"}
    ra = a.post(f"{API}/datasets", json={"name": "d", "kind": "scans"}, headers=key)
    rb = b.post(f"{API}/datasets", json={"name": "d", "kind": "scans"}, headers=key)
    assert ra.status_code == rb.status_code == 201 and ra.json()["id"] != rb.json()["id"]
    assert "idempotent-replayed" not in rb.headers  # b never sees a's answer
    assert a.post(f"{API}/datasets", json={"name": "d", "kind": "scans"}, headers=key).json()["id"] == ra.json()["id"]
    # a request authorize refuses is refused, not replayed
    _is_problem(_client(app).post(f"{API}/datasets", json={"name": "d", "kind": "scans"}, headers=key), 401,
                "api_key_required")


def test_a_key_still_running_answers_409_and_a_multipart_repeat_replays(app_with):
    from datetime import timedelta

    from bodyatlas.api.services import idempotency
    from bodyatlas.settings import get_settings

    c = _client(app_with())
    # another request holds the key (it claimed it and has not answered yet)
    assert idempotency.claim(get_settings(), "", "in-flight", timedelta(hours=1), timedelta(minutes=5))[0]
    r = c.post(f"{API}/datasets", json={"name": "d", "kind": "scans"}, headers={"Idempotency-Key": "in-flight"})
    _is_problem(r, 409, "idempotency_key_in_use")
    assert r.headers["retry-after"] == "1" and _n_datasets() == 0

    ds = c.post(f"{API}/datasets", json={"name": "scans", "kind": "scans"}).json()["id"]
    key = {"Idempotency-Key": "upload-1"}
    files = {"files": ("a.ply", b"ply\nnot really a scan\n")}
    first = c.post(f"{API}/datasets/{ds}/scans", files=files, headers=key)  # httpx: a new random boundary each
    again = c.post(f"{API}/datasets/{ds}/scans", files=files, headers=key)
    assert first.status_code == again.status_code and again.content == first.content, (first.text, again.text)
    assert again.headers.get("idempotent-replayed") == "true" and first.headers["location"] == f"{API}/datasets/{ds}"
    other = c.post(f"{API}/datasets/{ds}/scans", files={"files": ("b.ply", b"ply\nanother\n")}, headers=key)
    _is_problem(other, 422, "idempotency_key_reused")


# ---- ETag, If-None-Match, If-Match, Location ---------------------------------------------------------------

def test_mesh_etag_and_if_none_match(app_with, template):
    from bodyatlas.body.export import export_mesh
    from bodyatlas.settings import get_settings
    from bodyatlas.store.blobs import FolderBlobStore
    from bodyatlas.store.db import session_factory
    from bodyatlas.store.repositories import BodyRepository

    c = _client(app_with())
    settings = get_settings()
    s = session_factory(settings.resolved_database_url)()
    key = FolderBlobStore(settings.resolved_blob_dir).put(export_mesh(template.vertices, template.faces, "ply"))
    body = BodyRepository(s).create(source="demo", state="SUCCESS", stage="done", mesh_key=key).id
    other = BodyRepository(s).create(source="demo", state="SUCCESS", stage="done", mesh_key=key).id
    s.close()
    r = c.get(f"{API}/bodies/{body}/mesh.ply")
    etag = r.headers["etag"]
    assert r.status_code == 200 and etag.startswith('"') and len(r.content) > 100_000
    r304 = c.get(f"{API}/bodies/{body}/mesh.ply", headers={"If-None-Match": etag})
    assert r304.status_code == 304 and r304.content == b"" and r304.headers["etag"] == etag
    assert c.get(f"{API}/bodies/{body}/mesh.ply", headers={"If-None-Match": f'"x", W/{etag}'}).status_code == 304
    # another format, other export options: other bytes, another ETag
    tags = {etag, c.get(f"{API}/bodies/{body}/mesh.obj").headers["etag"],
            c.get(f"{API}/bodies/{body}/mesh.ply", params={"preset": "blender"}).headers["etag"]}
    assert len(tags) == 3
    assert c.get(f"{API}/bodies/{body}/mesh.ply", headers={"If-None-Match": '"stale"'}).status_code == 200
    # the ETag is the content's, not the row's: a body with the same mesh has it too
    assert c.get(f"{API}/bodies/{other}/mesh.ply").headers["etag"] == etag
    t = c.get(f"{API}/template/mesh.glb")
    assert c.get(f"{API}/template/mesh.glb", headers={"If-None-Match": t.headers["etag"]}).status_code == 304
    x = c.get(f"{API}/bodies/{body}/inertia.xml")
    assert c.get(f"{API}/bodies/{body}/inertia.xml", headers={"If-None-Match": x.headers["etag"]}).status_code == 304


def test_a_stale_if_match_on_a_chart_edit_is_412_and_writes_nothing(app_with):
    c = _client(app_with())
    chart = c.post(f"{API}/size-charts", json=CHART).json()
    url = f"{API}/size-charts/{chart['id']}"
    v1 = c.get(url).headers["etag"]
    assert c.get(url, headers={"If-None-Match": v1}).status_code == 304
    r = c.put(url, json=dict(CHART, name="v2"), headers={"If-Match": v1})
    assert r.status_code == 200 and r.json()["version"] == 2
    v2 = r.headers["etag"]
    assert v2 != v1 and c.get(url).headers["etag"] == v2
    body = _is_problem(c.put(url, json=dict(CHART, name="lost update"), headers={"If-Match": v1}), 412,
                       "precondition_failed")
    assert v2 in body["detail"]
    assert c.get(url).json()["name"] == "v2"  # nothing written
    _is_problem(c.delete(url, headers={"If-Match": v1}), 412, "precondition_failed")
    assert c.put(url, json=dict(CHART, name="v3"), headers={"If-Match": "*"}).status_code == 200
    assert c.put(url, json=dict(CHART, name="v4")).status_code == 200  # no If-Match: unconditional, as before
    v4 = c.get(url).headers["etag"]
    assert c.delete(url, headers={"If-Match": v4}).status_code == 204
    _is_problem(c.get(url), 404, "not_found")


@pytest.mark.parametrize("what", ["synthetic", "optimize", "demo"])
def test_a_202_says_where_to_poll_and_when(app_with, what):
    c = _client(app_with())
    if what == "demo":
        r = c.post(f"{API}/bodies/demo", json={})
        where = f"{API}/jobs/{r.json()['job']['id']}"
    else:
        ds = c.post(f"{API}/datasets", json={"name": "d", "kind": "synthetic"}).json()["id"]
        if what == "synthetic":
            r = c.post(f"{API}/datasets/{ds}/synthetic", json={"n": 1})
            where = f"{API}/datasets/{ds}"
        else:
            from bodyatlas.settings import get_settings
            from bodyatlas.store.db import session_factory
            from bodyatlas.store.repositories import BodyRepository

            s = session_factory(get_settings().resolved_database_url)()
            for i in range(6):
                BodyRepository(s).create(source="row", state="SUCCESS", dataset_id=ds,
                                         measurements={"chest_girth": 900.0 + 20 * i, "waist_girth": 800.0 + 20 * i})
            s.close()
            r = c.post(f"{API}/size-charts/optimize", json={"dataset_id": ds, "dims": ["chest_girth"], "width": [40]})
            where = f"{API}/jobs/{r.json()['id']}"
    assert r.status_code == 202, r.text
    assert r.headers["location"] == where and int(r.headers["retry-after"]) >= 1
    assert c.get(r.headers["location"]).status_code == 200  # the Location is a resource to poll
