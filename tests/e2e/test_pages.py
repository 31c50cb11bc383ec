"""The frontend in a real browser (Debian's chromium via playwright-core) against a real embedded server
seeded with 6 ANSUR II people (tests/e2e/conftest.py)."""

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from .conftest import ARTIFACTS, REPO, api, run_node

pytestmark = pytest.mark.e2e


def test_every_page_loads_without_console_errors_at_laptop_and_tablet_widths(server, seeded):
    result = json.loads(run_node("pages.mjs", server, str(ARTIFACTS), seeded["dataset_id"]))
    assert len(result) == 14  # 7 pages x 2 widths
    for key, page in result.items():
        assert page["ready"], f"{key} never became ready"
        assert page["error"] is None, f"{key}: {page['error']}"
        assert page["consoleErrors"] == [], f"{key}: {page['consoleErrors']}"
        assert not page["overflowX"], f"{key} scrolls sideways"
        assert page["notAvailable"] == [], f"{key} shows 'not available': {page['notAvailable']}"
    assert result["explorer@laptop"]["state"]["points"] == len(seeded["points"])


def test_bodies_page_shows_the_body_with_girths_and_the_cluster_representatives(server, seeded):
    body_id = seeded["body_ids"][0]
    r = json.loads(run_node("viewer.mjs", server, str(ARTIFACTS), seeded["dataset_id"], body_id))
    assert r["consoleErrors"] == []
    assert r["vertices"] == 13718
    assert r["nonBackground"] > 0.02, "the canvas shows (almost) only background"
    # the four girth lines are drawn with the server's measured values
    measured = api(server, "GET", f"/bodies/{body_id}")["measurements"]
    assert len(r["labels"]) == 4
    for label in r["labels"]:
        name, value, unit = label.split()
        assert unit == "cm" and math.isclose(float(value), measured[f"{name}_girth"] / 10, abs_tol=0.051), label
    # the loops drawn are the server's tapes: each drawn loop's length is the measurement, within 1 %
    assert set(r["girths"]) == {"chest_girth", "waist_girth", "hip_girth", "neck_girth"}
    for name, drawn in r["girths"].items():
        assert abs(drawn - measured[name]) / measured[name] < 0.01, (name, drawn, measured[name])
    assert r["representatives"] == sum(1 for c in seeded["clusters"] if c.get("representative_body_id"))
    assert r["repsNonBackground"] > 0.01
    assert r["glb"] == f"/api/v1/bodies/{body_id}/mesh.glb"


def test_clicking_a_scatter_point_changes_the_body_in_the_viewer(server, seeded):
    # the two points farthest apart on the map, so neither click can hit the other
    pts = seeded["points"]
    a, b = max(((p, q) for p in pts for q in pts), key=lambda pq: (pq[0]["x"] - pq[1]["x"]) ** 2 + (pq[0]["y"] - pq[1]["y"]) ** 2)
    r = json.loads(run_node("explorer.mjs", server, str(ARTIFACTS), seeded["dataset_id"], a["body_id"], b["body_id"]))
    assert r["consoleErrors"] == []
    assert r["points"] == len(pts)
    assert r["tooltipA"] and a["body_id"][:8] in r["tooltipA"] and "cm" in r["tooltipA"]
    assert r["fracA"] > 0.02 and r["fracB"] > 0.02
    assert r["changedFraction"] > 0.002, "the viewer's pixels did not change between the two bodies"
    assert b["body_id"][:8] in r["info"]


def test_size_charts_page_evaluates_two_charts_side_by_side(server, seeded):
    r = json.loads(run_node("charts.mjs", server, str(ARTIFACTS), seeded["dataset_id"]))
    assert r["consoleErrors"] == []
    assert r["tables"] == ["brand-a — inches", "brand-b — inches"]
    assert r["sizeColumns"] == [6, 9]  # the seed's Tables 4 and 5
    for chart, shown in zip(("brand-a", "brand-b"), r["fits"]):
        ev = api(server, "POST", f"/size-charts/{chart}/evaluate", {"dataset_id": seeded["dataset_id"]})
        assert shown == f"{100 * ev['fit']:.1f} %"
    assert r["boxCanvases"] >= 2
    # every Min and Max stands under its own size's header, the allowance under "allowance"
    for chart, cells in zip(("brand-a", "brand-b"), r["cells"]):
        spec = api(server, "GET", f"/size-charts/{chart}")
        for d in spec["dims"]:
            shown = cells[d.removesuffix("_girth").replace("_", " ")]
            for size in spec["sizes"]:
                r = size["ranges"][d]
                lo, hi = (r, r) if isinstance(r, (int, float)) else r
                assert shown["Min"][size["label"]] == f"{lo:.2f}", (chart, d, size["label"], shown)
                assert shown["Max"][size["label"]] == f"{hi:.2f}", (chart, d, size["label"], shown)
            assert float(shown["Min"]["allowance"]) == pytest.approx(spec["allowance"].get(d, 0.0), abs=0.005)
            assert "allowance" not in shown["Max"]  # the allowance cell spans both rows


@pytest.mark.parametrize("unit,measurements", [("cm", {"chest_girth": 100, "waist_girth": 86}),
                                               ("in", {"chest_girth": 39.4, "waist_girth": 33.9})])
def test_size_finder_answers_with_the_size_and_margins(server, unit, measurements):
    r = json.loads(run_node("finder.mjs", server, str(ARTIFACTS), "brand-b", unit, json.dumps(measurements)))
    assert r["consoleErrors"] == []
    expected = api(server, "POST", "/size-charts/brand-b/recommend", {"measurements": measurements, "unit": unit})
    assert r["answer"]["size"] == expected["size"] == "M"
    assert f"Your size: {expected['size']}" in r["shown"]
    for dim, x in expected["dims"].items():
        assert r["answer"]["dims"][dim]["margin"] == pytest.approx(x["margin"])
        assert f"{x['margin']:.1f}" in r["shown"]


@pytest.fixture(scope="session")
def scan_file(tmp_path_factory):
    """A scan-like mesh (benchmarks/make_scans.py): another connectivity, noise, holes, random pose and unit."""
    sys.path.insert(0, str(REPO / "benchmarks"))
    from make_scans import make_scan

    scan, _, meta = make_scan(5, n_vertices=20_000)
    path = Path(tmp_path_factory.mktemp("scan")) / "scan_05.ply"
    scan.export(path)
    return path


def test_uploading_a_scan_shows_progress_and_ends_with_the_fitted_body(server, scan_file):
    r = json.loads(run_node("upload.mjs", server, str(ARTIFACTS), str(scan_file), "420", timeout=480))
    assert r["consoleErrors"] == []
    assert "queued for fitting" in r["uploadResult"], r["uploadResult"]
    # the upload's bar moved through intermediate values (XHR upload progress on a 512 kB/s link) to 100 %
    progress = r["uploadProgress"]
    assert progress[-1] == 100 and any(0 < p < 100 for p in progress), progress
    assert progress == sorted(progress)
    # the fit job's row showed its progress live, then the fitted body came on screen
    assert r["done"], f"no fitted body on screen: {r['summary']} {r['failures']}"
    pcts = [int(j["pct"]) for j in r["jobProgress"] if j["pct"] is not None]
    assert len(set(pcts)) >= 2, f"the job's progress never moved: {pcts}"
    body = api(server, "GET", f"/bodies/{r['bodyId']}")
    assert r["bodyId"] in r["uploaded"]
    assert body["source"] == "scan" and body["state"] == "SUCCESS"
    assert r["vertices"] == 13718
    assert r["nonBackground"] > 0.02


@pytest.fixture(scope="module")
def twelve(server, ansur_dir):
    """12 ANSUR II people (6 women, 6 men) with their bodies done: enrichment needs 11 neighbours or more."""
    from .conftest import _ansur_rows, wait_until

    ds = api(server, "POST", "/datasets", {"name": "e2e enrich", "kind": "measurements"})
    assert api(server, "POST", f"/datasets/{ds['id']}/measurements", _ansur_rows(Path(ansur_dir), 6),
               "text/csv")["accepted"] == 12
    wait_until("the 12 bodies", lambda: (d := api(server, "GET", f"/datasets/{ds['id']}"))["progress"] >= 1.0 and d,
               timeout=600)
    bodies = api(server, "GET", f"/datasets/{ds['id']}/bodies?state=SUCCESS&limit=100")["items"]
    assert len(bodies) >= 11, len(bodies)
    return {"dataset_id": ds["id"], "body_ids": [b["id"] for b in bodies]}


@pytest.mark.parametrize("dim,delta", [("waist_girth", 50)])
def test_moving_an_enrichment_slider_changes_that_measurement_as_asked(server, twelve, dim, delta):
    """Through the browser: the slider's delta reaches the server, the enriched body shown is measured with
    `dim` moved in the asked direction (within 40 % of the asked amount on this 12-body population), its
    stature kept (< 15 mm), and the page's table shows the server's numbers."""
    seeded = twelve
    body_id = seeded["body_ids"][0]
    r = json.loads(run_node("enrich.mjs", server, str(ARTIFACTS), seeded["dataset_id"], body_id, dim, str(delta),
                            timeout=480))
    assert r["timeout"] is None, (r["timeout"], r["status"])  # the page's status says why
    assert r["consoleErrors"] == [], r["consoleErrors"]
    assert r["enriched"] and r["enriched"] != body_id, r["status"]
    before = api(server, "GET", f"/bodies/{body_id}")["measurements"]
    after = api(server, "GET", f"/bodies/{r['enriched']}")
    assert after["parent_id"] == body_id and after["source"] == "enriched"
    change = after["measurements"][dim] - before[dim]
    assert np.sign(change) == np.sign(delta) and abs(change - delta) <= 0.4 * abs(delta), (dim, delta, change)
    assert abs(after["measurements"]["stature"] - before["stature"]) < 15
    row = r["rows"][dim.replace("_", " ")]  # body, enriched, delta in cm as the page shows them
    assert float(row[1]) == pytest.approx(after["measurements"][dim] / 10, abs=0.051), row
    assert any(o.endswith(" cm") and float(o.split()[0]) == delta / 10 for o in r["shownOutput"]), r["shownOutput"]


def test_how_many_sizes_runs_the_curve_and_plots_one_point_per_size(server, twelve):
    """Through the browser: the curve job runs on 12 people with chart 1's dims and widths, the bar shows its
    progress, the plot has one point per size at the job's own held-out fits, and the fit rises with K."""
    r = json.loads(run_node("curve.mjs", server, str(ARTIFACTS), twelve["dataset_id"], "5", "chest_girth, waist_girth", "4, 4"))
    assert r["consoleErrors"] == [] and r["error"] is None, r
    brand_a = api(server, "GET", "/size-charts/brand-a")  # chart 1: its dims and unit prefill the panel
    assert r["prefilled"]["dims"] == ", ".join(brand_a["dims"][:4]) and r["prefilled"]["unit"] == brand_a["unit"]
    jobs = api(server, "GET", f"/datasets/{twelve['dataset_id']}/jobs?limit=50")["items"]
    job = next(j for j in jobs if j["kind"] == "size_curve" and len((j["result"] or {}).get("rows", [])) == 5)
    assert job["state"] == "SUCCESS" and job["result"]["n"] >= 11 and job["result"]["width"] == [4, 4], job
    rows = job["result"]["rows"]
    assert [p["k"] for p in r["points"]] == [1, 2, 3, 4, 5] == [row["n_sizes"] for row in rows]
    assert [p["fit"] for p in r["points"]] == pytest.approx([row["fit"] for row in rows])
    # more sizes fit more of the people they were chosen for (the held-out share is 4 people: it may tie)
    assert rows[-1]["train_fit"] > rows[0]["train_fit"], rows
    assert r["points"][-1]["fit"] >= r["points"][0]["fit"]
    assert (r["points"][-1]["cy"] < r["points"][0]["cy"]) == (r["points"][-1]["fit"] > r["points"][0]["fit"])
    assert r["band"] and len(r["table"]) == 5
    assert r["table"][0][1] == f"{100 * rows[0]['fit']:.1f}"
    assert 100 in r["progressSeen"], r["progressSeen"]  # the bar followed the job to its end
    assert r["grading"][0] == "measurement (in)" and len(r["grading"]) == 1 + 6  # brand-a's 6 sizes


def test_the_curve_plot_and_brand_b_fit_models_side_by_side_in_3d(server, twelve):
    """Through the browser: the curve plots one point per size, then chart 2's (brand-b) fit models: one body in
    3D per size with people, each GLB answered 200 with an ETag, the people counts on screen the API's, each
    size body's chart dims inside its range; the XLSX link downloads the workbook with its Grading sheet."""
    ds = twelve["dataset_id"]
    r = json.loads(run_node("fit-models.mjs", server, str(ARTIFACTS), ds, "3", timeout=420))
    assert r["consoleErrors"] == [] and r["curve"]["error"] is None and r["error"] is None, r
    assert [p["k"] for p in r["curve"]["points"]] == [1, 2, 3]
    assert r["chart"] == "brand-b"
    fm = api(server, "GET", f"/fit-models/{r['state']['jobId']}")
    assert fm["state"] == "SUCCESS" and fm["chart_id"] == "brand-b" and fm["dataset_id"] == ds
    with_people = [s for s in fm["sizes"] if s["n"]]
    assert with_people, fm["sizes"]  # 12 ANSUR II people: some fit brand-b
    # the people each size fits, as the chart's evaluation counts them
    ev = api(server, "POST", "/size-charts/brand-b/evaluate", {"dataset_id": ds})
    assert {s["label"]: s["n"] for s in fm["sizes"]} == ev["per_size"]
    assert {row["size"]: row["n"] for row in r["rows"]} == ev["per_size"] == r["state"]["sizes"]
    # one body per size with people in the viewer, its GLB served
    assert r["state"]["bodies"] == len(with_people) == len(r["labels"])
    assert r["labels"] == [f"{s['label']} · {s['n']}" for s in with_people]
    assert r["canvases"] == 1 and r["nonBackground"] > 0.01, r["nonBackground"]
    paths = sorted({g["url"] for g in r["glbs"]})
    assert paths == sorted(f"/api/v1/fit-models/{fm['id']}/sizes/{s['label']}/mesh.glb" for s in with_people)
    assert all(g["status"] == 200 and g["etag"] and g["type"] == "model/gltf-binary" for g in r["glbs"]), r["glbs"]
    for s in with_people:  # the size's body measures inside the size (the ✓ on screen)
        assert all(s["inside"].values()), s
        row = next(x for x in r["rows"] if x["size"] == s["label"])
        assert all(c.endswith("✓") for c in row["cells"]), row
    assert r["xlsx"] == f"/api/v1/size-charts/brand-b/chart.xlsx?dataset_id={ds}"
    x = r["xlsxDownload"]
    assert x["status"] == 200 and x["zip"] and x["sheets"] == 2 and "spreadsheetml" in x["type"], x


def test_optimising_a_chart_and_exporting_its_csv_gives_the_table_on_screen(server, twelve):
    """Through the browser: optimise 3 chest × waist sizes, download the new chart's CSV from the page, parse
    it, and find every Min and Max the page's table shows (2 decimals)."""
    import csv as csv_mod
    import io

    r = json.loads(run_node("chart-export.mjs", server, str(ARTIFACTS), twelve["dataset_id"]))
    assert r["consoleErrors"] == [] and "New chart" in r["status"], r["status"]
    assert r["filename"].endswith(".csv")
    rows = [row for row in csv_mod.reader(io.StringIO(r["csv"])) if row and not row[0].startswith("#")]
    header, body = rows[0], {row[0]: row[1:] for row in rows[1:]}
    sizes = header[1:-1]
    assert sizes == r["shown"]["heads"][2:-1] and len(sizes) == 3
    for d in ("chest_girth", "waist_girth"):
        for which, key in (("Min", f"{d} (min)"), ("Max", f"{d} (max)")):
            shown = r["shown"]["rows"][f"{d.removesuffix('_girth')} {which}"]
            assert [shown[s] for s in sizes] == [f"{float(v):.2f}" for v in body[key][:-1]], (d, which, shown, body[key])
