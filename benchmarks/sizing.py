"""Size-chart benchmarks: recommendation throughput and latency, and the optimiser against greedy.

    OMP_NUM_THREADS=2 .venv/bin/python benchmarks/sizing.py [--people 100000] [--splits 3]

Prints both sides of every comparison measured in the same run (the machine is shared,
so absolute times are noisy; the ratios are the figures to read):
* recommend_many on N people (vectorised) vs recommend() called once per person;
* one recommend() call (what an API request pays), and SizeChart.assign for comparison;
* CoverageOptimizer with local search vs greedy only, fitted on a seeded 70 % of the
  ANSUR II training split and counted on the other 30 %.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from _common import ANSUR
from bodyatlas.sizing.io import builtin_chart, read_population
from bodyatlas.sizing.optimize import CoverageOptimizer
from bodyatlas.sizing.recommend import recommend, recommend_many


def best_of(fn, repeat=5):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times), float(np.median(times))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--people", type=int, default=100_000)
    ap.add_argument("--splits", type=int, default=3)
    args = ap.parse_args(argv)

    men = read_population(ANSUR / "ANSUR_II_MALE_train.csv")
    rng = np.random.default_rng(0)
    print(f"recommendation throughput ({args.people:,} people resampled from ANSUR II men, +-5 mm noise)")
    for name in ("brand-a", "brand-b"):
        chart = builtin_chart(name)
        M = men.matrix(chart.dims)
        X = M[rng.integers(0, len(M), args.people)] + rng.normal(0, 5, (args.people, len(chart.dims)))
        vec_best, vec_med = best_of(lambda: recommend_many(chart, X))
        m = 2000
        rows = [dict(zip(chart.dims, x)) for x in X[:m]]
        t0 = time.perf_counter()
        for r in rows:
            recommend(chart, r, "mm")
        loop = (time.perf_counter() - t0) / m
        one_best, one_med = best_of(lambda: recommend(chart, rows[0], "mm"), repeat=200)
        assign_best, _ = best_of(lambda: chart.assign(X))
        print(f"  {name}: recommend_many {vec_best:.3f} s best / {vec_med:.3f} s median for {args.people:,} "
              f"({args.people / vec_best:,.0f} people/s); SizeChart.assign {assign_best:.3f} s; "
              f"recommend() per person {1e6 * loop:.0f} us -> {loop * args.people:.1f} s for {args.people:,} "
              f"(vectorised is {loop * args.people / vec_best:.0f}x faster); one call {1e6 * one_best:.0f} us best, "
              f"{1e6 * one_med:.0f} us median; under 1 s: {'yes' if vec_best < 1.0 else 'NO'}")

    print(f"\noptimiser: local search vs greedy, fitted on 70 % / counted on the held-back 30 %, {args.splits} seeds")
    women = read_population(ANSUR / "ANSUR_II_FEMALE_train.csv")
    cases = [("men", men, ["chest_girth", "waist_girth"], [4, 4]),
             ("women", women, ["chest_girth", "waist_girth"], [4, 4]),
             ("men", men, ["neck_girth", "sleeve_length", "chest_girth", "waist_girth"], [1, 1.5, 4, 4])]
    for who, pop, dims, widths in cases:
        X = pop.matrix(dims)
        res = {"greedy": [], "local search": []}
        secs = {"greedy": [], "local search": []}
        for s in range(args.splits):
            perm = np.random.default_rng(s).permutation(len(X))
            k = int(round(0.3 * len(X)))
            te, tr = perm[:k], perm[k:]
            for method, kw in (("greedy", {"n_starts": 1, "local_search": False}), ("local search", {})):
                t0 = time.perf_counter()
                opt = CoverageOptimizer(6, np.asarray(widths) * 25.4, random_state=s, **kw).fit(X[tr])
                secs[method].append(time.perf_counter() - t0)
                res[method].append(opt.to_chart(dims, "in").coverage(X[te]))
        g, ls = np.array(res["greedy"]), np.array(res["local search"])
        print(f"  {who}, {'+'.join(d.split('_')[0] for d in dims)} ({'/'.join(map(str, widths))} in), 6 sizes: "
              f"unseen fit greedy {100 * g.mean():.2f} % vs local search {100 * ls.mean():.2f} % "
              f"(per seed: {', '.join(f'{100 * a:.1f}/{100 * b:.1f}' for a, b in zip(g, ls))}); "
              f"time greedy {np.mean(secs['greedy']):.2f} s vs local search {np.mean(secs['local search']):.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
