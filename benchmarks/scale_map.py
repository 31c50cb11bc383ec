"""Scale: a 2-D map and six Ward clusters of 100,000 spectrum-like rows; writes reports/spectra-scale.md.

    .venv/bin/python benchmarks/scale_map.py [--n 100000] [--k 300]

The rows are synthetic (no 100,000 real spectra exist here): six groups on a 5-dimensional
latent shape space, mapped linearly into k correlated features with a Weyl-like rising
mean and independent noise. Timed (wall and CPU seconds of this process, load beside):
the analysis' map route, `registry.embed("sammon", X)`, which above `LANDMARK_MAP_ABOVE`
rows is a landmark map (Sammon on 2,000 random landmarks, the rest placed by inverse-
square-distance interpolation of 10 nearest landmarks in a 50-component PCA space); the
old route, a 2-D PCA (randomized SVD), side by side; and the clusters
(`cluster_features(..., "ward")`, which above 20,000 rows takes the sub-cluster route of
`ward_via_subclusters`). Checked: trustworthiness (10 neighbours) of each map on a random
2,000-row subset, by scikit-learn and by a second, plain implementation of Venna & Kaski's
formula written here, on two subsets (seeds 0 and 1; the method was chosen on seed 0's),
and the clusters against the planted groups (adjusted Rand index).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import numpy as np


def plain_trustworthiness(X, Y, k: int = 10) -> float:
    """T(k) = 1 - 2/(n k (2n - 3k - 1)) sum_i sum_{j in U_k(i)} (r(i, j) - k), from full rank tables.

    U_k(i): the map's k nearest neighbours of i that are not among its k nearest in X;
    r(i, j): the rank of j by distance from i in X (1 = nearest). Independent of scikit-learn.
    """
    n = len(X)
    def sq_dist(A):  # |a|² + |b|² - 2 a·b: n x n without an n x n x d array
        g = (A * A).sum(1)
        return g[:, None] + g[None, :] - 2.0 * (A @ A.T)

    dx, dy = sq_dist(np.asarray(X, float)), sq_dist(np.asarray(Y, float))
    np.fill_diagonal(dx, np.inf)
    np.fill_diagonal(dy, np.inf)
    rank_x = np.empty((n, n), dtype=np.int64)
    order_x = np.argsort(dx, axis=1, kind="stable")
    rank_x[np.arange(n)[:, None], order_x] = np.arange(1, n + 1)[None, :]
    nn_y = np.argsort(dy, axis=1, kind="stable")[:, :k]
    r = rank_x[np.arange(n)[:, None], nn_y]
    penalty = np.where(r > k, r - k, 0).sum()
    return float(1.0 - 2.0 / (n * k * (2 * n - 3 * k - 1)) * penalty)


def timed(fn):
    l0, t0, c0 = os.getloadavg()[0], time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - t0, time.process_time() - c0, max(l0, os.getloadavg()[0])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=100_000)
    ap.add_argument("--k", type=int, default=300)
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "..", "reports", "spectra-scale.md"))
    args = ap.parse_args(argv)
    from sklearn.decomposition import PCA
    from sklearn.manifold import trustworthiness
    from sklearn.metrics import adjusted_rand_score

    from bodyatlas.population.clusters import cluster_features

    rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    rng = np.random.default_rng(0)
    n, d = args.n, args.k
    truth = rng.integers(0, 6, n)
    z = rng.normal(0, 1, (n, 5)) + rng.normal(0, 3, (6, 5))[truth]
    X = z @ (rng.normal(0, 1, (5, d)) * np.linspace(1, 3, d)) + rng.normal(0, 0.5, (n, d)) + np.arange(d) * 10.0
    from bodyatlas.manifold import registry

    Y, map_s, map_cpu, map_load = timed(lambda: registry.embed("sammon", X, 2))
    Y_pca, pca_s, pca_cpu, pca_load = timed(lambda: PCA(2, svd_solver="randomized", random_state=0).fit_transform(X))
    print(f"landmark map {map_s:.1f} s ({map_cpu:.1f} CPU s), PCA {pca_s:.1f} s, load {map_load:.1f}", flush=True)
    labels, cl_s, cl_cpu, cl_load = timed(lambda: cluster_features(X, 6, "ward"))
    print(f"clusters {cl_s:.1f} s ({cl_cpu:.1f} CPU s), load {cl_load:.1f}", flush=True)
    ari = adjusted_rand_score(truth, labels)
    tw = {}
    for seed in (0, 1):
        sub = np.random.default_rng(seed).choice(n, 2000, replace=False)
        for name, M in (("landmark", Y), ("pca", Y_pca)):
            tw[name, seed] = (trustworthiness(X[sub], M[sub], n_neighbors=10), plain_trustworthiness(X[sub], M[sub], 10))
    rows = []
    for name, label, s_, c_, l_ in (("landmark", f"landmark Sammon ({registry.LANDMARKS:,} landmarks)", map_s, map_cpu, map_load),
                                     ("pca", "2-D PCA (the old route)", pca_s, pca_cpu, pca_load)):
        t0, t1 = tw[name, 0], tw[name, 1]
        rows.append(f"| {label} | {s_:.1f} / {c_:.1f} ({l_:.1f}) | {cl_s:.1f} / {cl_cpu:.1f} ({cl_load:.1f}) | "
                    f"**{s_ + cl_s:.1f}** / {c_ + cl_cpu:.1f} | {t0[0]:.3f} / {t0[1]:.3f} | {t1[0]:.3f} / {t1[1]:.3f} | {ari:.3f} |")
    print("\n".join(rows))
    with open(args.out, "w") as fh:
        fh.write("# Scale: map and clusters of 100,000 spectra\n\n"
                 f"Generated by `python benchmarks/scale_map.py --n {n} --k {d}` at commit {rev}, 2 shared CPUs "
                 f"(1-minute load average beside each time). Synthetic spectrum-like rows ({n:,} x {d}, see the script's "
                 "docstring): a scale test of the route, not a validation on real bodies. The map is the analysis' "
                 "route (`registry.embed`, default method Sammon), which above "
                 f"{registry.LANDMARK_MAP_ABOVE:,} rows fits the method on landmarks and places the rest out-of-sample "
                 "(`bodyatlas.manifold.landmark_map`); the 2-D PCA that was the route before is measured beside it, "
                 "the clusters once (the same for both).\n\n"
                 "| map | map s wall / CPU (load) | clusters s wall / CPU (load) | map + clusters s wall / CPU "
                 "| trustworthiness, subset seed 0: sklearn / plain | subset seed 1: sklearn / plain "
                 "| ARI vs planted groups |\n"
                 "| --- | ---: | ---: | ---: | ---: | ---: | ---: |\n" + "\n".join(rows) + "\n\n"
                 "Trustworthiness: 10 neighbours on a random 2,000-row subset, by `sklearn.manifold.trustworthiness` "
                 "and by `plain_trustworthiness` in the script (the formula from full rank tables, independent of "
                 "scikit-learn); the landmark method was chosen on subset 0 (UMAP and t-SNE on the landmarks reached "
                 "0.96 but cost 30-50 CPU s for 1,000-3,000 landmarks, numba's first compile of UMAP minutes), subset 1 "
                 "was not looked at while choosing. CPU seconds count this process' threads only (the clusters' and the "
                 "map's BLAS use both cores): at a load above 2 the wall time includes the minutes other jobs held "
                 "the cores.\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
