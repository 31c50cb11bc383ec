"""The whole pipeline on real services, on SQLite and on PostgreSQL.

Three generated scans (one as a file, two in a zip) and a 20-row ANSUR II measurement
CSV go in (on PostgreSQL one scan: a fit costs ~35 s of a shared core and the fit does
not depend on the store, so the store is exercised by the rows); every body reaches SUCCESS through fit/synthesise -> measure -> spectrum on
a real Celery worker over Redis; an analysis maps and clusters the rows; a chart is
evaluated on the dataset and a size is recommended without the queue.
"""

import io
import zipfile

import numpy as np
import pytest
import trimesh

from .conftest import SCAN_TRUTH, SPECTRUM_K

pytestmark = [pytest.mark.service, pytest.mark.postgres]


@pytest.fixture(scope="module")
def uploaded(stack, scan_files, measurement_csv):
    """Queue everything first, so fits and syntheses share the worker's two processes."""
    scans = stack.ok("POST", "/datasets", 201, body={"name": "three scans", "kind": "scans"})
    names = sorted(scan_files) if stack.backend == "sqlite" else sorted(scan_files)[:1]
    zbuf = io.BytesIO()
    with zipfile.ZipFile(zbuf, "w") as z:
        for n in names[1:]:
            z.writestr(f"batch/{n}", scan_files[n])
    files = [(names[0], scan_files[names[0]])] + ([("scans.zip", zbuf.getvalue())] if len(names) > 1 else [])
    status, scan_up = stack.upload(f"/datasets/{scans['id']}/scans", files)
    assert status == 202, scan_up
    rows = stack.ok("POST", "/datasets", 201, body={"name": "ANSUR rows", "kind": "measurements"})
    row_up = stack.ok("POST", f"/datasets/{rows['id']}/measurements", 202, data=measurement_csv, ctype="text/csv")
    return {"scans": scans, "scan_up": scan_up, "rows": rows, "row_up": row_up}


def n_scans(stack) -> int:
    return 3 if stack.backend == "sqlite" else 1


def test_uploads_answer_per_file_and_per_row(stack, uploaded):
    up = uploaded["scan_up"]
    assert up["accepted"] == n_scans(stack) and up["rejected"] == 0
    assert sorted(f["filename"].rsplit("/", 1)[-1] for f in up["files"]) == [
        "scan_11.ply", "scan_12.ply", "scan_13.ply"][:n_scans(stack)]
    assert all(f["bytes"] > 100_000 and f["body_id"] and f["job_id"] for f in up["files"])
    rows = uploaded["row_up"]
    assert rows["accepted"] == 20 and rows["rejected"] == 1
    bad = [r for r in rows["rows"] if not r["accepted"]]
    assert bad[0]["row"] == 21 and "implausible" in bad[0]["reason"]
    assert [r["row"] for r in rows["rows"]] == list(range(1, 22))


def test_every_body_reaches_success(stack, uploaded):
    for key, n in (("rows", 20), ("scans", n_scans(stack))):
        ds = stack.wait_bodies(uploaded[key]["id"], n, timeout=300)
        assert ds["bodies"] == {"SUCCESS": n}, ds
        assert ds["progress"] == 1.0
    jobs = stack.ok("GET", f"/jobs?dataset_id={uploaded['scans']['id']}")
    assert jobs["total"] == n_scans(stack)
    for job in jobs["items"]:
        assert job["state"] == "SUCCESS" and job["progress"] == 1.0
        assert set(job["timings"]) == {"fit", "measure", "spectrum"}, job
        assert job["started_at"] <= job["finished_at"]
        print(f"[{stack.backend}] scan job timings (s): {job['timings']}")
    rows = stack.ok("GET", f"/jobs?dataset_id={uploaded['rows']['id']}&limit=1")["items"][0]
    print(f"[{stack.backend}] row job timings (s): {rows['timings']}")


def test_fitted_scan_is_a_measured_body_in_template_topology(stack, uploaded):
    body_id = uploaded["scan_up"]["files"][0]["body_id"]
    body = stack.ok("GET", f"/bodies/{body_id}")
    assert body["source"] == "scan" and body["has_mesh"] and body["has_spectrum"]
    m = stack.ok("GET", f"/bodies/{body_id}/measurements?unit=cm")["measurements"]
    # the fitted body is the scanned one: held to the generating body's own measurements
    truth = SCAN_TRUTH[uploaded["scan_up"]["files"][0]["filename"]]
    assert abs(10 * m["stature"] - truth["stature"]) < 20, (m["stature"], truth["stature"])
    for girth in ("chest_girth", "waist_girth", "hip_girth", "thigh_girth"):  # the optional girths too
        assert abs(10 * m[girth] - truth[girth]) < 30, (girth, m[girth], truth[girth])
    report = stack.ok("GET", f"/bodies/{body_id}/report")
    assert report, "the fit report is kept with the body"
    glb = stack.ok("GET", f"/bodies/{body_id}/mesh.glb")
    mesh = trimesh.load(io.BytesIO(glb), file_type="glb", force="mesh", process=False)
    assert len(mesh.vertices) == 13718
    spec = stack.ok("GET", f"/bodies/{body_id}/spectrum")
    ev = np.array(spec["eigenvalues"])
    assert spec["k"] == SPECTRUM_K and len(ev) == SPECTRUM_K and np.all(np.diff(ev) >= -1e-12) and ev[0] > 0


def test_synthesised_rows_match_their_targets(stack, uploaded):
    page = stack.ok("GET", f"/datasets/{uploaded['rows']['id']}/bodies?limit=100")
    assert page["total"] == 20 and len(page["items"]) == 20
    errs = [abs(b["measurements"]["stature"] - b["target"]["stature"]) for b in page["items"]]
    assert np.median(errs) < 15, errs  # synthesis matches the row (issue 3 validates the figures)
    assert {b["gender"] for b in page["items"]} == {"male", "female"}


def test_analysis_maps_and_clusters_the_rows(stack, uploaded):
    ds_id = uploaded["rows"]["id"]
    a = stack.ok("POST", f"/datasets/{ds_id}/analyses", 202, body={"method": "pca", "clusters": 2, "by_gender": True})
    job = stack.wait_job(a["job_id"], timeout=120)
    assert job["state"] == "SUCCESS", job
    a = stack.ok("GET", f"/analyses/{a['id']}")
    assert a["state"] == "SUCCESS" and len(a["points"]) == 20
    assert {p["cluster"] for p in a["points"]} == {"M1", "M2", "F1", "F2"}
    assert sum(c["size"] for c in a["clusters"]) == 20
    for c in a["clusters"]:
        rep = stack.ok("GET", f"/bodies/{c['representative_body_id']}")
        assert rep["source"] == "representative" and rep["has_mesh"] and rep["measurements"]["stature"] > 1200
    assert stack.ok("GET", f"/datasets/{ds_id}")["latest_analysis_id"] == a["id"]


def test_chart_is_evaluated_and_a_size_recommended(stack, uploaded):
    ds_id = uploaded["rows"]["id"]
    ev = stack.ok("POST", "/size-charts/brand-b/evaluate", body={"dataset_id": ds_id})
    assert ev["n"] == 20 and 0 <= ev["fit"] <= 1
    assert sum(ev["per_size"].values()) == round(ev["fit"] * 20)
    assert len(ev["bodies"]) == 20
    strict = stack.ok("POST", "/size-charts/brand-b/evaluate", body={"dataset_id": ds_id, "strict": True})
    assert strict["fit"] <= ev["fit"]
    # a stored chart, recommended for one person and for a body of the dataset
    chart = stack.ok("POST", "/size-charts", 201, body={
        "name": "two sizes", "unit": "cm", "dims": ["chest_girth", "waist_girth"],
        "allowance": {"chest_girth": 2, "waist_girth": 2},
        "sizes": [{"label": "M", "ranges": {"chest_girth": [90, 100], "waist_girth": [75, 85]}},
                  {"label": "L", "ranges": {"chest_girth": [100, 110], "waist_girth": [85, 95]}}]})
    rec = stack.ok("POST", f"/size-charts/{chart['id']}/recommend",
                   body={"measurements": {"chest_girth": 104, "waist_girth": 90}, "unit": "cm"})
    assert rec["fits"] and rec["size"] == "L" and rec["dims"]["chest_girth"]["margin"] == pytest.approx(6.0)
    out = stack.ok("POST", f"/size-charts/{chart['id']}/recommend",
                   body={"measurements": {"chest_girth": 130, "waist_girth": 90}, "unit": "cm"})
    assert not out["fits"] and out["nearest"] == "L" and out["dims"]["chest_girth"]["out_by"] == pytest.approx(20.0)
    body_id = ev["bodies"][0]["body_id"]
    by_body = stack.ok("POST", "/size-charts/brand-b/recommend", body={"body_id": body_id})
    assert by_body["size"] == ev["bodies"][0]["size"] or (by_body["size"] is None and ev["bodies"][0]["size"] is None)
    status, err = stack.call("POST", "/size-charts/brand-b/recommend", body={"measurements": {"chest_girth": 100}})
    assert status == 422 and "waist_girth" in err["detail"]


def test_enrichment_makes_a_new_body(stack, uploaded):
    page = stack.ok("GET", f"/datasets/{uploaded['rows']['id']}/bodies?source=row&limit=1")
    src = page["items"][0]
    q = stack.ok("POST", f"/bodies/{src['id']}/enrich", 202, body={"deltas": {"waist_girth": 5}, "unit": "cm"})
    job = stack.wait_job(q["job"]["id"], timeout=120)
    assert job["state"] == "SUCCESS", job
    new = stack.ok("GET", f"/bodies/{q['body']['id']}")
    assert new["source"] == "enriched" and new["parent_id"] == src["id"] and new["has_mesh"]
    grew = new["measurements"]["waist_girth"] - src["measurements"]["waist_girth"]
    assert 35 < grew < 65, grew  # +50 mm asked (issue 6 validates the +-10 mm figure)
    status, err = stack.call("POST", f"/bodies/{src['id']}/enrich", body={"deltas": {"wingspan": 5}})
    assert status == 422 and "wingspan" in err["detail"]


def test_chart_optimised_by_the_worker_and_round_tripped_as_csv(stack, uploaded):
    """POST /size-charts/optimize runs on the worker; its chart's fit is recounted from the bodies."""
    ds_id = uploaded["rows"]["id"]
    stack.wait_bodies(ds_id, 20, timeout=900)
    assert stack.ok("GET", f"/datasets/{ds_id}/bodies?source=row&state=SUCCESS&limit=100")["total"] == 20
    q = stack.ok("POST", "/size-charts/optimize", 202, body={
        "dataset_id": ds_id, "dims": ["chest_girth", "waist_girth"], "width": [4, 4], "unit": "in", "sizes": 3,
        "name": "three from twenty"})
    assert q["kind"] == "optimize_chart"
    job = stack.wait_job(q["id"], timeout=180)
    assert job["state"] == "SUCCESS", job
    chart = stack.ok("GET", f"/size-charts/{job['chart_id']}")
    assert chart["name"] == "three from twenty" and len(chart["sizes"]) == 3
    assert chart["effective_width"]["chest_girth"] == pytest.approx(4.0, abs=1e-3)
    # the fit, recounted by hand from the bodies' measurements and the chart's brackets
    people = stack.ok("GET", f"/datasets/{ds_id}/bodies?source=row&state=SUCCESS&limit=100")["items"]
    mm = {"mm": 1.0, "cm": 10.0, "in": 25.4}[chart["unit"]]
    lo_hi = {}
    for size in chart["sizes"]:
        for d, (lo, hi) in size["ranges"].items():
            lo_hi.setdefault(size["label"], {})[d] = (mm * (lo - chart["allowance"].get(d, 0.0)), mm * hi)
    fits = sum(any(all(b[d][0] - 1e-6 <= p["measurements"][d] <= b[d][1] + 1e-6 for d in b) for b in lo_hi.values())
               for p in people)
    ev = stack.ok("POST", f"/size-charts/{chart['id']}/evaluate", body={"dataset_id": ds_id})
    assert ev["n"] == len(people) == 20
    assert ev["fit"] == pytest.approx(fits / 20)
    assert fits >= 10  # three 4-in boxes placed on these 20 people hold most of them
    # the seed's CSV layout out and back in: the same sizes and ranges
    status, text = stack.call("GET", f"/size-charts/{chart['id']}/chart.csv")
    assert status == 200 and b"chest_girth" in text
    again = stack.ok("POST", f"/size-charts/csv?unit={chart['unit']}&name=again", 201, data=text, ctype="text/csv")
    got = stack.ok("GET", f"/size-charts/{again['id']}")
    assert [s["label"] for s in got["sizes"]] == [s["label"] for s in chart["sizes"]]
    for a, b in zip(got["sizes"], chart["sizes"]):
        for d in chart["dims"]:
            assert a["ranges"][d] == pytest.approx(b["ranges"][d], abs=0.01)


def test_deleting_the_datasets_erases_every_scan_mesh_and_spectrum(stack, uploaded):
    """Body scans are personal data: deleting their datasets leaves none of their blobs on disk
    (fitted and synthesised meshes, representatives, enriched bodies, spectra, uploaded scans,
    a cached inertia)."""
    for key, n in (("rows", 20), ("scans", n_scans(stack))):  # finished (at once after the tests above)
        stack.wait_bodies(uploaded[key]["id"], n, timeout=300)
    rows_id = uploaded["rows"]["id"]
    row_body = stack.ok("GET", f"/datasets/{rows_id}/bodies?source=row&state=SUCCESS&limit=1")["items"][0]
    assert stack.ok("GET", f"/bodies/{row_body['id']}/inertia")["segments"]  # derived and cached
    blob_root = stack.log_dir / "blobs"
    assert any(p.is_file() for p in blob_root.rglob("*"))
    for ds in (uploaded["scans"], uploaded["rows"]):
        status, _ = stack.call("DELETE", f"/datasets/{ds['id']}")
        assert status == 204
    left = [p for p in blob_root.rglob("*") if p.is_file()]
    assert left == [], f"{len(left)} blobs outlived their datasets: {left[:3]}"
