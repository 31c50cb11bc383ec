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

    OMP_NUM_THREADS=1 python benchmarks/fit_hard.py --n 20 --seed 5000 --calibration --out reports/fitting.md \
        --json reports/fitting.json
    python benchmarks/fit_hard.py --reflag reports/fitting.json --out reports/fitting.md   # flags with new thresholds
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


def run_one(scan, gt, meta, skin, landmarks, seed, **kw):
    from bodyatlas.fitting import fit_scan
    from bodyatlas.fitting.landmarks import landmark_ids

    t, c = time.perf_counter(), time.process_time()
    try:
        res = fit_scan(scan, landmarks=landmarks, seed=seed, **kw)
    except ValueError as exc:
        return {"refused": str(exc), "runtime_s": time.perf_counter() - t}
    runtime, cpu = time.perf_counter() - t, time.process_time() - c
    canon = hard_scans.to_canonical(res.in_scan_frame(), meta)
    err = hard_scans.similarity_aligned_errors(canon, gt, skin)
    raw = np.linalg.norm(canon - gt, axis=1)[skin]
    rep = res.report
    return {"mean_mm": float(err.mean()), "p95_mm": float(np.percentile(err, 95)),
            "placement_mean_mm": float(raw.mean()), "placement_p95_mm": float(np.percentile(raw, 95)),
            "runtime_s": runtime, "cpu_s": cpu, "quality": rep["quality"],
            "evidence": rep["evidence"], "scan_to_body": rep["scan_to_body"], "coverage": rep["coverage"],
            "detected_landmarks": detected_accuracy(rep["landmarks_detected"], gt, meta, landmark_ids()), "quality_reasons": rep["quality_reasons"],
            "refused": rep["quality"] == "failed" and rep["quality_reasons"][0] if rep["quality"] == "failed" else None,
            "unit_ok": rep["unit"] == meta["unit"], "cleanup": rep.get("cleanup"),
            "orientation": {k: rep["orientation"].get(k) for k in ("chosen_by", "margin", "checked")},
            "scan_to_body_p95_mm": rep["scan_to_body"]["p95_mm"]}


def detected_accuracy(detected: dict, gt, meta, ids) -> dict:
    """Error (mm, known placement undone) of the automatically detected landmarks, by confidence."""
    err = {n: float(np.linalg.norm(hard_scans.to_canonical(np.array(d["position"]), meta) - gt[ids[n]]))
           for n, d in detected.items()}
    conf = {n: d["confidence"] for n, d in detected.items()}
    hi = [e for n, e in err.items() if conf[n] >= 0.5]
    lo = [e for n, e in err.items() if conf[n] < 0.5]
    return {"n": len(err), "n_confident": len(hi), "median_mm_confident": float(np.median(hi)) if hi else None,
            "p90_mm_confident": float(np.percentile(hi, 90)) if hi else None,
            "median_mm_unconfident": float(np.median(lo)) if lo else None}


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


def meets(r, key) -> bool:
    tm, tp = TARGETS["no_landmarks" if key == "degraded" else key]
    return "mean_mm" in r and r["mean_mm"] <= tm and r["p95_mm"] <= tp


def flag_precision(rows, n_calibration: int) -> dict:
    """Precision and recall of quality == "good" against the targets, on the calibration scans (the first
    n_calibration, on which the thresholds were chosen) and on the held-out rest."""
    out = {}
    for part, sel in (("calibration", rows[:n_calibration]), ("held_out", rows[n_calibration:])):
        fits = [(r[k], k) for r in sel for k in ("landmarks", "no_landmarks", "degraded") if k in r and "mean_mm" in r[k]]
        good = [(f, k) for f, k in fits if f["quality"] == "good"]
        right = [(f, k) for f, k in fits if meets(f, k)]
        tp = sum(1 for f, k in good if meets(f, k))
        out[part] = {"fits": len(fits), "flagged_good": len(good), "good_and_right": tp, "right": len(right),
                     "precision": tp / len(good) if good else None, "recall": tp / len(right) if right else None}
    return out


def suggest_thresholds(rows) -> dict:
    """Thresholds for report.GOOD from calibration rows: 1.2 x the largest value among the fits that meet
    their target (every right fit passes, with a margin), for the evidence a wrong fit drives up."""
    right = [r[k] for r in rows for k in ("landmarks", "no_landmarks", "degraded") if k in r and meets(r[k], k)]
    return {key: round(1.2 * max(f["evidence"][key] for f in right), 1)
            for key in ("model_median_mm", "nonrigid_p95_mm") if right}


def reflag(rows):
    """The quality flag of every stored fit recomputed with the fitter's current thresholds."""
    from bodyatlas.fitting.report import quality_flag

    for r in rows:
        for k in ("landmarks", "no_landmarks", "degraded"):
            f = r.get(k)
            if f and "evidence" in f:
                f.update(quality_flag({"scan_to_body": f["scan_to_body"], "coverage": f["coverage"],
                                       "evidence": f["evidence"]}))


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
             "Times: wall-clock seconds (CPU seconds of the process, all threads, in brackets: the shared machine's "
             "load stretches the wall time, not the CPU time).", "",
             "| scan | kind | unit | points (clutter) | floor | LM mean | LM p95 | LM s | LM flag | no-LM mean | "
             "no-LM p95 | no-LM s | no-LM flag |", "|" + "---|" * 13]
    def cell(r, k):
        if r.get("refused") and "mean_mm" not in r:
            return "refused", "", f"{r['runtime_s']:.1f}", "refused"
        ok = r["mean_mm"] <= TARGETS[k][0] and r["p95_mm"] <= TARGETS[k][1]
        mark = "" if ok else " ✗"
        return f"{r['mean_mm']:.1f}{mark}", f"{r['p95_mm']:.1f}", f"{r['runtime_s']:.0f} ({r['cpu_s']:.0f})", r["quality"]
    for r in rows:
        a, b = cell(r["landmarks"], "landmarks"), cell(r["no_landmarks"], "no_landmarks")
        lines.append(f"| {r['seed']} | {r['kind']} | {r['unit']} | {r['n_vertices']} ({r['n_clutter']}) | "
                     f"{'yes' if r['floor'] else 'no'} | " + " | ".join(a) + " | " + " | ".join(b) + " |")
    lines += ["", "## Summary", ""]
    for k, s in summary["modes"].items():
        lines.append(f"- **{k.replace('_', ' ')}**: mean of means {s['mean_mm']:.2f} mm (worst {s['worst_mean_mm']:.2f}),"
                     f" mean p95 {s['p95_mm']:.2f} mm (worst {s['worst_p95_mm']:.2f}); {s['meet_target']}/{s['n']} "
                     f"scans meet the target; refused {s['refused']}; wall time mean {s['runtime_mean_s']:.1f} s, max "
                     f"{s['runtime_max_s']:.1f} s (max at >= 180k points: {s['runtime_max_200k_s']}); CPU time mean "
                     f"{s['cpu_mean_s']:.1f} s, max {s['cpu_max_s']:.1f} s (max at >= 180k points: {s['cpu_max_200k_s']}); "
                     f"flagged good {s['good']} of which {s['good_correct']} meet the target "
                     f"(precision {s['good_precision']}); units right {s['unit_ok']}/{s['n']}")
    fp = summary.get("flag")
    if fp:
        from bodyatlas.fitting.report import GOOD
        lines += ["", "## Quality flag", "",
                  "A fit is *right* when it meets the target of its mode (the short 8+8-iteration calibration fits "
                  "are held to the no-landmark target). Thresholds chosen on the first "
                  f"{summary['n_calibration']} scans (1.2 x the largest model-stage median and non-rigid p95 among their "
                  "right fits; the flags are recomputed from each fit's stored evidence with `--reflag`), precision "
                  "also given on the other, held-out ones. Thresholds: "
                  + ", ".join(f"`{k}` {v}" for k, v in GOOD.items()) + ".", "",
                  "| scans | fits | flagged good | good and right | right | precision | recall |", "|---|---|---|---|---|---|---|"]
        for part, f in fp.items():
            prec = "n/a" if f["precision"] is None else f"{f['precision']:.2f}"
            rec = "n/a" if f["recall"] is None else f"{f['recall']:.2f}"
            lines.append(f"| {part.replace('_', '-')} | {f['fits']} | {f['flagged_good']} | {f['good_and_right']} | "
                         f"{f['right']} | {prec} | {rec} |")
    det = [r[k]["detected_landmarks"] for r in rows for k in ("landmarks", "no_landmarks")
           if "detected_landmarks" in r.get(k, {})]
    if det:
        med = [d["median_mm_confident"] for d in det if d["median_mm_confident"] is not None]
        p90 = [d["p90_mm_confident"] for d in det if d["p90_mm_confident"] is not None]
        lo = [d["median_mm_unconfident"] for d in det if d["median_mm_unconfident"] is not None]
        lines += ["", "## Automatic landmarks", "",
                  f"{det[0]['n']} landmarks detected per fit; confidence >= 0.5 on "
                  f"{np.mean([d['n_confident'] for d in det]):.1f} of them on average; their error (known placement "
                  f"undone, no similarity): median {np.median(med):.1f} mm, p90 {np.median(p90):.1f} mm (medians over "
                  f"fits); the low-confidence ones: median {np.median(lo) if lo else float('nan'):.1f} mm."]
    if summary.get("timing"):
        tm = summary["timing"]
        r = tm["scans"][0]
        lines += ["", "## Time on a large scan at low load", "",
                  f"`{tm['info']['command']}` (commit {tm['info']['commit']}, load average {tm['info']['load_before']} "
                  f"before, {tm['info']['load_after']} after): scan {r['seed']}, {r['n_vertices']} points "
                  f"({r['n_clutter']} clutter), " + "; ".join(
                      f"{k.replace('_', ' ')} {r[k]['runtime_s']:.1f} s wall, {r[k]['cpu_s']:.1f} s CPU, "
                      f"{r[k]['mean_mm']:.1f} / {r[k]['p95_mm']:.1f} mm" for k in ("landmarks", "no_landmarks") if k in r)
                  + "."]
    ref = summary["refusals"]
    lines += ["", f"- box (500 x 300 x 1750 mm): quality `{ref['box']['quality']}` — “{ref['box']['sentence']}”",
              f"- empty scan: refused {ref['empty']['refused']} — “{ref['empty'].get('sentence', '')}”", ""]
    return "\n".join(lines)


def summarise(rows, key):
    rs = [r[key] for r in rows]
    fitted = [r for r in rs if "mean_mm" in r]
    tm, tp = TARGETS[key]
    hits = [r for r in fitted if r["mean_mm"] <= tm and r["p95_mm"] <= tp and r["quality"] != "failed"]
    good = [r for r in fitted if r["quality"] == "good"]
    good_ok = [r for r in good if meets(r, key)]
    big = [r["runtime_s"] for r, row in zip(rs, rows) if row["n_vertices"] >= 180_000]
    big_cpu = [r["cpu_s"] for r, row in zip(rs, rows) if row["n_vertices"] >= 180_000 and "cpu_s" in r]
    cpu = [r["cpu_s"] for r in rs if "cpu_s" in r]
    return {"n": len(rs), "mean_mm": float(np.mean([r["mean_mm"] for r in fitted])) if fitted else float("nan"),
            "worst_mean_mm": float(max(r["mean_mm"] for r in fitted)) if fitted else float("nan"),
            "p95_mm": float(np.mean([r["p95_mm"] for r in fitted])) if fitted else float("nan"),
            "worst_p95_mm": float(max(r["p95_mm"] for r in fitted)) if fitted else float("nan"),
            "meet_target": len(hits), "refused": sum(1 for r in rs if r.get("refused")),
            "runtime_mean_s": float(np.mean([r["runtime_s"] for r in rs])),
            "runtime_max_s": float(max(r["runtime_s"] for r in rs)),
            "runtime_max_200k_s": f"{max(big):.1f} s" if big else "none that large",
            "cpu_mean_s": float(np.mean(cpu)) if cpu else float("nan"), "cpu_max_s": float(max(cpu)) if cpu else float("nan"),
            "cpu_max_200k_s": f"{max(big_cpu):.1f} s" if big_cpu else "none that large",
            "good": len(good), "good_correct": len(good_ok),
            "good_precision": f"{len(good_ok) / len(good):.2f}" if good else "n/a",
            "unit_ok": sum(1 for r in fitted if r["unit_ok"])}


def run_info(argv, load_before) -> dict:
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                            cwd=Path(__file__).parent).stdout.strip()
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True, text=True,
                           cwd=Path(__file__).parent).stdout.strip()
    return {"command": "python benchmarks/fit_hard.py " + " ".join(argv if argv is not None else sys.argv[1:]),
            "commit": commit + (" (with uncommitted changes)" if dirty else ""),
            "load_before": load_before, "load_after": " ".join(f"{x:.1f}" for x in os.getloadavg()),
            "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=20)
    p.add_argument("--seed", type=int, default=5000)
    p.add_argument("--out", type=Path, default=None, help="write the markdown report here")
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--modes", default="landmarks,no_landmarks")
    p.add_argument("--calibration", action="store_true",
                   help="also fit each scan with a short model fit (8+8 iterations, no landmarks) for the flag's precision")
    p.add_argument("--combine", type=Path, nargs="+", default=None,
                   help="summarise the per-scan rows of earlier --json runs (shards), run the refusal checks, write --out")
    p.add_argument("--timing", type=Path, default=None,
                   help="with --combine: the --json of a separate run on a large scan at low load, quoted for the time target")
    p.add_argument("--n-calibration", type=int, default=None,
                   help="scans (in seed order) on which the flag's thresholds are chosen; default half")
    p.add_argument("--reflag", type=Path, default=None,
                   help="recompute the quality flags of an earlier --json run with the current thresholds, rewrite --out")
    args = p.parse_args(argv)
    if args.combine:
        parts = [json.loads(f.read_text()) for f in args.combine]
        rows = sorted((r for part in parts for r in part["scans"]), key=lambda r: r["seed"])
        info = parts[0]["info"]
        info["command"] = " ; ".join(part["info"]["command"] for part in parts) + \
            " ; python benchmarks/fit_hard.py --combine " + " ".join(f.name for f in args.combine)
        info["load_after"] = " / ".join(part["info"]["load_after"] for part in parts)
        info["load_before"] = " / ".join(part["info"]["load_before"] for part in parts)
        info["commit"] = f"fits at {info['commit']}; flags and summary at {run_info(None, '')['commit']}"
        reflag(rows)  # the flags with the fitter's current thresholds (chosen on the calibration scans' evidence)
        modes = [m for m in ("landmarks", "no_landmarks") if m in rows[0]]
        n_cal = args.n_calibration if args.n_calibration is not None else len(rows) // 2
        summary = {"modes": {m: summarise(rows, m) for m in modes}, "refusals": refusals(),
                   "n_calibration": n_cal, "flag": flag_precision(rows, n_cal)}
        if args.timing:
            summary["timing"] = json.loads(args.timing.read_text())
            info["command"] += f" --timing {args.timing.name}"
        print(json.dumps(summary, indent=2))
        print("suggested from the calibration scans:", suggest_thresholds(rows[:n_cal]))
        if args.out:
            args.out.write_text(markdown(rows, summary, info))
        if args.json:
            args.json.write_text(json.dumps({"summary": summary, "scans": rows, "info": info}, indent=2, default=str))
        return 0
    if args.reflag:
        stored = json.loads(args.reflag.read_text())
        rows, info = stored["scans"], stored["info"]
        reflag(rows)
        summary = {**stored["summary"], "modes": {m: summarise(rows, m) for m in stored["summary"]["modes"]},
                   "flag": flag_precision(rows, stored["summary"]["n_calibration"])}
        info["command"] += f"  (flags recomputed: python benchmarks/fit_hard.py --reflag {args.reflag.name} --out ...)"
        print(json.dumps(summary["flag"], indent=2))
        print("suggested from the calibration scans:", suggest_thresholds(rows[:summary["n_calibration"]]))
        if args.out:
            args.out.write_text(markdown(rows, summary, info))
        if args.json:
            args.json.write_text(json.dumps({"summary": summary, "scans": rows, "info": info}, indent=2, default=str))
        return 0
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
        if args.calibration:  # short, worse fits: the quality flag must also say "not good" when it is not
            row["degraded"] = run_one(scan, gt, meta, skin, None, seed, init_iterations=(8, 8))
        rows.append(row)
        if args.json:  # after every scan: a long run that stops keeps what it measured
            args.json.write_text(json.dumps({"scans": rows, "info": run_info(argv, load_before)}, indent=2, default=str))
        print(json.dumps({k2: (v if not isinstance(v, dict) else {a: b for a, b in v.items()
                                                                   if a in ("mean_mm", "p95_mm", "runtime_s", "quality", "refused", "orientation")})
                          for k2, v in row.items()}), flush=True)
    n_cal = args.n // 2
    summary = {"modes": {m: summarise(rows, m) for m in args.modes.split(",")}, "refusals": refusals(),
               "n_calibration": n_cal, "flag": flag_precision(rows, n_cal)}
    info = run_info(argv, load_before)
    print(json.dumps(summary, indent=2))
    if args.json:
        args.json.write_text(json.dumps({"summary": summary, "scans": rows, "info": info}, indent=2, default=str))
    if args.out:
        args.out.write_text(markdown(rows, summary, info))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
