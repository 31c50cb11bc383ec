"""Development figures for the acromion and trochanterion rules (issue 18, fourth pass): which rule reads ANSUR's.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/landmark_rules.py [--per-gender 16] [--write-report]

Rows: development rows only, never the held-back ones: per gender `numpy.random.default_rng(5)`'s draw of 200
rows of the ANSUR II training split, the held-back 20 % (`synth_fidelity.held_back`) removed, rows 24 to
24 + `--per-gender` of what is left (the third pass used the first 24). Each is synthesised with every target
the table has, as synth_fidelity does; the rules are then read on the same bodies (bias = ours - ANSUR, mm).

Acromial height (ANSUR: standing, arms hanging at the sides):
* `A-pose vertex`: the acromion vertex in Anny's A-pose (the rule before this pass);
* `arm lowered, no girdle`: the same vertex after `posture.arms_down` with the girdle's share set to 0;
* `arm lowered` (the rule now): `posture.arms_down` as shipped (the girdle's published share);
* `arm lowered, Anny's joints`: the same with Anny's bone heads instead of the joints estimated from the vertices;
* `tape corner, arm lowered`: the independent tape's own rule (`independent_tape.acromion_height`).

Trochanterion height (not changed; what was tried):
* `template vertex` (the rule): the template's trochanterion vertex (most lateral at the hip joint's height
  on the template);
* `per body, Anny's joint`: the same rule applied on each body at Anny's own hip joint height (bone head);
* `per body, regressed joint`: the same at a hip joint height estimated from the vertices (an affine-equivariant
  ridge regression, penalty 10, of Anny's hip bone head on the heights of the joint's skin ring, the vertices
  whose thigh skin weight is 0.2-0.8, fitted on 300 random Anny bodies, seed 1: no ANSUR data);
* `hip joint height`: the regressed joint's height itself (the trochanter's tip is level with the femoral head).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import independent_tape as tape  # noqa: E402
from synth_fidelity import ANSUR, REPORT, held_back  # noqa: E402

BEGIN, END = "<!-- landmark_rules:begin -->", "<!-- landmark_rules:end -->"


def dev_rows(n_rows: int, k: int) -> np.ndarray:
    hb = set(held_back(n_rows).tolist())
    draw = [int(i) for i in np.random.default_rng(5).choice(n_rows, 200, replace=False) if i not in hb]
    return np.array(draw[24:24 + k])


def hip_regressor(t, seed: int = 1, n: int = 300, ridge: float = 10.0):
    from bodyatlas.body.posture import _subtree
    from bodyatlas.body.synthesis import LOCAL_CHANGES, full_body
    from bodyatlas.body.template import anny_model

    bone = t.bone_labels.index("upperleg01.R")
    leg = np.asarray(t.skin_weight_matrix.tocsc()[:, _subtree(t, "upperleg01.R")].sum(axis=1)).ravel()
    ring = np.flatnonzero((t.component_labels == 0) & (leg > 0.2) & (leg < 0.8))
    labels = list(anny_model("default").phenotype_labels)
    rng = np.random.default_rng(seed)
    phen = np.array([[rng.uniform(0.6, 0.95) if k == "age" else rng.uniform(0, 1) for k in labels] for _ in range(n)])
    lc = rng.uniform(-1, 1, (n, len(LOCAL_CHANGES)))
    z, hip = [], []
    for s in range(0, n, 50):
        v, h = full_body(phen[s:s + 50], lc[s:s + 50])
        z.append(v[:, ring, 2].astype(float))
        hip.append(h[:, bone, 2].astype(float))
    z, hip = np.concatenate(z), np.concatenate(hip)
    zbar = z.mean(axis=1, keepdims=True)
    X, y = z - zbar, hip - zbar[:, 0]
    w = np.linalg.solve(X.T @ X + ridge * np.eye(X.shape[1]), X.T @ y)
    return lambda v: float(v[ring, 2].mean() + w @ (v[ring, 2] - v[ring, 2].mean()))


def stats(e):
    e = np.asarray(e, dtype=float)
    return {"bias": float(e.mean()), "median": float(np.median(np.abs(e))), "sd": float(e.std()),
            "within15": float(np.mean(np.abs(e) <= 15))}


def run(g: str, k: int, hip_z) -> dict:
    from bodyatlas.body import posture
    from bodyatlas.body.landmarks import ARM_BONE_PREFIXES, LANDMARKS, bone_weight
    from bodyatlas.body.measurements import measure
    from bodyatlas.body.names import MEASURABLE, MEASUREMENTS
    from bodyatlas.body.synthesis import synthesize
    from bodyatlas.body.tables import read_population_table
    from bodyatlas.body.template import load_template

    t = load_template()
    L = t.bone_labels
    table = read_population_table(ANSUR / f"ANSUR_II_{g.upper()}_train.csv", measurements=MEASURABLE)
    idx = dev_rows(len(table), k)
    names = [m for m in MEASUREMENTS if m in table.values]
    res = synthesize({m: table.values[m][idx] for m in names}, [table.genders[i] for i in idx])
    body = t.component_labels == 0
    trunk_r = np.flatnonzero(body & (bone_weight(t, ARM_BONE_PREFIXES) <= 0.5) & (t.vertices[:, 0] < 0))
    acr, tro = LANDMARKS["right_acromion"], LANDMARKS["right_trochanterion"]
    rows = {k2: [] for k2 in ("A-pose vertex", "arm lowered, no girdle", "arm lowered", "arm lowered, Anny's joints",
                              "tape corner, arm lowered", "template vertex", "per body, Anny's joint",
                              "per body, regressed joint", "hip joint height")}
    share = posture.SCAPULAR_SHARE
    for j, i in enumerate(idx):
        v, h = res.vertices[j].astype(float), res.bone_heads[j].astype(float)
        floor = v[body, 2].min()
        A, T = table.values["acromial_height"][i], table.values["trochanterion_height"][i]
        joints = {"sternoclavicular": h[L.index("clavicle.R")], "shoulder": h[L.index("upperarm01.R")],
                  "elbow": h[L.index("lowerarm01.R")]}
        down = posture.arms_down(v)
        rows["A-pose vertex"].append(v[acr, 2] - floor - A)
        posture.SCAPULAR_SHARE = ()
        rows["arm lowered, no girdle"].append(posture.arms_down(v)[acr, 2] - floor - A)
        posture.SCAPULAR_SHARE = share
        rows["arm lowered"].append(measure(v, names=["acromial_height"])["acromial_height"] - A)
        rows["arm lowered, Anny's joints"].append(posture.arms_down(v, joints=joints)[acr, 2] - floor - A)
        rows["tape corner, arm lowered"].append(tape.acromion_height(down) - A)
        rows["template vertex"].append(v[tro, 2] - floor - T)
        for name, zh in (("per body, Anny's joint", h[L.index("upperleg01.R"), 2]), ("per body, regressed joint", hip_z(v))):
            band = trunk_r[np.abs(v[trunk_r, 2] - zh) < 10.0]
            rows[name].append(v[band[np.argmin(v[band, 0])], 2] - floor - T)
        rows["hip joint height"].append(hip_z(v) - floor - T)
    return {"n": len(idx), "rows": {k2: stats(e) for k2, e in rows.items()}}


def render(res, meta) -> list[str]:
    L = [BEGIN, "", "### Acromion and trochanterion rules on development rows", "",
         f"Regenerated by `{meta['command']}` (commit {meta['commit']}, load average {meta['load'][0]:.1f} at the start, "
         f"{meta['load'][1]:.1f} at the end). Development rows only ({res['male']['n']} men, {res['female']['n']} women: "
         "`numpy.random.default_rng(5)`'s draw of 200, the held-back 20 % removed, rows 24 onwards), every target fitted; "
         "ours - ANSUR in mm. The rules are described in the script's docstring.", "",
         "| quantity | rule | men bias | median | sd | ≤ 15 mm | women bias | median | sd | ≤ 15 mm |",
         "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for k in res["male"]["rows"]:
        q = "acromial height" if k in list(res["male"]["rows"])[:5] else "trochanterion height"
        cells = []
        for g in ("male", "female"):
            s = res[g]["rows"][k]
            cells += [f"{s['bias']:+.1f}", f"{s['median']:.1f}", f"{s['sd']:.1f}", f"{100 * s['within15']:.0f} %"]
        L.append(f"| {q} | {k} | " + " | ".join(cells) + " |")
    return L + ["", END]


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--per-gender", type=int, default=16)
    ap.add_argument("--write-report", action="store_true")
    args = ap.parse_args()
    import torch

    from bodyatlas.body.template import load_template

    torch.set_num_threads(1)
    l0, t0 = os.getloadavg()[0], time.time()
    commit = subprocess.run(["git", "-C", str(REPORT.parents[1]), "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    hip_z = hip_regressor(load_template())
    res = {g: run(g, args.per_gender, hip_z) for g in ("male", "female")}
    meta = {"command": "OMP_NUM_THREADS=1 .venv/bin/python benchmarks/landmark_rules.py "
            + " ".join(a for a in sys.argv[1:] if a != "--write-report"), "commit": commit,
            "load": [l0, os.getloadavg()[0]], "wall_s": time.time() - t0}
    lines = render(res, meta)
    print("\n".join(lines))
    if args.write_report:
        text = REPORT.read_text()
        if BEGIN in text:
            text = text[: text.index(BEGIN)] + "\n".join(lines) + text[text.index(END) + len(END):]
        else:
            text = text.rstrip() + "\n\n" + "\n".join(lines) + "\n"
        REPORT.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
