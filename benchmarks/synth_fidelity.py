"""ANSUR II fidelity of synthesised bodies, on rows held back from all tuning, checked by an independent tape.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/synth_fidelity.py [--per-gender 150] [--cv-per-gender 60]
        [--mass-per-gender 60] [--threads 1] [--write-report]

Rows: per gender, a fixed 20 % of the ANSUR II training split (`held_back`, seed 18) drawn from
the rows no development run or test looked at (`EXPLORED`); nothing was tuned on them. From it
`--per-gender` rows are synthesised with every target the table has (`names.MEASUREMENTS`: the ten,
the limb girths and lengths, the landmark heights).

Figures, men and women apart:

1. per ANSUR II measurement the mesh defines (`names.MEASURABLE`: targets and the measured-only
   heights, breadths and depths), |measured on the body - ANSUR| in mm: median, 90th percentile,
   share within 10 and 15 mm; the targets are measured by `measure`, as the product does;
2. the independent tape (`benchmarks/independent_tape.py`, no bodyatlas code): the trunk girths
   at the heights the row gives (chest at chestheight, waist at waistheightomphalion, buttock at
   buttockheight), the trunk's breadths and depths there (the chest breadth in front of the arms, the
   hip breadth at trochanterionheight), and heights found by its own rules;
   and how far it is from `measure` on the same body;
3. the ten canonical measurements' within-tolerance share (synthesis.TOLERANCE_MM);
4. weight, never a target: the body's mass (`inertia.body_inertia`, its default density model, with the row's
   gender and age) against
   `weightkg`, MAPE and bias, on the first `--mass-per-gender` bodies;
5. cross-validation: bodies fitted with a group of measurements withheld (`CV_GROUPS`), the
   withheld ones measured on the body (trunk girths by the independent tape at ANSUR's heights);
6. speed: wall and CPU time per body, with the load average.

`--write-report` replaces the section between the markers in reports/synthesis.md.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

import independent_tape as tape
from _common import ANSUR, REPORTS, commit, regenerated, report_arguments, row, write_section

REPORT = REPORTS / "synthesis.md"
BEGIN, END = "<!-- synth_fidelity:begin -->", "<!-- synth_fidelity:end -->"

HOLD_BACK_FRACTION = 0.2
HOLD_BACK_SEED = 18
# (rng seed, rows per gender) of the random draws development runs and the tests used, plus the first 40
# rows of each file: excluded before the held-back rows are drawn
EXPLORED_DRAWS = ((5, 20), (7, 14), (11, 6), (2, 40))
EXPLORED_FIRST = 40
TRUNK = {"chest": ("chest_height", "chest_girth"), "waist": ("waist_height", "waist_girth"),
         "buttock": ("buttock_height", "hip_girth")}
TAPE_HEIGHTS = {"stature": "stature", "crotchheight": "inseam", "buttockheight": "buttock_height",
                "chestheight": "chest_height", "waistheightomphalion": "waist_height"}
# Cross-validation: each of these is withheld alone (the body fitted to every other target), and the
# ten-only fit (every non-canonical measurement withheld at once, what a table of the ten gives)
CV_SINGLE = ("chest_girth", "waist_girth", "hip_girth", "neck_girth", "thigh_girth", "shoulder_breadth",
             "knee_height", "buttock_height", "waist_height", "chest_height", "cervicale_height")
TEN_ONLY = "the ten canonical only"


def held_back(n_rows: int) -> np.ndarray:
    """Sorted row indices of the held-back 20 % of a training file of `n_rows` rows (never tuned on)."""
    explored = set(range(EXPLORED_FIRST))
    for seed, k in EXPLORED_DRAWS:
        explored |= set(np.random.default_rng(seed).choice(n_rows, k, replace=False).tolist())
    free = np.array(sorted(set(range(n_rows)) - explored))
    k = int(round(HOLD_BACK_FRACTION * n_rows))
    return np.sort(np.random.default_rng(HOLD_BACK_SEED).choice(free, k, replace=False))


def stats(err: np.ndarray) -> dict:
    a = np.abs(err[np.isfinite(err)])
    return {"n": int(len(a)), "median": float(np.median(a)), "p90": float(np.percentile(a, 90)),
            "within10": float(np.mean(a <= 10)), "within15": float(np.mean(a <= 15)),
            "bias": float(np.mean(err[np.isfinite(err)]))}


def independent(vertices, faces, table, idx) -> dict[str, np.ndarray]:
    """Independent tape on each body: {quantity: (n,) value}."""
    out = {f"{k}_girth": [] for k in TRUNK}
    out.update({f"{k}_{w}": [] for k in TRUNK for w in ("breadth", "depth")})
    out.update({f"height_{k}": [] for k in TAPE_HEIGHTS})
    out.update({"chest_breadth_front": [], "hip_breadth": [], "acromion_down": [], "acromion_apose": []})
    from bodyatlas.body.posture import arms_down  # the posture change is ours; the tape's rule on it is its own

    failures = 0
    for j, i in enumerate(idx):
        v = vertices[j]
        mesh = tape._mesh(v, faces)
        for key, fn in (("chest_breadth_front", lambda: tape.chest_breadth(v, faces, table.values["chest_height"][i],
                                                                             mesh=mesh)),
                        ("hip_breadth", lambda: tape.trunk_extent(v, faces, table.values["trochanterion_height"][i],
                                                                  mesh=mesh)[0])):
            try:
                out[key].append(fn())
            except ValueError:
                out[key].append(np.nan)
                failures += 1
        for k, (h, _) in TRUNK.items():
            try:
                g = tape.trunk_girth(v, faces, table.values[h][i], mesh=mesh)
                b, d = tape.trunk_extent(v, faces, table.values[h][i], mesh=mesh)
            except ValueError:  # counted: a NaN is left out of the statistics, whose n says so
                g = b = d = np.nan
                failures += 1
            out[f"{k}_girth"].append(g)
            out[f"{k}_breadth"].append(b)
            out[f"{k}_depth"].append(d)
        for key, body in (("acromion_down", lambda: arms_down(v)), ("acromion_apose", lambda: v)):
            try:
                out[key].append(tape.acromion_height(body()))
            except ValueError:
                out[key].append(np.nan)
                failures += 1
        try:
            hs = tape.heights(v, faces)
        except ValueError:
            hs = {k: np.nan for k in TAPE_HEIGHTS}
            failures += 1
        for k in TAPE_HEIGHTS:
            out[f"height_{k}"].append(hs[k])
    out = {k: np.asarray(x, dtype=float) for k, x in out.items()}
    out["failures"] = failures
    return out


def run_gender(g: str, args) -> dict:
    from bodyatlas.inertia.inertia import body_inertia
    from bodyatlas.body.measurements import measure
    from bodyatlas.body.names import CANONICAL_MEASUREMENTS, MEASURABLE, MEASUREMENTS
    from bodyatlas.body.prior import predict
    from bodyatlas.body.synthesis import TOLERANCE_MM, synthesize
    from bodyatlas.body.tables import read_population_table
    from bodyatlas.body.template import load_template

    faces = load_template().faces
    table = read_population_table(ANSUR / f"ANSUR_II_{g.upper()}_train.csv", measurements=MEASURABLE)
    pool = held_back(len(table))
    idx = pool[: args.per_gender]
    names = [m for m in MEASUREMENTS if m in table.values]
    targets = {m: table.values[m][idx] for m in names}
    genders = [table.genders[i] for i in idx]
    w0, c0, l0 = time.time(), time.process_time(), os.getloadavg()[0]
    res = synthesize(targets, genders)
    wall, cpu = time.time() - w0, time.process_time() - c0
    out = {"n": len(idx), "held_back_rows": len(pool), "wall_s": wall, "cpu_s": cpu,
           "load": [l0, os.getloadavg()[0]], "measurements": {}, "tape": {}, "cv": {}}
    measured = [measure(v, names=MEASURABLE) for v in res.vertices]
    for m in MEASURABLE:
        ours = np.array([r[m] for r in measured])
        out["measurements"][m] = {**stats(ours - table.values[m][idx]), "target": m in names}
    ten = np.all([np.abs(res.achieved[m] - targets[m]) <= TOLERANCE_MM.get(m, 15.0) for m in CANONICAL_MEASUREMENTS],
                 axis=0)
    out["ten_within"] = float(ten.mean())
    out["ten_each"] = {m: float(np.mean(np.abs(res.achieved[m] - targets[m]) <= TOLERANCE_MM.get(m, 15.0)))
                       for m in CANONICAL_MEASUREMENTS}
    out["shift"] = {k: {**stats(v), "reached": float(np.mean(res.height_reached[k]))} for k, v in res.height_shift.items()}
    # the independent tape
    ind = independent(res.vertices, faces, table, idx)
    out["tape_failures"] = ind.pop("failures")
    for k, (h, gname) in TRUNK.items():
        out["tape"][f"{k}_girth at {h}"] = {**stats(ind[f"{k}_girth"] - table.values[gname][idx]),
                                            "vs_measure": stats(ind[f"{k}_girth"] - res.achieved[gname])}
    # breadths and depths at the row's heights (the chest's breadth in front of the arms, the whole section's
    # beside it; the hip breadth at the row's trochanterion height), against ANSUR and `measure`
    for k, col in (("chest_breadth_front", "chest_breadth"), ("chest_breadth", None), ("chest_depth", "chest_depth"),
                   ("waist_breadth", "waist_breadth"), ("waist_depth", "waist_depth"),
                   ("hip_breadth", "hip_breadth"), ("buttock_depth", "buttock_depth")):
        label = "chest_breadth, whole section" if col is None else col
        ref = table.values["chest_breadth" if col is None else col][idx]
        tape_row = stats(ind[k] - ref)
        if col is not None:
            tape_row["vs_measure"] = stats(ind[k] - np.array([r[col] for r in measured]))
        out["tape"][f"{label} at ANSUR's height"] = tape_row
    # the acromial height: the tape's own rule (the shoulder's 45 deg corner) on the body with the right arm lowered
    # (`posture.arms_down`, as ANSUR stands), and in the A-pose for comparison
    acr = np.array([r["acromial_height"] for r in measured])
    out["tape"]["height acromialheight, arm lowered"] = {**stats(ind["acromion_down"] - table.values["acromial_height"][idx]),
                                                        "vs_measure": stats(ind["acromion_down"] - acr)}
    out["tape"]["height acromialheight, A-pose"] = stats(ind["acromion_apose"] - table.values["acromial_height"][idx])
    for k, m in TAPE_HEIGHTS.items():
        out["tape"][f"height {k}"] = {**stats(ind[f"height_{k}"] - table.values[m][idx]),
                                      "vs_measure": stats(ind[f"height_{k}"] - res.achieved[m])}
    # mass against weightkg (never a target)
    k = min(args.mass_per_gender, len(idx))
    t0 = time.time()
    from bodyatlas.inertia.inertia import DEFAULT_DENSITY
    from mass_density import ages  # the row's Age, for the living model's lung air

    age = ages(ANSUR / f"ANSUR_II_{g.upper()}_train.csv", [table.rows[i] for i in idx[:k]])
    mass = np.array([body_inertia(res.vertices[j], gender=genders[j], age_years=age[j])["mass_kg"] for j in range(k)])
    weight = table.extra["weight_kg"][idx[:k]]
    ape = (mass - weight) / weight * 100
    out["mass"] = {"density": DEFAULT_DENSITY, "n": k, "mape": float(np.mean(np.abs(ape))), "bias": float(np.mean(ape)),
                   "p90": float(np.percentile(np.abs(ape), 90)), "s_per_body": (time.time() - t0) / max(k, 1)}
    # cross-validation: withhold a group, predict it
    cv_idx = idx[: args.cv_per_gender]
    groups = {m: (m,) for m in CV_SINGLE}
    groups[TEN_ONLY] = tuple(m for m in names if m not in CANONICAL_MEASUREMENTS)
    for group, held in groups.items():
        given = {m: table.values[m][cv_idx] for m in names if m not in held}
        fit = synthesize(given, genders[: len(cv_idx)])
        # what any linear predictor from the given measurements can do: the prior's conditional std
        _, cond_std = predict(given, genders[: len(cv_idx)])
        rows = {}
        for m in held:
            if m in TRUNK_GIRTH_AT:  # a trunk girth: the independent tape at the row's ANSUR height
                h = TRUNK_GIRTH_AT[m]
                ours = np.array([safe_girth(v, faces, table.values[h][i]) for v, i in zip(fit.vertices, cv_idx)])
            else:
                ours = np.array([measure(v, names=[m])[m] for v in fit.vertices])
            rows[m] = {**stats(ours - table.values[m][cv_idx]), "cond_std": float(np.median(cond_std[m]))}
        out["cv"][group] = rows
    return out


TRUNK_GIRTH_AT = {g: h for h, g in TRUNK.values()}


def safe_girth(v, faces, height) -> float:
    try:
        return tape.trunk_girth(v, faces, height)
    except ValueError:
        return np.nan


def fmt_pct(x):
    return f"{100 * x:.0f} %"


def render(res: dict, meta: dict) -> list[str]:
    from bodyatlas.body.names import CANONICAL_MEASUREMENTS, MEASURABLE, ANSUR_COLUMNS

    G = ("male", "female")
    L = [BEGIN, "", "## ANSUR II fidelity on held-back rows (issue 18)", "",
         regenerated(meta, f", {meta['cores']} cores,") + ", other sessions running). "
         f"Rows: per gender the first {res['male']['n']} men / {res['female']['n']} women of a fixed 20 % of the "
         f"ANSUR II training split ({res['male']['held_back_rows']} men, {res['female']['held_back_rows']} women; "
         "seed 18, drawn from rows no development run or test had looked at); nothing was tuned on them. "
         "Every target the table has (`names.MEASUREMENTS`: the ten, the limb girths and lengths, the eight "
         "landmark heights) is fitted; the breadths and depths are measured only; weight is never a target.", "",
         "### Every measurement the mesh defines", "",
         "|measured on the body - ANSUR| in mm (`measure`, as the product measures); T = a target, "
         "R = measured only (never fitted).", "",
         "| measurement | ANSUR II column | | men median | p90 | ≤ 10 mm | ≤ 15 mm | bias | women median | p90 | ≤ 10 mm | ≤ 15 mm | bias |",
         "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for m in MEASURABLE:
        cells = []
        for g in G:
            s = res[g]["measurements"][m]
            cells += [f"{s['median']:.1f}", f"{s['p90']:.1f}", fmt_pct(s["within10"]), fmt_pct(s["within15"]),
                      f"{s['bias']:+.1f}"]
        L.append(row(m, ANSUR_COLUMNS[m], "T" if res["male"]["measurements"][m]["target"] else "R", *cells))
    L += ["", "### The independent tape (benchmarks/independent_tape.py: trimesh's plane section, the piece "
          "straddling the midline, its convex hull; no bodyatlas code)", "",
          "Trunk girths, breadths and depths at the height the row gives, against ANSUR's, and against `measure` "
          "on the same body (vs measure); the chest breadth in front of the arms by the tape's own rule (the arms' "
          "front just below the armpits, `independent_tape.chest_breadth`), and the whole section's breadth "
          "beside it; heights by the tape's own rules; the acromial height by the tape's own rule (the right shoulder's "
          "45 deg corner, `independent_tape.acromion_height`) on the body with the right arm lowered by `posture.arms_down` "
          "(ANSUR stands arms hanging; the posture change is ours, the rule is the tape's), and in the A-pose beside it.", "",
          "| quantity | men median | p90 | ≤ 15 mm | bias | vs measure (median / p90) | women median | p90 | ≤ 15 mm | bias | vs measure (median / p90) |",
          "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for q in res["male"]["tape"]:
        cells = []
        for g in G:
            s = res[g]["tape"][q]
            vm = s.get("vs_measure")
            cells += [f"{s['median']:.1f}", f"{s['p90']:.1f}", fmt_pct(s["within15"]), f"{s['bias']:+.1f}",
                      f"{vm['median']:.1f} / {vm['p90']:.1f}" if vm else "-"]
        L.append(row(q, *cells))
    L += ["", "Bodies on which a tape plane or a height rule found nothing (left out of the figures above): "
          + ", ".join(f"{g} {res[g].get('tape_failures', 0)}" for g in G) + ".",
          "", "### The ten canonical measurements, mass, the re-map", "",
          "| | men | women |", "| --- | --- | --- |",
          row("all ten within tolerance (per body)", *(fmt_pct(res[g]["ten_within"]) for g in G))]
    for m in CANONICAL_MEASUREMENTS:
        L.append(row(f"{m} within tolerance", *(fmt_pct(res[g]["ten_each"][m]) for g in G)))
    L.append(row(f"mass vs weightkg: MAPE (bias), n; density `{res['male']['mass'].get('density', 'dempster')}`", *(
        f"{res[g]['mass']['mape']:.2f} % ({res[g]['mass']['bias']:+.2f} %), {res[g]['mass']['n']}" for g in G)))
    L.append(row("synthesis time per body, wall (CPU), 1 thread", *(
        f"{res[g]['wall_s'] / res[g]['n']:.2f} s ({res[g]['cpu_s'] / res[g]['n']:.2f} s)" for g in G)))
    for k in res["male"]["shift"]:
        L.append(row(f"re-map shift at {k}: median / p90 mm, knot used, reached the person", *(
            f"{res[g]['shift'][k]['median']:.1f} / {res[g]['shift'][k]['p90']:.1f}, "
            f"{res[g]['shift'][k]['n'] / res[g]['n']:.0%}, {res[g]['shift'][k].get('reached', float('nan')):.0%}"
            for g in G)))
    L += ["", f"### Cross-validation: measurements withheld from the fit ({res['male']['cv_n']} men, "
          f"{res['female']['cv_n']} women of the same rows)", "",
          "Each measurement of the first rows is left out of the targets alone, the body fitted to the rest, and "
          "the left-out one measured on it (trunk girths by the independent tape at ANSUR's heights); the last "
          "rows fit the ten canonical measurements only and measure all the others (what a table of the ten "
          "gives a designer). The fit uses the population prior (`body/prior.py`: each missing measurement's "
          "conditional mean given the row's others, a weak target). σ|given: the prior's conditional std of the "
          "withheld measurement given the others (mm); the best linear predictor from them has a median |error| of 0.674 σ "
          "(for Gaussian errors): the floor of what a prior like this one can give.", "",
          "| withheld | measurement | men median | p90 | ≤ 10 mm | ≤ 15 mm | bias | σ\\|given | women median | p90 | ≤ 10 mm | ≤ 15 mm | bias | σ\\|given |",
          "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for group, rows in res["male"]["cv"].items():
        for m in rows:
            group_label = "alone" if group != TEN_ONLY else TEN_ONLY
            cells = []
            for g in G:
                s = res[g]["cv"][group][m]
                cells += [f"{s['median']:.1f}", f"{s['p90']:.1f}", fmt_pct(s["within10"]), fmt_pct(s["within15"]),
                          f"{s['bias']:+.1f}", f"{s.get('cond_std', float('nan')):.1f}"]
            L.append(row(group_label, m, *cells))
    L += ["", END]
    return L


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--per-gender", type=int, default=150)
    ap.add_argument("--cv-per-gender", type=int, default=60)
    ap.add_argument("--mass-per-gender", type=int, default=60)
    ap.add_argument("--threads", type=int, default=1)
    report_arguments(ap, "render the figures a previous run wrote with --json")
    args = ap.parse_args()
    if args.from_json:
        saved = json.loads(args.from_json.read_text())
        meta, res = saved["meta"], saved["results"]
    else:
        import torch

        torch.set_num_threads(args.threads)
        load_start = os.getloadavg()[0]
        # the commit of the code this run imports (read now: commits made while it runs are not in it)
        head = commit()
        res = {}
        for g in ("male", "female"):
            res[g] = run_gender(g, args)
            res[g]["cv_n"] = min(args.cv_per_gender, res[g]["n"])
            if args.json:  # each gender as soon as it is done
                args.json.write_text(json.dumps({"partial": res}, indent=1))
            print(f"{g}: {res[g]['n']} bodies in {res[g]['wall_s']:.0f} s, ten within {res[g]['ten_within']:.1%}, "
                  f"mass MAPE {res[g]['mass']['mape']:.2f} %", flush=True)
        meta = {"command": "OMP_NUM_THREADS=1 .venv/bin/python benchmarks/synth_fidelity.py "
                + " ".join(a for a in sys.argv[1:] if a != "--write-report"),
                "commit": head, "cores": os.cpu_count(), "load_start": load_start, "load_end": os.getloadavg()[0]}
    if args.json and not args.from_json:  # before rendering: a run is never lost to a rendering error
        args.json.write_text(json.dumps({"meta": meta, "results": res}, indent=1))
    lines = render(res, meta)
    print("\n".join(lines))
    if args.write_report:
        section = "\n".join(lines)
        write_section(REPORT, section, BEGIN, END, otherwise=lambda text: text.rstrip() + "\n\n" + section + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
