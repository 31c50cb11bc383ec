"""Representative bodies of clusters (the seed's 6.4): the vertex average and the medoid.

All bodies share the template's topology, so a cluster's average body is the
vertex-wise mean of its members, v_bar = (1/|C|) sum_{b in C} v_b (the seed's method).
The medoid is the member nearest all others in feature space,
argmin_{b in C} sum_{c in C} |f_b - f_c| (a real body, never smoothed by averaging).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from bodyatlas.errors import InputError


def medoid_index(features: np.ndarray) -> int:
    """Index (into the rows of `features`) of the medoid: least summed Euclidean distance."""
    from scipy.spatial.distance import cdist  # noqa: PLC0415

    X = np.asarray(features, dtype=np.float64)
    if len(X) == 0:
        raise InputError("a cluster without members has no medoid")
    return int(np.argmin(cdist(X, X).sum(1)))


def vertex_average(vertices_stack) -> np.ndarray:
    """(V, 3) vertex-wise mean of (n, V, 3) bodies in one topology."""
    v = np.asarray(vertices_stack, dtype=np.float64)
    if v.ndim != 3 or len(v) == 0:
        raise InputError("vertex_average needs an (n, V, 3) stack of at least one body")
    return v.mean(0)


def cluster_representatives(labels, features: np.ndarray, load_vertices: Callable[[int], np.ndarray],
                            progress: Callable[[float, str], None] | None = None) -> dict[str, dict]:
    """Per label: {"average": (V, 3) mean body, "medoid": index, "members": indices}.

    `load_vertices(i)` gives body i's (V, 3) vertices; bodies are read one at a time and
    summed, so a population of thousands never sits in memory at once. `progress(fraction,
    message)` is told i/n after each of the n bodies is read.
    """
    labels = np.asarray(labels).astype(str)
    X = np.asarray(features, dtype=np.float64)
    if len(X) != len(labels):
        raise InputError("one feature row per label is needed")
    sums: dict[str, np.ndarray] = {}
    for i, lab in enumerate(labels):
        v = np.asarray(load_vertices(i), dtype=np.float64)
        sums[lab] = v if lab not in sums else sums[lab] + v
        if progress is not None:
            progress((i + 1) / len(labels), f"{i + 1} of {len(labels)} bodies")
    out = {}
    for lab, total in sums.items():
        members = np.flatnonzero(labels == lab)
        out[lab] = {"average": total / len(members), "members": members,
                    "medoid": int(members[medoid_index(X[members])])}
    return out
