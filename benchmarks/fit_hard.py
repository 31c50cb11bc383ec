"""Benchmark of `fit_scan` on raw-scan-like inputs (`hard_scans.make_hard_scan`) -> reports/fitting.md.

Every scan (a body outside the model: bumps of 1-2 cm, asymmetric limbs and trunk; marching
cubes; floor, 0.3 % strays, small pieces, occlusions; mesh, point cloud or multi-mesh scene;
any rotation; mm/cm/m/in) is fitted twice, with its 23 noisy landmarks and without any.

Score: the fitted body is taken to the scan's frame (`FitResult.in_scan_frame`), then to the
ground truth's frame by undoing the generator's placement, then aligned to the ground truth
by a least-squares similarity (`hard_scans.similarity_aligned_errors`, written apart from
the fitter), and compared vertex by vertex over the 13,348 skin vertices: mean and p95 per
scan. The error without the similarity (the known placement only) is kept in the JSON too.

Quality flag precision: of the fits the report calls "good", the share meeting the target
(mean <= 5 mm and p95 <= 15 mm with landmarks, <= 6 / 18 mm without).
Refusals: a box and an empty scan must be refused with a sentence.

    OMP_NUM_THREADS=1 python benchmarks/fit_hard.py --n 20 --seed 5000 --out reports/fitting.md --json /tmp/fit.json
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import hard_scans  # noqa: E402

TARGETS = {"landmarks": (5.0, 15.0), "no_landmarks": (6.0, 18.0)}


def run_one(scan, gt, meta, skin, landmarks, seed):
    from bodyatlas.fitting import fit_scan

    t = time.perf_counter()
    try:
        res = fit_scan(scan, landmarks=landmarks, seed=seed)
    except ValueError as exc:
        return {"refused": str(exc), "runtime_s": time.perf_counter() - t}
    runtime = time.perf_counter() - t
    canon = hard_scans.to_canonical(res.in_scan_frame(), meta)
    err = hard_scans.similarity_aligned_errors(canon, gt, skin)
    raw = np.linalg.norm(canon - gt, axis=1)[skin]
    rep = res.report
    return {"mean_mm": float(err.mean()), "p95_mm": float(np.percentile(err, 95)),
            "placement_mean_mm": float(raw.mean()), "placement_p95_mm": float(np.percentile(raw, 95)),
            "runtime_s": runtime, "quality": rep["quality"], "quality_reasons": rep["quality_reasons"],
            "refused": rep["quality"] == "failed" and rep["quality_reasons"][0] if rep["quality"] == "failed" else None,
            "unit_ok": rep["unit"] == meta["unit"], "cleanup": rep.get("cleanup"),
            "orientation": rep.get("orientation", {}).get("chosen"),
            "scan_to_body_p95_mm": rep["scan_to_body"]["p95_mm"]}


def refusals():
    import trimesh

    from bodyatlas.fitting import fit_scan

    out = {}
    box = trimesh.creation.box(extents=(500, 300, 1750)).subdivide().subdivide().subdivide().subdivide()
    res = fit_scan(box, unit="mm")
    out["box"] = {"quality": res.report["quality"], "sentence": (res.report["quality_reasons"] or [""])[0]}
    try:
        fit_scan(np.zeros((0, 3)))
        out["empty"] = {"refused": False}
    except ValueError as exc:
        out["empty"] = {"refused": True, "sentence": str(exc)}
    return out


def markdown(rows, summary, info) -> str:
    lines = ["# Fitting raw scans: hard generated scans, with and without landmarks", "",
             f"Command: `{info['command']}`  ", f"Commit: `{info['commit']}`; load average before/after: "
             f"{info['load_before']} / {info['load_after']} (2-core machine shared with other sessions); "
             f"{info['date']}", "",
             "Scans: `benchmarks/hard_scans.py` (out-of-model bumps of 1-2 cm, asymmetric limbs and trunk, "
             "marching cubes, floor in 70 %, 0.3 % strays, small pieces, occluded armpits/crotch/inner thighs/"
             "inner arms/soles/head top, mesh / point cloud / multi-mesh GLB, any rotation, mm/cm/m/in). "
             "Error: per skin vertex, after undoing the known placement and a least-squares similarity to the "
             "ground truth (an implementation separate from the fitter's). Targets: with landmarks mean <= 5 mm "
             "and p95 <= 15 mm, without mean <= 6 mm and p95 <= 18 mm, on every scan, none refused; <= 30 s per "
             "200k-point scan.", "",
             "| scan | kind | unit | points (clutter) | floor | LM mean | LM p95 | LM s | LM flag | no-LM mean | "
             "no-LM p95 | no-LM s | no-LM flag |", "|" + "---|" * 13]
    def cell(r, k):
        if r.get("refused") and "mean_mm" not in r:
            return "refused", "", f"{r['runtime_s']:.1f}", "refused"
        ok = r["mean_mm"] <= TARGETS[k][0] and r["p95_mm"] <= TARGETS[k][1]
        mark = "" if ok else " ✗"
        return f"{r['mean_mm']:.1f}{mark}", f"{r['p95_mm']:.1f}", f"{r['runtime_s']:.1f}", r["quality"]
    for r in rows:
        a, b = cell(r["landmarks"], "landmarks"), cell(r["no_landmarks"], "no_landmarks")
        lines.append(f"| {r['seed']} | {r['kind']} | {r['unit']} | {r['n_vertices']} ({r['n_clutter']}) | "
                     f"{'yes' if r['floor'] else 'no'} | " + " | ".join(a) + " | " + " | ".join(b) + " |")
    lines += ["", "## Summary", ""]
    for k, s in summary["modes"].items():
        lines.append(f"- **{k.replace('_', ' ')}**: mean of means {s['mean_mm']:.2f} mm (worst {s['worst_mean_mm']:.2f}),"
                     f" mean p95 {s['p95_mm']:.2f} mm (worst {s['worst_p95_mm']:.2f}); {s['meet_target']}/{s['n']} "
                     f"scans meet the target; refused {s['refused']}; time mean {s['runtime_mean_s']:.1f} s, max "
                     f"{s['runtime_max_s']:.1f} s (max at >= 180k points: {s['runtime_max_200k_s']}); "
                     f"flagged good {s['good']} of which {s['good_correct']} meet the target "
                     f"(precision {s['good_precision']}); units right {s['unit_ok']}/{s['n']}")
    ref = summary["refusals"]
    lines += ["", f"- box (500 x 300 x 1750 mm): quality `{ref['box']['quality']}` — “{ref['box']['sentence']}”",
              f"- empty scan: refused {ref['empty']['refused']} — “{ref['empty'].get('sentence', '')}”", ""]
    return "\n".join(lines)


def summarise(rows, key):
    rs = [r[key] for r in rows]
    fitted = [r for r in rs if "mean_mm" in r]
    tm, tp = TARGETS[key]
    meets = [r for r in fitted if r["mean_mm"] <= tm and r["p95_mm"] <= tp and r["quality"] != "failed"]
    good = [r for r in fitted if r["quality"] == "good"]
    good_ok = [r for r in good if r["mean_mm"] <= tm and r["p95_mm"] <= tp]
    big = [r["runtime_s"] for r, row in zip(rs, rows) if row["n_vertices"] >= 180_000]
    return {"n": len(rs), "mean_mm": float(np.mean([r["mean_mm"] for r in fitted])) if fitted else float("nan"),
            "worst_mean_mm": float(max(r["mean_mm"] for r in fitted)) if fitted else float("nan"),
            "p95_mm": float(np.mean([r["p95_mm"] for r in fitted])) if fitted else float("nan"),
            "worst_p95_mm": float(max(r["p95_mm"] for r in fitted)) if fitted else float("nan"),
            "meet_target": len(meets), "refused": sum(1 for r in rs if r.get("refused")),
            "runtime_mean_s": float(np.mean([r["runtime_s"] for r in rs])),
            "runtime_max_s": float(max(r["runtime_s"] for r in rs)),
            "runtime_max_200k_s": f"{max(big):.1f} s" if big else "none that large",
            "good": len(good), "good_correct": len(good_ok),
            "good_precision": f"{len(good_ok) / len(good):.2f}" if good else "n/a",
            "unit_ok": sum(1 for r in fitted if r["unit_ok"])}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=20)
    p.add_argument("--seed", type=int, default=5000)
    p.add_argument("--out", type=Path, default=None, help="write the markdown report here")
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--modes", default="landmarks,no_landmarks")
    args = p.parse_args(argv)
    from bodyatlas.body.template import load_template

    skin = load_template().component_labels == 0
    load_before = " ".join(f"{x:.1f}" for x in os.getloadavg())
    rows = []
    for k in range(args.n):
        seed = args.seed + k
        t = time.perf_counter()
        scan, gt, meta = hard_scans.make_hard_scan(seed)
        gen = time.perf_counter() - t
        row = {"seed": seed, "kind": meta["kind"], "unit": meta["unit"], "n_vertices": meta["n_vertices"],
               "n_clutter": meta["n_clutter_points"], "floor": meta["floor"], "generate_s": gen}
        for mode in args.modes.split(","):
            row[mode] = run_one(scan, gt, meta, skin, meta["landmarks"] if mode == "landmarks" else None, seed)
        rows.append(row)
        print(json.dumps({k2: (v if not isinstance(v, dict) else {a: b for a, b in v.items()
                                                                   if a in ("mean_mm", "p95_mm", "runtime_s", "quality", "refused", "orientation")})
                          for k2, v in row.items()}), flush=True)
    summary = {"modes": {m: summarise(rows, m) for m in args.modes.split(",")}, "refusals": refusals()}
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                            cwd=Path(__file__).parent).stdout.strip()
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True, text=True,
                           cwd=Path(__file__).parent).stdout.strip()
    info = {"command": "python benchmarks/fit_hard.py " + " ".join(argv if argv is not None else sys.argv[1:]),
            "commit": commit + (" (with uncommitted changes)" if dirty else ""),
            "load_before": load_before, "load_after": " ".join(f"{x:.1f}" for x in os.getloadavg()),
            "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}
    print(json.dumps(summary, indent=2))
    if args.json:
        args.json.write_text(json.dumps({"summary": summary, "scans": rows, "info": info}, indent=2, default=str))
    if args.out:
        args.out.write_text(markdown(rows, summary, info))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
