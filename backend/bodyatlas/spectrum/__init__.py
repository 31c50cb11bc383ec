"""Spectral shape descriptors: mesh operators (mds, lbo, power) and the eigen solver.

    spectrum(vertices, faces, operator="mds", k=300) -> SpectrumResult
    batch_spectra(vertices_stack, faces, operator="mds", k=300) -> (n, k) array
    PopulationSolver(faces, operator, k).solve(vertices) -> SpectrumResult (one body at a time)

A spectrum is the k smallest eigenvalues of the operator's generalised problem
A f = λ B f with the zero modes (one per connected component: the template has four,
body, teeth/tongue and two eyes) dropped. Eigenvalues are in the body's own units
(1/mm² for lbo and power, 1/mm for mds); `normalize_area=True` makes them
scale-free: λ·S for lbo and power, λ·√S for mds (S = total surface area).
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context

import numpy as np

from bodyatlas.spectrum.lbo import lbo_operator
from bodyatlas.geometry import mesh_edges
from bodyatlas.spectrum.mds import mds_operator
from bodyatlas.spectrum.meshcheck import check_faces, check_mesh, check_vertices, degenerate_faces
from bodyatlas.spectrum.power import DEFAULT_POINTS, power_operator
from bodyatlas.spectrum.solver import (can_fork_workers, default_jobs, smallest_eigenvalues, spectral_scale,
                                       zero_mode_count)
from bodyatlas.errors import InputError

Progress = Callable[[float, str], None]  # progress(fraction 0-1, message), as in fitting and sizing

OPERATORS = ("mds", "lbo", "power")
MAX_K = 500

__all__ = ["OPERATORS", "PopulationSolver", "SpectrumResult", "batch_spectra", "operator_matrices", "spectrum"]


@dataclass
class SpectrumResult:
    operator: str
    k: int
    eigenvalues: np.ndarray  # (k,), zero modes dropped, ascending
    n_vertices: int  # vertices (lbo, mds) or sample points (power) of the operator
    n_components: int  # zero modes dropped
    seconds: float
    normalized_area: bool = False
    changes: tuple[str, ...] = ()  # repairs made to the input mesh

    def to_json(self) -> dict:
        return {"operator": self.operator, "k": self.k, "eigenvalues": [float(x) for x in self.eigenvalues],
                "n_vertices": int(self.n_vertices), "n_components": int(self.n_components),
                "seconds": round(float(self.seconds), 4)}


def surface_area(vertices: np.ndarray, faces: np.ndarray) -> float:
    t = vertices[faces]
    return float(0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1).sum())


def _check_request(operator: str, k: int) -> None:
    if operator not in OPERATORS:
        raise InputError(f"operator must be one of {', '.join(OPERATORS)}, got {operator!r}")
    if not isinstance(k, (int, np.integer)) or not 1 <= k <= MAX_K:
        raise InputError(f"k must be an integer between 1 and {MAX_K}, got {k!r}")


def operator_matrices(vertices, faces, operator: str = "mds", *, mass: str = "voronoi",
                      n_points: int = DEFAULT_POINTS, seed: int = 0, edges=None):
    """(A, B) of the operator on a checked mesh (see the operator modules for the formulas)."""
    if operator == "mds":
        return mds_operator(vertices, faces, edges)
    if operator == "lbo":
        return lbo_operator(vertices, faces, mass)
    if operator == "power":
        a, b, _ = power_operator(vertices, faces, n_points=n_points, seed=seed)
        return a, b
    raise InputError(f"operator must be one of {', '.join(OPERATORS)}, got {operator!r}")


def _area_factor(operator: str, area: float) -> float:
    # λ scales like 1/length² (lbo, power) or 1/length (mds)
    return float(np.sqrt(area)) if operator == "mds" else area


def spectrum(vertices, faces, operator: str = "mds", k: int = 300, normalize_area: bool = False, *,
             mass: str = "voronoi", n_points: int = DEFAULT_POINTS, seed: int = 0,
             n_jobs: int | None = None, repair: bool = True) -> SpectrumResult:
    """The first `k` non-zero eigenvalues of `operator` on a triangle mesh.

    `mass` (lbo only): "voronoi" (Meyer et al. 2002), "lumped" or "consistent" (LaPy's
    two linear-FEM masses). `n_points`, `seed` (power only): sample count and seed.
    Bad meshes are refused or repaired with a warning (`bodyatlas.spectrum.meshcheck`).
    """
    t0 = time.perf_counter()
    _check_request(operator, k)
    mesh = check_mesh(vertices, faces, repair=repair)
    a, b = operator_matrices(mesh.vertices, mesh.faces, operator, mass=mass, n_points=n_points, seed=seed)
    n_zero = zero_mode_count(a)
    if k + n_zero >= a.shape[0] - 1:
        raise InputError(f"k = {k} is too large for an operator of size {a.shape[0]} with {n_zero} components")
    values = smallest_eigenvalues(a, b, k + n_zero, n_jobs=n_jobs).eigenvalues
    _check_zero_modes(values, n_zero, a, b)
    values = values[n_zero:]
    if normalize_area:
        values = values * _area_factor(operator, surface_area(mesh.vertices, mesh.faces))
    return SpectrumResult(operator, int(k), values, a.shape[0], n_zero, time.perf_counter() - t0,
                          bool(normalize_area), tuple(mesh.changes))


def _check_zero_modes(values: np.ndarray, n_zero: int, a, b) -> None:
    # the null space must be exactly the components; a larger one means a broken operator
    scale = abs(values[n_zero]) if len(values) > n_zero else spectral_scale(a, b)
    if n_zero and np.max(np.abs(values[:n_zero])) > 1e-6 * scale:
        warnings.warn(f"the {n_zero} zero modes are not numerically zero (max {np.max(np.abs(values[:n_zero])):.3g})",
                      stacklevel=3)


# -- many bodies of one topology -------------------------------------------------------

class PopulationSolver:
    """Spectra of a stream of bodies that share one triangle list (a dataset's bodies).

    Work shared across bodies: the topology is checked once; the edge list and the
    number of zero modes (components) are computed once; the solver's symbolic
    factorisation (QDLDL's ordering and elimination tree, `solver.factorize`) is computed
    once per process for the pattern every body and shift shares; and the last body's
    spectrum, rescaled by trace(A)/trace(B), places every cut point (and so slice) of the next body at once
    (no sequential first slice that measures the eigenvalue density). A body with
    degenerate triangles is refused, as in `batch_spectra` (its spectrum is undefined).

        ps = PopulationSolver(faces, "lbo", k=300, mass="lumped")
        values = [ps.eigenvalues(v) for v in bodies]
    """

    def __init__(self, faces, operator: str = "mds", k: int = 300, normalize_area: bool = False, *,
                 mass: str = "voronoi", n_points: int = DEFAULT_POINTS, seed: int = 0, n_jobs: int | None = 1):
        _check_request(operator, k)
        self.faces = np.asarray(faces)
        self.operator, self.k, self.normalize_area = operator, int(k), bool(normalize_area)
        self.mass, self.n_points, self.seed, self.n_jobs = mass, n_points, seed, n_jobs
        self.edges = None
        self.n_vertices = 0
        self.n_zero: int | None = None
        self.reference: np.ndarray | None = None  # the last body's spectrum, zero modes included
        self.reference_scale = 1.0

    def _prime(self, vertices: np.ndarray) -> None:
        f = check_faces(self.faces, len(vertices))
        first = check_mesh(vertices, f, repair=False)  # the topology must be clean as it is
        self.faces = first.faces
        self.edges = mesh_edges(first.faces)
        self.n_vertices = len(vertices)

    def eigenvalues(self, vertices) -> np.ndarray:
        """(k,) the body's first k non-zero eigenvalues (area-normalised if asked)."""
        return self.solve(vertices).eigenvalues

    def solve(self, vertices) -> SpectrumResult:
        t0 = time.perf_counter()
        v = check_vertices(vertices)
        if self.edges is None:
            self._prime(v)
        if len(v) != self.n_vertices:
            raise InputError(f"a body has {len(v)} vertices, the population's first body had {self.n_vertices}")
        if degenerate_faces(v, self.faces).any():
            raise InputError("a body has degenerate triangles (zero area): its spectrum is undefined")
        a, b = operator_matrices(v, self.faces, self.operator, mass=self.mass, n_points=self.n_points,
                                 seed=self.seed, edges=self.edges)
        n_zero = self.n_zero if self.n_zero is not None and self.operator != "power" else zero_mode_count(a)
        if self.n_zero is None:
            self.n_zero = n_zero
            if self.k + n_zero >= a.shape[0] - 1:
                raise InputError(f"k = {self.k} is too large for an operator of size {a.shape[0]} "
                                 f"with {n_zero} components")
        scale = spectral_scale(a, b)
        ref = None if self.reference is None else self.reference * (scale / self.reference_scale)
        values = smallest_eigenvalues(a, b, self.k + n_zero, n_jobs=self.n_jobs, reference=ref).eigenvalues
        self.reference, self.reference_scale = values, scale
        values = values[n_zero:]
        if self.normalize_area:
            values = values * _area_factor(self.operator, surface_area(v, self.faces))
        return SpectrumResult(self.operator, self.k, values, a.shape[0], n_zero, time.perf_counter() - t0,
                              self.normalize_area)


_POOL_SOLVER: PopulationSolver | None = None  # the primed solver a forked worker inherits


def _pool_body(vertices):
    return _POOL_SOLVER.eigenvalues(vertices)


def batch_spectra(vertices_stack, faces, operator: str = "mds", k: int = 300, normalize_area: bool = False, *,
                  mass: str = "voronoi", n_points: int = DEFAULT_POINTS, seed: int = 0,
                  n_jobs: int | None = None, progress: Progress | None = None) -> np.ndarray:
    """(n, k) spectra of n bodies (n, V, 3) that share one triangle list `faces`.

    The bodies go through one `PopulationSolver`: the first body is solved with all
    `n_jobs` processes (its slices in parallel), then the primed solver (topology checked,
    edges, zero modes, the symbolic factorisation and the first spectrum as reference) is
    inherited by `n_jobs` forked workers, each solving one body at a time.
    `progress(fraction, message)` is told i/n after each of the n bodies (in order).
    """
    global _POOL_SOLVER
    _check_request(operator, k)
    stack = np.asarray(vertices_stack, dtype=np.float64)
    if stack.ndim != 3 or stack.shape[2] != 3:
        raise InputError(f"vertices_stack must be an (n, V, 3) array, got shape {stack.shape}")
    if len(stack) == 0:
        return np.empty((0, k))
    f = check_faces(faces, stack.shape[1])
    n_jobs = n_jobs or default_jobs()
    solver = PopulationSolver(f, operator, k, normalize_area, mass=mass, n_points=n_points, seed=seed,
                              n_jobs=n_jobs)
    out = np.empty((len(stack), k))
    n = len(stack)

    def done(i: int) -> None:
        if progress is not None:
            progress((i + 1) / n, f"{i + 1} of {n} bodies")

    out[0] = solver.eigenvalues(stack[0])
    done(0)
    solver.n_jobs = 1  # from here on, parallel across bodies
    if n_jobs <= 1 or n <= 2 or not can_fork_workers():
        for i in range(1, n):
            out[i] = solver.eigenvalues(stack[i])
            done(i)
    else:
        _POOL_SOLVER = solver
        try:
            with ProcessPoolExecutor(n_jobs, mp_context=get_context("fork")) as pool:
                for i, r in enumerate(pool.map(_pool_body, stack[1:], chunksize=1), start=1):
                    out[i] = r
                    done(i)
        finally:
            _POOL_SOLVER = None
    return out
