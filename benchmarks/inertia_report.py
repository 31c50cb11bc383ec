"""Validate the body inertia model on synthesised ANSUR II people and write reports/inertia.md.

Bodies are synthesised from their tape measurements only (`bodyatlas.body.synthesis.synthesize`,
which never sees `weightkg`), then cut into segments (`bodyatlas.inertia.inertia`). Three samples,
each N men and N women of the ANSUR II training split, run side by side:

* `population`: a random sample, synthesised from the ten canonical measurements plus the
  thigh, lower thigh and calf girths (the product's synthesis when a table has them);
* `population-ten`: the same people from the ten canonical measurements only;
* `deleva-like`: people whose body-mass index is within 1.5 kg/m^2 of de Leva's (1996)
  subjects' mean (men 73.0 kg, 1.741 m; women 61.99 kg, 1.735 m), with the limb girths.

For each: whole-body mass (sum of segment volume x density, the library's default model
`inertia.DEFAULT_DENSITY` or `--density`; with `living`, the trunk less the lungs' FRC from the
row's stature, gender and ANSUR `Age`) against the measured weight (MAPE, bias), beside it the
Dempster cadaver mass of the same segment volumes (sum of V_s rho_D,s, no second segmentation), segment mass fractions against de Leva, the partition and watertightness
checks and the time per body; a figure of the trunk and thigh fractions against BMI.

Usage: OMP_NUM_THREADS=2 python benchmarks/inertia_report.py [--n 200] [--samples population,deleva-like]
Per-body rows are kept in --cache (one JSON per sample) so the report can be re-rendered with --reuse.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

REPO = Path(__file__).resolve().parents[1]
ANSUR = REPO.parent / "shared" / "data" / "ansur2"
FILES = {"male": "ANSUR_II_MALE_train.csv", "female": "ANSUR_II_FEMALE_train.csv"}
KINDS = ("head", "trunk", "upper_arm", "forearm", "hand", "thigh", "shank", "foot")
ACCEPTANCE_KINDS = ("head", "trunk", "thigh")
SAMPLES = ("population", "population-ten", "deleva-like")
BMI_WINDOW = 1.5
LABEL = {"male": "men", "female": "women"}


def bmi(table) -> np.ndarray:
    return table.extra["weight_kg"] / (table.values["stature"] / 1000.0) ** 2


def draw(sample: str, n: int, seed: int):
    """[(gender, PopulationTable)] of the sample: random, or BMI-matched to de Leva's subjects."""
    from bodyatlas.inertia.inertia import DE_LEVA_SUBJECTS
    from bodyatlas.body.tables import read_population_table

    out = []
    for gender, fname in FILES.items():
        table = read_population_table(ANSUR / fname)
        rng = np.random.default_rng(seed)
        pool = np.arange(len(table))
        if sample == "deleva-like":
            stature_m, mass = DE_LEVA_SUBJECTS[gender]
            pool = pool[np.abs(bmi(table) - mass / stature_m ** 2) <= BMI_WINDOW]
        idx = np.sort(rng.choice(pool, size=min(n, len(pool)), replace=False))
        mask = np.zeros(len(table), dtype=bool)
        mask[idx] = True
        out.append((gender, table.select(mask)))
    return out


def ansur_column(fname: str, column: str) -> dict[str, float]:
    """{subject id: value} of one ANSUR II column (ids as body.tables reads them)."""
    import csv

    with open(ANSUR / fname, newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        cols = {c.lower(): c for c in reader.fieldnames}
        return {row[cols["subjectid"]].strip(): float(row[cols[column]]) for row in reader}


def synthesis_targets(table, sample: str) -> dict[str, np.ndarray]:
    from bodyatlas.body.names import CANONICAL_MEASUREMENTS

    values = dict(table.values)
    if sample == "population-ten":
        values = {k: v for k, v in values.items() if k in CANONICAL_MEASUREMENTS}
    return values


def run_sample(sample: str, n: int, seed: int, density: str) -> dict:
    """Per-body rows and timings of one sample."""
    from bodyatlas.inertia.inertia import DEMPSTER_DENSITY_KG_M3, body_inertia, segment_kind
    from bodyatlas.body.measurements import measure
    from bodyatlas.inertia.segments import segment_meshes
    from bodyatlas.body.synthesis import synthesize
    from bodyatlas.commands.common import progress_bar

    thigh_measured, age = {}, {}
    for fname in FILES.values():
        thigh_measured.update(ansur_column(fname, "thighcircumference"))
        age.update(ansur_column(fname, "age"))
    rows, failures, t_synth, t_inertia = [], [], {}, []
    for gender, table in draw(sample, n, seed):
        targets = synthesis_targets(table, sample)
        t0 = time.perf_counter()
        with progress_bar(f"{sample}: synthesise {gender}", len(table), "body") as progress:
            res = synthesize(targets, [gender] * len(table), progress=progress)
        t_synth[gender] = (time.perf_counter() - t0) / len(table)
        body_bmi = bmi(table)
        for i in tqdm(range(len(table)), desc=f"{sample}: inertia {gender}", file=sys.stderr):
            v = res.vertices[i]
            t1 = time.perf_counter()
            try:
                r = body_inertia(v, density, gender=gender, age_years=age.get(table.ids[i]))
            except ValueError as exc:  # counted and reported, the body kept for inspection
                failures.append({"id": table.ids[i], "gender": gender, "reason": str(exc)})
                fail_dir = Path("/tmp/inertia_failures")
                fail_dir.mkdir(exist_ok=True)
                np.save(fail_dir / f"{table.ids[i]}.npy", v)
                continue
            t_inertia.append(time.perf_counter() - t1)
            frac = {k: 0.0 for k in KINDS}
            for s, e in r["segments"].items():
                k = s[:-2] if s.endswith(("_l", "_r")) else s
                frac[k] += e["mass_fraction"] / (2 if s.endswith(("_l", "_r")) else 1)
            watertight = None
            if i < 40:  # watertightness re-checked on the first bodies of each gender
                watertight = all(m.is_watertight for m in segment_meshes(v).values())
            rows.append({"id": table.ids[i], "gender": gender, "success": bool(res.success[i]),
                         "weight_kg": float(table.extra["weight_kg"][i]), "bmi": float(body_bmi[i]),
                         "mass_kg": r["mass_kg"], "volume_l": r["volume_l"],
                         "mass_dempster_kg": sum(e["volume_l"] * 1e-3 * DEMPSTER_DENSITY_KG_M3[segment_kind(s)]
                                                 for s, e in r["segments"].items()),
                         "lung_air_l": r["density"].get("lung_air_l"), "age": age.get(table.ids[i]),
                         "closed_body_volume_l": r["closed_body_volume_l"],
                         "fractions_percent": {k: 100 * x for k, x in frac.items()}, "watertight": watertight,
                         "thigh_girth_mm": float(measure(v, names=["thigh_girth"])["thigh_girth"]),
                         "thigh_girth_measured_mm": thigh_measured.get(table.ids[i])})
    return {"sample": sample, "density": density, "rows": rows, "failures": failures, "t_synth": t_synth,
            "t_inertia": t_inertia}


def mass_stats(rows, key: str = "mass_kg") -> dict:
    pred = np.array([r[key] for r in rows])
    meas = np.array([r["weight_kg"] for r in rows])
    err = 100 * (pred - meas) / meas
    return {"n": len(rows), "mape": float(np.mean(np.abs(err))), "bias": float(np.mean(err)),
            "median": float(np.median(np.abs(err))), "p90": float(np.percentile(np.abs(err), 90)),
            "density": float(np.mean(meas / np.array([r["volume_l"] for r in rows])) * 1000)}


def fraction_stats(rows, gender) -> dict:
    from bodyatlas.inertia.inertia import DE_LEVA_MASS_PERCENT

    rs = [r for r in rows if r["gender"] == gender]
    out = {}
    for k in KINDS:
        x = np.array([r["fractions_percent"][k] for r in rs])
        out[k] = (float(x.mean()), float(x.std()), float(x.mean() - DE_LEVA_MASS_PERCENT[gender][k]))
    return out


def plot(results: dict, path: Path) -> None:
    """Trunk and thigh mass fractions against BMI, per gender, with de Leva's subjects' values."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from bodyatlas.inertia.inertia import DE_LEVA_MASS_PERCENT, DE_LEVA_SUBJECTS

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    colours = {"male": "tab:blue", "female": "tab:red"}
    for ax, kind in zip(axes, ("trunk", "thigh")):
        for gender, colour in colours.items():
            rows = [r for name in ("population", "deleva-like") if name in results
                    for r in results[name]["rows"] if r["gender"] == gender]
            if not rows:
                continue
            x = np.array([r["bmi"] for r in rows])
            y = np.array([r["fractions_percent"][kind] for r in rows])
            ax.scatter(x, y, s=6, alpha=0.35, color=colour, label=f"{LABEL[gender]} (synthesised ANSUR II)")
            slope, icpt = np.polyfit(x, y, 1)
            xs = np.linspace(x.min(), x.max(), 2)
            ax.plot(xs, slope * xs + icpt, color=colour, lw=1)
            stature_m, mass = DE_LEVA_SUBJECTS[gender]
            ref = DE_LEVA_MASS_PERCENT[gender][kind]
            ax.errorbar([mass / stature_m ** 2], [ref], yerr=[[2.0], [2.0]], fmt="*", ms=14, color=colour,
                        mec="k", capsize=4, label=f"de Leva {LABEL[gender]} (+-2 pp)")
        ax.set_xlabel("body-mass index kg/m^2 (measured)")
        ax.set_ylabel(f"{kind} mass, % of body" + (" (one side)" if kind == "thigh" else ""))
        ax.set_title(f"{kind} mass fraction against BMI")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def render(results: dict, args) -> list[str]:
    from bodyatlas.inertia.inertia import DE_LEVA_SOURCE, DE_LEVA_SUBJECTS, DENSITY_SOURCE, LIVING_SOURCE

    lines = ["# Body inertia: validation on synthesised ANSUR II people", "",
             "Generated by `benchmarks/inertia_report.py` "
             f"(`OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', '')} python benchmarks/inertia_report.py "
             f"--n {args.n} --seed {args.seed} "
             f"--samples {','.join(results)} --density {args.density}`), "
             f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}.", "",
             "Every body is synthesised from tape measurements only (`bodyatlas.body.synthesis.synthesize`), "
             "which never sees `weightkg`; masses use "
             + {"living": LIVING_SOURCE + " (the row's stature, gender and ANSUR `Age`)",
                "dempster": DENSITY_SOURCE}.get(args.density, f"one density of {args.density} kg/m^3")
             + " (the `Dempster mass` columns: the same segment volumes at Dempster's cadaver densities). "
             "Samples (ANSUR II training "
             f"split, seed {args.seed}, up to {args.n} per gender):", ""]
    described = {
        "population": "men and women drawn at random; targets: the ten canonical measurements plus `thigh_girth`, "
                      "`lower_thigh_girth`, `calf_girth`, `wrist_girth`, `forearm_girth`, `foot_length` and "
                      "`hand_length` (ANSUR's `thighcircumference`, `lowerthighcircumference`, `calfcircumference`, "
                      "`wristcircumference`, `forearmcircumferenceflexed`, `footlength`, `handlength`), as the "
                      "product synthesises any table that has them;",
        "population-ten": "the same people, the ten canonical measurements only;",
        "deleva-like": f"people whose measured BMI is within {BMI_WINDOW} kg/m^2 of the mean BMI of de Leva's "
                       "(Zatsiorsky's) subjects (" + ", ".join(
                           f"{LABEL[g]} {m:.2f} kg / {s:.3f} m = {m / s ** 2:.1f}"
                           for g, (s, m) in DE_LEVA_SUBJECTS.items())
                       + " kg/m^2), with the limb girths: the population the reference fractions describe.",
    }
    lines += [f"- `{name}`: {described[name]}" for name in results] + [""]
    lines += ["## Acceptance figures", "",
              "Aims (issue 11): whole-body mass MAPE <= 6 %; head, trunk and thigh mass fractions within "
              "2 pp of de Leva.", "",
              "| sample | group | mass MAPE % (bias) | head pp | trunk pp | thigh pp | all met |",
              "| --- | --- | --- | --- | --- | --- | --- |"]
    for name, res in results.items():
        for gender in FILES:
            rs = [r for r in res["rows"] if r["gender"] == gender]
            if not rs:
                continue
            m, f = mass_stats(rs), fraction_stats(res["rows"], gender)
            met = m["mape"] <= 6.0 and all(abs(f[k][2]) <= 2.0 for k in ACCEPTANCE_KINDS)
            lines.append(f"| {name} | {LABEL[gender]} | {m['mape']:.2f} ({m['bias']:+.2f}) | "
                         + " | ".join(f"{f[k][2]:+.2f}" for k in ACCEPTANCE_KINDS) + f" | {'yes' if met else 'no'} |")
    lines += ["", "![trunk and thigh mass fractions against BMI](inertia.png)", "",
              "## Whole-body mass (volume x density) against measured weight", "",
              "| sample | group | n | MAPE % | bias % (mean signed) | median APE % | 90th pct APE % | "
              "implied density kg/m^3 | Dempster mass MAPE % (bias) | median lung air l |",
              "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name, res in results.items():
        for label, sel in (("men", lambda r: r["gender"] == "male"), ("women", lambda r: r["gender"] == "female"),
                           ("all, synthesis succeeded", lambda r: r["success"])):
            rs = [r for r in res["rows"] if sel(r)]
            if rs:
                m = mass_stats(rs)
                d = mass_stats(rs, "mass_dempster_kg") if all("mass_dempster_kg" in r for r in rs) else None
                air = [r["lung_air_l"] for r in rs if r.get("lung_air_l") is not None]
                lines.append(f"| {name} | {label} | {m['n']} | {m['mape']:.2f} | {m['bias']:+.2f} | "
                             f"{m['median']:.2f} | {m['p90']:.2f} | {m['density']:.0f} | "
                             + (f"{d['mape']:.2f} ({d['bias']:+.2f})" if d else "-") + " | "
                             + (f"{np.median(air):.2f}" if air else "-") + " |")
    lines += ["", "Thigh girth of the synthesised bodies (`measure(..., names=['thigh_girth'])`) against the "
              "same people's ANSUR `thighcircumference`, and how the thigh girth error goes with the mass error:",
              "", "| sample | group | n | synthesised mm | measured mm | difference % | corr(girth error, mass error) |",
              "| --- | --- | --- | --- | --- | --- | --- |"]
    for name, res in results.items():
        for gender in FILES:
            rs = [r for r in res["rows"] if r["gender"] == gender and r["thigh_girth_measured_mm"]]
            if len(rs) < 3:
                continue
            a = np.array([r["thigh_girth_mm"] for r in rs])
            b = np.array([r["thigh_girth_measured_mm"] for r in rs])
            me = np.array([(r["mass_kg"] - r["weight_kg"]) / r["weight_kg"] for r in rs])
            lines.append(f"| {name} | {LABEL[gender]} | {len(rs)} | {a.mean():.0f} | {b.mean():.0f} | "
                         f"{100 * np.mean((a - b) / b):+.1f} | {np.corrcoef((a - b) / b, me)[0, 1]:.2f} |")
    lines += ["", "## Segment mass fractions against de Leva (1996)", "",
              f"Reference: {DE_LEVA_SOURCE}. Limb values are one side (mean of left and right). "
              "Mean +- SD over the sample, difference in percentage points (pp).", ""]
    for gender in FILES:
        names = [n for n in results if any(r["gender"] == gender for r in results[n]["rows"])]
        stats = {n: fraction_stats(results[n]["rows"], gender) for n in names}
        from bodyatlas.inertia.inertia import DE_LEVA_MASS_PERCENT

        lines += [f"### {LABEL[gender]}", "", "| segment | de Leva % | " + " | ".join(
            f"{n} % (pp)" for n in names) + " |", "| --- | --- | " + " | ".join("---" for _ in names) + " |"]
        for k in KINDS:
            lines.append(f"| {k} | {DE_LEVA_MASS_PERCENT[gender][k]:.2f} | " + " | ".join(
                f"{stats[n][k][0]:.2f} +- {stats[n][k][1]:.2f} ({stats[n][k][2]:+.2f})" for n in names) + " |")
        lines.append("")
    lines += ["## Checks and cost", ""]
    for name, res in results.items():
        rows, failures = res["rows"], res["failures"]
        part = np.array([abs(r["volume_l"] - r["closed_body_volume_l"]) / r["closed_body_volume_l"] for r in rows])
        checked = [r["watertight"] for r in rows if r["watertight"] is not None]
        lines += [f"- `{name}`: partition max |sum of segment volumes - closed body volume| / body volume = "
                  f"{part.max():.1e} over {len(rows)} bodies; {sum(checked)} of {len(checked)} bodies re-checked "
                  f"had all 14 segments watertight; segmentation failures {len(failures)} of "
                  f"{len(rows) + len(failures)}"
                  + (" (" + "; ".join(f"{f['gender']} {f['id']}: {f['reason']}" for f in failures) + ")" if failures
                     else "")
                  + f"; synthesis success (every target within tolerance) {sum(r['success'] for r in rows)} of "
                  f"{len(rows)}; time per body: inertia {np.mean(res['t_inertia']):.2f} s (median "
                  f"{np.median(res['t_inertia']):.2f} s), synthesis "
                  + ", ".join(f"{g} {t:.2f} s" for g, t in res["t_synth"].items()) + "."]
    lines += ["", "## Method", "",
              "Segments (`bodyatlas.inertia.segments`): every body-surface vertex is labelled with the segment that "
              "carries most of its skin weight (104 Anny bones -> 14 segments), and the closed body surface is "
              "cut (manifold3d) by one plane per joint. The planes follow Zatsiorsky & Seluyanov's gamma-scan "
              "segmentation where de Leva's fractions depend on it: the head (with the neck) ends at the plane "
              "through the cervicale and the suprasternale; the thigh begins at the plane through the "
              "iliospinale inclined at 37 degrees to the sagittal plane (laid through the crotch point, which "
              "it meets at the midline; 7 mm from Bell's iliospinale on the template); the upper arm begins at "
              "the plane through the acromion and the axilla, above the armpit only (the shoulder cap: below "
              "the armpit that nearly vertical plane would run into the chest and hips). The other joints are "
              "cut through the joint centre (Anny's bone head, predicted from the vertices by a fitted linear "
              "regressor): parallel to the skin-weight boundary ring at the shoulder (which cuts the arm off "
              "before the cap is added), across "
              "the parent bone at the wrist and ankle, across the bisector of the two bones at the elbow and "
              "knee. Limbs are cut off the trunk first, then within the limb. Mass properties are the exact "
              "polyhedral integrals (trimesh) of each closed segment.", ""]
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200, help="people per gender and sample")
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--samples", default=",".join(SAMPLES), help=f"comma-separated, of {', '.join(SAMPLES)}")
    ap.add_argument("--out", default=str(REPO / "reports" / "inertia.md"))
    ap.add_argument("--cache", default="/tmp/inertia_validation", help="per-body rows, one JSON per sample")
    ap.add_argument("--reuse", action="store_true", help="re-render from the cached rows instead of recomputing")
    ap.add_argument("--density", default=None, help="density model: living, dempster or kg/m^3 "
                                                     "(default: inertia.DEFAULT_DENSITY)")
    args = ap.parse_args(argv)
    from bodyatlas.inertia.inertia import DEFAULT_DENSITY, density_model

    args.density = density_model(args.density or DEFAULT_DENSITY)
    samples = [s.strip() for s in args.samples.split(",") if s.strip()]
    unknown = set(samples) - set(SAMPLES)
    if unknown:
        ap.error(f"unknown samples {sorted(unknown)}; choose from {', '.join(SAMPLES)}")
    cache = Path(args.cache)
    cache.mkdir(parents=True, exist_ok=True)
    results = {}
    for sample in samples:
        path = cache / f"{sample}-n{args.n}-seed{args.seed}-{args.density}.json"
        if args.reuse and path.exists():
            results[sample] = json.loads(path.read_text())
            continue
        results[sample] = run_sample(sample, args.n, args.seed, args.density)
        path.write_text(json.dumps(results[sample]))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    plot(results, out.with_suffix(".png"))
    lines = render(results, args)
    if out.exists():  # keep a hand-written discussion block across re-runs
        old = out.read_text()
        start, end = old.find("<!-- discussion -->"), old.find("<!-- /discussion -->")
        if 0 <= start < end:
            lines += [old[start:end + len("<!-- /discussion -->")], ""]
    out.write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
