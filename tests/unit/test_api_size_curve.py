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


def test_the_grading_table_is_exported_as_csv_and_as_the_xlsx_workbooks_second_sheet(client):
    import csv
    import io

    from openpyxl import load_workbook

    X = _population(80)
    ds = _dataset_with_bodies(client, X)
    chart = {"name": "two", "unit": "cm", "dims": ["chest_girth"],
             "sizes": [{"label": "S", "ranges": {"chest_girth": [80, 99.9999]}},
                       {"label": "L", "ranges": {"chest_girth": [100, 130]}}]}
    cid = client.post("/api/v1/size-charts", json=chart).json()["id"]
    g = client.get(f"/api/v1/size-charts/{cid}/grading", params={"dataset_id": ds}).json()
    small, large = (X[:, 0] >= 800) & (X[:, 0] < 1000), (X[:, 0] >= 1000) & (X[:, 0] <= 1300)

    def check(rows, number):
        head = next(i for i, r in enumerate(rows) if r and r[0] == "Measurement")
        assert rows[head][:5] == ["Measurement", "Statistic", "Unit", "S", "L"]
        table = {(r[0], r[1]): r[3:5] for r in rows[head + 1:] if r and r[0]}
        assert [int(number(v)) for v in table[("People", "n")]] == [int(small.sum()), int(large.sum())]
        mean, sd, grade = (table[("Stature", k)] for k in ("mean", "sd", "grade"))
        assert [number(v) for v in mean] == pytest.approx([X[small, 2].mean() / 10, X[large, 2].mean() / 10], abs=1e-3)
        assert number(sd[0]) == pytest.approx(X[small, 2].std(ddof=1) / 10, abs=1e-3)
        assert grade[0] in ("", None)
        assert number(grade[1]) == pytest.approx((X[large, 2].mean() - X[small, 2].mean()) / 10, abs=1e-3)
        assert number(mean[1]) == pytest.approx(g["measurements"]["stature"]["mean"][1] / 10, abs=1e-3)

    r = client.get(f"/api/v1/size-charts/{cid}/grading.csv", params={"dataset_id": ds, "delimiter": ";",
                                                                      "decimal": ","})
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv"), r.text
    check(list(csv.reader(io.StringIO(r.text), delimiter=";")), lambda v: float(str(v).replace(",", ".")))
    r = client.get(f"/api/v1/size-charts/{cid}/chart.xlsx", params={"dataset_id": ds})
    assert r.status_code == 200
    wb = load_workbook(io.BytesIO(r.content), data_only=True)
    assert wb.sheetnames == ["Spec", "Grading"]
    check([list(row) for row in wb["Grading"].iter_rows(values_only=True)], float)
    # the workbook still imports as the chart (its Spec sheet)
    back = client.post("/api/v1/size-charts/import", content=r.content, params={"format": "xlsx"})
    assert back.status_code == 201 and back.json()["sizes"] == client.get(f"/api/v1/size-charts/{cid}").json()["sizes"]
    plain = client.get(f"/api/v1/size-charts/{cid}/chart.xlsx")
    assert load_workbook(io.BytesIO(plain.content)).sheetnames == ["Spec"]
    assert client.get(f"/api/v1/size-charts/{cid}/grading.csv", params={"dataset_id": "0" * 32}).status_code == 404
    assert client.get(f"/api/v1/size-charts/{cid}/chart.xlsx", params={"dataset_id": "0" * 32}).status_code == 404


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


def test_a_target_market_reweights_the_curve_by_its_stature_bands(client):
    from bodyatlas.worker.tasks import size_curve

    X = _population(120, seed=5)
    ds = _dataset_with_bodies(client, X)
    edges, shares = [1500, 1700, 1800, 2100], [0.6, 0.3, 0.1]  # a shorter market than the sample
    req = {"dataset_id": ds, "dims": DIMS, "width": [4, 4], "unit": "in", "max_sizes": 2,
           "market": {"stature": {"edges": edges, "shares": shares}}}
    r = client.post("/api/v1/size-charts/curve", json=req)
    assert r.status_code == 202, r.text
    job = r.json()
    size_curve.apply(args=[job["id"], {**req, "gender": None}], task_id=job["id"])
    done = client.get(f"/api/v1/jobs/{job['id']}").json()
    assert done["state"] == "SUCCESS", done
    res = done["result"]
    assert res["market"] == req["market"]
    # one variable: the raking weight of a person is the market's share of their band over the sample's
    band = np.searchsorted(edges, X[:, 2], side="right") - 1
    sample = np.bincount(band, minlength=3) / len(X)
    w = np.array(shares)[band] / sample[band]
    order = np.random.default_rng(0).permutation(len(X))
    test = order[:round(0.3 * len(X))]
    width = 4 * 25.4
    for row in res["rows"]:
        lo = np.array(row["lower_mm"])
        inside = np.all((X[test, None, :2] >= lo[None] - 1e-6) & (X[test, None, :2] <= lo[None] + width + 1e-6), axis=2)
        fits = inside.any(axis=1)
        assert row["fit"] == pytest.approx((w[test] * fits).sum() / w[test].sum(), abs=1e-9), row
        assert abs(row["fit"] - fits.mean()) > 1e-6 or sample[0] == shares[0]  # the weights did change the figure


def test_a_market_the_bodies_cannot_reach_is_a_422_with_a_sentence(client):
    ds = _dataset_with_bodies(client, _population(40))
    ok = {"dataset_id": ds, "dims": DIMS, "width": [4, 4], "unit": "in"}
    bad = [({"age": {"edges": [18, 30, 60], "shares": [0.5, 0.5]}}, "carry no age"),
           ({"height": {"edges": [1500, 2100], "shares": [1.0]}}, "unknown market variable"),
           ({"stature": {"edges": [1500, 1700, 2100], "shares": [1.0]}}, "one share per band"),
           ({"stature": {"edges": [1500, 1700, 2100], "shares": [0.7, 0.7]}}, "sum to 1"),
           ({"stature": {"edges": [1700, 1500], "shares": [1.0]}}, "increasing"),
           ({"stature": {"edges": [1000, 1100, 2500], "shares": [0.5, 0.5]}}, "nobody in the sample is in band 0"),
           ({"stature": {"edges": [1500, 2100]}}, "shares")]
    for market, words in bad:
        r = client.post("/api/v1/size-charts/curve", json={**ok, "market": market})
        assert r.status_code == 422, (market, r.text)
        assert words in r.text and isinstance(r.json()["detail"], str), (market, r.text)
