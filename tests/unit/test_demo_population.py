"""The demo population looks like the survey: its marginals and correlations against the ANSUR II CSV.

The survey's statistics are computed here from the CSV with the csv module (not from the
project's table reader or from `demo.ANSUR_II_SUMMARY`), so a wrong constant, a swapped
column or a broken sampler fails.
"""

from __future__ import annotations

import csv

import numpy as np
import pytest

from bodyatlas.body.demo import sample_demo_population

# canonical name -> ANSUR II column, as ../shared/data/ansur2/README.md maps them
COLUMNS = {
    "stature": "stature", "chest_girth": "chestcircumference", "waist_girth": "waistcircumference",
    "hip_girth": "buttockcircumference", "neck_girth": "neckcircumference",
    "neck_base_girth": "neckcircumferencebase", "sleeve_length": "sleevelengthspinewrist",
    "sleeve_outseam": "sleeveoutseam", "inseam": "crotchheight", "shoulder_breadth": "biacromialbreadth",
}
N = 40_000


def survey(path) -> np.ndarray:
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    return np.array([[float(r[c]) for c in COLUMNS.values()] for r in rows])


@pytest.fixture(scope="module")
def demo():
    values, genders = sample_demo_population(N, seed=11)
    X = np.column_stack([values[m] for m in COLUMNS])
    return X, np.asarray(genders)


@pytest.mark.parametrize("gender, file", [("male", "ANSUR_II_MALE_train.csv"), ("female", "ANSUR_II_FEMALE_train.csv")])
def test_demo_marginals_and_correlations_match_the_survey(ansur_dir, demo, gender, file):
    S = survey(ansur_dir / file)
    X, genders = demo
    D = X[genders == gender]
    sd = S.std(axis=0)
    # means within 0.05 SD (sampling error of 20k draws ~0.01 SD; the survey's own mean is the target)
    np.testing.assert_array_less(np.abs(D.mean(axis=0) - S.mean(axis=0)), 0.05 * sd)
    # SDs within 5 % (redrawing beyond 3 SD narrows them by ~1.5 %)
    np.testing.assert_allclose(D.std(axis=0), sd, rtol=0.05)
    # every pairwise correlation within 0.04
    diff = np.abs(np.corrcoef(D, rowvar=False) - np.corrcoef(S, rowvar=False))
    assert diff.max() < 0.04, f"{gender}: correlations off by up to {diff.max():.3f}"


def test_demo_population_is_half_men_half_women_and_reproducible(demo):
    _, genders = demo
    assert abs((genders == "male").mean() - 0.5) < 0.01
    a, ga = sample_demo_population(50, seed=3)
    b, gb = sample_demo_population(50, seed=3)
    assert ga == gb and all(np.array_equal(a[m], b[m]) for m in a)
    c, _ = sample_demo_population(50, seed=4)
    assert not np.array_equal(a["stature"], c["stature"])
