"""Tenancy: a key sees, lists and deletes only its own datasets (with their bodies, jobs, analyses and
meshes) and charts; another key's answer 404 as missing ones do; an admin key sees and deletes all;
rows from before tenancy (no owner) are the admin's; an open server without keys stays one tenant."""

import pytest
from fastapi.testclient import TestClient

CSV_ROWS = b"id,gender,stature,chest_girth,waist_girth,unit\na,male,1750,980,850,mm\nb,female,1650,900,760,mm\n"
CHART_CSV = b"# unit: in\ndim,S,M\nchest (min),30,34\nchest (max),34,38\n"


def _client(app, token=None):
    return TestClient(app, base_url="http://127.0.0.1", client=("127.0.0.1", 5000),
                      headers={"X-API-Key": token} if token else None)


def _key(name, admin=False):
    from bodyatlas.api.auth import create_key
    from bodyatlas.settings import get_settings
    from bodyatlas.store.db import session_factory

    s = session_factory(get_settings().resolved_database_url)()
    try:
        return create_key(s, name, admin=admin)[1]
    finally:
        s.close()


def _give_mesh(body_id):
    """As a finished fit leaves it: the body's mesh in the blob store (the worker is not part of this test)."""
    from bodyatlas.settings import get_settings
    from bodyatlas.store.blobs import FolderBlobStore
    from bodyatlas.store.db import session_factory
    from bodyatlas.store.repositories import BodyRepository

    settings = get_settings()
    key = FolderBlobStore(settings.resolved_blob_dir).put(f"ply mesh of {body_id}".encode())
    s = session_factory(settings.resolved_database_url)()
    try:
        BodyRepository(s).update(body_id, mesh_key=key, state="SUCCESS", measurements={"stature": 1750.0,
                                                                                         "chest_girth": 980.0})
    finally:
        s.close()


def _tenant_data(c):
    """A dataset with two rows' bodies and jobs, a mesh, an analysis and a chart, all made by `c`'s key."""
    ds = c.post("/api/v1/datasets", json={"name": "mine", "kind": "measurements"}).json()["id"]
    r = c.post(f"/api/v1/datasets/{ds}/measurements", content=CSV_ROWS, headers={"content-type": "text/csv"})
    assert r.status_code == 202, r.text
    bodies = c.get(f"/api/v1/datasets/{ds}/bodies").json()["items"]
    assert len(bodies) == 2
    _give_mesh(bodies[0]["id"])
    analysis = c.post(f"/api/v1/datasets/{ds}/analyses", json={})
    assert analysis.status_code == 202, analysis.text
    chart = c.post("/api/v1/size-charts/csv", content=CHART_CSV, headers={"content-type": "text/csv"})
    assert chart.status_code == 201, chart.text
    return {"dataset": ds, "body": bodies[0]["id"], "job": bodies[0]["job_id"], "analysis": analysis.json()["id"],
            "chart": chart.json()["id"]}


def _reads(d):
    return [f"/api/v1/datasets/{d['dataset']}", f"/api/v1/datasets/{d['dataset']}/bodies",
            f"/api/v1/datasets/{d['dataset']}/jobs", f"/api/v1/datasets/{d['dataset']}/analyses",
            f"/api/v1/bodies/{d['body']}", f"/api/v1/bodies/{d['body']}/mesh.ply",
            f"/api/v1/bodies/{d['body']}/measurements", f"/api/v1/jobs/{d['job']}",
            f"/api/v1/analyses/{d['analysis']}", f"/api/v1/size-charts/{d['chart']}",
            f"/api/v1/size-charts/{d['chart']}/chart.csv"]


@pytest.fixture()
def keyed(app_with):
    app = app_with(write_requires_key="true", read_requires_key="true", rate_limit="off")
    return app, _key("a"), _key("b"), _key("root", admin=True)


def test_a_key_sees_only_its_own_data_and_another_keys_answers_404(keyed):
    app, a_token, b_token, _ = keyed
    a, b = _client(app, a_token), _client(app, b_token)
    mine, theirs = _tenant_data(a), _tenant_data(b)

    for path in _reads(mine):
        assert a.get(path).status_code == 200, path
        r = b.get(path)
        assert r.status_code == 404 and r.json()["detail"].startswith("no "), (path, r.text)  # as if missing
    missing = b.get("/api/v1/datasets/0123456789abcdef0123456789abcdef")
    assert missing.status_code == 404 and missing.json()["detail"].startswith("no dataset")

    lists = {"/api/v1/datasets": "dataset", "/api/v1/bodies": "body", "/api/v1/jobs": "job",
             "/api/v1/size-charts": "chart"}
    for path, what in lists.items():
        ids_b = {x["id"] for x in b.get(path, params={"limit": 1000}).json()["items"]}
        assert mine[what] not in ids_b and theirs[what] in ids_b, path
    assert b.get("/api/v1/bodies", params={"dataset_id": mine["dataset"]}).json()["total"] == 0
    assert b.get("/api/v1/jobs", params={"dataset_id": mine["dataset"]}).json()["total"] == 0
    assert {x["id"] for x in b.get("/api/v1/size-charts").json()["items"]} >= {"brand-a", "brand-b"}

    # b can change nothing of a's: every write answers 404
    writes = [b.delete(f"/api/v1/datasets/{mine['dataset']}"),
              b.post(f"/api/v1/datasets/{mine['dataset']}/measurements", content=CSV_ROWS,
                     headers={"content-type": "text/csv"}),
              b.post(f"/api/v1/datasets/{mine['dataset']}/synthetic", json={"n": 1}),
              b.post(f"/api/v1/datasets/{mine['dataset']}/analyses", json={}),
              b.post(f"/api/v1/bodies/{mine['body']}/enrich", json={"deltas": {"waist_girth": 10}}),
              b.post(f"/api/v1/jobs/{mine['job']}/cancel"),
              b.delete(f"/api/v1/size-charts/{mine['chart']}"),
              b.put(f"/api/v1/size-charts/{mine['chart']}", json=a.get(f"/api/v1/size-charts/brand-a").json()),
              b.post(f"/api/v1/size-charts/{mine['chart']}/recommend",
                     json={"measurements": {"chest_girth": 32}, "unit": "in"}),
              b.post("/api/v1/size-charts/brand-a/recommend", json={"body_id": mine["body"]}),
              b.post(f"/api/v1/size-charts/brand-a/evaluate", json={"dataset_id": mine["dataset"]}),
              b.post("/api/v1/size-charts/optimize", json={"dataset_id": mine["dataset"], "dims": ["chest_girth"],
                                                          "width": [40]})]
    for r in writes:
        assert r.status_code == 404, (r.request.method, r.request.url, r.text)
    for path in _reads(mine):
        assert a.get(path).status_code == 200, path  # all still there for its owner
    assert a.post(f"/api/v1/size-charts/{mine['chart']}/recommend",
                  json={"measurements": {"chest_girth": 32}, "unit": "in"}).status_code == 200
    assert a.delete(f"/api/v1/datasets/{mine['dataset']}").status_code == 204
    assert a.get(f"/api/v1/datasets/{mine['dataset']}").status_code == 404
    assert b.get(f"/api/v1/datasets/{theirs['dataset']}").status_code == 200


def test_an_admin_key_sees_and_deletes_every_keys_data(keyed):
    app, a_token, b_token, root_token = keyed
    a, b, root = _client(app, a_token), _client(app, b_token), _client(app, root_token)
    mine, theirs = _tenant_data(a), _tenant_data(b)
    listed = {x["id"] for x in root.get("/api/v1/datasets").json()["items"]}
    assert {mine["dataset"], theirs["dataset"]} <= listed
    for path in _reads(mine) + _reads(theirs):
        assert root.get(path).status_code == 200, path
    charts = {x["id"] for x in root.get("/api/v1/size-charts").json()["items"]}
    assert {mine["chart"], theirs["chart"]} <= charts
    assert root.delete(f"/api/v1/datasets/{theirs['dataset']}").status_code == 204
    assert b.get(f"/api/v1/datasets/{theirs['dataset']}").status_code == 404
    assert root.delete(f"/api/v1/size-charts/{mine['chart']}").status_code == 204
    assert a.get(f"/api/v1/size-charts/{mine['chart']}").status_code == 404


def test_rows_from_before_tenancy_belong_to_the_admin(tmp_path, monkeypatch, app_with):
    """Migrate a store at revision 0002 holding a dataset: after `upgrade head` it has no owner, so only the
    admin (and the keyless single tenant) sees it."""
    import sqlalchemy as sa

    from bodyatlas.store import db

    url = f"sqlite:///{tmp_path / 'bodyatlas.db'}"
    monkeypatch.setenv("BODYATLAS_DATABASE_URL", url)
    from alembic import command

    command.upgrade(db.alembic_config(url), "0002")
    with db.get_engine(url).begin() as conn:
        conn.execute(sa.text("INSERT INTO datasets (id, name, kind, spectrum_operator, spectrum_k, is_demo, created_at)"
                             " VALUES ('old0', 'before tenancy', 'scans', 'mds', 300, 0, '2026-01-01 00:00:00')"))
    app = app_with(write_requires_key="true", read_requires_key="true", rate_limit="off")  # upgrades to head
    assert _client(app, _key("k")).get("/api/v1/datasets/old0").status_code == 404
    root = _client(app, _key("root", admin=True))
    assert root.get("/api/v1/datasets/old0").json()["name"] == "before tenancy"

    open_app = app_with(write_requires_key="false", read_requires_key="false")
    assert _client(open_app).get("/api/v1/datasets/old0").status_code == 200  # the open server's one tenant


def test_an_open_server_without_keys_is_one_tenant(app_with):
    c = _client(app_with())
    d = _tenant_data(c)
    for path in _reads(d):
        assert c.get(path).status_code == 200, path
    assert d["dataset"] in {x["id"] for x in c.get("/api/v1/datasets").json()["items"]}
    assert c.delete(f"/api/v1/datasets/{d['dataset']}").status_code == 204
