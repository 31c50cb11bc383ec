"""The k smallest eigenvalues of a generalised problem A x = λ B x, by counted spectrum slicing.

A (stiffness) is symmetric positive semi-definite, B (mass) symmetric positive definite.
Around a shift σ, shift-invert Lanczos (ARPACK through `scipy.sparse.linalg.eigsh`,
with a sparse LDLᵀ factorisation of A − σB) finds the m eigenvalues nearest σ, because the
eigenvalues of (A − σB)⁻¹B are θ = 1/(λ − σ).

Counted slices (the default, `_counted`): Sylvester's law of inertia counts the eigenvalues
below any cut c that is not one of them: A − cB = P L D Lᵀ Pᵀ gives ν(D) = #{λ < c}
(ν: negative entries of D; B ≻ 0, so A − cB ≺ 0 on exactly the span of the eigenvectors with
λ < c). One LDLᵀ factorisation per cut (about 1/20 of a slice's Lanczos work) thus gives the
exact number m_j = ν(c_{j+1}) − ν(c_j) of eigenvalues between two cuts, and one shift-invert
solve at the interval's midpoint asks for exactly m_j: the m_j values nearest the midpoint are
the interval's. Every interval is proven complete (copies of repeated eigenvalues included)
when the values found inside it number m_j; the slices need no overlap, and Lanczos runs
only to tol = 1e-8 (`COUNTED_TOL`; eigenvalue errors are about the square of it: ~1e-13
against LaPy), because a copy it misses leaves the count short and that slice is re-solved at
tol = 0 with a few more values. Cuts are placed about `slice_size` values apart, in the
widest gaps of a predicted spectrum: a previous body's (a population), or the first slice's
values extrapolated at their density (Weyl's law: the counting function of a surface
Laplacian grows about linearly); a short prediction adds cuts, a long interval is split.

Overlapping slices (the fallback, when a count still disagrees): a slice of m values
certifies the open interval (σ − r, σ + r), r = max |λ − σ| over the values found; slices are
placed so that their certified intervals overlap and merged at a cut point inside each
overlap (`merge_slices`), ARPACK at machine precision (`DEFAULT_TOL` = 0), and one more count
at a cut just above the k-th value proves completeness (`inertia_check`; on a mismatch the
slices are re-solved with more Lanczos vectors, and if the count still disagrees an
`IncompleteSpectrumError` is raised: an incomplete spectrum is never returned).

Why slicing is faster than one k-eigenvalue solve: the Lanczos work of one slice grows like
n·m² (orthogonalisation against the m-dimensional basis, restarts), so s slices of
m = k/s values do about 1/s of that work, and they are independent (parallel). Only
eigenvalues are computed (no Ritz vectors).

Factorisation: QDLDL (the `qdldl` package, AMD ordering, LDLᵀ without pivoting, which
suits the shifted Laplacians here; residuals are checked). Its symbolic analysis (ordering,
elimination tree, the pattern of L) depends only on the sparsity pattern, which every
shift and every body of one topology share: it is computed once per pattern and process
(`factorize`) and each new A − σB only refactorises numerically (`update`), about
4x cheaper than a SuperLU factorisation; its solves are about 2x faster too.
"""

from __future__ import annotations

import os
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import current_process, get_context

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import LinearOperator, eigsh, splu
from threadpoolctl import threadpool_limits

from bodyatlas.errors import InputError

DEFAULT_SLICE_SIZE = 30  # QDLDL factorisations are cheap: smaller slices, less Lanczos work (measured 30 < 50 < 80)
# ARPACK to machine precision: a looser tol (1e-9: 15-20% fewer solves) stops before single-vector
# Lanczos has found every copy of an exact multiplet (measured: a sphere's triple 19.48 lost a copy)
DEFAULT_TOL = 0.0
_SYMBOLIC: dict[tuple, object] = {}  # one QDLDL analysis per sparsity pattern, per process


@dataclass(frozen=True)
class Slice:
    """The eigenvalues nearest one shift and the open interval they certify."""

    shift: float
    eigenvalues: np.ndarray  # sorted
    lo: float  # every eigenvalue in (lo, hi) is in `eigenvalues`
    hi: float
    seconds: float


class IncompleteSpectrumError(RuntimeError):
    """The inertia count disagrees with the eigenvalues found: some are missing (or doubled)."""


@dataclass(frozen=True)
class InertiaCheck:
    """ν(A − cB) (the eigenvalues below `cut`, by Sylvester) against the values found below it."""

    cut: float
    found: int  # values found below `cut`
    expected: int  # negative pivots of the LDLᵀ factorisation of A − cB

    @property
    def ok(self) -> bool:
        return self.found == self.expected


@dataclass
class Solution:
    eigenvalues: np.ndarray  # the smallest `k` (sorted, zero modes included)
    slices: list[Slice] = field(default_factory=list)
    seconds: float = 0.0
    check: InertiaCheck | None = None  # the count that proves no value below check.cut is missing
    check_seconds: float = 0.0

    @property
    def shifts(self) -> list[float]:
        return [s.shift for s in self.slices]


def zero_mode_count(stiffness: sp.spmatrix) -> int:
    """Dimension of the null space of a graph Laplacian: its number of connected components."""
    a = sp.csr_matrix(stiffness, copy=True)
    a.setdiag(0)
    a.eliminate_zeros()
    return int(connected_components(a, directed=False)[0])


def spectral_scale(stiffness: sp.spmatrix, mass: sp.spmatrix) -> float:
    """trace(A)/trace(B): the order of magnitude of the operator's eigenvalues (sets tolerances)."""
    return float(stiffness.diagonal().sum() / mass.diagonal().sum())


def solve_slice(stiffness, mass, shift: float, m: int, tol: float = DEFAULT_TOL) -> Slice:
    """The `m` eigenvalues of A x = λ B x nearest `shift` (shift-invert Lanczos, values only)."""
    t0 = time.perf_counter()
    # Lanczos' BLAS calls are small: threads only add overhead (parallelism is across slices)
    with threadpool_limits(1):
        ev = _nearest_eigenvalues(stiffness, mass, shift, m, tol)
    r = float(np.max(np.abs(ev - shift)))
    # strictly inside the radius: a multiplet cut at the edge is not certified
    margin = r * 1e-9 + 1e-15 * max(abs(shift), r)
    return Slice(float(shift), ev, float(shift - r + margin), float(shift + r - margin),
                 time.perf_counter() - t0)


def _pattern_key(m: sp.csc_matrix) -> tuple:
    # per thread too: a solver holds one numeric factorisation at a time
    return (threading.get_ident(), m.shape[0], m.nnz, hash(m.indptr.tobytes()), hash(m.indices.tobytes()))


def factorize(matrix) -> object:
    """A solver for `matrix` (symmetric), with `.solve(b)`: QDLDL, reusing the symbolic analysis.

    The analysis of a pattern seen before in this process is reused (only the numeric
    factorisation is redone): the returned QDLDL solver is valid until the next
    `factorize` call of the same pattern in this thread. Falls back to SuperLU where QDLDL
    is not installed or its solution is inaccurate (a tiny pivot: LDLᵀ without pivoting on
    an indefinite matrix).
    """
    m = sp.csc_matrix(matrix)
    m.sort_indices()
    try:
        import qdldl
    except ImportError:  # an optional speed-up: SuperLU gives the same values
        return splu(m)
    key = _pattern_key(m)
    cached = _SYMBOLIC.get(key)
    if cached is None:  # the upper triangle's entries of this pattern (QDLDL reads only those)
        cols = np.repeat(np.arange(m.shape[0]), np.diff(m.indptr))
        upper = m.indices <= cols
        indptr = np.concatenate([[0], np.cumsum(np.bincount(cols[upper], minlength=m.shape[0]))]).astype(m.indptr.dtype)
        cached = (None, upper, m.indices[upper], indptr)
    solver, upper, indices, indptr = cached
    triu = sp.csc_matrix((m.data[upper], indices, indptr), shape=m.shape)
    probe = np.cos(np.arange(m.shape[0]) * 0.618) + 0.5
    try:
        if solver is None:
            solver = qdldl.Solver(triu, upper=True)
            if len(_SYMBOLIC) > 8:  # bounded: a process sees one or two topologies
                _SYMBOLIC.clear()
            _SYMBOLIC[key] = (solver, upper, indices, indptr)
        else:
            solver.update(triu, upper=True)
        x = solver.solve(probe)
    except (RuntimeError, ValueError):  # a zero pivot, or a pattern QDLDL cannot order
        _SYMBOLIC.pop(key, None)
        return splu(m)
    residual = np.abs(m @ x - probe).max() / (np.abs(m.data).max() * np.abs(x).max() + np.abs(probe).max())
    if not np.isfinite(residual) or residual > 1e-10:
        _SYMBOLIC.pop(key, None)
        return splu(m)
    return solver


def negative_count(stiffness, mass, cut: float) -> int:
    """ν(A − cB): the negative pivots of an LDLᵀ factorisation = #{λ < cut} (Sylvester's law of inertia).

    QDLDL's D (`factors()`), the same symbolic analysis as the slices; where QDLDL is not
    usable, SuperLU in symmetric mode (no row pivoting: U's diagonal is D).
    """
    m = sp.csc_matrix(stiffness - cut * sp.csc_matrix(mass))
    solver = factorize(m)
    if hasattr(solver, "factors"):
        return int(np.count_nonzero(solver.factors()[1] < 0))
    m.sort_indices()
    lu = splu(m, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    if not np.array_equal(lu.perm_r, lu.perm_c):
        raise IncompleteSpectrumError(f"no symmetric factorisation of A - {cut:g} B to count its inertia")
    return int(np.count_nonzero(lu.U.diagonal() < 0))


def check_cut(values: np.ndarray, k: int, top: float = np.inf) -> float:
    """A cut point just above the k-th value of `values` (sorted) and past every copy of it.

    Values closer than 1e-6 (relative) are taken as copies of one eigenvalue; the cut is
    the midpoint to the next distinct value found, or, beyond the last one, a quarter of
    the mean spacing above it (capped by `top`, the end of the certified range): far
    enough from any eigenvalue for a stable factorisation.
    """
    v = np.sort(np.asarray(values, dtype=float))
    scale = max(float(np.max(np.abs(v))), 1e-300)
    j = k - 1
    while j + 1 < len(v) and v[j + 1] - v[j] <= 1e-6 * scale:
        j += 1
    if j + 1 < len(v):
        return float(0.5 * (v[j] + v[j + 1]))
    spacing = (v[-1] - v[0]) / max(len(v) - 1, 1)
    cut = v[-1] + 0.25 * spacing
    return float(min(cut, 0.5 * (v[-1] + top))) if top > v[-1] else float(cut)


def inertia_check(stiffness, mass, values: np.ndarray, k: int, top: float = np.inf) -> InertiaCheck:
    """Sylvester's count at `check_cut(values, k)`: `.ok` proves every eigenvalue below the cut is in `values`."""
    cut = check_cut(values, k, top)
    with threadpool_limits(1):
        expected = negative_count(stiffness, mass, cut)
    return InertiaCheck(cut, int(np.count_nonzero(np.asarray(values) < cut)), expected)


def _nearest_eigenvalues(stiffness, mass, shift: float, m: int, tol: float) -> np.ndarray:
    a = sp.csc_matrix(stiffness)
    b = sp.csc_matrix(mass)
    n = a.shape[0]
    # B's pattern is diagonal or A's: every shift and body of a topology shares one pattern
    lu = factorize(a - shift * b)
    op_inv = LinearOperator((n, n), matvec=lu.solve, dtype=np.float64)
    # a fixed start vector makes results reproducible run to run
    v0 = np.cos(np.arange(n) * 0.7548776662466927) + 1.5
    ev = eigsh(a, k=m, M=_mass_operator(b), sigma=shift, OPinv=op_inv, which="LM", tol=tol,
               return_eigenvectors=False, v0=v0)
    return np.sort(ev.real)


def _mass_operator(b: sp.csc_matrix):
    """B itself, or for a diagonal (lumped) B the elementwise product d * x (no sparse matvec per step)."""
    n = b.shape[0]
    if b.nnz != n or not (np.array_equal(b.indices, np.arange(n)) and np.array_equal(b.indptr, np.arange(n + 1))):
        return b
    d = b.diagonal()
    return LinearOperator(b.shape, matvec=lambda x: d * x.ravel(), dtype=np.float64)


def _solve_slice_args(args):
    return solve_slice(*args)


def can_fork_workers() -> bool:
    """False inside a daemonic process (e.g. a Celery prefork worker), which may not have children."""
    return not current_process().daemon


def default_jobs() -> int:
    """Worker processes to use: the CPUs available (at most 2), 1 where children are not allowed."""
    return min(2, len(os.sched_getaffinity(0))) if can_fork_workers() else 1


def _executor(n_jobs: int):
    if n_jobs <= 1 or not can_fork_workers():
        return None
    # fork: the matrices are small to pickle and workers start in milliseconds
    return ProcessPoolExecutor(max_workers=n_jobs, mp_context=get_context("fork"))


def _run(jobs, pool):
    if pool is None or len(jobs) == 1:
        return [solve_slice(*j) for j in jobs]
    return list(pool.map(_solve_slice_args, jobs))


def merge_slices(slices: list[Slice], floor: float = -np.inf) -> tuple[np.ndarray, list[tuple[float, float]]]:
    """Eigenvalues certified by the union of slices, each counted once; and the gaps left.

    `floor`: a lower bound of the spectrum (below the smallest eigenvalue); the lowest slice
    must certify down to it, else (floor, its lower end) is a gap and nothing is returned
    (a slice placed from another body's spectrum may start above this body's first values).

    Slices are sorted by shift; between two overlapping neighbours the cut is placed in
    the widest gap between eigenvalues of their overlap, so that one eigenvalue found by
    both (with rounding differences) falls on one side only.
    Returns the merged values (those below the first gap) and the uncovered intervals.
    """
    slices = sorted(slices, key=lambda s: s.shift)
    if slices and slices[0].lo > floor:
        return np.empty(0), [(floor, slices[0].lo)]
    values: list[np.ndarray] = []
    gaps: list[tuple[float, float]] = []
    lower = -np.inf
    for i, s in enumerate(slices):
        upper = s.hi
        if i + 1 < len(slices):
            nxt = slices[i + 1]
            if nxt.lo > s.hi:  # touching at a counted cut is no gap
                gaps.append((s.hi, nxt.lo))
            else:
                lo_o, hi_o = max(nxt.lo, lower), s.hi
                inside = np.concatenate([[lo_o], s.eigenvalues[(s.eigenvalues > lo_o) & (s.eigenvalues < hi_o)], [hi_o]])
                j = int(np.argmax(np.diff(inside)))
                upper = 0.5 * (inside[j] + inside[j + 1])
        sel = s.eigenvalues[(s.eigenvalues >= lower) & (s.eigenvalues < upper)]
        values.append(sel)
        if gaps:
            break
        lower = upper
    return np.concatenate(values) if values else np.empty(0), gaps


def _first_shift(stiffness, mass) -> float:
    # below 0 so A − σB is positive definite; small against the spectrum's scale
    return -1e-4 * spectral_scale(stiffness, mass) / 1e3


def plan_shifts(reference: np.ndarray, k: int, slice_size: int, overlap: float = 0.2,
                multiple_of: int = 1) -> list[float]:
    """Shifts that cover the first `k` values of a spectrum like `reference` (sorted).

    Each slice of `slice_size` values is centred so that neighbours share about
    `overlap` of their values; beyond `reference`, its last density is extrapolated.
    The count is padded up to a multiple of `multiple_of` (the parallel workers): a
    slice beyond k is free in wall time and spares a round when the estimate is short.
    """
    ref = np.sort(np.asarray(reference, dtype=float))
    step = max(1, int(round(slice_size * (1 - overlap))))
    half = slice_size // 2
    tail = ref[-min(len(ref), max(4, slice_size)):]
    slope = (tail[-1] - tail[0]) / max(len(tail) - 1, 1)

    def value_at(i: float) -> float:
        if i < len(ref):
            return float(np.interp(i, np.arange(len(ref)), ref))
        return float(ref[-1] + (i - len(ref) + 1) * slope)

    shifts = []
    centre = half
    while True:
        shifts.append(value_at(centre))
        if centre + half >= k + slice_size * overlap * 0.5 and len(shifts) % multiple_of == 0:
            break
        centre += step
    return shifts


COUNTED_TOL = 1e-8  # counted slices: a copy Lanczos missed shows as a count mismatch and is re-solved at tol 0
COUNTED_MARGIN = 4  # values a counted slice's re-solve asks for beyond its count


def place_cuts(reference: np.ndarray, start: int, k: int, slice_size: int) -> list[float]:
    """Cut points for counted slices, about `slice_size` values of `reference` apart.

    `reference` (sorted) predicts the spectrum; from its index `start` on, a cut goes every
    `slice_size` values, at the widest relative gap of the prediction within a quarter
    slice of that index (a cut far from any eigenvalue: the slice's edge values converge
    fast), beyond the prediction at the extrapolated value; the last cut lies a little
    past the k-th value (2%: the prediction of another body is not exact).
    """
    ref = np.sort(np.asarray(reference, dtype=float))
    value_at = _extrapolation(ref, slice_size)
    end = k + max(2, k // 50)
    half_window = max(1, slice_size // 4)
    cuts, i = [], start
    while i < end:
        j = min(i + slice_size, end)  # the cut's nominal count: values below it
        lo, hi = max(j - 1 - half_window, i), min(j - 1 + half_window, len(ref) - 2)
        if j == end:
            lo = max(lo, end - 1)
        if lo > hi:  # beyond the prediction: no gaps known
            cuts.append(value_at(j - 0.5))
            i = j
            continue
        g = np.arange(lo, hi + 1)
        rel_gap = (ref[g + 1] - ref[g]) / np.maximum(np.abs(ref[g + 1]), 1e-300)
        best = int(g[np.argmax(rel_gap)])
        cuts.append(float(0.5 * (ref[best] + ref[best + 1])))
        i = best + 1
    return cuts


def _extrapolation(ref: np.ndarray, slice_size: int):
    """i -> the i-th value of a spectrum like `ref` (interpolated; beyond it, its last density)."""
    tail = ref[-min(len(ref), max(4, slice_size)):]
    slope = (tail[-1] - tail[0]) / max(len(tail) - 1, 1)

    def value_at(i: float) -> float:
        if i <= len(ref) - 1:
            return float(np.interp(i, np.arange(len(ref)), ref))
        return float(ref[-1] + (i - len(ref) + 1) * slope)

    return value_at


def _counts(stiffness, mass, cuts: list[float], counts: dict, k: int, slice_size: int, floor: float) -> dict:
    """ν(A − cB) at every cut; cuts added until the top one counts k, intervals of over 1.6 slices split."""
    for c in cuts:
        if c not in counts:
            counts[c] = negative_count(stiffness, mass, c)
    for _ in range(4 * (k // max(slice_size, 1) + 4)):
        cs = sorted(counts)
        top = cs[-1]
        if counts[top] < k:  # the prediction was short: one more cut at the density counted so far
            density = max(counts[top], 1) / (top - floor)
            want = min(k + max(2, k // 50), counts[top] + slice_size) - counts[top]
            new = top + want / density
            counts[new] = negative_count(stiffness, mass, new)
            continue
        big = [(lo, hi) for lo, hi in zip(cs, cs[1:]) if counts[hi] - counts[lo] > 1.6 * slice_size]
        if not big:
            break
        for lo, hi in big:
            parts = int(np.ceil((counts[hi] - counts[lo]) / slice_size))
            for c in np.linspace(lo, hi, parts + 1)[1:-1]:
                counts[float(c)] = negative_count(stiffness, mass, float(c))
    return counts


def solve_counted(stiffness, mass, lo: float, hi: float, shift: float, m: int, tol: float) -> Slice:
    """The eigenvalues in (lo, hi), an interval holding `m` of them (counted), by one shift-invert solve.

    The m values nearest the midpoint `shift` are exactly those in the interval; values
    found outside it (a missed copy of a multiplet) leave fewer than m inside: the caller
    compares the count and re-solves.
    """
    t0 = time.perf_counter()
    n = stiffness.shape[0]
    with threadpool_limits(1):
        ev = _nearest_eigenvalues(stiffness, mass, shift, min(m, n - 2), tol)
    return Slice(float(shift), ev[(ev > lo) & (ev < hi)], float(lo), float(hi), time.perf_counter() - t0)


def _solve_counted_args(args):
    return solve_counted(*args)


def _counted(stiffness, mass, k: int, slice_size: int, tol: float, pool, reference, t0: float) -> Solution | None:
    """Counted spectrum slicing: slices between cut points whose eigenvalue counts are known (Sylvester).

    ν(A − cB) at each cut c (one LDLᵀ factorisation, ~1/20 of a slice's Lanczos work) gives the
    exact number of eigenvalues between two cuts; one shift-invert solve at the interval's
    midpoint asks for exactly that many (the nearest ones are the interval's), so the slices
    need no overlap and every interval is proven complete when its count of values found
    agrees. The lowest interval starts at the first shift (below 0) and is solved there.
    None when a count still disagrees after a re-solve at tol 0 (the caller then slices
    with overlaps).
    """
    a, b = sp.csc_matrix(stiffness), sp.csc_matrix(mass)
    floor = _first_shift(a, b)
    counts = {floor: 0}
    c0 = time.perf_counter()
    done: list[Slice] = []
    if reference is not None and len(reference) >= 8:
        cuts = place_cuts(reference, 0, k, slice_size)
    else:
        first = solve_slice(a, b, floor, slice_size, tol)
        ev = first.eigenvalues[first.eigenvalues < first.hi]
        upper = ev[len(ev) // 2:]  # the first cut in the widest relative gap of the upper half
        if len(upper) < 2:
            return None
        g = int(np.argmax(np.diff(upper) / np.maximum(np.abs(upper[1:]), 1e-300)))
        c1 = float(0.5 * (upper[g] + upper[g + 1]))
        counts[c1] = negative_count(a, b, c1)
        if counts[c1] != np.count_nonzero(ev < c1):  # a copy missed (the zero modes): once more at tol 0
            first = solve_slice(a, b, floor, slice_size, 0.0)
            ev = first.eigenvalues[first.eigenvalues < first.hi]
            if counts[c1] != np.count_nonzero(ev < c1):
                return None
        done.append(Slice(floor, ev[ev < c1], floor, c1, first.seconds))
        cuts = [c1] + place_cuts(ev, counts[c1], k, slice_size)
    counts = _counts(a, b, cuts, counts, k, slice_size, floor)
    keep = [floor]
    for c in sorted(counts)[1:]:
        if counts[c] > counts[keep[-1]]:  # empty intervals merged
            keep.append(c)
        if counts[c] >= k:
            break
    t_count = time.perf_counter() - c0
    solved = {s.lo for s in done}
    jobs = [(a, b, lo, hi, floor if lo == floor else 0.5 * (lo + hi), counts[hi] - counts[lo], tol)
            for lo, hi in zip(keep, keep[1:]) if lo not in solved]
    results = list(pool.map(_solve_counted_args, jobs)) if pool is not None and len(jobs) > 1 else \
        [solve_counted(*j) for j in jobs]
    slices = sorted(done + results, key=lambda s: s.lo)
    for i, s in enumerate(slices):
        want = counts[s.hi] - counts[s.lo]
        if len(s.eigenvalues) != want:  # re-solved once, to machine precision with a few more values
            m = min(want + COUNTED_MARGIN, a.shape[0] - 2)
            slices[i] = s = solve_counted(a, b, s.lo, s.hi, s.shift, m, 0.0)
        if len(s.eigenvalues) != want:
            return None
    values = np.concatenate([s.eigenvalues for s in slices])
    top = keep[-1]
    check = InertiaCheck(float(top), int(np.count_nonzero(values < top)), int(counts[top]))
    return Solution(values[:k], slices, time.perf_counter() - t0, check, t_count)


def smallest_eigenvalues(stiffness, mass, k: int, *, slice_size: int = DEFAULT_SLICE_SIZE,
                         n_jobs: int | None = None, reference: np.ndarray | None = None,
                         tol: float | None = None, max_rounds: int = 8,
                         counted: bool = True) -> Solution:
    """The `k` smallest eigenvalues of A x = λ B x (zero modes included), sorted.

    `reference`: the sorted spectrum of a similar operator (e.g. another body of the
    same topology) used to place all slices at once; without it a first slice near 0
    measures the eigenvalue density. `n_jobs` parallel worker processes (default: the
    CPUs available, at most 2 on this project's machines).
    """
    t0 = time.perf_counter()
    n = stiffness.shape[0]
    if not 1 <= k < n - 1:
        raise InputError(f"k must be between 1 and {n - 2} for an operator of size {n}, got {k}")
    n_jobs = n_jobs or default_jobs()
    # one shift-invert solve is best when the slices would not be much smaller than k
    if k <= 1.5 * slice_size or k + slice_size >= n - 2:
        # two values beyond k: the inertia check's cut can then sit between values found
        tol = DEFAULT_TOL if tol is None else tol
        slices = [solve_slice(stiffness, mass, _first_shift(stiffness, mass), min(k + 2, n - 2), tol)]
        return _proven(stiffness, mass, slices, k, tol, None, t0)
    slices: list[Slice] = []
    pool = _executor(n_jobs)
    try:
        if counted:
            sol = _counted(stiffness, mass, k, slice_size, COUNTED_TOL if tol is None else tol, pool, reference, t0)
            if sol is not None:
                return sol
        tol = DEFAULT_TOL if tol is None else tol
        if reference is None or len(reference) < 8:
            first = solve_slice(stiffness, mass, _first_shift(stiffness, mass), slice_size, tol)
            slices.append(first)
            # the first slice is done: pad the rest to whole rounds of the workers
            shifts = plan_shifts(first.eigenvalues, k, slice_size)[1:]
            while len(shifts) % n_jobs:
                shifts.append(2 * shifts[-1] - shifts[-2] if len(shifts) > 1 else 2 * shifts[-1])
        else:
            shifts = plan_shifts(reference, k, slice_size, multiple_of=n_jobs)
        floor = _first_shift(stiffness, mass)  # A is PSD: every eigenvalue is above this shift
        for _ in range(max_rounds):
            slices += _run([(stiffness, mass, s, slice_size, tol) for s in shifts], pool)
            values, gaps = merge_slices(slices, floor)
            if len(values) >= k and not (gaps and gaps[0][0] < values[k - 1]):
                break
            if gaps:
                # a slice centred in each gap (rare: the density estimate was off); below the
                # lowest slice, one at the first shift, which certifies down past 0
                shifts = [floor if lo == floor else 0.5 * (lo + hi) for lo, hi in gaps]
            else:
                # not far enough: continue above the last certified value
                top = max(slices, key=lambda s: s.hi)
                width = top.hi - top.shift
                shifts = [top.hi + width * 0.8 * (i + 1) for i in range(max(1, n_jobs))]
        else:
            raise RuntimeError(f"spectrum slicing did not cover {k} eigenvalues in {max_rounds} rounds")
        return _proven(stiffness, mass, slices, k, tol, pool, t0, floor)
    finally:
        if pool is not None:
            pool.shutdown()


def _values(slices: list[Slice], floor: float | None) -> tuple[np.ndarray, float]:
    """The values found and the top of the range they cover (one slice: all of its values)."""
    if len(slices) == 1:
        return slices[0].eigenvalues, np.inf
    values, gaps = merge_slices(slices, floor if floor is not None else -np.inf)
    top = gaps[0][0] if gaps else max(s.hi for s in slices)
    return values, top


def _proven(stiffness, mass, slices: list[Slice], k: int, tol: float, pool, t0: float,
            floor: float | None = None, max_repairs: int = 3) -> Solution:
    """The slices' k smallest values once Sylvester's count agrees; re-solves slices until it does.

    A mismatch is located by the same count at each slice's shift: the first shift below
    which values are missing, and the slice below it, are re-solved with twice the
    Lanczos vectors (nearest values: a wider certified radius that takes in every copy of
    a multiplet); a mismatch above every shift re-solves the top slice.
    """
    slices = sorted(slices, key=lambda s: s.shift)
    n = stiffness.shape[0]
    t_check = 0.0
    for attempt in range(max_repairs + 1):
        values, top = _values(slices, floor)
        c0 = time.perf_counter()
        check = inertia_check(stiffness, mass, values, k, top)
        t_check += time.perf_counter() - c0
        if check.ok and len(values) >= k:
            return Solution(values[:k], slices, time.perf_counter() - t0, check, t_check)
        if attempt == max_repairs:
            break
        redo = {len(slices) - 1}
        for i, s in enumerate(slices):
            if s.shift > check.cut:
                break
            if s.shift > (floor if floor is not None else -np.inf) and \
                    negative_count(stiffness, mass, s.shift) != np.count_nonzero(values < s.shift):
                redo = {max(i - 1, 0), i}
                break
        jobs = [(stiffness, mass, slices[i].shift, min(2 * len(slices[i].eigenvalues), n - 2), tol) for i in sorted(redo)]
        for i, new in zip(sorted(redo), _run(jobs, pool)):
            slices[i] = new
    raise IncompleteSpectrumError(
        f"spectrum slicing found {check.found} eigenvalues below {check.cut:.6g}, but the inertia of "
        f"A - {check.cut:.6g} B counts {check.expected} (Sylvester), after {max_repairs} re-solves")


def reference_eigenvalues(stiffness, mass, k: int, tol: float = 1e-12) -> np.ndarray:
    """The `k` smallest eigenvalues by one plain scipy shift-invert solve (for checks)."""
    a = sp.csc_matrix(stiffness)
    b = sp.csc_matrix(mass)
    ev = eigsh(a, k=k, M=b, sigma=_first_shift(a, b), which="LM", tol=tol, return_eigenvectors=False)
    return np.sort(ev)
