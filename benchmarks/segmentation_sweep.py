"""Robustness of the segmentation on extreme Anny bodies, far outside any survey.

    OMP_NUM_THREADS=2 .venv/bin/python benchmarks/segmentation_sweep.py [--n 300] [--seed 5] [--keep DIR]

Every phenotype (gender, age, muscle, weight, height, proportions) and every Anny
`measure-*` local change is drawn uniformly over its whole range, the rest body is built
and cut into its 14 segments (`segments.segment_manifolds`). Prints how many bodies failed
(with the sentence), how many left the trunk in more than one shell, the time per body and
the range of the upper arm's volume share. `--keep DIR` saves each failing body's vertices.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=300)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--keep", default=None, help="folder for the vertices of failing bodies (.npy)")
    args = ap.parse_args()

    import torch

    from bodyatlas.inertia.segments import segment_manifolds
    from bodyatlas.body.template import M_TO_MM, anny_model

    model = anny_model("default")
    rng = np.random.default_rng(args.seed)
    n = args.n
    pheno = {"gender": rng.uniform(0, 1, n), "age": rng.uniform(0.3, 1.0, n), "muscle": rng.uniform(0, 1, n),
             "weight": rng.uniform(0, 1, n), "height": rng.uniform(0, 1, n), "proportions": rng.uniform(0, 1, n)}
    local = {k: rng.uniform(-1, 1, n) for k in model.local_change_labels if k.startswith("measure-")}
    failures, split_trunks, seconds, arm_share = [], 0, [], []
    bar = tqdm(total=n, desc="segment", file=sys.stderr)
    for s in range(0, n, 20):
        with torch.no_grad():
            out = model(phenotype_kwargs={k: torch.tensor(v[s:s + 20]) for k, v in pheno.items()},
                        local_changes_kwargs={k: torch.tensor(v[s:s + 20]) for k, v in local.items()})
        for i, v in enumerate(out["rest_vertices"].double().numpy() * M_TO_MM):
            t0 = time.perf_counter()
            try:
                solids = segment_manifolds(v)
            except ValueError as exc:
                failures.append((s + i, str(exc)))
                if args.keep:
                    Path(args.keep).mkdir(parents=True, exist_ok=True)
                    np.save(Path(args.keep) / f"body-{s + i}.npy", v)
            else:
                total = sum(m.volume() for m in solids.values())
                arm_share.append(100.0 * solids["upper_arm_l"].volume() / total)
                split_trunks += len(solids["trunk"].decompose()) > 1
            seconds.append(time.perf_counter() - t0)
            bar.update(1)
    bar.close()
    print(f"{n} bodies (seed {args.seed}): {len(failures)} failed to segment, {split_trunks} with the trunk in "
          f"more than one shell; {np.median(seconds):.2f} s per body (median, max {max(seconds):.2f} s); "
          f"upper arm {np.mean(arm_share):.2f} % of the volume ({min(arm_share):.2f}-{max(arm_share):.2f})")
    for index, reason in failures:
        print(f"  body {index}: {reason}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
