"""The MDS and power operators against cases computed without the project's operator code.

* MDS on the unit octahedron, by hand: every edge is √2 long and every vertex has degree 4,
  so L = (4 I − A)/√2 with A the octahedron's adjacency (eigenvalues 4, 0 ×3, −2 ×2) and
  D = 4 I: λ = 0, 1/√2 ×3, 1.5/√2 ×2.
* MDS on an irregular mesh against the seed's eq. 3.4 written out as the non-symmetric
  matrix (Δf)(v_i) = Σ_j (|e_ij| / deg(i)) / |e_ij|² (f_j − f_i), solved densely by numpy.
* The power spectrum (samples + point-cloud Laplacian) of spheres, whose LBO eigenvalues are
  l(l+1)/r² with multiplicity 2l+1, one sphere and two of different radii in one mesh.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from bodyatlas.spectrum import spectrum


def test_mds_of_the_unit_octahedron_by_hand():
    v = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    f = trimesh.convex.convex_hull(v).faces
    ev = spectrum(v, f, "mds", k=3).eigenvalues
    np.testing.assert_allclose(ev, [1 / np.sqrt(2)] * 3, rtol=1e-9)


def test_mds_matches_the_seeds_formula_on_an_irregular_mesh():
    s = trimesh.creation.icosphere(subdivisions=1)
    rng = np.random.default_rng(5)
    v = s.vertices * rng.uniform(0.7, 1.4, size=(len(s.vertices), 1)) * [1.0, 1.6, 0.8]
    n = len(v)
    edges = {tuple(sorted(e)) for e in s.edges}
    deg = np.zeros(n)
    for i, j in edges:
        deg[i] += 1
        deg[j] += 1
    delta = np.zeros((n, n))
    for i, j in edges:
        length = np.linalg.norm(v[i] - v[j])
        for a, b in ((i, j), (j, i)):
            w = (length / deg[a]) / length**2
            delta[a, b] += w
            delta[a, a] -= w
    exact = np.sort(np.linalg.eigvals(-delta).real)[1:11]  # the constant mode dropped
    ev = spectrum(v, s.faces, "mds", k=10).eigenvalues
    np.testing.assert_allclose(ev, exact, rtol=1e-8)
    assert np.ptp(exact) > 0.5 * exact.mean()  # irregular: not a degenerate, all-equal case


def sphere_lbo(radii, count):
    values = sorted(l * (l + 1) / r**2 for r in radii for l in range(1, 12) for _ in range(2 * l + 1))
    return np.array(values[:count])


@pytest.mark.parametrize("radii", [(1.0,), (1.0, 2.0)])
def test_power_spectrum_of_spheres(radii):
    meshes = [trimesh.creation.icosphere(subdivisions=4, radius=r).apply_translation([5.0 * i, 0, 0])
              for i, r in enumerate(radii)]
    both = trimesh.util.concatenate(meshes)
    result = spectrum(both.vertices, both.faces, "power", k=24, n_points=6000)
    assert result.n_components == len(radii)  # one zero mode per sphere
    exact = sphere_lbo(radii, 24)
    # Measured: the point-cloud Laplacian of 6,000 samples runs 4 % (one sphere) to 5-8 % (two)
    # below the exact values, uniformly; the bound leaves room for that, not for a wrong operator.
    ratio = result.eigenvalues / exact
    assert np.all((ratio > 0.9) & (ratio < 1.02)), np.round(ratio, 3)
    # the multiplicities: each degree's 2l+1 values stay together, below the next degree's
    for r in radii:
        group = np.isclose(exact, 2 / r**2)
        assert np.ptp(result.eigenvalues[group]) < 0.1 * 2 / r**2
