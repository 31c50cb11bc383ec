"""Sylvester's law of inertia proves that spectrum slicing found every eigenvalue (copies included)."""

from dataclasses import replace

import numpy as np
import pytest
import trimesh

from bodyatlas.spectrum import operator_matrices
from bodyatlas.spectrum.lbo import lbo_operator
from bodyatlas.spectrum.solver import (IncompleteSpectrumError, _first_shift, _proven, inertia_check,
                                       negative_count, place_cuts, smallest_eigenvalues)


@pytest.fixture(scope="module")
def sphere_problem():
    s = trimesh.creation.icosphere(subdivisions=4)
    a, b = lbo_operator(s.vertices, s.faces)
    return a, b, smallest_eigenvalues(a, b, 121, slice_size=30, n_jobs=1)  # l <= 10: multiplets 2l+1


def test_negative_count_is_the_number_of_eigenvalues_below_the_cut():
    # a small problem whose eigenvalues are known from a dense solve, one independent of the solver
    import scipy.linalg

    s = trimesh.creation.icosphere(subdivisions=2)
    a, b = lbo_operator(s.vertices, s.faces, mass="consistent")
    dense = scipy.linalg.eigh(a.toarray(), b.toarray(), eigvals_only=True)
    # between multiplets (l = 3 ends at index 15, l = 5 at 35), below and above everything
    for cut in (-1.0, 0.5 * (dense[15] + dense[16]), 0.5 * (dense[35] + dense[36]), dense[-1] + 1):
        assert negative_count(a, b, cut) == np.count_nonzero(dense < cut)


def test_sphere_multiplets_pass_the_count(sphere_problem):
    a, b, sol = sphere_problem
    assert len(sol.slices) >= 3
    assert sol.check is not None and sol.check.ok
    assert sol.check.cut > sol.eigenvalues[-1]  # the proof covers every value returned
    # the cut lies past every copy of the last multiplet (l = 10: 21 copies near 110)
    assert sol.check.found >= 121


def test_body_passes_the_count(template):
    a, b = operator_matrices(template.vertices, template.faces, "lbo", mass="lumped")
    sol = smallest_eigenvalues(a, b, 134, slice_size=30, n_jobs=2)
    assert sol.check.ok and sol.check.cut > sol.eigenvalues[-1]
    assert sol.check.expected == negative_count(a, b, sol.check.cut)


def test_a_dropped_eigenvalue_is_detected(sphere_problem):
    a, b, sol = sphere_problem
    ev = sol.eigenvalues
    for i in (0, 50, 100, 120):  # a zero mode, copies inside multiplets, the last multiplet
        chk = inertia_check(a, b, np.delete(ev, i), 120)
        assert not chk.ok and chk.found < chk.expected


def test_a_slice_missing_a_copy_is_re_solved(sphere_problem):
    a, b, sol = sphere_problem
    slices = list(sol.slices)
    i = len(slices) // 2
    slices[i] = replace(slices[i], eigenvalues=np.delete(slices[i].eigenvalues, len(slices[i].eigenvalues) // 2))
    repaired = _proven(a, b, slices, 121, 0.0, None, 0.0, _first_shift(a, b))
    assert repaired.check.ok
    np.testing.assert_allclose(repaired.eigenvalues, sol.eigenvalues, rtol=1e-9, atol=1e-12)


def test_an_unrepairable_spectrum_raises(sphere_problem):
    a, b, sol = sphere_problem
    # no re-solve allowed: the missing copy must be an error, never a shorter spectrum
    slices = list(sol.slices)
    slices[1] = replace(slices[1], eigenvalues=np.delete(slices[1].eigenvalues, 3))
    with pytest.raises(IncompleteSpectrumError, match="Sylvester"):
        _proven(a, b, slices, 121, 0.0, None, 0.0, _first_shift(a, b), max_repairs=0)


def test_one_slice_spectrum_passes_the_count(sphere_problem):
    a, b, sol = sphere_problem
    small = smallest_eigenvalues(a, b, 9, n_jobs=1)  # l <= 2: one shift-invert solve, cut after the quintuplet
    assert len(small.slices) == 1 and small.check.ok
    assert small.check.cut > small.eigenvalues[-1]
    np.testing.assert_allclose(small.eigenvalues, sol.eigenvalues[:9], rtol=1e-9, atol=1e-12)


def test_counted_slices_prove_each_interval_by_its_counts(template):
    a, b = operator_matrices(template.vertices, template.faces, "lbo", mass="lumped")
    counted = smallest_eigenvalues(a, b, 134, slice_size=30, n_jobs=1)
    overlapping = smallest_eigenvalues(a, b, 134, slice_size=30, n_jobs=1, counted=False)
    np.testing.assert_allclose(counted.eigenvalues[4:], overlapping.eigenvalues[4:], rtol=1e-10)
    s = counted.slices
    assert len(s) >= 4 and all(x.hi == y.lo for x, y in zip(s, s[1:]))  # no overlap: the intervals touch
    for x in s:  # every interval holds exactly the values Sylvester counts in it
        assert len(x.eigenvalues) == negative_count(a, b, x.hi) - (negative_count(a, b, x.lo) if x.lo > s[0].lo else 0)
    assert counted.check.ok and counted.check.cut == s[-1].hi


def test_a_loose_lanczos_tolerance_is_caught_by_the_counts(sphere_problem):
    # at tol 0.1 Lanczos stops before it has every copy of the multiplets: the counts must notice
    # (re-solve at tol 0, else the overlapping fallback), never return a wrong spectrum
    a, b, sol = sphere_problem
    loose = smallest_eigenvalues(a, b, 121, slice_size=30, n_jobs=1, tol=0.1)
    np.testing.assert_allclose(loose.eigenvalues, sol.eigenvalues, rtol=1e-9, atol=1e-12)


def test_cuts_sit_in_the_predictions_gaps_and_past_k():
    ref = np.sort(np.concatenate([np.arange(1.0, 61.0), [20.5, 40.5]]))  # two near-copies
    cuts = place_cuts(ref, 0, 50, 20)
    assert np.all(np.diff(cuts) > 0) and cuts[-1] > ref[49]
    assert not np.any(np.isin(ref, cuts))
    # no cut splits the near-copies 20/20.5 or 40/40.5 (the widest relative gap nearby is elsewhere)
    assert not any(20 < c < 20.5 or 40 < c < 40.5 for c in cuts)
