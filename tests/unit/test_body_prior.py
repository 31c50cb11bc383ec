"""The population prior (body/prior.py): the conditional Gaussian, the shipped statistics, and that its
predictions beat the population mean on ANSUR II rows it was not derived from."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))


def test_conditional_gaussian_is_the_textbook_formula():
    from bodyatlas.body.prior import conditional

    # two coordinates, correlation rho: E[a | b] = mu_a + rho s_a / s_b (b - mu_b), sd = s_a sqrt(1 - rho^2)
    rho, sa, sb = 0.6, 30.0, 50.0
    mean = np.array([100.0, 500.0])
    cov = np.array([[sa ** 2, rho * sa * sb], [rho * sa * sb, sb ** 2]])
    mu, sd = conditional(mean, cov, np.array([False, True]), np.array([[600.0], [500.0]]))
    assert mu[:, 0] == pytest.approx([100.0 + rho * sa / sb * 100.0, 100.0])
    assert sd == pytest.approx([sa * np.sqrt(1 - rho ** 2)])
    mu0, sd0 = conditional(mean, cov, np.array([False, False]), np.zeros((1, 0)))  # nothing known: the marginal
    assert mu0[0] == pytest.approx(mean) and sd0 == pytest.approx([sa, sb])


def test_shipped_prior_is_what_its_script_derives(ansur_dir):
    import json

    from derive_prior import derive

    from bodyatlas.body.names import MEASUREMENTS
    from bodyatlas.body.prior import PRIOR_FILE

    shipped = json.loads(PRIOR_FILE.read_text())
    assert shipped == json.loads(json.dumps(derive(ansur_dir)))
    assert shipped["names"] == list(MEASUREMENTS)
    assert PRIOR_FILE.stat().st_size < 50_000  # small derived statistics, not the data


def test_prediction_beats_the_population_mean_on_rows_the_prior_never_saw(ansur_dir):
    """On the held-back rows (outside the prior), each measurement predicted from the ten canonical ones is
    closer to ANSUR's than the population mean, and its error matches the conditional std it reports."""
    from synth_fidelity import held_back

    from bodyatlas.body.names import CANONICAL_MEASUREMENTS, MEASURABLE, MEASUREMENTS
    from bodyatlas.body.prior import load_prior, predict
    from bodyatlas.body.tables import read_population_table

    prior = load_prior()
    for g in ("male", "female"):
        t = read_population_table(ansur_dir / f"ANSUR_II_{g.upper()}_train.csv", measurements=MEASURABLE)
        idx = held_back(len(t))[:200]
        given = {m: t.values[m][idx] for m in CANONICAL_MEASUREMENTS}
        pred, std = predict(given, [g] * len(idx))
        assert set(pred) == set(MEASUREMENTS) - set(CANONICAL_MEASUREMENTS)
        mean = prior["groups"][g]["mean"]
        for m in pred:
            truth = t.values[m][idx]
            rms_pred = np.sqrt(np.mean((pred[m] - truth) ** 2))
            rms_mean = np.sqrt(np.mean((mean[prior["names"].index(m)] - truth) ** 2))
            assert rms_pred < rms_mean, (g, m, rms_pred, rms_mean)
            assert 0.75 < rms_pred / std[m][0] < 1.35, (g, m, rms_pred, std[m][0])  # the std is honest
        # a row's own values are never overwritten: a given measurement has no prediction
        pred2, _ = predict({**given, "thigh_girth": t.values["thigh_girth"][idx]}, [g] * len(idx))
        assert "thigh_girth" not in pred2


def test_unknown_gender_uses_the_pooled_statistics():
    from bodyatlas.body.prior import conditional, load_prior, predict

    prior = load_prior()
    row = {"stature": np.array([1750.0]), "chest_girth": np.array([1000.0])}
    pred, _ = predict(row, [None])
    s = prior["groups"]["pooled"]
    known = np.array([m in row for m in prior["names"]])
    mu, _ = conditional(s["mean"], s["cov"], known, np.array([[1750.0, 1000.0]]))
    unknown = [m for m in prior["names"] if m not in row]
    assert pred["waist_girth"][0] == pytest.approx(mu[0, unknown.index("waist_girth")])
    pm, _ = predict(row, ["male"])
    assert pm["waist_girth"][0] != pytest.approx(pred["waist_girth"][0])
