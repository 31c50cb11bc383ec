"""The coverage-sizes curve as a job (POST /size-charts/curve) and a chart's grading table (GET .../grading)."""

import numpy as np
import pytest
from fastapi.testclient import TestClient

DIMS = ["chest_girth", "waist_girth"]


def _client(app):
    return TestClient(app, base_url="http://127.0.0.1", client=("127.0.0.1", 5000))


def _population(n=80, seed=3):
    """Correlated chest and waist girths (mm) and a stature, as a market's rows."""
    rng = np.random.default_rng(seed)
    chest = rng.normal(1000, 80, n)
    waist = 0.9 * chest - 60 + rng.normal(0, 40, n)
    stature = rng.normal(1750, 70, n)
    return np.column_stack([chest, waist, stature])


def _dataset_with_bodies(c, X):
    from bodyatlas.settings import get_settings
    from bodyatlas.store.db import session_factory
    from bodyatlas.store.models import Body

    ds = c.post("/api/v1/datasets", json={"name": "market", "kind": "measurements"}).json()["id"]
    s = session_factory(get_settings().resolved_database_url)()
    try:
        s.add_all([Body(dataset_id=ds, source="row", state="SUCCESS", name=f"r{i}",
                        measurements={"chest_girth": float(a), "waist_girth": float(b), "stature": float(h)})
                   for i, (a, b, h) in enumerate(X)])
        s.commit()
    finally:
        s.close()
    return ds


@pytest.fixture()
def client(app_with):
    return _client(app_with())


def test_bad_curve_requests_are_422_with_a_sentence_and_a_missing_dataset_404(client):
    ds = _dataset_with_bodies(client, _population(12))
    ok = {"dataset_id": ds, "dims": DIMS, "width": [4, 4], "unit": "in"}
    bad = [({"max_sizes": 21}, "max_sizes"), ({"max_sizes": 0}, "max_sizes"),
           ({"dims": DIMS * 2 + ["hip_girth"], "width": [4] * 5}, "dims"),
           ({"width": [4]}, "one width per dim"), ({"dims": ["chest", "waist_girth"]}, "unknown dim"),
           ({"width": [4, -1]}, "positive"), ({"dims": ["chest_girth", "chest_girth"]}, "each dim once")]
    for change, words in bad:
        r = client.post("/api/v1/size-charts/curve", json={**ok, **change})
        assert r.status_code == 422, (change, r.text)
        assert words in r.text and isinstance(r.json()["detail"], str), (change, r.text)
    r = client.post("/api/v1/size-charts/curve", json={**ok, "dataset_id": "0" * 32})
    assert r.status_code == 404 and "no dataset" in r.json()["detail"]
    r = client.post("/api/v1/size-charts/curve", json={**ok, "dims": ["hip_girth"], "width": [4]})
    assert r.status_code == 409 and "hip_girth" in r.json()["detail"]
    small = _dataset_with_bodies(client, _population(6))
    r = client.post("/api/v1/size-charts/curve", json={**ok, "dataset_id": small})
    assert r.status_code == 409 and "at least 10" in r.json()["detail"], r.text


def test_the_curve_job_stores_one_row_per_size_that_a_plain_count_confirms(client):
    from bodyatlas.worker.tasks import size_curve

    X = _population(80)
    ds = _dataset_with_bodies(client, X)
    req = {"dataset_id": ds, "dims": DIMS, "width": [4, 4], "unit": "in", "max_sizes": 3}
    r = client.post("/api/v1/size-charts/curve", json=req)
    assert r.status_code == 202, r.text
    job = r.json()
    assert job["kind"] == "size_curve" and job["state"] == "PENDING"
    full = {**req, "gender": None}
    size_curve.apply(args=[job["id"], full], task_id=job["id"])  # the worker's task, run here
    done = client.get(f"/api/v1/jobs/{job['id']}").json()
    assert done["state"] == "SUCCESS" and done["progress"] == 1.0, done
    res = done["result"]
    assert res["n"] == 80 and res["unit"] == "in" and res["holdout"] == 0.3
    rows = res["rows"]
    assert [row["n_sizes"] for row in rows] == [1, 2, 3]
    n_test = round(0.3 * 80)
    w = 4 * 25.4
    for row in rows:
        lo, hi = row["interval"]
        assert 0 <= lo <= row["fit"] <= hi <= 1
        assert len(row["lower_mm"]) == row["n_sizes"] and row["upper_bound"] is None
        # independent count over everyone: the boxes [lower, lower + width] per dim, in a plain loop
        covered = sum(any(all(b[d] - 1e-6 <= x[d] <= b[d] + w + 1e-6 for d in range(2)) for b in row["lower_mm"])
                      for x in X[:, :2])
        assert abs(covered - (row["train_fit"] * (80 - n_test) + row["fit"] * n_test)) < 0.5, row
    assert rows[-1]["train_fit"] >= rows[0]["train_fit"]


def test_the_grading_table_counts_each_size_and_grades_every_measurement(client):
    X = _population(80)
    ds = _dataset_with_bodies(client, X)
    chart = {"name": "two", "unit": "mm", "dims": ["chest_girth"],
             "sizes": [{"label": "S", "ranges": {"chest_girth": [800, 999.999]}},
                       {"label": "L", "ranges": {"chest_girth": [1000, 1300]}}]}
    cid = client.post("/api/v1/size-charts", json=chart).json()["id"]
    r = client.get(f"/api/v1/size-charts/{cid}/grading", params={"dataset_id": ds})
    assert r.status_code == 200, r.text
    g = r.json()
    assert g["sizes"] == ["S", "L"] and g["n_bodies"] == 80 and g["unit"] == "mm"
    small, large = (X[:, 0] >= 800) & (X[:, 0] < 1000), (X[:, 0] >= 1000) & (X[:, 0] <= 1300)
    assert g["n"] == {"S": int(small.sum()), "L": int(large.sum())}
    stature = g["measurements"]["stature"]
    assert stature["mean"] == pytest.approx([X[small, 2].mean(), X[large, 2].mean()])
    assert stature["grade"][1] == pytest.approx(X[large, 2].mean() - X[small, 2].mean())
    assert set(g["measurements"]) == {"chest_girth", "waist_girth", "stature"}
    assert client.get(f"/api/v1/size-charts/{cid}/grading", params={"dataset_id": "0" * 32}).status_code == 404
    assert client.get("/api/v1/size-charts/nope/grading", params={"dataset_id": ds}).status_code == 404
    assert client.get(f"/api/v1/size-charts/{cid}/grading").status_code == 422


def test_a_curve_the_broker_cannot_take_is_a_503_and_its_job_ends(app_with, monkeypatch):
    from bodyatlas.worker.app import celery_app

    c = _client(app_with())
    # the real Celery app, pointed at a port nothing listens on, with no retries
    monkeypatch.setitem(celery_app.conf, "broker_url", "redis://127.0.0.1:1/0")
    monkeypatch.setitem(celery_app.conf, "task_publish_retry", False)
    monkeypatch.setattr(celery_app, "_pool", None)
    monkeypatch.setattr(celery_app.amqp, "_producer_pool", None)
    ds = _dataset_with_bodies(c, _population(12))
    r = c.post("/api/v1/size-charts/curve", json={"dataset_id": ds, "dims": DIMS, "width": [4, 4]})
    assert r.status_code == 503 and "task queue" in r.json()["detail"], r.text
    jobs = c.get(f"/api/v1/datasets/{ds}/jobs").json()["items"]
    assert [(j["kind"], j["state"]) for j in jobs] == [("size_curve", "FAILURE")]
