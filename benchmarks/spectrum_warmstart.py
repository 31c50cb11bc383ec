"""Benchmark: is a previous body's eigenbasis a near-exact start for the next body? Writes reports/spectra-warmstart.md.

    .venv/bin/python benchmarks/spectrum_warmstart.py [--k 300] [--buffer 60] [--bodies 3] [--iters 6]

The population lever of issue 20: every body shares the template's triangles, so body 0's
first p = k + zeros + buffer eigenvectors X (B0-orthonormal) may span the next body's first
k eigenvectors nearly exactly. Measured on random Anny bodies in metres (lumped LBO), for
each later body j:
- Rayleigh–Ritz on span(X): the eigenvalues θ of (XᵀAⱼX, XᵀBⱼX), against LaPy's cold values;
- then shift-invert subspace iteration with ONE factorisation of Aⱼ − σBⱼ (σ below 0):
  Y ← (Aⱼ − σBⱼ)⁻¹ Bⱼ Y and Rayleigh–Ritz, `--iters` times; after each, the largest relative
  eigenvalue error of the first k and the largest relative residual ‖Ay − θBy‖/(θ‖By‖);
  an eigenvalue i converges like ((λᵢ − σ)/(λ_{p+1} − σ))² per iteration;
- the CPU seconds of each step against our cold solver (`smallest_eigenvalues` with the
  previous body's spectrum placing the slices, as `PopulationSolver` does) on the same body.
Truth: LaPy `Solver(TriaMesh(v_m, f), lump=True).eigs(k)`, a different code.
Everything runs in this process on one thread, so CPU seconds (time.process_time) compare.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from spectrum import MM_TO_M, commit, lapy_eigenvalues, load, random_bodies  # noqa: E402


def cpu_timed(fn, *args):
    c0 = time.process_time()
    out = fn(*args)
    return out, time.process_time() - c0


def rayleigh_ritz(a, b, y):
    """Ritz values and B-orthonormal Ritz vectors of (A, B) on span(y), ascending."""
    import scipy.linalg as sl

    ha, hb = y.T @ (a @ y), y.T @ (b @ y)
    theta, c = sl.eigh(0.5 * (ha + ha.T), 0.5 * (hb + hb.T))
    return theta, y @ c


def rel_residuals(a, b, theta, x, n_zero):
    r = a @ x - (b @ x) * theta
    return np.linalg.norm(r[:, n_zero:], axis=0) / (np.abs(theta[n_zero:]) * np.linalg.norm((b @ x)[:, n_zero:], axis=0))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--k", type=int, default=300)
    ap.add_argument("--buffer", type=int, default=60, help="extra basis vectors beyond k + zero modes")
    ap.add_argument("--bodies", type=int, default=3, help="body 0 gives the basis, the others are solved")
    ap.add_argument("--iters", type=int, default=6)
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "..", "reports", "spectra-warmstart.md"))
    args = ap.parse_args(argv)
    command = "python benchmarks/spectrum_warmstart.py " + " ".join(argv if argv is not None else sys.argv[1:])
    t_start, load0, rev = time.perf_counter(), load(), commit()

    import scipy.sparse as sp
    from scipy.sparse.linalg import eigsh
    from threadpoolctl import threadpool_limits

    from bodyatlas.body.template import load_template
    from bodyatlas.spectrum.lbo import lbo_operator
    from bodyatlas.spectrum.solver import factorize, smallest_eigenvalues, spectral_scale, zero_mode_count

    threadpool_limits(1)
    faces = load_template().faces
    stack = random_bodies(args.bodies, seed=1) * MM_TO_M  # the first bodies of benchmarks/spectrum.py's population
    a0, b0 = lbo_operator(stack[0], faces, "lumped")
    n_zero = zero_mode_count(a0)
    k_all, p = args.k + n_zero, args.k + n_zero + args.buffer
    (w0, x0), basis_cpu = cpu_timed(lambda: eigsh(a0, k=p, M=b0, sigma=-0.01, which="LM"))
    order = np.argsort(w0)
    w0, x0 = w0[order], x0[:, order]
    print(f"basis: body 0, {p} eigenvectors, {basis_cpu:.1f} s CPU, load {load()}", flush=True)
    rows = []
    for j in range(1, args.bodies):
        a, b = lbo_operator(stack[j], faces, "lumped")
        truth = lapy_eigenvalues(stack[j], faces, True, k_all, 1)[n_zero:]
        cold, cold_cpu = cpu_timed(lambda: smallest_eigenvalues(
            a, b, k_all, n_jobs=1, reference=w0 * spectral_scale(a, b) / spectral_scale(a0, b0)).eigenvalues)
        cold_err = float(np.max(np.abs(cold[n_zero:] - truth) / truth))
        change = float(np.max(np.abs(w0[n_zero:k_all] - truth) / truth))
        c0 = time.process_time()
        theta, y = rayleigh_ritz(a, b, x0)
        steps = [(0, time.process_time() - c0, theta, y)]
        shift = -1e-7 * spectral_scale(a, b)  # below 0: A − σB is positive definite
        lu = factorize(sp.csc_matrix(a - shift * b))
        for it in range(1, args.iters + 1):
            by = b @ y
            y = np.column_stack([lu.solve(by[:, i]) for i in range(p)])
            theta, y = rayleigh_ritz(a, b, y)
            steps.append((it, time.process_time() - c0, theta, y))
        for it, cpu, theta, y in steps:
            err = np.abs(theta[n_zero:k_all] - truth) / truth
            res = rel_residuals(a, b, theta[:k_all], y[:, :k_all], n_zero)
            rows.append({"body": j, "iter": it, "cpu": cpu, "max_err": float(err.max()), "median_err": float(np.median(err)),
                         "err_top": float(err[-1]), "converged_1e8": int((err <= 1e-8).sum()), "max_res": float(res.max()),
                         "cold_cpu": cold_cpu, "cold_err": cold_err, "change": change, "load": load()})
            print(rows[-1], flush=True)
    write(args.out, command, rev, load0, time.perf_counter() - t_start, args, p, basis_cpu, rows)
    print(f"wrote {os.path.abspath(args.out)}")
    return 0


def write(path, command, rev, load0, seconds, args, p, basis_cpu, rows):
    lines = ["# Spectra: a previous body's eigenbasis as the next body's start (measured)", "",
             f"Generated by `{command}` at commit {rev} on {os.cpu_count()} CPUs (load average {load0} at the start, "
             f"load per row below). Run time {seconds:.0f} s. One thread, CPU seconds (`time.process_time`).", "",
             f"Random Anny bodies in metres (the first {args.bodies} of `benchmarks/spectrum.py`'s population), lumped "
             f"LBO, k = {args.k}. Basis: body 0's first p = {p} eigenvectors (k + zero modes + {args.buffer}; scipy "
             f"`eigsh`, {basis_cpu:.1f} s CPU, paid once). For each later body: Rayleigh–Ritz on that basis (iteration 0), "
             "then shift-invert subspace iterations with one factorisation of A − σB (σ just below 0) and "
             "Rayleigh–Ritz after each. Errors against LaPy's cold eigenvalues of that body; `cold` is our sliced "
             "solver on the same body (slices placed from body 0's spectrum, as `PopulationSolver` does).", "",
             "| body | iteration | CPU s (cumulative) | max rel err | median rel err | rel err of λ_k | of k within 1e-8 "
             "| max rel residual | cold CPU s | cold max rel err | body 0 → body j: max rel change of λ | load |",
             "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for r in rows:
        lines.append(f"| {r['body']} | {r['iter']} | {r['cpu']:.2f} | {r['max_err']:.1e} | {r['median_err']:.1e} | "
                     f"{r['err_top']:.1e} | {r['converged_1e8']} / {args.k} | {r['max_res']:.1e} | {r['cold_cpu']:.2f} | "
                     f"{r['cold_err']:.1e} | {r['change']:.2f} | {r['load']} |")
    last = [r for r in rows if r["iter"] == args.iters]
    first = [r for r in rows if r["iter"] == 0]
    if last and first:
        rate = np.mean([(lr["max_err"] / fr["max_err"]) ** (1 / args.iters) for lr, fr in zip(last, first)])
        need = np.mean([np.log(1e-8 / fr["max_err"]) / np.log(rate) for fr in first]) if rate < 1 else float("inf")
        per_iter = np.mean([(lr["cpu"] - fr["cpu"]) / args.iters for lr, fr in zip(last, first)])
        cold = np.mean([r["cold_cpu"] for r in first])
        lines += ["", "## What it says", "",
                  f"- The bodies differ too much for the basis to be near-exact: Rayleigh–Ritz on body 0's basis leaves "
                  f"errors of {np.mean([r['max_err'] for r in first]):.0e} (max) / "
                  f"{np.mean([r['median_err'] for r in first]):.0e} (median), far from 1e-8.",
                  f"- The largest error (of the first k) shrinks by {rate:.2f} per subspace iteration (measured over {args.iters}); reaching "
                  f"1e-8 needs about {need:.0f} iterations at {per_iter:.2f} s CPU each, "
                  f"≈ {need * per_iter:.0f} s CPU, against {cold:.2f} s CPU for our cold sliced solve of the same body.",
                  ("- So the warm start is not built into `PopulationSolver`: a larger buffer speeds the rate but "
                   "each iteration's p solves and the n·p² Rayleigh–Ritz grow with it, and a bigger block starts "
                   "no closer. What the population solver does share: the topology checks, the symbolic factorisation "
                   "and a previous body's spectrum for slice placement (reports/spectra.md)."
                   if need * per_iter >= cold else
                   "- At this rate the warm start beats the cold solve: worth building into `PopulationSolver`.")]
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    sys.exit(main())
