"""Benchmark: our LBO eigen solver against LaPy, fair by construction; writes reports/spectra.md.

    .venv/bin/python benchmarks/spectrum.py [--k 300] [--cores 1,2] [--reps 2] [--population 200]
                                            [--lapy-bodies 10] [--out reports/spectra.md]

Fairness, by construction:
- the same problem: the 13,718-vertex template in **metres** (LaPy shift-inverts at its
  default sigma = -0.01, which suits eigenvalues of order 1..1e4 /m²; in millimetres the
  shift sits far beyond the wanted values and LaPy slows down for no good reason), LaPy's
  two masses (`lump=True` and `lump=False`) against our "lumped" and "consistent" masses
  (the matrices are checked equal to LaPy's), k + 4 values on both sides (the template's
  4 zero modes included), the non-zero ones compared;
- LaPy at its best settings here: `Solver(TriaMesh(v_m, f), lump=...).eigs(k)` with SuperLU
  (its `use_cholmod=True` needs scikit-sparse, which the registry has only as a source package
  that builds against SuiteSparse from apt; not installed, so SuperLU is LaPy's best here; noted in
  the report), timed with 1 BLAS thread and, on 2 cores, also with 2 threads; its faster
  time is used;
- the same cores: on c cores LaPy gets c BLAS threads (its only parallelism for one body)
  or, for a population, c processes each solving one body; ours gets c worker processes
  (n_jobs=c) and 1 BLAS thread per process;
- side by side: each repetition times both sides one after the other, the order swapped
  every repetition; each figure is the best of `--reps` (the same rule for both), with the
  1-minute load average at the time it was measured; on 1 core both sides run in this
  process, so their CPU seconds (`time.process_time`) are measured too: on a loaded machine
  they are the cleaner figure (wall time counts the minutes other jobs held the core);
- a population: ours solves all `--population` bodies; LaPy, whose per-body time does not
  depend on the body before it, solves the first `--lapy-bodies` of the same bodies (all of
  them if larger), and those are asserted equal;
- eigenvalues asserted equal to LaPy's to 1e-8 relative (the script fails otherwise).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

import numpy as np

REL_TOL = 1e-8
MM_TO_M = 1e-3


def load() -> float:
    return round(os.getloadavg()[0], 1)


def lapy_eigenvalues(vertices_m, faces, lump: bool, k: int, threads: int) -> np.ndarray:
    from lapy import Solver, TriaMesh
    from threadpoolctl import threadpool_limits

    with threadpool_limits(threads):
        mesh = TriaMesh(vertices_m, faces)
        assert mesh.v.shape[0] == len(vertices_m), "LaPy changed the vertex count"
        ev, _ = Solver(mesh, lump=lump).eigs(k=k)
    return np.sort(ev)


def _lapy_job(args):
    return lapy_eigenvalues(*args)


def ours_eigenvalues(vertices_m, faces, mass: str, k: int, n_jobs: int) -> np.ndarray:
    from threadpoolctl import threadpool_limits

    from bodyatlas.spectrum.lbo import lbo_operator
    from bodyatlas.spectrum.solver import smallest_eigenvalues

    with threadpool_limits(1):
        a, b = lbo_operator(vertices_m, faces, mass)
        return smallest_eigenvalues(a, b, k, n_jobs=n_jobs).eigenvalues


def timed(fn, *args):
    """(result, wall s, CPU s of this process, load): CPU counts only work done in this process."""
    l0 = load()
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn(*args)
    return out, time.perf_counter() - t0, time.process_time() - c0, max(l0, load())


def max_rel_diff(x, y, n_zero: int) -> float:
    x, y = np.asarray(x)[..., n_zero:], np.asarray(y)[..., n_zero:]
    return float(np.max(np.abs(x - y) / np.abs(y)))


def check_matrices(vertices_m, faces):
    from lapy import Solver, TriaMesh

    from bodyatlas.spectrum.lbo import lbo_operator

    for lump, kind in ((True, "lumped"), (False, "consistent")):
        s = Solver(TriaMesh(vertices_m, faces), lump=lump)
        a, b = lbo_operator(vertices_m, faces, kind)
        da = abs(a - s.stiffness).max() / abs(a).max()
        db = abs(b - s.mass).max() / abs(b).max()
        assert da < 1e-12 and db < 1e-12, f"our {kind} matrices differ from LaPy's ({da:.1e}, {db:.1e})"


def one_body(vertices_m, faces, k_total: int, n_zero: int, cores: int, reps: int) -> list[dict]:
    rows = []
    for lump, kind in ((True, "lumped"), (False, "consistent")):
        lapy_t, ours_t, lapy_threads = [], [], {}
        for rep in range(reps):
            order = ("lapy", "ours") if rep % 2 == 0 else ("ours", "lapy")
            for side in order:
                if side == "lapy":
                    for threads in sorted({1, cores}):
                        ev_l, dt, cpu, ld = timed(lapy_eigenvalues, vertices_m, faces, lump, k_total, threads)
                        lapy_t.append((dt, ld, cpu))
                        lapy_threads[len(lapy_t) - 1] = threads
                else:
                    ev_o, dt, cpu, ld = timed(ours_eigenvalues, vertices_m, faces, kind, k_total, cores)
                    ours_t.append((dt, ld, cpu))
        rel = max_rel_diff(ev_o, ev_l, n_zero)
        assert rel <= REL_TOL, f"{kind}: eigenvalues differ from LaPy's by {rel:.1e} (> {REL_TOL:.0e})"
        il = int(np.argmin([t for t, _, _ in lapy_t]))
        io = int(np.argmin([t for t, _, _ in ours_t]))
        row = {"mass": kind, "cores": cores, "lapy_s": lapy_t[il][0], "lapy_load": lapy_t[il][1],
               "lapy_threads": lapy_threads[il], "ours_s": ours_t[io][0], "ours_load": ours_t[io][1],
               "ratio": lapy_t[il][0] / ours_t[io][0], "rel": rel,
               "all_lapy": [round(t, 2) for t, _, _ in lapy_t], "all_ours": [round(t, 2) for t, _, _ in ours_t]}
        if cores == 1:  # both sides ran in this process on one thread: CPU seconds are comparable
            lc, oc = min(c for _, _, c in lapy_t), min(c for _, _, c in ours_t)
            row.update(lapy_cpu=lc, ours_cpu=oc, cpu_ratio=lc / oc)
        rows.append(row)
        print(rows[-1], flush=True)
    return rows


def population(stack_m, faces, k: int, n_zero: int, cores: int, reps: int, lapy_bodies: int) -> dict:
    """Per-body seconds: ours on every body of `stack_m`, LaPy on the first `lapy_bodies` of them."""
    from bodyatlas.spectrum import batch_spectra

    sub = stack_m[:max(1, min(lapy_bodies, len(stack_m)))]

    def run_lapy():
        jobs = [(v, faces, True, k + n_zero, 1) for v in sub]
        if cores == 1:
            return np.array([_lapy_job(j) for j in jobs])
        with ProcessPoolExecutor(cores, mp_context=get_context("fork")) as pool:
            return np.array(list(pool.map(_lapy_job, jobs)))

    def run_ours():
        return batch_spectra(stack_m, faces, "lbo", k, mass="lumped", n_jobs=cores)

    lapy_t, ours_t = [], []
    for rep in range(reps):
        order = (("lapy", run_lapy), ("ours", run_ours))
        for name, fn in (order if rep % 2 == 0 else order[::-1]):
            out, dt, cpu, ld = timed(fn)
            n = len(sub) if name == "lapy" else len(stack_m)
            (lapy_t if name == "lapy" else ours_t).append((dt / n, ld, cpu / n))
            print(f"  {name}: {n} bodies, {dt:.1f} s wall, {cpu:.1f} s CPU, load {ld}", flush=True)
            if name == "lapy":
                ev_l = out
            else:
                ev_o = out
    rel = max_rel_diff(ev_o[:len(sub)], ev_l[:, n_zero:], 0)
    assert rel <= REL_TOL, f"population: eigenvalues differ from LaPy's by {rel:.1e} (> {REL_TOL:.0e})"
    bl, bo = min(lapy_t), min(ours_t)
    row = {"cores": cores, "bodies": len(stack_m), "lapy_bodies": len(sub), "lapy_per_body": bl[0],
           "lapy_load": bl[1], "ours_per_body": bo[0], "ours_load": bo[1], "ratio": bl[0] / bo[0], "rel": rel,
           "all_lapy": [round(t, 2) for t, _, _ in lapy_t], "all_ours": [round(t, 2) for t, _, _ in ours_t]}
    if cores == 1:
        lc, oc = min(c for _, _, c in lapy_t), min(c for _, _, c in ours_t)
        row.update(lapy_cpu=lc, ours_cpu=oc, cpu_ratio=lc / oc)
    return row


def random_bodies(n: int, seed: int = 0) -> np.ndarray:
    """n random Anny bodies in rest pose (mm), the population the service sees."""
    import torch

    from bodyatlas.body.model import PHENOTYPES, random_phenotype
    from bodyatlas.body.template import M_TO_MM, anny_model

    rng = np.random.default_rng(seed)
    rows = [random_phenotype(rng) for _ in range(n)]
    model = anny_model("default")
    out = []
    with torch.no_grad():
        for start in range(0, n, 50):
            chunk = rows[start:start + 50]
            kw = {p: torch.tensor([r[p] for r in chunk], dtype=torch.float64) for p in PHENOTYPES}
            out.append(model(phenotype_kwargs=kw)["rest_vertices"].cpu().numpy() * M_TO_MM)
    return np.concatenate(out).astype(np.float64)


def commit() -> str:
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True, text=True).stdout.strip()
        return rev + (" (with uncommitted changes)" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _cpu_cells(r) -> str:
    if "cpu_ratio" not in r:
        return "– | – | –"
    return f"{r['lapy_cpu']:.2f} | {r['ours_cpu']:.2f} | **{r['cpu_ratio']:.2f}x**"


def write_report(path, command, single, pops, k, n_vertices, started_load, seconds, rev, notes=()):
    lines = [
        "# Spectra: our LBO solver against LaPy (fair comparison)", "",
        f"Generated by `{command}` at commit {rev} on {os.cpu_count()} CPUs "
        f"(load average {started_load} at the start; this machine is shared, each figure has its own load). "
        f"Run time {seconds:.0f} s.", "",
        f"Problem: the {n_vertices}-vertex template in metres, cotangent LBO, k = {k} non-zero eigenvalues "
        f"(+ 4 zero modes on both sides). LaPy {_lapy_version()} `Solver(TriaMesh(v_m, f), lump).eigs(k)` "
        "(sigma = -0.01, SuperLU; `use_cholmod` needs scikit-sparse, not installed here: the registry has it only as "
        "a source package to build against SuiteSparse from apt). "
        "Ours: `bodyatlas.spectrum.solver.smallest_eigenvalues` (spectrum slicing, QDLDL LDLᵀ factorisations). "
        f"Eigenvalues asserted equal to LaPy's to {REL_TOL:.0e} relative. Same cores: on c cores LaPy has c BLAS "
        "threads (or c processes for a population), ours c worker processes. Each figure: best of the repetitions, "
        "both sides timed alternately in one run. On 1 core both sides run in the benchmark's process with one "
        "thread, so their CPU seconds are comparable too: at a load above the 2 cores they are the cleaner ratio.", "",
        "## One body", "",
        "| mass | cores | LaPy wall s (BLAS threads, load) | ours wall s (load) | LaPy / ours (wall) | LaPy CPU s | ours CPU s "
        "| LaPy / ours (CPU) | max rel diff | all LaPy wall s | all ours wall s |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- | --- |",
    ]
    for r in single:
        lines.append(f"| {r['mass']} | {r['cores']} | {r['lapy_s']:.2f} ({r['lapy_threads']}, {r['lapy_load']}) | "
                     f"{r['ours_s']:.2f} ({r['ours_load']}) | **{r['ratio']:.2f}x** | {_cpu_cells(r)} | {r['rel']:.1e} | "
                     f"{r['all_lapy']} | {r['all_ours']} |")
    if pops:
        lines += ["", "## A population (random Anny bodies, lumped mass)", "",
                  "LaPy: one `Solver(...).eigs` per body (c processes of 1 BLAS thread), on the first bodies of the "
                  "population (its per-body time does not depend on the other bodies). Ours: `batch_spectra(stack_m, "
                  "faces, 'lbo', k, mass='lumped', n_jobs=c)` on every body: one `PopulationSolver` (topology checked "
                  "once, the symbolic factorisation shared, a previous body's spectrum places the next body's cut points). "
                  "Per-body seconds: a side's total over its bodies (our first body included).", "",
                  "| bodies (ours / LaPy) | cores | LaPy wall s/body (load) | ours wall s/body (load) | LaPy / ours (wall) "
                  "| LaPy CPU s/body | ours CPU s/body | LaPy / ours (CPU) | max rel diff | code |",
                  "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |"]
        for p in pops:
            lines.append(f"| {p['bodies']} / {p.get('lapy_bodies', p['bodies'])} | {p['cores']} | "
                         f"{p['lapy_per_body']:.2f} ({p['lapy_load']}) | {p['ours_per_body']:.2f} ({p['ours_load']}) | "
                         f"**{p['ratio']:.2f}x** | {_cpu_cells(p)} | {p['rel']:.1e} | {p.get('commit', rev)} |")
    lines += ["", "## How to read it", "",
              "- The machine has 2 cores shared with other jobs; the load average beside each figure is the 1-minute "
              "load when it was measured (above 2 means the sides shared the cores with others). Both sides were "
              "timed alternately in the same minutes, so the ratios compare like with like.",
              "- Ours: `qdldl` LDLᵀ factorisations of A − σB (one symbolic analysis per sparsity pattern and process, "
              "reused across shifts and bodies); counted slices: Sylvester counts ν(A − cB) at cut points about 30 values "
              "apart give each slice its exact number of eigenvalues (no overlap), ARPACK at tol = 1e-8 per slice "
              "(a count mismatch is re-solved at tol = 0), eigenvalues only. "
              "In a cProfile of one body (not re-measured by this script) about 50% of our time is QDLDL "
              "triangular solves (~2.8 per eigenvalue, ~850 per body) and 35-40% ARPACK's "
              "own orthogonalisation, the rest the ~24 numeric factorisations (12 shifts, 12 counts).",
              *notes,
              *[f"- The {r.get('mass', 'population')} row's two sides ran at loads {r['lapy_load']} (LaPy) and "
                f"{r['ours_load']} (ours): its wall ratio is skewed by the load, its CPU ratio is the figure."
                for r in [*single, *pops] if "cpu_ratio" in r and abs(r["lapy_load"] - r["ours_load"]) > 2],
              "",
              "## Not measured here (on paper)", "",
              "- 100,000 spectra embedded and clustered: `benchmarks/scale_map.py` (reports/spectra-scale.md) times the "
              "analysis' map route (above 10,000 rows a landmark map, `manifold/landmark_map.py`: Sammon on 2,000 "
              "landmarks, the rest placed out-of-sample) and Ward through sub-clusters (`population/clusters.py`: exact "
              "scipy Ward below 20,000 rows, above it PCA(20) + MiniBatchKMeans(1,000) and Ward on the centroids) on "
              "synthetic spectrum-like rows; its figures are in that report.",
              "- A million bodies on the Celery/Redis deployment: the spectrum stage is per body and its cost is the "
              "single-core population figure above per body; a worker process keeps one `PopulationSolver` per "
              "(operator, k), so its topology checks and symbolic factorisation are paid once per process, and "
              "throughput scales with the number of `heavy` worker processes (one core each). Redis carries only "
              "task ids; spectra go to the content-addressed blob store.",
              ]
    text = "\n".join(lines) + "\n"
    # keep the inertia section that benchmarks/spectrum_inertia.py writes into this report
    old = open(path).read() if os.path.exists(path) else ""
    begin, end = "<!-- inertia:begin -->", "<!-- inertia:end -->"
    if begin in old and end in old:
        kept = old[old.index(begin):old.index(end) + len(end)]
        text = text.replace("## How to read it", kept + "\n\n## How to read it", 1)
    with open(path, "w") as fh:
        fh.write(text)


def _lapy_version() -> str:
    from importlib.metadata import version

    return version("lapy")


def render_log(args) -> int:
    """Re-render reports/spectra.md from the dict lines a run printed (its command line is the log's first line)."""
    import ast

    with open(args.render_log) as fh:
        lines = fh.read().splitlines()
    command, header = lines[0].lstrip("# "), lines[1]
    rows = [ast.literal_eval(line) for line in lines[2:] if line.startswith("{")]
    single = [r for r in rows if "mass" in r]
    pops = [{"commit": args.commit, **r} for r in rows if "bodies" in r]
    seconds = float(header.split("run time ")[1].split(" s")[0])
    load0 = float(header.split("load ")[1].split(";")[0])
    write_report(args.out, command, single, pops, int(command.split("--k ")[1].split()[0]), 13718, load0, seconds,
                 f"{args.commit} (report text re-rendered from `{os.path.basename(args.render_log)}`)")
    print(f"wrote {os.path.abspath(args.out)}")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--k", type=int, default=300)
    ap.add_argument("--cores", default="1,2", help="comma-separated core counts to compare at")
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--population", type=int, default=200, help="bodies in the population timing (0: skip)")
    ap.add_argument("--lapy-bodies", type=int, default=10, help="LaPy solves the first N bodies of the population")
    ap.add_argument("--pop-reps", type=int, default=1, help="repetitions of the population timing")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "..", "reports", "spectra.md"))
    ap.add_argument("--skip-single", action="store_true", help="only the population timing")
    ap.add_argument("--render-log", help="write the report from a run's printed results (no timing)")
    ap.add_argument("--commit", help="with --render-log: the commit the logged run imported")
    args = ap.parse_args(argv)
    if args.render_log:
        return render_log(args)
    command = "python benchmarks/spectrum.py " + " ".join(argv if argv is not None else sys.argv[1:])
    t_start, load_start, rev = time.perf_counter(), load(), commit()  # the code this run imports

    from bodyatlas.body.template import load_template
    from bodyatlas.spectrum.lbo import lbo_operator
    from bodyatlas.spectrum.solver import zero_mode_count

    t = load_template()
    v_m = t.vertices * MM_TO_M
    check_matrices(v_m, t.faces)
    n_zero = zero_mode_count(lbo_operator(v_m, t.faces)[0])
    cores = [int(c) for c in args.cores.split(",")]
    print(f"# {command}\n{os.cpu_count()} CPUs, load {load_start}; template {t.n_vertices} vertices; {n_zero} zero modes",
          flush=True)
    single = []
    for c in ([] if args.skip_single else cores):
        single += one_body(v_m, t.faces, args.k + n_zero, n_zero, c, args.reps)
    pops = []
    if args.population:
        stack_m = random_bodies(args.population, seed=1) * MM_TO_M
        for c in cores:
            pops.append({**population(stack_m, t.faces, args.k, n_zero, c, args.pop_reps, args.lapy_bodies),
                         "commit": rev})
            print(pops[-1], flush=True)
    notes = ("- Warm start from a previous body's eigenvectors (the population lever the issue names): "
             "measured in `reports/spectra-warmstart.md` (`benchmarks/spectrum_warmstart.py`); not used here.",)
    write_report(args.out, command, single, pops, args.k, t.n_vertices, load_start, time.perf_counter() - t_start, rev,
                 notes)
    print(f"wrote {os.path.abspath(args.out)}; run time {time.perf_counter() - t_start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
