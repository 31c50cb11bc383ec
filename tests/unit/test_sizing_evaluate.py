"""Evaluating charts on the real ANSUR II training split: the issue's exact figures, and why people miss."""

from __future__ import annotations

import numpy as np
import pytest

from bodyatlas.sizing.evaluate import evaluate_chart
from bodyatlas.sizing.io import builtin_chart, read_population


@pytest.fixture(scope="module")
def men(ansur_dir):
    return read_population(ansur_dir / "ANSUR_II_MALE_train.csv")


@pytest.fixture(scope="module")
def women(ansur_dir):
    return read_population(ansur_dir / "ANSUR_II_FEMALE_train.csv")


@pytest.mark.parametrize("who, chart, percent", [
    ("men", "brand-b", 54.06), ("men", "brand-a", 9.32),
    ("women", "brand-b", 38.77), ("women", "brand-a", 0.79),
])
def test_issue_figures_exactly(request, who, chart, percent):
    pop = request.getfixturevalue(who)
    ev = evaluate_chart(builtin_chart(chart), pop)
    assert round(100 * ev.fit, 2) == pytest.approx(percent, abs=0.005)
    assert sum(ev.per_size.values()) == round(ev.fit * ev.n)
    assert ev.outliers == pytest.approx(1 - ev.fit)


def test_first_fit_counting_matches_an_independent_loop(men):
    # the rule written out person by person, in inches, against the vectorised one
    chart = builtin_chart("brand-a")
    X = men.matrix(chart.dims) / 25.4
    counted = np.full(len(X), -1)
    for i, x in enumerate(X[:400]):
        for k, s in enumerate(chart.sizes):
            if all(s.ranges[d][0] - chart.allowance[d] <= x[j] <= s.ranges[d][1] for j, d in enumerate(chart.dims)):
                counted[i] = k
                break
    np.testing.assert_array_equal(chart.assign(men)[:400], counted[:400])


def test_strict_rule_is_narrower(men):
    b = builtin_chart("brand-b")
    strict = evaluate_chart(b, men, strict=True)
    loose = evaluate_chart(b, men)
    assert strict.rule == "strict" and 0 < strict.fit < loose.fit
    assert strict.fit_with_allowance == loose.fit and loose.fit_strict == strict.fit
    # the strict rule never counts anyone outside [min, max]
    k = strict.assignment
    X = men.matrix(b.dims)
    inside = (X >= b.min_mm[k]) & (X <= b.max_mm[k])
    assert inside[k >= 0].all()


def test_outlier_dims_point_at_the_culprits(men, women):
    a = builtin_chart("brand-a")
    ev = evaluate_chart(a, women)
    rep = ev.outlier_dims
    # Brand A's smallest collar is 12.5 in: women's necks are too small for it
    assert rep["neck_girth"]["too_small_in_nearest"] > 0.8 * ev.outliers * ev.n
    assert rep["neck_girth"]["fit_without"] == max(r["fit_without"] for r in rep.values())
    evm = evaluate_chart(a, men)
    # dropping any dim can only help
    for d, r in evm.outlier_dims.items():
        assert r["fit_without"] >= evm.fit
    assert evm.outlier_dims["sleeve_length"]["too_big_in_nearest"] > evm.outlier_dims["sleeve_length"]["too_small_in_nearest"]


def test_by_gender_and_bad_population(men, women):
    from bodyatlas.body.tables import PopulationTable

    both = PopulationTable(ids=men.ids + women.ids, genders=men.genders + women.genders,
                           values={k: np.concatenate([men.values[k], women.values[k]]) for k in men.values})
    ev = evaluate_chart(builtin_chart("brand-b"), both)
    assert ev.by_gender["male"]["fit"] == pytest.approx(0.5406, abs=5e-5)
    assert ev.by_gender["female"]["n"] == len(women)
    with pytest.raises(ValueError, match="no hip_girth|needs"):
        evaluate_chart(builtin_chart("brand-b"), {"chest_girth": np.ones(3)})


def test_outlier_report_agrees_with_a_person_by_person_count(men):
    """A second, plain implementation (loops over people, sizes and dims) of the outlier report."""
    chart = builtin_chart("brand-a")
    X = chart.measurement_matrix(men)[:400]
    ev = evaluate_chart(chart, X)
    lo, hi = chart.bounds_mm(False)
    eps = 1e-6
    D = len(chart.dims)

    def out_dims(x, s):
        return [j for j in range(D) if not (lo[s, j] - eps <= x[j] <= hi[s, j] + eps)]

    for j, d in enumerate(chart.dims):
        fit_without = only = 0
        for x in X:
            misses = [out_dims(x, s) for s in range(len(chart.sizes))]
            fits = any(not m for m in misses)
            fit_without += any(set(m) <= {j} for m in misses)
            only += (not fits) and any(m == [j] for m in misses)
        assert ev.outlier_dims[d]["fit_without"] == pytest.approx(fit_without / len(X), abs=1e-12), d
        assert ev.outlier_dims[d]["only_dim_out"] == only, d
    n_fit = sum(any(not out_dims(x, s) for s in range(len(chart.sizes))) for x in X)
    assert ev.fit == pytest.approx(n_fit / len(X), abs=1e-12)
    assert n_fit < len(X)  # the check above must have outliers to count
