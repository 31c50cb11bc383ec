"""Reproduce the seed's chapter 6 on ANSUR II bodies and write reports/ansur-clusters.md.

    .venv/bin/python benchmarks/cluster_report.py [--men 180] [--women 120] [--k 100] [--work DIR]
                                                  [--population DIR]

1. Bodies: the first `--men` / `--women` rows of the ANSUR II training split, synthesised in
   template topology by `bodyatlas synth` (issue 3), merged into one population folder
   (or `--population DIR`, an existing synth folder with both genders).
2. `bodyatlas analyze` on it: MDS spectra (k eigenvalues), Ward linkage on their Euclidean
   distances per gender, six clusters each, Sammon maps per gender, representative bodies.
3. Separation of the clusters in chest, waist, neck and sleeve (the seed's Figures 35-37):
   the share of each measurement's variance between clusters (eta^2), and how well the
   cluster can be told from 1, 2, 3 or 4 of the measurements (5-fold cross-validated
   5-nearest-neighbour accuracy on z-scores; chance = largest cluster's share).
4. The comparison sheet of all map methods on the men's spectra (Figures 16-30).
Work files (bodies, spectra) stay in --work; only the report and small PNGs go to reports/.
"""

from __future__ import annotations

import argparse
import itertools
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
ANSUR = REPO.parent / "shared" / "data" / "ansur2"
REPORT = REPO / "reports" / "ansur-clusters.md"
FIGS = REPO / "reports" / "ansur-clusters"
GARMENT = ("chest_girth", "waist_girth", "neck_girth", "sleeve_length")
SEED_TABLE_3 = {"male": [39, 10, 17, 97, 102, 146], "female": [41, 34, 60, 73, 9, 41]}


def synth(work: Path, men: int, women: int) -> Path:
    """Synthesise both genders with `bodyatlas synth` and merge them into work/pop."""
    exe = [sys.executable, "-m", "bodyatlas.cli"]
    parts = []
    for gender, n, csv in (("male", men, "ANSUR_II_MALE_train.csv"), ("female", women, "ANSUR_II_FEMALE_train.csv")):
        out = work / gender
        if not (out / "population.json").exists():
            t0 = time.perf_counter()
            if (REPO / "backend" / "bodyatlas" / "commands" / "synth.py").exists():
                subprocess.run(exe + ["synth", "--from", str(ANSUR / csv), "--gender", gender, "--limit", str(n),
                                      "--out", str(out)], check=True)
            else:  # the CLI is not there yet: the same synthesis through its Python entry point
                synth_direct(out, gender, n, ANSUR / csv)
            print(f"synth {gender}: {n} rows in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
        doc = json.loads((out / "population.json").read_text())
        doc["bodies"] = doc["bodies"][:n]  # the folder may hold more rows from an earlier, larger run
        parts.append((gender, doc))
    pop = work / "pop"
    pop.mkdir(parents=True, exist_ok=True)
    bodies, skipped = [], []
    for gender, doc in parts:
        for b in doc["bodies"]:
            bodies.append({**b, "id": f"{gender[0]}{b['id']}", "gender": b.get("gender") or gender,
                           "mesh": f"../{gender}/{b['mesh']}"})
        skipped += [{**s, "gender": gender} for s in doc.get("skipped", [])]
    (pop / "population.json").write_text(json.dumps({"bodies": bodies, "skipped": skipped}))
    return pop


def synth_direct(out: Path, gender: str, n: int, csv: Path) -> None:
    """`bodyatlas.body.synthesis.synthesize` on the first n rows, written as a synth folder."""
    from bodyatlas.body.export import export_mesh
    from bodyatlas.body.synthesis import synthesize
    from bodyatlas.body.tables import read_population_table
    from bodyatlas.body.template import load_template

    table = read_population_table(csv)
    idx = np.arange(min(n, len(table.ids)))
    table = table.select(np.isin(np.arange(len(table.ids)), idx))
    targets = {m: v for m, v in table.values.items()}
    res = synthesize(targets, [gender] * len(table.ids))
    faces = load_template().faces
    (out / "bodies").mkdir(parents=True, exist_ok=True)
    bodies = []
    for i, pid in enumerate(table.ids):
        (out / "bodies" / f"{pid}.ply").write_bytes(export_mesh(res.vertices[i], faces, "ply"))
        bodies.append({"id": str(pid), "gender": gender, "mesh": f"bodies/{pid}.ply",
                       "target": {m: float(res.target[m][i]) for m in res.target},
                       "achieved": {m: float(res.achieved[m][i]) for m in res.achieved}})
    skipped = [s if isinstance(s, dict) else {"row": getattr(s, "row", None), "reason": str(getattr(s, "reason", s))}
               for s in table.skipped]
    (out / "population.json").write_text(json.dumps({"bodies": bodies, "skipped": skipped}))


def separation(meas: dict[str, np.ndarray], labels: np.ndarray, idx: np.ndarray) -> dict:
    from sklearn.model_selection import StratifiedKFold, cross_val_score
    from sklearn.neighbors import KNeighborsClassifier

    lab = labels[idx]
    out = {"eta2": {}, "knn": {}}
    for m in GARMENT:
        x = meas[m][idx]
        between = sum((lab == u).sum() * (x[lab == u].mean() - x.mean()) ** 2 for u in set(lab))
        out["eta2"][m] = float(between / (((x - x.mean()) ** 2).sum()))
    counts = np.unique(lab, return_counts=True)[1]
    out["chance"] = float(counts.max() / counts.sum())
    cv = StratifiedKFold(5, shuffle=True, random_state=0) if counts.min() >= 5 else 3
    for size in range(1, len(GARMENT) + 1):
        scores = {}
        for combo in itertools.combinations(GARMENT, size):
            Z = np.column_stack([meas[m][idx] for m in combo])
            Z = (Z - Z.mean(0)) / Z.std(0)
            scores[combo] = float(cross_val_score(KNeighborsClassifier(5), Z, lab, cv=cv).mean())
        best = max(scores, key=scores.get)
        out["knn"][size] = {"mean": float(np.mean(list(scores.values()))), "best": scores[best], "best_dims": best}
    return out


def small_png(src: Path, dst: Path, max_bytes: int = 400_000) -> None:
    dst.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src, dst)
    if dst.stat().st_size > max_bytes:  # re-render smaller through matplotlib's image IO
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        img = plt.imread(src)
        step = int(np.ceil(np.sqrt(dst.stat().st_size / max_bytes)))
        plt.imsave(dst, img[::step, ::step])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--men", type=int, default=180)
    ap.add_argument("--women", type=int, default=120)
    ap.add_argument("--k", type=int, default=100)
    ap.add_argument("--work", default="/tmp/bodyatlas-ch6")
    ap.add_argument("--population", help="an existing population folder (skips synthesis)")
    ap.add_argument("--population-note", default="", help="how the population was made, for the report")
    ap.add_argument("--sheet-methods", default="", help="comma list (default: all)")
    args = ap.parse_args()
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)

    from bodyatlas.commands.analyze import analyze_population
    from bodyatlas.commands.common import progress_bar
    from bodyatlas.manifold.registry import EMBEDDINGS
    from bodyatlas.manifold.sheet import compare_methods, plot_sheet

    pop = Path(args.population) if args.population else synth(work, args.men, args.women)
    t0 = time.perf_counter()
    doc = analyze_population(pop, work / "analysis", "sammon", 2, 6, "ward", True, "mds", args.k)
    t_analyze = time.perf_counter() - t0
    bodies = doc["bodies"]
    labels = np.array([b["cluster"] for b in bodies])
    genders = np.array([b["gender"] for b in bodies])
    meas = {m: np.array([b["measurements"][m] for b in bodies]) for m in bodies[0]["measurements"]}
    sep = {g: separation(meas, labels, np.flatnonzero(genders == g)) for g in ("male", "female")}

    spectra = np.load(work / "analysis" / f"spectra-mds-{args.k}.npz")["spectra"]
    men = np.flatnonzero(genders == "male")
    methods = [m for m in args.sheet_methods.split(",") if m] or None
    with progress_bar("maps", len(methods) if methods else len(EMBEDDINGS), "map") as progress:
        sheet = compare_methods(spectra[men], labels=labels[men], methods=methods, n_components=2, progress=progress)
    plot_sheet(sheet, labels[men], work / "analysis" / "sheet.png",
               title=f"maps of {len(men)} men's MDS spectra (k={args.k}), coloured by Ward cluster")

    for name in ("map.png", "representatives.png", "measurements.png", "measurements_3d.png", "sheet.png"):
        small_png(work / "analysis" / name, FIGS / name)

    src = json.loads((pop / "population.json").read_text())
    err = {m: np.array([b["achieved"][m] - b["target"][m] for b in src["bodies"]
                        if m in (b.get("target") or {}) and m in (b.get("achieved") or {})]) for m in GARMENT + ("stature", "hip_girth")}
    write_report(doc, sep, sheet, args, t_analyze, src, err)
    print(f"wrote {REPORT}")


def write_report(doc, sep, sheet, args, t_analyze, src, err) -> None:
    clusters = doc["clusters"]
    n_m = sum(c["size"] for c in clusters if c["gender"] == "male")
    n_f = sum(c["size"] for c in clusters if c["gender"] == "female")
    L = []
    L.append("# Chapter 6 on ANSUR II: clusters of body shapes and their representative bodies\n")
    L.append(f"Made by `benchmarks/cluster_report.py --men {args.men} --women {args.women} --k {args.k}` "
             f"({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}). {args.population_note}\n")
    L.append("## Population\n")
    L.append(f"{n_m} men and {n_f} women: the first rows of the ANSUR II training split "
             f"(`../shared/data/ansur2/`), each synthesised as an Anny body in template topology by "
             f"`bodyatlas synth` (issue 3); {len(src.get('skipped', []))} rows skipped. How close the bodies "
             f"are to their rows (achieved - target, mm):\n")
    L.append("| measurement | median abs | 90th pct abs | max abs |\n| --- | ---: | ---: | ---: |")
    for m, e in err.items():
        if len(e):
            a = np.abs(e)
            L.append(f"| {m} | {np.median(a):.1f} | {np.percentile(a, 90):.1f} | {a.max():.1f} |")
    L.append("")
    L.append("## Method\n")
    L.append(f"As the seed's 6.5: each body's Metric Dependent Spectrum (MDS operator, the first {args.k} "
             "non-zero eigenvalues, raw, in 1/mm), Ward linkage on the Euclidean distances between spectra, "
             "**per gender**, cut at six clusters; Sammon maps of the spectra per gender; the representative "
             "body of a cluster is the vertex-wise average of its members (and the medoid is the member nearest "
             "all others). Labels are ordered by the cluster's mean chest girth (1 = smallest), so M1..M6 and "
             f"F1..F6 read as sizes. Whole analysis: {t_analyze:.0f} s (spectra {doc['seconds']['spectra']:.0f} s, "
             f"clustering {doc['seconds']['cluster']:.2f} s, maps {doc['seconds']['embed']:.1f} s).\n")
    L.append("## Cluster sizes (the seed's Table 3)\n")
    L.append("| cluster | men (ours) | women (ours) | men (seed, CAESAR/Santos) | women (seed) |\n| --- | ---: | ---: | ---: | ---: |")
    size = {c["label"]: c["size"] for c in clusters}
    for i in range(1, 7):
        L.append(f"| {i} | {size.get(f'M{i}', '')} | {size.get(f'F{i}', '')} | {SEED_TABLE_3['male'][i - 1]} | "
                 f"{SEED_TABLE_3['female'][i - 1]} |")
    L.append(f"| total | {n_m} | {n_f} | 411 | 258 |\n")
    L.append("The seed's cluster numbers are in its own (arbitrary) order; ours are ordered by chest girth, so "
             "compare the spread of sizes, not row by row.\n")
    L.append("## Representative bodies\n")
    L.append("![representative bodies](ansur-clusters/representatives.png)\n")
    L.append("Tape measurements (mm) of each cluster: the mean over its members, and in brackets the "
             "measurement of the vertex-average body itself.\n")
    head = ("stature", "chest_girth", "waist_girth", "hip_girth", "neck_girth", "sleeve_length")
    L.append("| cluster | n | " + " | ".join(head) + " | medoid |\n| --- | ---: | " + " | ".join("---:" for _ in head) + " | --- |")
    for c in clusters:
        cells = [f"{c['mean'][m]:.0f} ({c['representative_measurements'][m]:.0f})" for m in head]
        L.append(f"| {c['label']} | {c['size']} | " + " | ".join(cells) + f" | {c['medoid']} |")
    L.append("")
    L.append("## Sammon maps coloured by cluster (the seed's Figure 32)\n")
    L.append("![Sammon maps](ansur-clusters/map.png)\n")
    L.append("| map | trustworthiness (k=10) | continuity (k=10) | Sammon stress | distance rank correlation |\n| --- | ---: | ---: | ---: | ---: |")
    for g, q in doc["quality"].items():
        L.append(f"| {g} | {q['trustworthiness']:.3f} | {q['continuity']:.3f} | {q['sammon_stress']:.4f} | "
                 f"{q['distance_rank_correlation']:.3f} |")
    L.append("")
    L.append("## Separation in chest, waist, neck and sleeve (the seed's Figures 35-37)\n")
    L.append("![measurement pairs](ansur-clusters/measurements.png)\n")
    L.append("![three measurements](ansur-clusters/measurements_3d.png)\n")
    L.append("Share of each measurement's variance that lies between the clusters (eta^2; 1 = the clusters "
             "are disjoint intervals of it, 0 = they do not differ):\n")
    L.append("| gender | " + " | ".join(GARMENT) + " |\n| --- | " + " | ".join("---:" for _ in GARMENT) + " |")
    for g, s in sep.items():
        L.append(f"| {g} | " + " | ".join(f"{s['eta2'][m]:.2f}" for m in GARMENT) + " |")
    L.append("")
    L.append("How well a body's cluster can be told from 1-4 of these measurements (5-nearest-neighbour "
             "classifier, 5-fold cross-validated accuracy; mean over the subsets of that size, and the best subset):\n")
    L.append("| gender | chance | 1 measurement | 2 | 3 | all 4 | best pair |\n| --- | ---: | ---: | ---: | ---: | ---: | --- |")
    for g, s in sep.items():
        k = s["knn"]
        L.append(f"| {g} | {s['chance']:.2f} | {k[1]['mean']:.2f} (best {k[1]['best']:.2f}) | {k[2]['mean']:.2f} | "
                 f"{k[3]['mean']:.2f} | {k[4]['mean']:.2f} | {', '.join(k[2]['best_dims'])} |")
    L.append("")
    L.append("## All map methods on the men's spectra (the seed's Figures 16-30)\n")
    L.append("![comparison sheet](ansur-clusters/sheet.png)\n")
    L.append("| method | trustworthiness | continuity | Sammon stress | rank corr. | seconds |\n| --- | ---: | ---: | ---: | ---: | ---: |")
    for r in sheet:
        if r["quality"] is None:
            L.append(f"| {r['method']} | failed: {r['error'][:60]} | | | | |")
        else:
            q = r["quality"]
            L.append(f"| {r['method']} | {q['trustworthiness']:.3f} | {q['continuity']:.3f} | {q['sammon_stress']:.4f} | "
                     f"{q['distance_rank_correlation']:.3f} | {r['seconds']:.1f} |")
    L.append("")
    L.append("<!-- findings -->\n")
    REPORT.parent.mkdir(parents=True, exist_ok=True)
    findings = ""
    if REPORT.exists() and "<!-- findings -->" in REPORT.read_text():
        findings = REPORT.read_text().split("<!-- findings -->", 1)[1]
    REPORT.write_text("\n".join(L) + findings)
    (FIGS / "summary.json").write_text(json.dumps({"separation": {g: {**s, "knn": {str(k): {**v, "best_dims": list(v["best_dims"])}
                                                                                  for k, v in s["knn"].items()}}
                                                                  for g, s in sep.items()},
                                                   "sizes": {c["label"]: c["size"] for c in clusters},
                                                   "quality": doc["quality"]}, indent=1))


if __name__ == "__main__":
    main()
