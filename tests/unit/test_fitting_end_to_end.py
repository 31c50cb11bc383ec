"""Generated scans are fitted end to end to the issue's targets: a clean re-tessellated scan, and two
hard ones (`benchmarks/hard_scans.py`: out-of-model bumps, asymmetric limbs and trunk, floor, strays,
small pieces, occlusions, any rotation) with and without landmarks, the error per vertex after a
similarity alignment; a box and an empty scan are refused; the CLI writes the body and the report."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from bodyatlas.cli import main
from bodyatlas.fitting import fit_scan

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import hard_scans  # noqa: E402
import make_scans  # noqa: E402

# the targets: per-vertex error after a similarity alignment to the ground truth
WITH_LANDMARKS = (5.0, 15.0)  # mean, p95 mm
WITHOUT_LANDMARKS = (6.0, 18.0)


@pytest.fixture(scope="module")
def small_scan():
    return make_scans.make_scan(7, n_vertices=40_000)


def test_generated_scan_fitted_end_to_end(template, small_scan):
    scan, gt, meta = small_scan
    assert len(scan.vertices) > 20_000 and len(scan.vertices) != len(gt)  # a genuinely different mesh
    res = fit_scan(scan, landmarks=meta["landmarks"])
    rep = res.report
    assert res.vertices.shape == (13718, 3)
    assert rep["quality"] == "good", rep["quality_reasons"]
    assert rep["unit"] == meta["unit"]
    assert rep["scan_to_body"]["p95_mm"] < 10
    assert rep["coverage"]["scan_explained"] > 0.97
    # per-vertex error in the ground truth's frame, after undoing the known placement only
    skin = template.component_labels == 0
    canon = make_scans.to_canonical(res.in_scan_frame(), meta)
    err = np.linalg.norm(canon - gt, axis=1)[skin]
    assert err.mean() < 6.0, err.mean()  # without any re-alignment
    aligned = hard_scans.similarity_aligned_errors(canon, gt, skin)
    assert aligned.mean() <= WITH_LANDMARKS[0] and np.percentile(aligned, 95) <= WITH_LANDMARKS[1]
    assert rep["landmarks"]["median_mm"] < 15
    assert set(rep["runtime_s"]) >= {"normalize_s", "initial_fit_s", "nonrigid_s", "total_s"}
    # the body comes back upright in the template frame: head up, face towards -Y
    v, t = res.vertices, template.vertices
    top, nose = np.argmax(np.where(skin, t[:, 2], -np.inf)), np.argmin(np.where(skin, t[:, 1], np.inf))
    assert v[top, 2] > v[skin, 2].max() - 30
    assert v[nose, 1] < v[skin, 1].mean() - 50
    m = rep["measurements_mm"]
    assert m is not None and 1200 < m["stature"] < 2300


@pytest.mark.parametrize("seed,kind,with_landmarks", [(11, "mesh", True), (12, "points", False)])
def test_hard_scan_meets_the_targets(template, seed, kind, with_landmarks):
    """A raw-scan-like input (floor, strays, pieces, holes, out-of-model and asymmetric body, any pose and unit)."""
    scan, gt, meta = hard_scans.make_hard_scan(seed, n_vertices=70_000, kind=kind, floor=True, unit="in")
    res = fit_scan(scan, landmarks=meta["landmarks"] if with_landmarks else None, seed=seed)
    rep = res.report
    assert rep["quality"] != "failed", rep["quality_reasons"]
    assert rep["unit"] == "in"
    assert rep["cleanup"]["floor_points"] > 0.9 * meta["n_clutter_points"] - meta["n_stray"] - 3000
    assert rep["cleanup"]["stray_points"] + rep["cleanup"]["small_piece_points"] > 0.5 * meta["n_stray"]
    skin = template.component_labels == 0
    err = hard_scans.similarity_aligned_errors(hard_scans.to_canonical(res.in_scan_frame(), meta), gt, skin)
    mean_max, p95_max = WITH_LANDMARKS if with_landmarks else WITHOUT_LANDMARKS
    assert err.mean() <= mean_max, err.mean()
    assert np.percentile(err, 95) <= p95_max, np.percentile(err, 95)
    # the asymmetry is kept: the left-right difference of each upper arm's and thigh's mean radius follows the truth's
    from bodyatlas.body.landmarks import bone_weight

    def radius(v, bone, side):
        sel = skin & (bone_weight(template, (bone,), side) > 0.5)
        return np.linalg.norm(v[sel] - v[sel].mean(axis=0), axis=1).mean()

    fitted = res.vertices
    for bone in ("upperarm", "upperleg"):
        truth = radius(gt, bone, "L") - radius(gt, bone, "R")
        got = radius(fitted, bone, "L") - radius(fitted, bone, "R")
        assert abs(got - truth) < 2.5, (bone, got, truth)
    assert rep["orientation"]["from_landmarks"] == with_landmarks
    det = rep["landmarks_detected"]
    confident = [n for n, d in det.items() if d["confidence"] >= 0.5]
    assert len(confident) >= 20
    from bodyatlas.fitting.landmarks import landmark_ids

    ids = landmark_ids()
    lm_err = [np.linalg.norm(hard_scans.to_canonical(np.array(det[n]["position"]), meta) - gt[ids[n]]) for n in confident]
    assert np.median(lm_err) < 8.0


def test_box_is_reported_as_a_failed_fit():
    box = trimesh.creation.box(extents=(500, 300, 1750)).subdivide().subdivide().subdivide().subdivide()
    res = fit_scan(box, unit="mm", init_iterations=(15, 10))
    assert res.report["quality"] == "failed"
    assert not res.ok and res.report["quality_reasons"]
    assert "does not look like a human body" in res.report["quality_reasons"][0]


def test_empty_scan_is_refused_with_a_sentence():
    with pytest.raises(ValueError, match="empty"):
        fit_scan(np.zeros((0, 3)))


def test_cli_writes_body_and_report(tmp_path, small_scan, capsys):
    scan, gt, meta = small_scan
    cloud = tmp_path / "scan.ply"
    trimesh.PointCloud(scan.vertices).export(cloud)  # a bare point cloud this time
    lm = tmp_path / "lm.json"
    lm.write_text(json.dumps(meta["landmarks"]))
    out, report = tmp_path / "body.obj", tmp_path / "report.json"
    code = main(["fit", str(cloud), "--out", str(out), "--landmarks", str(lm), "--report", str(report), "--json",
                 "--preset", "unity"])
    assert code == 0
    body = trimesh.load(out, process=False)
    assert len(body.vertices) == 13348  # skin only, Y up, metres, feet on the floor
    assert abs(body.vertices[:, 1].min()) < 1e-6 and 1.0 < body.vertices[:, 1].max() < 2.2
    rep = json.loads(report.read_text())
    assert rep["quality"] in ("good", "poor") and rep["scan_to_body"]["p95_mm"] < 15
    printed = json.loads(capsys.readouterr().out)
    assert printed["out"] == str(out)


def test_cli_bad_input_is_one_sentence(tmp_path, capsys):
    bad = tmp_path / "scan.obj"
    bad.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    code = main(["fit", str(bad), "--out", str(tmp_path / "o.ply")])
    assert code == 1
    err = capsys.readouterr().err
    assert "1 triangle" in err and "Traceback" not in err


def test_close_orientation_candidates_are_decided_by_a_model_fit(template, small_scan, monkeypatch):
    """When the ICP scores do not separate the candidates, a short model fit of each does (forced here)."""
    import bodyatlas.fitting as fitting

    monkeypatch.setattr(fitting, "ORIENTATION_CLOSE", 1e-3)  # every candidate counts as close
    scan, gt, meta = small_scan
    told = []
    res = fit_scan(trimesh.PointCloud(scan.vertices), init_iterations=(40, 20),
                   progress=lambda fraction, message: told.append((fraction, message)))
    fractions = [f for f, _ in told]
    # the fit's progress moves forward step by step through the trials, the model fit and the refinement
    assert fractions == sorted(fractions) and fractions[0] == 0.0 and fractions[-1] == 0.95
    assert len([f for f in fractions if 0.1 < f < 0.95]) >= 50
    messages = [m for _, m in told]
    assert any("close orientation" in m for m in messages) and any("non-rigid" in m for m in messages)
    o = res.report["orientation"]
    assert o["chosen_by"] == "model fit of the close candidates" and len(o["checked"]) == 3
    # the wrong-way-round candidates leave the model far from the scan
    medians = sorted(c["model_median_mm"] for c in o["checked"])
    assert medians[1] > 1.5 * medians[0]
    skin = template.component_labels == 0
    err = np.linalg.norm(make_scans.to_canonical(res.in_scan_frame(), meta) - gt, axis=1)[skin]
    assert err.mean() < 20.0  # a short fit, but the right way round: a turned body is off by decimetres
    v, t = res.vertices, template.vertices
    nose = np.argmin(np.where(skin, t[:, 1], np.inf))
    assert v[nose, 1] < v[skin, 1].mean() - 50  # facing -Y
