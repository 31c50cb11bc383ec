"""`bodyatlas analyze DIR --embed sammon --clusters 6 [--by-gender] --out ADIR`.

Reads a population folder (DIR/population.json from `bodyatlas synth`, or a folder of
PLY bodies in template topology), computes the bodies' spectra (cached in ADIR), clusters
them (Ward on Euclidean distances of the spectra, per gender with --by-gender), maps them
(any method of the manifold registry) and writes

    ADIR/analysis.json            labels, map coordinates, measurements, clusters, map quality
    ADIR/representatives/<label>.ply|.glb   vertex-average body of each cluster
    ADIR/cluster_sizes.md         the size table (the seed's Table 3)
    ADIR/map.png, ADIR/measurements.png, ADIR/measurements_3d.png, ADIR/representatives.png
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from bodyatlas.commands.common import CommandError, emit, progress_bar


def register(sub) -> None:
    p = sub.add_parser("analyze", help="map, cluster and summarise a population of bodies")
    p.add_argument("dir", nargs="?", help="population folder (population.json from `synth`, or PLY bodies)")
    p.add_argument("--embed", default="sammon", help="manifold map method (see --list-methods)")
    p.add_argument("--dims", type=int, default=2, choices=(2, 3), help="map dimension")
    p.add_argument("--clusters", type=int, default=6, help="clusters (per gender with --by-gender)")
    p.add_argument("--cluster-method", default="ward", choices=("ward", "kmeans", "gmm"))
    p.add_argument("--by-gender", action="store_true", help="cluster and map men and women separately")
    p.add_argument("--operator", default="mds", choices=("mds", "lbo", "power"), help="spectrum operator")
    p.add_argument("--k", type=int, default=300, help="eigenvalues per spectrum")
    p.add_argument("--scale", default="none", choices=("none", "standard", "log"),
                   help="feature scaling before distances (none = the seed's raw eigenvalues)")
    p.add_argument("--order-by", default="chest_girth", help="measurement ordering the cluster labels")
    p.add_argument("--no-glb", action="store_true", help="write representatives as PLY only")
    p.add_argument("--out", required=False, help="output folder ADIR")
    p.add_argument("--list-methods", action="store_true", help="print the available map methods and exit")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=run)


def _progress(total: int, desc: str):
    from tqdm import tqdm  # noqa: PLC0415

    # shown in logs too (not only on a terminal), at most every 5 s
    return tqdm(total=total, desc=desc, file=sys.stderr, leave=False, mininterval=5.0)


def load_population(folder: Path) -> list[dict]:
    """[{"id", "gender", "mesh": Path, "achieved": {...}}] of a synth folder or a folder of PLYs."""
    if not folder.is_dir():
        raise CommandError(f"population folder {folder} does not exist")
    index = folder / "population.json"
    if index.exists():
        try:
            doc = json.loads(index.read_text())
            bodies = doc["bodies"]
        except (json.JSONDecodeError, KeyError, TypeError):
            raise CommandError(f"{index} is not a population index (needs a 'bodies' list)") from None
        out = []
        for b in bodies:
            if "id" not in b or "mesh" not in b:
                raise CommandError(f"{index}: every body needs an 'id' and a 'mesh'")
            out.append({"id": str(b["id"]), "gender": b.get("gender"), "mesh": folder / b["mesh"],
                        "achieved": b.get("achieved") or {}})
    else:
        meshes = sorted(folder.glob("*.ply")) or sorted((folder / "bodies").glob("*.ply"))
        out = [{"id": m.stem, "gender": None, "mesh": m, "achieved": {}} for m in meshes]
    if not out:
        raise CommandError(f"{folder} holds no bodies (no population.json and no .ply files)")
    missing = [b["mesh"] for b in out if not b["mesh"].exists()]
    if missing:
        raise CommandError(f"{len(missing)} body meshes are missing, e.g. {missing[0]}")
    return out


def _spectra(stack: np.ndarray, faces: np.ndarray, ids: list[str], operator: str, k: int, out: Path) -> np.ndarray:
    """Spectra of all bodies, reusing ADIR/spectra.npz when it holds the same bodies, operator and k."""
    cache = out / f"spectra-{operator}-{k}.npz"
    if cache.exists():
        z = np.load(cache, allow_pickle=False)
        if list(z["ids"]) == ids and z["spectra"].shape == (len(ids), k):
            return z["spectra"]
    from bodyatlas.spectrum import batch_spectra  # noqa: PLC0415

    chunk = 100  # each batch places its eigen-solver shifts from its first body, then runs in parallel
    parts = []
    with progress_bar("spectra", len(stack), "body", mininterval=5.0) as progress:
        for s in range(0, len(stack), chunk):
            part = stack[s:s + chunk]
            parts.append(batch_spectra(part, faces, operator=operator, k=k,
                                       progress=lambda f, m, s=s, n=len(part): progress((s + f * n) / len(stack), m)))
    spectra = np.concatenate(parts)
    np.savez(cache, ids=np.array(ids), spectra=spectra)
    return spectra


def analyze_population(folder: Path, out: Path, embed_method: str = "sammon", dims: int = 2, n_clusters: int = 6,
                       cluster_method: str = "ward", by_gender: bool = False, operator: str = "mds", k: int = 300,
                       scale: str = "none", order_by: str = "chest_girth", glb: bool = True) -> dict:
    from bodyatlas.body.export import export_mesh, load_body_vertices  # noqa: PLC0415
    from bodyatlas.body.names import CANONICAL_MEASUREMENTS  # noqa: PLC0415
    from bodyatlas.body.template import load_template  # noqa: PLC0415
    from bodyatlas.manifold.registry import EMBEDDINGS  # noqa: PLC0415
    from bodyatlas.population import plots  # noqa: PLC0415
    from bodyatlas.population.analysis import AnalysisParams, analyse, scale_features  # noqa: PLC0415
    from bodyatlas.population.clusters import cluster_size_table  # noqa: PLC0415

    started = time.perf_counter()
    method = embed_method.lower().replace("-", "_")
    if method not in EMBEDDINGS:
        raise CommandError(f"unknown map method {embed_method!r}: use one of {', '.join(sorted(EMBEDDINGS))}")
    if n_clusters < 1:
        raise CommandError("--clusters must be at least 1")
    if order_by not in CANONICAL_MEASUREMENTS:
        raise CommandError(f"--order-by must be a canonical measurement ({', '.join(CANONICAL_MEASUREMENTS)})")
    bodies = load_population(folder)
    n = len(bodies)
    genders = [(b["gender"] or "unknown").lower() for b in bodies]
    if by_gender and any(g not in ("male", "female") for g in genders):
        raise CommandError("--by-gender needs every body's gender in population.json ('male' or 'female')")
    groups_n = {g: genders.count(g) for g in set(genders)} if by_gender else {"all": n}
    small = {g: c for g, c in groups_n.items() if c < max(n_clusters + 1, 5)}
    if small:
        raise CommandError(f"too few bodies to map and cluster into {n_clusters}: {small}")
    template = load_template()
    out.mkdir(parents=True, exist_ok=True)
    (out / "representatives").mkdir(exist_ok=True)

    stack = np.empty((n, template.n_vertices, 3), dtype=np.float32)
    bar = _progress(n, "reading bodies")
    for i, b in enumerate(bodies):
        try:
            stack[i] = load_body_vertices(b["mesh"].read_bytes(), template.n_vertices)
        except ValueError as exc:
            raise CommandError(f"body {b['id']}: {exc}") from None
        bar.update(1)
    bar.close()

    # measurements: the tape-measured values synth recorded, else measure the meshes now
    meas = {m: np.full(n, np.nan) for m in CANONICAL_MEASUREMENTS}
    todo = [i for i, b in enumerate(bodies) if any(m not in b["achieved"] for m in CANONICAL_MEASUREMENTS)]
    for i, b in enumerate(bodies):
        for m in CANONICAL_MEASUREMENTS:
            if m in b["achieved"]:
                meas[m][i] = float(b["achieved"][m])
    if todo:
        from bodyatlas.body.measurements import measure  # noqa: PLC0415

        bar = _progress(len(todo), "measuring bodies")
        for i in todo:
            for m, val in measure(stack[i].astype(np.float64)).items():
                meas[m][i] = val
            bar.update(1)
        bar.close()

    ids = [b["id"] for b in bodies]
    t0 = time.perf_counter()
    spectra = _spectra(stack, template.faces, ids, operator, k, out)
    t_spectra = time.perf_counter() - t0

    features = scale_features(spectra, scale)
    params = AnalysisParams(method=method, n_components=dims, n_clusters=n_clusters, cluster_method=cluster_method,
                            by_gender=by_gender, map_per_gender=by_gender)
    bar = _progress(100, "clustering and mapping")

    def progress(fraction: float, message: str) -> None:
        bar.set_description(message, refresh=False)
        bar.update(round(100 * fraction) - bar.n)

    t0 = time.perf_counter()
    result = analyse(features, genders, params, progress, order_by=meas[order_by],
                     load_vertices=lambda i: stack[i].astype(np.float64))
    bar.close()
    t_analysis = time.perf_counter() - t0
    labels, coords, groups = result.labels, result.coords, result.groups

    clusters = []
    rep_bodies, rep_titles = [], []
    for c in result.clusters:
        lab, members, average = c.label, c.members, c.average
        (out / "representatives" / f"{lab}.ply").write_bytes(export_mesh(average, template.faces, "ply"))
        if glb:
            (out / "representatives" / f"{lab}.glb").write_bytes(export_mesh(average, template.faces, "glb"))
        clusters.append({
            "label": lab,
            "gender": genders[members[0]] if by_gender else None,
            "size": int(len(members)),
            "mean": {m: float(np.nanmean(meas[m][members])) for m in CANONICAL_MEASUREMENTS},
            "sd": {m: float(np.nanstd(meas[m][members])) for m in CANONICAL_MEASUREMENTS},
            "representative": f"representatives/{lab}.ply",
            "representative_glb": f"representatives/{lab}.glb" if glb else None,
            "representative_measurements": c.measurements,
            "medoid": ids[c.medoid],
        })
        rep_bodies.append(average)
        rep_titles.append(f"{lab} (n={len(members)})")

    table = cluster_size_table(labels, genders if by_gender else None)
    (out / "cluster_sizes.md").write_text(table + "\n")
    title = f"{method} of {operator} spectra (k={k})"
    plots.plot_map(coords, labels, out / "map.png", title=title, groups=groups)
    plots.plot_measurement_pairs(meas, labels, out / "measurements.png", groups=groups)
    plots.plot_measurements_3d(meas, labels, out / "measurements_3d.png", groups=groups)
    keep = template.component_labels[template.faces[:, 0]] == 0
    plots.render_bodies(rep_bodies, template.faces, rep_titles, out / "representatives.png",
                        columns=min(6, len(rep_bodies)), keep_faces=keep)

    doc = {
        "method": method,
        "params": {"dims": dims, "n_clusters": n_clusters, "cluster_method": cluster_method, "operator": operator,
                   "k": k, "scale": scale, "order_by": order_by, "map_per_gender": by_gender,
                   "quality_k": 10},
        "by_gender": by_gender,
        "quality": result.quality,
        "seconds": {"spectra": t_spectra, "cluster": result.seconds["cluster"], "embed": result.seconds["embed"],
                    "analysis": t_analysis,
                    "total": time.perf_counter() - started},
        "bodies": [{"id": ids[i], "gender": bodies[i]["gender"], "cluster": str(labels[i]),
                    "coords": [float(c) for c in coords[i]],
                    "measurements": {m: float(meas[m][i]) for m in CANONICAL_MEASUREMENTS}} for i in range(n)],
        "clusters": clusters,
        "cluster_size_table": table,
        "plots": {"map": "map.png", "measurements": "measurements.png", "measurements_3d": "measurements_3d.png",
                  "representatives": "representatives.png"},
    }
    (out / "analysis.json").write_text(json.dumps(doc, indent=1))
    return doc


def run(args) -> int:
    if args.list_methods:
        from bodyatlas.manifold.registry import DESCRIPTIONS  # noqa: PLC0415

        emit({"methods": DESCRIPTIONS}, args.json,
             "\n".join(f"{name:20s} {desc}" for name, desc in DESCRIPTIONS.items()))
        return 0
    if not args.dir:
        raise CommandError("give the population folder DIR (from `bodyatlas synth`)", code=2)
    if not args.out:
        raise CommandError("--out ADIR is required", code=2)
    if not 1 <= args.k <= 500:
        raise CommandError("--k must be between 1 and 500")
    doc = analyze_population(Path(args.dir), Path(args.out), args.embed, args.dims, args.clusters, args.cluster_method,
                             args.by_gender, args.operator, args.k, args.scale, args.order_by, not args.no_glb)
    summary = {"out": str(args.out), "method": doc["method"], "n_bodies": len(doc["bodies"]),
               "clusters": [{"label": c["label"], "size": c["size"]} for c in doc["clusters"]],
               "quality": doc["quality"], "seconds": doc["seconds"]}
    emit(summary, args.json, f"{len(doc['bodies'])} bodies -> {args.out}/analysis.json\n{doc['cluster_size_table']}")
    return 0
