"""Arm and shoulder size of synthesised ANSUR II bodies against the same people's ANSUR measurements.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/arm_girths.py [--n 60] [--seed 11] [--without wrist_girth]

Bodies are drawn and synthesised as `benchmarks/inertia_report.py` does (its `population` sample:
N random men and N random women, every target the table has: the ten canonical measurements and
the optional limb girths), or with `--without` some optional targets dropped. On each body:

* upper arm (relaxed): the section perpendicular to the upper arm's bone (Anny's shoulder -> elbow
  joint) through the midpoint of the acromion and the olecranon (ISO 8559-1's upper-arm girth);
  compared with ANSUR's `bicepscircumferenceflexed`, which is taken with the biceps flexed and
  contracted, so it is expected to exceed a relaxed girth;
* forearm (relaxed): `measure(..., names=["forearm_girth"])`, the largest section perpendicular to
  the forearm 10-50 % of the way down from the elbow (the table in reports/synthesis.md's "The
  arms" was taken with an earlier copy of it on Anny's bone heads, 5-50 %); against
  `forearmcircumferenceflexed` (fist clenched);
* wrist: `measure(..., names=["wrist_girth"])` against `wristcircumference` (relaxed, over bone);
* forearm and upper-arm length: the straight distances radiale-stylion and acromion-radiale
  between the body's landmarks, against `radialestylionlength` and `acromionradialelength`;
* bideltoid breadth and shoulder circumference: Anny's A-pose holds the arms 42 deg from the
  vertical, so the body is rebuilt with both upper arms lowered by 35 deg (Anny's skinning, from the
  body's fitted parameters); breadth = the largest left-right extent of 5 mm slices between the
  acromion height and 150 mm below it (the deltoids), circumference = the convex hull of the
  horizontal section there (trunk and both arms, hands excluded), against `bideltoidbreadth` and
  `shouldercircumference` (standing, arms hanging). The skinning's shoulder is approximate.

Prints mean synthesised vs measured (mm, %), the correlation, per gender, and the time per body.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent
sys.path.insert(0, str(REPO))

from inertia_report import ANSUR, FILES, LABEL, draw  # noqa: E402

COLUMNS = {"upper_arm_relaxed": "bicepscircumferenceflexed", "forearm_relaxed": "forearmcircumferenceflexed",
           "wrist_girth": "wristcircumference", "bideltoid_breadth": "bideltoidbreadth",
           "shoulder_circumference": "shouldercircumference",
           "forearm_length": "radialestylionlength", "upper_arm_length": "acromionradialelength"}
ARMS_DOWN_DEG = 35.0
DELTOID_BAND_MM = 150.0


def ansur_columns(fname: str) -> dict[str, dict[str, float]]:
    with open(ANSUR / fname, newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        cols = {c.lower(): c for c in reader.fieldnames}
        return {row[cols["subjectid"]].strip(): {c: float(row[cols[c]]) for c in COLUMNS.values()} for row in reader}


def _arm_edges():
    from bodyatlas.body.landmarks import bone_weight
    from bodyatlas.body.measurements import mesh_edges
    from bodyatlas.body.template import load_template

    t = load_template()
    e = mesh_edges(t.faces)
    body = t.component_labels == 0
    upper = body & (bone_weight(t, ("upperarm",), "R") > 0.5)
    hand = bone_weight(t, ("finger", "metacarpal", "wrist")) > 0.5
    return t, e[upper[e].all(1)], e[(body & ~hand)[e].all(1)]


def arm_girths(v: np.ndarray, heads: np.ndarray, t, upper_edges) -> dict[str, float]:
    from bodyatlas.body.landmarks import LANDMARKS
    from bodyatlas.body.measurements import girth_at_plane, measure

    def head(b):
        return heads[t.bone_labels.index(b)]

    sh, el = head("upperarm01.R"), head("lowerarm01.R")
    ua = (el - sh) / np.linalg.norm(el - sh)
    mid = 0.5 * (v[LANDMARKS["right_acromion"]] + v[LANDMARKS["right_olecranon"]])
    m = measure(v, names=["wrist_girth", "forearm_girth"])
    return {"upper_arm_relaxed": girth_at_plane(v, upper_edges, mid, ua), "forearm_relaxed": m["forearm_girth"],
            "wrist_girth": m["wrist_girth"],
            # straight landmark distances, as ANSUR takes them with the arm hanging
            "forearm_length": float(np.linalg.norm(v[LANDMARKS["right_stylion"]] - v[LANDMARKS["right_radiale"]])),
            "upper_arm_length": float(np.linalg.norm(v[LANDMARKS["right_acromion"]] - v[LANDMARKS["right_radiale"]]))}


def arms_down(params: list[dict]) -> np.ndarray:
    """(n, V, 3) mm: the bodies with both upper arms lowered by ARMS_DOWN_DEG (Anny's forward pass)."""
    import roma
    import torch

    from bodyatlas.body.template import M_TO_MM, anny_model

    m = anny_model("default")
    pose = torch.eye(4).repeat(len(params), m.bone_count, 1, 1)
    for bone, sign in (("upperarm01.R", 1.0), ("upperarm01.L", -1.0)):  # about the bone's own y: down
        rv = torch.tensor([0.0, -sign * np.radians(ARMS_DOWN_DEG), 0.0], dtype=torch.float32)
        pose[:, list(m.bone_labels).index(bone), :3, :3] = roma.rotvec_to_rotmat(rv)
    phen = {k: torch.tensor([p["phenotype"][k] for p in params]) for k in params[0]["phenotype"]}
    names = sorted({k for p in params for k in p["local_changes"]})
    lc = {k: torch.tensor([p["local_changes"].get(k, 0.0) for p in params]) for k in names}
    with torch.no_grad():
        out = m(pose_parameters=pose, phenotype_kwargs=phen, local_changes_kwargs=lc)
    return out["vertices"].double().numpy() * M_TO_MM


def shoulders(v: np.ndarray, t, no_hand_edges) -> dict[str, float]:
    from bodyatlas.body.landmarks import LANDMARKS
    from bodyatlas.body.measurements import convex_perimeter, section_points

    body = v[t.component_labels == 0]
    top = 0.5 * (v[LANDMARKS["right_acromion"], 2] + v[LANDMARKS["left_acromion"], 2])
    best, level = 0.0, top
    for z in np.arange(top - DELTOID_BAND_MM, top + 1.0, 5.0):
        s = body[np.abs(body[:, 2] - z) < 2.5]
        if len(s) and np.ptp(s[:, 0]) > best:
            best, level = float(np.ptp(s[:, 0])), z
    pts = section_points(v, no_hand_edges, (0.0, 0.0, level), (0.0, 0.0, 1.0))
    return {"bideltoid_breadth": best, "shoulder_circumference": convex_perimeter(pts[:, :2]),
            "deltoid_level_below_acromion_mm": float(top - level)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=60, help="people per gender")
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--without", default="", help="comma-separated optional targets to leave out")
    ap.add_argument("--json", type=Path, help="also write the per-body rows here")
    args = ap.parse_args(argv)
    from bodyatlas.body.synthesis import synthesize

    without = {w.strip() for w in args.without.split(",") if w.strip()}
    t, upper_edges, no_hand_edges = _arm_edges()
    out = {}
    for gender, table in draw("population", args.n, args.seed):
        measured = ansur_columns(FILES[gender])
        targets = {k: v for k, v in table.values.items() if k not in without}
        t0 = time.perf_counter()
        res = synthesize(targets, [gender] * len(table))
        per_body = (time.perf_counter() - t0) / len(table)
        down = arms_down(res.params)
        rows = []
        for i in range(len(table)):
            r = arm_girths(res.vertices[i].astype(float), res.bone_heads[i].astype(float), t, upper_edges)
            r.update(shoulders(down[i], t, no_hand_edges))
            r.update({f"ansur_{c}": measured[table.ids[i]][c] for c in COLUMNS.values()})
            rows.append(r)
        out[gender] = {"rows": rows, "s_per_body": per_body, "targets": list(targets),
                       "success": float(np.mean(res.success))}
    print(f"{args.n} men and {args.n} women (seed {args.seed}), targets: {', '.join(out['male']['targets'])}")
    print(f"{'':10s} {'ours':24s} {'ANSUR II':28s} {'ours':>7s} {'ANSUR':>7s} {'diff mm':>8s} {'diff %':>7s} {'r':>5s}")
    for gender, d in out.items():
        for ours, col in COLUMNS.items():
            a = np.array([r[ours] for r in d["rows"]])
            b = np.array([r[f"ansur_{col}"] for r in d["rows"]])
            print(f"{LABEL[gender]:10s} {ours:24s} {col:28s} {a.mean():7.1f} {b.mean():7.1f} {a.mean() - b.mean():+8.1f} "
                  f"{100 * (a.mean() / b.mean() - 1):+7.1f} {np.corrcoef(a, b)[0, 1]:5.2f}")
        lv = np.array([r["deltoid_level_below_acromion_mm"] for r in d["rows"]])
        print(f"{LABEL[gender]:10s} deltoid level {lv.mean():.0f} mm below the acromia (SD {lv.std():.0f}); "
              f"{d['s_per_body']:.2f} s per body to synthesise; all targets met {d['success']:.1%}")
    if args.json:
        args.json.write_text(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
