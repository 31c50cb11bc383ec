"""The LBO of the unit sphere: eigenvalues l(l+1) with multiplicity 2l+1 (l <= 10)."""

import numpy as np
import pytest
import trimesh

from bodyatlas.spectrum import spectrum


@pytest.fixture(scope="module")
def sphere():
    s = trimesh.creation.icosphere(subdivisions=5, radius=1.0)
    return np.asarray(s.vertices), np.asarray(s.faces)


@pytest.mark.parametrize("mass", ["voronoi", "lumped", "consistent"])
def test_unit_sphere_lbo_is_l_l_plus_1_with_multiplicity(sphere, mass):
    v, f = sphere
    lmax = 10
    k = (lmax + 1) ** 2 - 1  # every eigenvalue up to l = 10, the constant mode dropped
    result = spectrum(v, f, "lbo", k=k + 1, mass=mass)  # one more: the first of l = 11
    assert result.n_components == 1
    ev = result.eigenvalues
    for l in range(1, lmax + 1):
        group = ev[l * l - 1:(l + 1) ** 2 - 1]  # the 2l+1 values of degree l
        assert len(group) == 2 * l + 1
        np.testing.assert_allclose(group, l * (l + 1), rtol=0.015, err_msg=f"degree {l}")
    # and the next value belongs to l = 11 (132), not to l = 10 (110): no value of degree 10 is missing
    assert result.k == k + 1
    assert ev[k] == pytest.approx(11 * 12, rel=0.02)


def test_sphere_scales_like_one_over_radius_squared(sphere):
    v, f = sphere
    small = spectrum(v, f, "lbo", k=15).eigenvalues
    big = spectrum(3.0 * v, f, "lbo", k=15).eigenvalues
    np.testing.assert_allclose(big, small / 9.0, rtol=1e-9)
    np.testing.assert_allclose(spectrum(3.0 * v, f, "lbo", k=15, normalize_area=True).eigenvalues,
                               spectrum(v, f, "lbo", k=15, normalize_area=True).eigenvalues, rtol=1e-9)
