"""Body mass against ANSUR II `weightkg` (never a synthesis target), per density model, on held-back rows.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/mass_density.py [--per-gender 60] [--json OUT] [--write-report]

Rows: per gender the first `--per-gender` rows of `synth_fidelity.held_back` (the fixed 20 % of the
ANSUR II training split no development run or test looked at, seed 18; the same rows and the same
order as synth_fidelity.py's mass line), synthesised with every target the table has, as there.
Each body's mass by `inertia.body_inertia` with

* `dempster`: Dempster's (1955) cadaver segment densities;
* `living`: the same tissue densities, the trunk less the lungs' functional residual capacity
  (ERS/ECCS 1993 equation from the mesh's stature, the row's `Age` and gender);

and, for comparison only (not in the library), a published body-fat route: relative fat mass
RFM = 64 - 20 H / waist + 12 [female] (Woolcott & Bergman 2018, Sci Rep 8:10980; H and the waist
girth from the row), Siri's (1956) density D = 495 / (RFM + 450) g/cm^3 of the fat-free plus fat
tissue, mass = D (V_body - FRC). Nothing here is fitted to the rows.

Figures, men and women apart: MAPE, bias (mean signed error, % of weightkg), 90th percentile of
|error|, and r(error, BMI). `--write-report` replaces the section between the markers in
reports/synthesis.md.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from _common import ANSUR, REPORTS, commit, regenerated, report_arguments, row, write_section
from synth_fidelity import held_back

REPORT = REPORTS / "synthesis.md"
BEGIN, END = "<!-- mass_density:begin -->", "<!-- mass_density:end -->"

MODELS = ("dempster", "living", "rfm_siri (comparison)")


def ages(path: Path, rows: list[int]) -> np.ndarray:
    """The `Age` column (years) of the CSV's data rows numbered `rows` (1-based, as tables.rows)."""
    with path.open(newline="", encoding="utf-8-sig") as f:
        reader = csv.reader(f)
        header = [h.strip().lower() for h in next(reader)]
        col = header.index("age")
        by_row = {n: float(r[col]) for n, r in enumerate(reader, start=1) if r}
    return np.array([by_row[n] for n in rows])


def rfm_siri_mass(volume_l: float, frc_l: float, stature_mm: float, waist_mm: float, female: bool) -> float:
    """Siri's density of the RFM fat share times the volume less the lungs' air (kg)."""
    rfm = 64.0 - 20.0 * stature_mm / waist_mm + 12.0 * female
    return 495.0 / (rfm + 450.0) * (volume_l - frc_l)


def summary(mass: np.ndarray, weight: np.ndarray, bmi: np.ndarray) -> dict:
    ape = (mass - weight) / weight * 100
    return {"n": int(len(ape)), "mape": float(np.mean(np.abs(ape))), "bias": float(np.mean(ape)),
            "p90": float(np.percentile(np.abs(ape), 90)), "r_bmi": float(np.corrcoef(ape, bmi)[0, 1])}


def run_gender(g: str, n: int) -> dict:
    from bodyatlas.inertia.inertia import body_inertia, functional_residual_capacity_l
    from bodyatlas.body.names import MEASURABLE, MEASUREMENTS
    from bodyatlas.body.synthesis import synthesize
    from bodyatlas.body.tables import read_population_table

    path = ANSUR / f"ANSUR_II_{g.upper()}_train.csv"
    table = read_population_table(path, measurements=MEASURABLE)
    idx = held_back(len(table))[:n]
    names = [m for m in MEASUREMENTS if m in table.values]
    genders = [table.genders[i] for i in idx]
    age = ages(path, [table.rows[i] for i in idx])
    t0 = time.process_time()
    res = synthesize({m: table.values[m][idx] for m in names}, genders)
    synth_cpu = time.process_time() - t0
    weight = table.extra["weight_kg"][idx]
    stature = table.values["stature"][idx]
    bmi = weight / (stature * 1e-3) ** 2
    masses = {m: [] for m in MODELS}
    frc = []
    t0 = time.process_time()
    for j in range(len(idx)):
        d = body_inertia(res.vertices[j], "dempster")
        living = body_inertia(res.vertices[j], "living", gender=genders[j], age_years=age[j])
        masses["dempster"].append(d["mass_kg"])
        masses["living"].append(living["mass_kg"])
        air = functional_residual_capacity_l(living["density"]["stature_m"], genders[j], age[j])
        frc.append(air)
        masses["rfm_siri (comparison)"].append(rfm_siri_mass(d["volume_l"], air, stature[j],
                                                              table.values["waist_girth"][idx][j], g == "female"))
    inertia_cpu = time.process_time() - t0
    out = {"n": len(idx), "age_median": float(np.median(age)), "frc_l_median": float(np.median(frc)),
           "weight_median": float(np.median(weight)), "synth_cpu_s": synth_cpu, "inertia_cpu_s": inertia_cpu,
           "models": {m: summary(np.array(v), weight, bmi) for m, v in masses.items()}}
    return out


def render(res: dict, meta: dict) -> list[str]:
    G = ("male", "female")
    L = [BEGIN, "", "### Mass by density model (held-back rows)", "",
         regenerated(meta, ";") + f"). Rows: the first {res['male']['n']} men and "
         f"{res['female']['n']} women of the held-back 20 % (`synth_fidelity.held_back`, the rows of its mass "
         "line), synthesised with every target the table has; weight never a target, nothing fitted to the rows. "
         f"Median age {res['male']['age_median']:.0f} / {res['female']['age_median']:.0f} years, predicted FRC "
         f"{res['male']['frc_l_median']:.2f} / {res['female']['frc_l_median']:.2f} l (men / women).", "",
         "| model | men MAPE | bias | p90 | r(error, BMI) | women MAPE | bias | p90 | r(error, BMI) |",
         "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    def cells(s: dict) -> list[str]:  # one gender's four columns of a model
        return [f"{s['mape']:.2f} %", f"{s['bias']:+.2f} %", f"{s['p90']:.2f} %", f"{s['r_bmi']:+.2f}"]

    L += [row(m, *(c for g in G for c in cells(res[g]["models"][m]))) for m in MODELS]
    L += ["", "`dempster`: Dempster's (1955) cadaver segment densities; `living`: the same tissue, the trunk less "
          "its functional residual capacity of air (ERS/ECCS 1993, Quanjer et al.: FRC = 2.34 H + 0.009 A - 1.09 "
          "men, 2.24 H + 0.001 A - 1.00 women, litres, H m, A years); `rfm_siri`: a comparison only, not in the "
          "library — relative fat mass (Woolcott & Bergman 2018) from stature and waist, Siri's (1956) density "
          "of it, times the volume less the FRC.", "", END]
    return L


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--per-gender", type=int, default=60)
    report_arguments(ap, "render the figures of an earlier run's --json instead of running")
    args = ap.parse_args()
    if args.from_json:
        saved = json.loads(args.from_json.read_text())
        meta = saved.pop("meta")
        meta["command"] += f" --json {args.from_json.name}`, rendered by `--from-json {args.from_json.name} --write-report"
        return write_report(saved, meta) if args.write_report else 0
    import torch

    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1")))
    load_start = os.getloadavg()[0]
    res = {g: run_gender(g, args.per_gender) for g in ("male", "female")}
    for g, r in res.items():
        for m, s in r["models"].items():
            print(f"{g:6s} {m:24s} MAPE {s['mape']:.2f} %  bias {s['bias']:+.2f} %  p90 {s['p90']:.2f} %  "
                  f"r(err, BMI) {s['r_bmi']:+.2f}  n {s['n']}")
    meta = {"command": "OMP_NUM_THREADS=1 .venv/bin/python benchmarks/mass_density.py "
                       f"--per-gender {args.per_gender}" + (" --write-report" if args.write_report else ""),
            "commit": commit(), "load_start": load_start, "load_end": os.getloadavg()[0]}
    if args.json:
        args.json.write_text(json.dumps({"meta": meta, **res}, indent=1))
    if args.write_report:
        write_report(res, meta)
    return 0


def write_report(res: dict, meta: dict) -> int:
    write_section(REPORT, "\n".join(render(res, meta)), BEGIN, END)
    return 0


if __name__ == "__main__":
    sys.exit(main())
