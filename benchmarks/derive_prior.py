"""Derive the synthesis' population prior (`backend/bodyatlas/body/prior_ansur2.json`) from ANSUR II.

    .venv/bin/python benchmarks/derive_prior.py [--check]

Per gender, the mean vector and covariance of `names.MEASUREMENTS` (mm) over the ANSUR II training
rows OUTSIDE the held-back 20 % that `benchmarks/synth_fidelity.py` evaluates on (`held_back`), so the
fidelity report's cross-validation never sees its own rows in the prior; 'pooled' is both genders'
rows together (bodies of unknown gender). Rows missing a value are left out. `--check` exits 1 when
the shipped file differs from what this script derives now (the unit test runs the same comparison).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from synth_fidelity import ANSUR, held_back  # noqa: E402


def derive(ansur_dir: Path = ANSUR) -> dict:
    from bodyatlas.body.names import MEASURABLE, MEASUREMENTS
    from bodyatlas.body.prior import gaussian_stats
    from bodyatlas.body.tables import read_population_table

    names = list(MEASUREMENTS)
    rows = {}
    for g in ("male", "female"):
        # read as synth_fidelity reads it, so held_back's indices are the same rows
        t = read_population_table(ansur_dir / f"ANSUR_II_{g.upper()}_train.csv", measurements=MEASURABLE)
        keep = np.setdiff1d(np.arange(len(t)), held_back(len(t)))
        rows[g] = t.matrix(names)[keep]
    rows["pooled"] = np.concatenate([rows["male"], rows["female"]])
    groups = {}
    for g, x in rows.items():
        s = gaussian_stats(x)
        groups[g] = {"n": s["n"], "mean": np.round(s["mean"], 3).tolist(), "cov": np.round(s["cov"], 3).tolist()}
    return {"source": "ANSUR II training split (Gordon et al. 2014), rows outside benchmarks/synth_fidelity.py's "
                      "held-back 20 %; derived by benchmarks/derive_prior.py",
            "units": "mm", "names": names, "groups": groups}


def main() -> int:
    from bodyatlas.body.prior import PRIOR_FILE

    ap = argparse.ArgumentParser()
    ap.add_argument("--check", action="store_true", help="compare with the shipped file instead of writing it")
    args = ap.parse_args()
    prior = derive()
    if args.check:
        same = json.loads(PRIOR_FILE.read_text()) == json.loads(json.dumps(prior))
        print("prior file matches" if same else f"{PRIOR_FILE} differs from what derive_prior.py derives")
        return 0 if same else 1
    PRIOR_FILE.write_text(json.dumps(prior, separators=(",", ":")) + "\n")
    print(f"wrote {PRIOR_FILE} ({PRIOR_FILE.stat().st_size} bytes): "
          + ", ".join(f"{g} {s['n']} rows" for g, s in prior["groups"].items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
