"""Sylvester's law of inertia proves that spectrum slicing found every eigenvalue (copies included)."""

from dataclasses import replace

import numpy as np
import pytest
import trimesh

from bodyatlas.spectrum import operator_matrices
from bodyatlas.spectrum.lbo import lbo_operator
from bodyatlas.spectrum.solver import (IncompleteSpectrumError, _first_shift, _proven, inertia_check,
                                       negative_count, smallest_eigenvalues)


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
