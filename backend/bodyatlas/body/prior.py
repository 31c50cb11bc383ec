"""A population prior on the measurements: what a table that lacks a measurement most likely had.

Per gender (and both pooled, for a body of unknown gender), the measurements x of
`names.MEASUREMENTS` are modelled as a Gaussian N(mu, S), mu and S the mean and covariance of
the ANSUR II training rows outside the benchmarks' held-back 20 % (derived by
`benchmarks/derive_prior.py` into `prior_ansur2.json`; the product ships only these statistics,
never ANSUR). For one body with the measurements b known and a unknown, the prediction is the
conditional Gaussian

    x_a | x_b ~ N(mu_a + S_ab S_bb^-1 (x_b - mu_b),  S_aa - S_ab S_bb^-1 S_ba),

whose mean is the best linear predictor of x_a from x_b and whose standard deviation
sqrt(diag(S_aa|b)) says how well any such prediction can do. The synthesis fits these predictions
as weak targets (`synthesis.synthesize(population_prior=...)`), so a measurement the table does
not give is steered towards the population's estimate instead of wherever the free parameters drift.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np

PRIOR_FILE = Path(__file__).with_name("prior_ansur2.json")
POOLED = "pooled"


@functools.lru_cache(maxsize=2)
def load_prior(path: str | None = None) -> dict:
    """{'names': [...], 'groups': {'male' | 'female' | 'pooled': {'n', 'mean' (M,), 'cov' (M, M)}}}, mm."""
    raw = json.loads(Path(path or PRIOR_FILE).read_text())
    groups = {g: {"n": s["n"], "mean": np.asarray(s["mean"], dtype=float), "cov": np.asarray(s["cov"], dtype=float)}
              for g, s in raw["groups"].items()}
    return {"names": list(raw["names"]), "groups": groups}


def gaussian_stats(x: np.ndarray) -> dict:
    """{'n', 'mean', 'cov'} of the rows of x (n, M) (complete rows only; the unbiased covariance)."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x).all(axis=1)]
    return {"n": int(len(x)), "mean": x.mean(axis=0), "cov": np.cov(x, rowvar=False)}


def conditional(mean: np.ndarray, cov: np.ndarray, known: np.ndarray, values: np.ndarray):
    """(mean (n, |a|), std (|a|,)) of the unknown coordinates a = ~known given x_b = values (n, |b|).

    mu_a + S_ab S_bb^-1 (x_b - mu_b) and sqrt(diag(S_aa - S_ab S_bb^-1 S_ba)); with nothing known,
    the marginal mean and std.
    """
    known = np.asarray(known, dtype=bool)
    a, b = ~known, known
    values = np.atleast_2d(np.asarray(values, dtype=float))
    if not b.any():
        return np.broadcast_to(mean[a], (len(values), int(a.sum()))).copy(), np.sqrt(np.diag(cov)[a])
    s_bb, s_ab = cov[np.ix_(b, b)], cov[np.ix_(a, b)]
    gain = np.linalg.solve(s_bb, s_ab.T).T  # S_ab S_bb^-1 (S_bb symmetric)
    pred = mean[a] + (values - mean[b]) @ gain.T
    var = np.diag(cov[np.ix_(a, a)] - gain @ s_ab.T)
    return pred, np.sqrt(np.clip(var, 0.0, None))


def predict(targets: dict[str, np.ndarray], genders, prior: dict | None = None):
    """({name: (n,) predicted mm}, {name: (n,) conditional std mm}) for every prior name a row lacks
    (absent from `targets` or NaN there), given the ones it has; NaN where the row has the value.

    Each row uses its gender's statistics ('male' / 'female', else the pooled ones); rows are grouped
    by which measurements they have, one solve per group.
    """
    prior = prior or load_prior()
    names = prior["names"]
    n = len(genders)
    x = np.column_stack([np.asarray(targets[m], dtype=float) if m in targets else np.full(n, np.nan) for m in names])
    pred, std = np.full_like(x, np.nan), np.full_like(x, np.nan)
    group = np.array([g if g in prior["groups"] else POOLED for g in genders])
    known = np.isfinite(x)
    patterns = {}
    for i in range(n):
        patterns.setdefault((group[i], known[i].tobytes()), []).append(i)
    for (g, _), rows in patterns.items():
        rows = np.asarray(rows)
        kb = known[rows[0]]
        if kb.all():
            continue
        s = prior["groups"][g]
        mu, sd = conditional(s["mean"], s["cov"], kb, x[np.ix_(rows, kb)])
        pred[np.ix_(rows, ~kb)] = mu
        std[np.ix_(rows, ~kb)] = sd
    return ({m: pred[:, j] for j, m in enumerate(names) if np.isfinite(pred[:, j]).any()},
            {m: std[:, j] for j, m in enumerate(names) if np.isfinite(pred[:, j]).any()})
