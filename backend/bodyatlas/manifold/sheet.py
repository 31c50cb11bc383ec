"""A comparison sheet: every map method on one population, with its quality (the seed's Figures 16-30).

`compare_methods` runs the methods and scores each map (trustworthiness and continuity at
k = 10, Sammon stress, rank correlation of distances, seconds); `plot_sheet` draws the grid
of scatter plots coloured by cluster with those figures under each panel.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from bodyatlas.manifold.quality import map_quality
from bodyatlas.manifold.registry import DESCRIPTIONS, EMBEDDINGS, embed


def compare_methods(X, labels=None, methods=None, n_components: int = 2, params: dict | None = None,
                    progress: Callable[[float, str], None] | None = None) -> list[dict]:
    """[{"method", "description", "coords", "quality", "seconds", "error"}] for each method (all by default).

    A method that fails on this data (e.g. a disconnected neighbour graph) is reported with
    its error, not raised, so one sheet always comes out. `progress(fraction, message)` is
    told i/n and the method's name after each of the n methods.
    """
    methods = list(methods or EMBEDDINGS)
    params = params or {}
    results = []
    for i, name in enumerate(methods):
        t0 = time.perf_counter()
        row = {"method": name, "description": DESCRIPTIONS.get(name, name), "coords": None, "quality": None,
               "seconds": None, "error": None}
        try:
            Y = embed(name, X, n_components, labels=labels, **params.get(name, {}))
            row["seconds"] = time.perf_counter() - t0
            row["coords"] = Y
            row["quality"] = map_quality(X, Y, k=10)
        except (ValueError, np.linalg.LinAlgError, MemoryError) as exc:
            row["error"] = f"{type(exc).__name__}: {exc}"
        results.append(row)
        if progress is not None:
            progress((i + 1) / len(methods), name)
    return results


def plot_sheet(results: list[dict], labels, path, columns: int = 5, title: str = "") -> Path:
    """Grid of the maps, points coloured by cluster label, quality figures under each panel."""
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    labels = np.asarray(labels).astype(str) if labels is not None else None
    uniq = sorted(set(labels)) if labels is not None else []
    cmap = plt.get_cmap("tab10" if len(uniq) <= 10 else "tab20")
    colour = {u: cmap(i % cmap.N) for i, u in enumerate(uniq)}
    rows = int(np.ceil(len(results) / columns))
    dims = next((r["coords"].shape[1] for r in results if r["coords"] is not None), 2)
    fig = plt.figure(figsize=(3.3 * columns, 3.5 * rows))
    for i, r in enumerate(results):
        ax = fig.add_subplot(rows, columns, i + 1, projection="3d" if dims == 3 else None)
        ax.set_title(r["method"], fontsize=9)
        ax.set_xticks([]), ax.set_yticks([])
        if dims == 3:
            ax.set_zticks([])
        if r["coords"] is None:
            ax.text(0.5, 0.5, "failed:\n" + (r["error"] or "")[:80], ha="center", va="center", fontsize=6,
                    transform=ax.transAxes, wrap=True)
            continue
        Y = r["coords"]
        if labels is None:
            ax.scatter(*Y.T, s=3, color="tab:blue")
        else:
            for u in uniq:
                sel = labels == u
                ax.scatter(*Y[sel].T, s=3, color=colour[u], label=u)
        q = r["quality"]
        text = (f"T={q['trustworthiness']:.3f} C={q['continuity']:.3f}\n"
                f"stress={q['sammon_stress']:.3f} rho={q['distance_rank_correlation']:.3f} {r['seconds']:.1f}s")
        if dims == 3:
            ax.text2D(0.0, -0.12, text, transform=ax.transAxes, fontsize=6.5)
        else:
            ax.set_xlabel(text, fontsize=6.5)
    if labels is not None and results:
        fig.legend(*fig.axes[0].get_legend_handles_labels(), loc="upper right", fontsize=7, markerscale=3)
    if title:
        fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return Path(path)
