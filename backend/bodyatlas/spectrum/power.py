"""The seed's "power spectrum": a Laplacian of evenly spaced samples over all components.

A body made of several meshes (here: body, teeth/tongue, two eyes) has one zero mode per
piece and a vertex density that differs from piece to piece. Following the seed, points
are sampled over the whole surface with a minimum distance r between samples
(rejection sampling, Poisson-disk style), so dense parts do not dominate:

    r = spacing · √(S / N),   S = total surface area, N = requested points,

(4N candidates are drawn uniformly by area, those closer than r to a kept one rejected,
and the first N kept; spacing 0.5 yields N for body-like surfaces),

and the point-cloud Laplacian of Sharp & Crane 2020 (`robust_laplacian`, a cotangent
Laplacian of the tufted cover of local Delaunay triangulations) gives (L, M):

    L f = λ M f,   L positive semi-definite, M diagonal (lumped area).

Eigenvalues are in 1/length² of the mesh's unit. Deterministic for a given `seed`.
Accuracy (tests/unit/test_spectrum_operators_exact.py): on spheres, whose LBO eigenvalues
are l(l+1)/r², 6,000 samples give values 4-8 % low, uniformly across the first 24 (the
point-cloud discretisation; the mesh vertices themselves give them to 0.1 %).
"""

from __future__ import annotations

import logging

import numpy as np
import scipy.sparse as sp

DEFAULT_POINTS = 6000


def sample_even_points(vertices: np.ndarray, faces: np.ndarray, n_points: int = DEFAULT_POINTS,
                       spacing: float = 0.5, seed: int = 0) -> np.ndarray:
    """About `n_points` surface samples, no two closer than spacing·√(S/N) (S: total area)."""
    import trimesh
    import trimesh.sample

    mesh = trimesh.Trimesh(vertices=np.asarray(vertices, float), faces=np.asarray(faces), process=False)
    radius = spacing * np.sqrt(mesh.area / n_points)
    # oversample, then rejection keeps a subset at least `radius` apart (in random order)
    log = logging.getLogger("trimesh")
    level = log.level
    log.setLevel(logging.ERROR)  # it warns whenever fewer than the 4N candidates remain
    try:
        points, _ = trimesh.sample.sample_surface_even(mesh, int(4 * n_points), radius=radius, seed=seed)
    finally:
        log.setLevel(level)
    return np.asarray(points[:n_points], dtype=np.float64)


def power_operator(vertices: np.ndarray, faces: np.ndarray, n_points: int = DEFAULT_POINTS,
                   spacing: float = 0.5, seed: int = 0, n_neighbors: int = 30):
    """(L, M, points): the point-cloud Laplacian and mass of even samples of the mesh."""
    import robust_laplacian

    points = sample_even_points(vertices, faces, n_points, spacing, seed)
    stiffness, mass = robust_laplacian.point_cloud_laplacian(points, n_neighbors=n_neighbors)
    return sp.csc_matrix(stiffness), sp.csc_matrix(mass), points
