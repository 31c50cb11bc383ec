"""Derive a size chart from clusters (the seed's Table 6).

Each cluster c becomes one size. On every dim d its effective interval is centred on the
cluster's mean m_{c,d} with the width W_d a brand chart gives that dim:

    lower_{c,d} = m_{c,d} - W_d / 2,   max_{c,d} = m_{c,d} + W_d / 2,   min_{c,d} = lower_{c,d} + a_d

so the effective interval max - (min - a) is exactly W_d, as in the brand chart, and
the comparison of coverage is between equally wide sizes. By default W_d = 2 a_d (the
seed's "mean +/- allowance"); `widths` (or `like=<brand chart>`) sets W_d explicitly,
e.g. Brand A's sleeve, whose effective width is its allowance (1.5 in), not twice it.

Sources: a `bodyatlas analyze` result (ADIR, its analysis.json, or the dict), cluster
means {label: {dim: mm}}, or plain (labels, measurements) with measurements an (n, D) mm
matrix in `dims` order or a {name: array} mapping / PopulationTable.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bodyatlas.population.clusters import cluster_features, order_labels
from bodyatlas.population.scaling import zscores
from bodyatlas.sizing.io import json_document
from bodyatlas.sizing.model import SizeChart
from bodyatlas.sizing.optimize import _per_dim
from bodyatlas.units import MM_PER_UNIT, check_unit
from bodyatlas.errors import InputError


def load_analysis(source) -> dict:
    """analysis.json of a `bodyatlas analyze` folder (or the file itself) as a dict."""
    p = Path(source)
    f = p / "analysis.json" if p.is_dir() else p
    if not f.is_file():
        raise FileNotFoundError(f"{p} has no analysis.json: run `bodyatlas analyze ... --out {p}` first")
    data = json_document(f.read_text(encoding="utf-8"), f)
    if not isinstance(data, dict) or not isinstance(data.get("clusters"), list):
        raise InputError(f"{f} has no 'clusters' list: is it a `bodyatlas analyze` result?")
    return data


def cluster_means(labels, measurements, dims) -> tuple[dict, dict]:
    """({label: {dim: mean mm}}, {label: size}) from per-person labels and measurements."""
    labels = np.asarray([str(x) for x in labels], dtype=object)
    if isinstance(measurements, np.ndarray):
        X = np.asarray(measurements, float)
        if X.ndim != 2 or X.shape[1] != len(dims):
            raise InputError(f"expected an (n, {len(dims)}) measurement matrix for {', '.join(dims)}, got {X.shape}")
    else:
        values = measurements if isinstance(measurements, dict) else getattr(measurements, "values", measurements)
        missing = [d for d in dims if d not in values]
        if missing:
            raise InputError(f"the measurements have no {missing[0]}")
        X = np.column_stack([np.asarray(values[d], float) for d in dims])
    if len(X) != len(labels):
        raise InputError(f"{len(labels)} cluster labels for {len(X)} people")
    means, sizes = {}, {}
    for lab in dict.fromkeys(labels):  # first-seen order
        m = labels == lab
        means[lab] = {d: float(v) for d, v in zip(dims, X[m].mean(axis=0))}
        sizes[lab] = int(m.sum())
    return means, sizes


def derive_chart(source, dims=None, allowance=None, unit: str = "in", widths=None, like=None,
                 gender: str | None = None, name: str = "clusters", order: str = "size") -> SizeChart:
    """A chart with one size per cluster, each dim's effective interval W_d wide and centred on the cluster mean.

    `source`: an analyze folder/file/dict, {label: {dim: mm}}, or (labels, measurements).
    `like`: a SizeChart whose dims, allowance and effective widths are copied (unless given).
    `allowance`, `widths`: per dim in `unit` (dict, list or scalar); widths default to 2 x allowance.
    `gender`: keep only that gender's clusters of an analysis. `order`: "size" sorts sizes
    from small to large (by the mean in width units), "cluster" keeps the clusters' order.
    """
    u = check_unit(unit)
    f = MM_PER_UNIT[u]
    if like is not None:
        dims = list(dims or like.dims)
        lf = MM_PER_UNIT[like.unit] / f
        if allowance is None:
            allowance = {d: like.allowance[d] * lf for d in dims}
        if widths is None:
            ew = like.effective_width
            widths = {d: ew[d] * lf for d in dims}
    if not dims:
        raise InputError("give the dims of the chart (or like=<a chart>)")
    dims = list(dims)
    a = _per_dim(allowance, dims, "allowance")
    w = _per_dim(widths, dims, "effective width") if widths is not None else {d: 2 * a[d] for d in dims}
    for d in dims:
        if w[d] <= 0:
            raise InputError(f"the effective width of {d} must be positive (give widths or a non-zero allowance)")
        if a[d] > w[d] + 1e-9:
            raise InputError(f"the allowance of {d} ({a[d]:g} {u}) is wider than its effective width ({w[d]:g} {u})")

    reps, counts = {}, {}
    if isinstance(source, tuple) and len(source) == 2:
        means, counts = cluster_means(source[0], source[1], dims)
    elif isinstance(source, dict) and "clusters" not in source:
        means = {str(k): dict(v) for k, v in source.items()}
    else:
        data = source if isinstance(source, dict) else load_analysis(source)
        clusters = data["clusters"]
        if gender:
            from bodyatlas.body.tables import normalise_gender

            g = normalise_gender(gender)
            clusters = [c for c in clusters if normalise_gender(c.get("gender")) == g]
            if not clusters:
                raise InputError(f"the analysis has no clusters of gender {gender}")
        means = {}
        for c in clusters:
            lab = str(c.get("label"))
            if not isinstance(c.get("mean"), dict):
                raise InputError(f"cluster {lab} of the analysis has no mean measurements")
            means[lab] = c["mean"]
            counts[lab] = int(c.get("size", 0))
            if c.get("representative"):
                reps[lab] = str(c["representative"])
    if not means:
        raise InputError("there are no clusters to derive sizes from")
    for lab, m in means.items():
        missing = [d for d in dims if d not in m or m[d] is None or not np.isfinite(float(m[d]))]
        if missing:
            raise InputError(f"cluster {lab} has no mean {missing[0]}")

    labels = list(means)
    if order == "size":
        labels.sort(key=lambda lab: sum(means[lab][d] / (w[d] * f) for d in dims))
    sizes = []
    for lab in labels:
        ranges = {}
        for d in dims:
            m = means[lab][d] / f
            lower, upper = m - w[d] / 2, m + w[d] / 2
            ranges[d] = [round(lower + a[d], 4), round(upper, 4)]
        entry = {"label": lab, "ranges": ranges}
        if lab in reps:
            entry["representative"] = reps[lab]
        sizes.append(entry)
    meta = {"method": "cluster-means", "effective_width": {d: w[d] for d in dims}}
    if counts:
        meta["cluster_sizes"] = {lab: counts[lab] for lab in labels if lab in counts}
    return SizeChart.create(name, u, dims, sizes, a, meta=meta)


def ward_labels(X: np.ndarray, n_clusters: int = 6, prefix: str = "C") -> np.ndarray:
    """Cluster labels ("C1".."Ck", numbered by cluster size, largest first) from Ward linkage
    on the z-scored measurements: the seed's Euclidean + Ward clustering, applied to
    measurements when no shape analysis is at hand."""
    X = np.asarray(X, float)
    if len(X) < n_clusters:
        raise InputError(f"{len(X)} people cannot make {n_clusters} clusters")
    labels = order_labels(cluster_features(zscores(X)[0], n_clusters, "ward"), None)  # 0 = the largest
    return np.asarray([f"{prefix}{v + 1}" for v in labels], dtype=object)
