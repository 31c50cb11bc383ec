"""How many sizes a market needs: intervals, target markets, grading, fit models, the curve."""

from pathlib import Path

import numpy as np
import pytest

from bodyatlas.sizing.curve import coverage_curve
from bodyatlas.sizing.evaluate import evaluate_chart
from bodyatlas.sizing.grading import grading_table, size_fit_models
from bodyatlas.sizing.io import builtin_chart, read_population
from bodyatlas.sizing.market import band_of, rake_weights
from bodyatlas.sizing.uncertainty import bootstrap_share, wilson_interval

ANSUR = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "ansur2"


@pytest.fixture(scope="module")
def men():
    return read_population(ANSUR / "ANSUR_II_MALE_train.csv")


def test_the_bootstrap_interval_agrees_with_wilsons_closed_form():
    rng = np.random.default_rng(0)
    for p, n in ((0.84, 2000), (0.27, 600)):
        fits = rng.random(n) < p
        lo, hi = bootstrap_share(fits, n_boot=4000, seed=1)
        wlo, whi = wilson_interval(int(fits.sum()), n)
        assert lo < fits.mean() < hi
        assert abs(lo - wlo) < 0.006 and abs(hi - whi) < 0.006, ((lo, hi), (wlo, whi))


def test_a_charts_fit_comes_with_its_interval(men):
    ev = evaluate_chart(builtin_chart("brand-b"), men)
    lo, hi = ev.fit_interval
    assert lo < ev.fit < hi and hi - lo < 0.05
    assert ev.to_dict()["fit_interval"] == [lo, hi]


def test_raking_reaches_the_target_marginals(men):
    stature = men.values["stature"]
    bands = band_of(stature, [1400, 1700, 1800, 2200])
    target = np.array([0.5, 0.3, 0.2])  # a shorter market than the army's
    w = rake_weights({"stature": bands}, {"stature": target})
    share = np.bincount(bands, weights=w, minlength=3) / w.sum()
    assert np.allclose(share, target, atol=1e-6)
    assert np.average(stature, weights=w) < stature.mean() - 20
    with pytest.raises(ValueError, match="nobody in the sample is in band"):
        rake_weights({"stature": band_of(stature, [1400, 1700, 2200, 2300])}, {"stature": [0.4, 0.4, 0.2]})


def test_grading_follows_the_people_in_each_size(men):
    chart = builtin_chart("brand-b")
    g = grading_table(chart, men.values)
    ev = evaluate_chart(chart, men)
    assert g["n"] == ev.per_size
    lo, hi = chart.bounds_mm()
    chest = g["measurements"]["chest_girth"]
    for k, mean in enumerate(chest["mean"]):
        if mean is not None:
            assert lo[k, 0] - 0.01 <= mean <= hi[k, 0] + 0.01  # the mean of people inside a bracket is inside it
    filled = [m for m in chest["mean"] if m is not None]
    grades = [x for x in chest["grade"][1:] if x is not None]
    assert all(x > 0 for x in grades)  # chest grades up from size to size
    assert sum(grades) == pytest.approx(filled[-1] - filled[0])
    assert np.all(np.array([x for x in g["measurements"]["stature"]["sd"] if x is not None]) > 0)


def test_each_sizes_fit_model_is_the_mean_of_its_people():
    chart = builtin_chart("brand-b")
    rng = np.random.default_rng(2)
    lo, hi = chart.bounds_mm()
    X = rng.uniform(lo.min(0), hi.max(0), size=(60, 2))
    bodies = rng.normal(size=(60, 5, 3))
    reps = size_fit_models(chart, X, lambda i: bodies[i], ids=[f"b{i}" for i in range(60)])
    assign = chart.assign(X)
    assert sum(len(r["members"]) for r in reps.values()) == int((assign >= 0).sum())
    for lab, r in reps.items():
        k = chart.labels.index(lab)
        assert set(r["members"]) == set(np.flatnonzero(assign == k))
        assert np.allclose(r["average"], bodies[r["members"]].mean(axis=0))
        assert r["medoid"] in r["members"] and r["medoid_id"] == f"b{r['medoid']}"


def test_the_curve_rises_with_diminishing_gains_and_certified_small_k(men):
    X = men.matrix(["chest_girth", "waist_girth"])
    rows = coverage_curve(X, [101.6, 101.6], sizes=[1, 2, 3, 6], n_starts=2, bound_up_to=2, bound_time_s=10)
    fits = [r["fit"] for r in rows]
    assert fits == sorted(fits) and fits[0] > 0.15 and fits[-1] > 0.8
    assert rows[1]["gain"] > rows[2]["gain"] > 0
    for r in rows[:2]:
        assert r["upper_bound"] >= r["train_fit"] and r["gap_points"] <= 1.0
        assert r["interval"][0] < r["fit"] < r["interval"][1]
    assert rows[3]["upper_bound"] is None
    with pytest.raises(ValueError, match="between 1 and 20"):
        coverage_curve(X, [101.6, 101.6], sizes=[0, 30])


def test_the_cli_prints_the_curve_and_refuses_bad_widths(capsys):
    from bodyatlas.cli import main

    women = str(ANSUR / "ANSUR_II_FEMALE_train.csv")
    assert main(["chart", "curve", "--population", women, "--dims", "chest_girth,waist_girth", "--width", "4,4",
                 "--max-sizes", "3", "--json"]) == 0
    import json

    out = json.loads(capsys.readouterr().out)
    assert [r["n_sizes"] for r in out["curve"]] == [1, 2, 3] and out["n"] == 1385
    assert out["curve"][2]["fit"] > out["curve"][0]["fit"]
    assert main(["chart", "curve", "--population", women, "--dims", "chest_girth", "--width", "4,4"]) == 2
    assert "one --width per dim" in capsys.readouterr().err
