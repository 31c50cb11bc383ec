"""A fit model per size (POST /fit-models, the worker's task, GET /fit-models/{id}, its GLBs) on real Anny bodies.

The bodies are 48 Anny bodies of random phenotypes, measured by `body.measurements.measure` and stored with
their meshes as a dataset's rows; the fit models are brand-b's (the seed's Table 5, chest x waist).
"""

from __future__ import annotations

import io

import numpy as np
import pytest

from .api_client import client as _client

N = 48


@pytest.fixture(scope="module")
def anny_bodies():
    import torch

    from bodyatlas.body.measurements import measure
    from bodyatlas.body.template import anny_model

    rng = np.random.default_rng(0)
    phen = {k: torch.tensor(rng.uniform(lo, hi, N), dtype=torch.float32)
            for k, (lo, hi) in {"gender": (0, 1), "height": (0.2, 0.8), "weight": (0.1, 0.9),
                                "muscle": (0.2, 0.8)}.items()}
    with torch.no_grad():
        out = anny_model("default")(phenotype_kwargs=phen)
    V = out["rest_vertices"].cpu().numpy().astype(np.float64) * 1000.0
    return V, [measure(v) for v in V], ["male" if g > 0.5 else "female" for g in phen["gender"].tolist()]


@pytest.fixture()
def setup(app_with, anny_bodies):
    from bodyatlas.settings import get_settings
    from bodyatlas.store.db import session_factory
    from bodyatlas.store.models import Body
    from bodyatlas.worker.context import store_mesh

    c = _client(app_with())
    V, M, genders = anny_bodies
    ds = c.post("/api/v1/datasets", json={"name": "anny", "kind": "measurements"}).json()["id"]
    s = session_factory(get_settings().resolved_database_url)()
    try:
        rows = [Body(dataset_id=ds, source="row", state="SUCCESS", name=f"a{i}", gender=g, measurements=m,
                     mesh_key=store_mesh(v)) for i, (v, m, g) in enumerate(zip(V, M, genders))]
        s.add_all(rows)
        s.commit()
        ids = [b.id for b in rows]
    finally:
        s.close()
    return c, ds, ids


def _run(c, req, chart=None):
    from bodyatlas.worker.tasks import fit_models

    r = c.post("/api/v1/fit-models", json=req)
    assert r.status_code == 202, r.text
    job = r.json()
    assert job["kind"] == "fit_models" and r.headers["location"] == f"/api/v1/fit-models/{job['id']}"
    pending = c.get(f"/api/v1/fit-models/{job['id']}").json()
    assert pending["state"] == "PENDING" and "sizes" not in pending
    from bodyatlas.sizing.io import builtin_chart

    chart = chart or builtin_chart(req["chart_id"]).to_dict()  # what the service queues with the job
    fit_models.apply(args=[job["id"], {"strict": False, "gender": None, **req, "chart": chart}], task_id=job["id"])
    return c.get(f"/api/v1/fit-models/{job['id']}").json()


def test_brand_b_fit_models_hold_each_sizes_people_and_measure_inside_its_ranges(setup, anny_bodies):
    import trimesh

    from bodyatlas.sizing.io import builtin_chart

    c, ds, ids = setup
    V, M, _ = anny_bodies
    out = _run(c, {"chart_id": "brand-b", "dataset_id": ds})
    assert out["state"] == "SUCCESS" and out["progress"] == 1.0, out
    assert out["n_bodies"] == N and out["unit"] == "in" and out["chart_id"] == "brand-b"
    chart = builtin_chart("brand-b")
    # the people of each size, counted here with a plain loop over the chart's brackets in inches
    sizes = {r["label"]: r for r in out["sizes"]}
    assert list(sizes) == chart.labels
    expected: dict[str, list[str]] = {lab: [] for lab in chart.labels}
    for body_id, m in zip(ids, M):
        for size in chart.sizes:
            if all(size.ranges[d][0] - chart.allowance[d] - 1e-9 <= m[d] / 25.4 <= size.ranges[d][1] + 1e-9
                   for d in chart.dims):
                expected[size.label].append(body_id)
                break
    with_people = [lab for lab, members in expected.items() if members]
    assert len(with_people) >= 3, expected  # the population spans several sizes
    for lab in chart.labels:
        assert sorted(sizes[lab]["body_ids"] if sizes[lab]["n"] else []) == sorted(expected[lab]), lab
        assert sizes[lab]["n"] == len(expected[lab])
    assert out["n_fitted"] == sum(map(len, expected.values()))

    for lab in with_people:
        row = sizes[lab]
        # the vertex mean of exactly these people's meshes, served as a GLB (Y up, m) with an ETag
        r = c.get(row["glb"])
        assert r.status_code == 200 and r.headers["content-type"] == "model/gltf-binary", (lab, r.status_code)
        etag = r.headers["etag"]
        assert c.get(row["glb"], headers={"If-None-Match": etag}).status_code == 304
        mesh = trimesh.load(io.BytesIO(r.content), file_type="glb", force="mesh", process=False)
        mean = V[[ids.index(b) for b in expected[lab]]].mean(0)
        assert len(mesh.vertices) == mean.shape[0] == 13718
        height_m = mesh.vertices[:, 1].max() - mesh.vertices[:, 1].min()
        assert height_m == pytest.approx((mean[:, 2].max() - mean[:, 2].min()) / 1000, abs=1e-3)
        # the size's body measures inside that size's brackets [min - allowance, max], mm
        k = chart.labels.index(lab)
        for j, d in enumerate(chart.dims):
            value = row["measurements"][d]
            lo, hi = chart.lower_mm[k, j], chart.max_mm[k, j]
            assert lo <= value <= hi, (lab, d, value, lo, hi)
            assert row["inside"][d] is True
        # the medoid is one of the size's people, with its own measurements
        assert row["medoid_body_id"] in expected[lab]
        assert row["medoid_measurements"]["chest_girth"] == pytest.approx(
            M[ids.index(row["medoid_body_id"])]["chest_girth"], abs=0.01)
        medoid = c.get(f"/api/v1/fit-models/{out['id']}/sizes/{lab}/mesh.glb", params={"body": "medoid"})
        assert medoid.status_code == 200
        assert (medoid.headers["etag"] == etag) == (len(expected[lab]) == 1)  # one person: the mean is the medoid
        # the stored representative is a body of the dataset, measured like any other
        body = c.get(f"/api/v1/bodies/{row['representative_body_id']}").json()
        assert body["source"] == "representative" and body["dataset_id"] == ds
    empty = next(lab for lab in chart.labels if not expected[lab])
    assert "representative_body_id" not in sizes[empty]
    r = c.get(f"/api/v1/fit-models/{out['id']}/sizes/{empty}/mesh.glb")
    assert r.status_code == 409 and "fits nobody" in r.json()["detail"]
    assert c.get(f"/api/v1/fit-models/{out['id']}/sizes/XXL9/mesh.glb").status_code == 404
    assert c.get(f"/api/v1/fit-models/{out['id']}/sizes/M/mesh.glb", params={"body": "mean"}).status_code == 422


def test_bad_fit_model_requests_are_problems_with_a_reason(setup, app_with):
    c, ds, _ = setup
    r = c.post("/api/v1/fit-models", json={"chart_id": "nope", "dataset_id": ds})
    assert r.status_code == 404 and r.headers["content-type"] == "application/problem+json"
    assert c.post("/api/v1/fit-models", json={"chart_id": "brand-b", "dataset_id": "0" * 32}).status_code == 404
    r = c.post("/api/v1/fit-models", json={"chart_id": "brand-b", "dataset_id": ds, "gender": "x"})
    assert r.status_code == 422
    bare = c.post("/api/v1/datasets", json={"name": "no meshes", "kind": "measurements"}).json()["id"]
    r = c.post("/api/v1/fit-models", json={"chart_id": "brand-b", "dataset_id": bare})
    assert r.status_code == 409 and "measured bodies" in r.json()["detail"]
    assert c.get("/api/v1/fit-models/" + "0" * 32).status_code == 404
    # another kind of job is not a fit model
    curve = c.post("/api/v1/size-charts/curve", json={"dataset_id": ds, "dims": ["chest_girth"], "width": [4],
                                                       "unit": "in"}).json()
    assert c.get(f"/api/v1/fit-models/{curve['id']}").status_code == 404


def test_size_labels_with_slashes_and_spaces_have_their_glbs(setup):
    """Combined sizes ("S/M") are common labels: each size's GLB URL works as given, whatever the label holds."""
    c, ds, _ = setup
    made = c.post("/api/v1/size-charts", json={"name": "combined", "unit": "in", "dims": ["chest_girth"], "sizes": [
        {"label": "S/M", "ranges": {"chest_girth": [30, 38]}},
        {"label": "L XL", "ranges": {"chest_girth": [38, 46]}},
        {"label": "2X/3X/4X", "ranges": {"chest_girth": [46, 60]}}]})
    assert made.status_code == 201, made.text
    chart = c.get(f"/api/v1/size-charts/{made.json()['id']}").json()
    out = _run(c, {"chart_id": chart["id"], "dataset_id": ds}, chart=chart)
    served = [row for row in out["sizes"] if row.get("glb")]
    assert {row["label"] for row in served} >= {"S/M", "L XL"}, out["sizes"]
    for row in served:
        r = c.get(row["glb"])
        assert r.status_code == 200 and r.content[:4] == b"glTF", (row["label"], r.status_code)
        assert "/" not in r.headers["content-disposition"].split("filename=")[1].strip('"'), r.headers
