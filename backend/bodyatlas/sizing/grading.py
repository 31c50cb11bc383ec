"""From a chart and a population to a spec sheet: grading tables and a fit model per size.

People are counted in the first size that fits them (`SizeChart.assign`). For every
measurement m the population has and every size s with people P_s:

    mean_{s,m} = (1/|P_s|) sum_{i in P_s} x_{i,m},   sd_{s,m} (ddof 1),
    grade_{s,m} = mean_{s,m} - mean_{s-1,m}   (the increment from the previous size),

the figures a PLM spec sheet grades from. A size's fit model is the representative body of
its people (`population.representatives`: the vertex mean of their bodies in template
topology, and the medoid, a real person), as for clusters.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from bodyatlas.population.representatives import cluster_representatives
from bodyatlas.sizing.model import SizeChart
from bodyatlas.errors import InputError


def grading_table(chart: SizeChart, values: dict, strict: bool = False) -> dict:
    """{"sizes": [label...], "n": {label: people}, "measurements": {m: {"mean", "sd", "grade"}}} in mm.

    `values`: {measurement: (n,) mm} including the chart's dims. Sizes with nobody get None.
    """
    X = chart.measurement_matrix(values)
    assign = chart.assign(X, strict=strict)
    labels = [s.label for s in chart.sizes]
    counts = {lab: int((assign == k).sum()) for k, lab in enumerate(labels)}
    table = {}
    for m, col in values.items():
        v = np.asarray(col, float)
        if v.shape != (len(X),):
            raise InputError(f"{m}: one value per person is needed")
        means, sds = [], []
        for k in range(len(labels)):
            sel = (assign == k) & np.isfinite(v)
            means.append(float(v[sel].mean()) if sel.any() else None)
            sds.append(float(v[sel].std(ddof=1)) if sel.sum() > 1 else None)
        grades = [None] + [None if a is None or b is None else b - a for a, b in zip(means[:-1], means[1:])]
        table[m] = {"mean": means, "sd": sds, "grade": grades}
    return {"sizes": labels, "n": counts, "unit": "mm", "measurements": table}


def size_fit_models(chart: SizeChart, X_mm, load_vertices: Callable[[int], np.ndarray], ids=None,
                    progress: Callable[[float, str], None] | None = None, strict: bool = False) -> dict:
    """{label: {"average": (V, 3), "medoid": index, "members": indices}} for every size with people.

    `X_mm` (n, len(chart.dims)) are the bodies' measurements, `load_vertices(i)` body i's vertices;
    `progress(fraction, message)` is told the share of the fitting bodies read so far.
    """
    X = np.asarray(X_mm, float)
    assign = chart.assign(X, strict=strict)
    people = np.flatnonzero(assign >= 0)
    if len(people) == 0:
        raise InputError(f"nobody in the dataset fits chart {chart.name!r}: there is no fit model to build")
    labels = np.array([chart.sizes[k].label for k in assign[people]], dtype=object)
    W = chart.effective_width_mm.max(axis=0)
    reps = cluster_representatives(labels, X[people] / W, lambda j: load_vertices(int(people[j])), progress)
    for rep in reps.values():  # back to the dataset's indices
        rep["members"] = people[rep["members"]]
        rep["medoid"] = int(people[rep["medoid"]])
        if ids is not None:
            rep["medoid_id"] = str(ids[rep["medoid"]])
    return reps


def inside_ranges(chart: SizeChart, label: str, values_mm: dict, strict: bool = False) -> dict:
    """{dim: whether values_mm[dim] lies in the size's bracket [min - allowance, max] (strict: [min, max]), mm}."""
    k = chart.labels.index(label)
    lo, hi = chart.bounds_mm(strict)
    return {d: bool(lo[k, j] - 1e-6 <= float(values_mm[d]) <= hi[k, j] + 1e-6) if d in values_mm else False
            for j, d in enumerate(chart.dims)}
