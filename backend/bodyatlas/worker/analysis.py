"""The per-dataset analysis task's body: features -> clusters -> map -> representative bodies.

Calls the core (`bodyatlas.population`, `bodyatlas.manifold`) on the dataset's finished
bodies and stores the representative bodies (vertex average of each cluster, measured)
as bodies of the dataset with `source = "representative"`.
"""

from __future__ import annotations

import json

import numpy as np

from bodyatlas.body.measurements import measure
from bodyatlas.body.names import CANONICAL_MEASUREMENTS
from bodyatlas.manifold import quality as quality_mod
from bodyatlas.manifold import registry
from bodyatlas.population import clusters as clusters_mod
from bodyatlas.population import representatives as reps_mod
from bodyatlas.store.models import Body
from bodyatlas.store.repositories import BodyRepository
from bodyatlas.worker.context import blobs, body_vertices, jsonable, store, store_mesh


def _features(bodies: list[Body], kind: str) -> tuple[list[Body], np.ndarray]:
    if kind == "measurements":
        names = [n for n in CANONICAL_MEASUREMENTS if all(n in (b.measurements or {}) for b in bodies)]
        if not names:
            raise ValueError("the bodies have no measurements in common to analyse")
        X = np.array([[b.measurements[n] for n in names] for b in bodies], dtype=float)
        return bodies, (X - X.mean(0)) / np.maximum(X.std(0), 1e-9)  # z-scores: mm of a girth ~ mm of a breadth
    kept = [b for b in bodies if b.spectrum_key]
    if not kept:
        raise ValueError("no body of the dataset has a spectrum yet")
    spectra = [json.loads(blobs().get(b.spectrum_key))["eigenvalues"] for b in kept]
    k = min(len(s) for s in spectra)
    return kept, np.array([s[:k] for s in spectra], dtype=float)


def analyse_dataset(dataset_id: str, analysis_id: str, params: dict, progress) -> dict:
    with store() as s:
        bodies = [b for b in BodyRepository(s).of_dataset(dataset_id, state="SUCCESS") if b.mesh_key]
    if len(bodies) < 3:
        raise ValueError(f"an analysis needs at least 3 finished bodies, the dataset has {len(bodies)}")
    bodies, X = _features(bodies, params.get("features", "spectrum"))
    genders = [b.gender for b in bodies]
    by_gender = bool(params.get("by_gender", True)) and all(g in ("male", "female") for g in genders)
    chest = np.array([(b.measurements or {}).get("chest_girth", np.nan) for b in bodies], dtype=float)
    progress(0.15, f"clustering {len(bodies)} bodies ({params.get('cluster_method', 'ward')})")
    labels = clusters_mod.cluster_population(X, genders if by_gender else None, n_clusters=int(params.get("clusters", 6)),
                                             method=params.get("cluster_method", "ward"), by_gender=by_gender,
                                             order_by=None if np.isnan(chest).any() else chest)
    method = params.get("method", "sammon")
    n_components = int(params.get("n_components", 2))
    progress(0.3, f"{method} map")
    extra = dict(params.get("params") or {})
    Y = registry.embed(method, X, n_components, labels=labels if method in registry.SUPERVISED else None, **extra)
    Y = np.asarray(Y, dtype=float)
    quality = {}
    if len(X) > 21:
        progress(0.55, "map quality")
        quality = quality_mod.map_quality(X, Y, k=10)

    progress(0.65, "representative bodies")
    reps = reps_mod.cluster_representatives(labels, X, lambda i: body_vertices(bodies[i]))
    sizes = {r["label"]: r for r in clusters_mod.cluster_sizes(labels, genders)}
    cluster_rows, new_bodies = [], []
    for n, lab in enumerate(sorted(reps, key=clusters_mod.label_sort_key)):
        rep = reps[lab]
        avg = np.asarray(rep["average"], dtype=float)
        values = {k: round(float(v), 2) for k, v in measure(avg).items()}
        g = sizes[lab]["gender"]
        body = Body(dataset_id=dataset_id, source="representative", parent_id=analysis_id, name=f"cluster {lab}",
                    gender=g if g in ("male", "female") else None, state="SUCCESS", stage="done",
                    mesh_key=store_mesh(avg), measurements=values)
        new_bodies.append(body)
        members = [int(i) for i in rep["members"]]
        measured = [bodies[i].measurements or {} for i in members]
        members_mean = {k: round(float(np.mean([m[k] for m in measured])), 2)
                        for k in values if all(k in m for m in measured)}
        cluster_rows.append({"label": lab, "gender": g, "size": len(members), "body": body,
                             "medoid_body_id": bodies[rep["medoid"]].id,
                             "measurements": values, "members_mean": members_mean})
        progress(0.65 + 0.3 * (n + 1) / len(reps), f"representative body of cluster {lab}")
    # one short write transaction (SQLite: progress updates from this process must not wait on it)
    with store() as s:
        BodyRepository(s).delete_representatives(dataset_id, analysis_id)  # idempotent on a rerun
        s.add_all(new_bodies)
        s.commit()
    for row in cluster_rows:
        row["representative_body_id"] = row.pop("body").id
    points = []
    for i, b in enumerate(bodies):
        p = {"body_id": b.id, "x": round(float(Y[i, 0]), 6), "y": round(float(Y[i, 1]), 6), "cluster": str(labels[i]),
             "gender": b.gender}
        if n_components == 3:
            p["z"] = round(float(Y[i, 2]), 6)
        points.append(p)
    return jsonable({"method": method, "n_components": n_components, "features": params.get("features", "spectrum"),
                     "n_features": int(X.shape[1]), "by_gender": by_gender, "points": points,
                     "clusters": cluster_rows, "quality": quality})
