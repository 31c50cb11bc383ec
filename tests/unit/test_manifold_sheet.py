"""The comparison sheet: every requested method scored, failures reported instead of raised, one PNG."""

from __future__ import annotations

import numpy as np

from bodyatlas.manifold.sheet import compare_methods, plot_sheet


def test_sheet_scores_methods_and_reports_failures(tmp_path):
    rng = np.random.default_rng(0)
    X = np.vstack([rng.normal(0, 1, (30, 6)), rng.normal(6, 1, (30, 6))])
    labels = np.repeat(["1", "2"], 30)
    told = []
    res = compare_methods(X, labels, methods=["pca", "sammon", "nca", "landmark_isomap"], n_components=2,
                          progress=lambda f, m: told.append((f, m)),
                          params={"landmark_isomap": {"n_neighbors": 3}})  # two far groups: a split 3-NN graph
    assert told == [(0.25, "pca"), (0.5, "sammon"), (0.75, "nca"), (1.0, "landmark_isomap")]  # a failure counts too
    by = {r["method"]: r for r in res}
    assert by["pca"]["quality"]["trustworthiness"] > 0.8 and by["pca"]["seconds"] >= 0
    assert by["sammon"]["quality"]["sammon_stress"] <= by["pca"]["quality"]["sammon_stress"] + 1e-9
    assert by["nca"]["coords"].shape == (60, 2)
    assert by["landmark_isomap"]["coords"] is None and "separate parts" in by["landmark_isomap"]["error"]
    out = plot_sheet(res, labels, tmp_path / "sheet.png", columns=2, title="test")
    assert out.stat().st_size > 10_000
