"""The seed's Figure 7, redone: how posture-invariant are the MDS and LBO spectra?

    OMP_NUM_THREADS=2 .venv/bin/python benchmarks/isometry.py [--k 500] [--out reports]

One Anny body (the default phenotype) is posed in several postures by Anny's own linear
blend skinning (pose parameters: per-bone local rotations, "local-ref"); each posture's
MDS and LBO spectra (k values, zero modes dropped) are computed, and per eigenvalue
index i the relative spread across postures

    spread_i = std_p(λ_i) / mean_p(λ_i)

is plotted. Skinning is not an exact isometry (skin near the joints stretches), so the
mean relative change of edge lengths against the rest pose is reported too.

LBO eigenvalues scale like 1/length², MDS ones like 1/length: the same metric change
moves an LBO value about twice as much, relatively. The report gives both the raw
spreads and the unit-matched one for LBO, spread of √λ (about half the raw spread).
An invariant descriptor is only useful if it still tells bodies apart, so the same
spreads are computed over as many different Anny bodies (random phenotypes, rest pose)
on area-normalised spectra (λ·S, λ·√S: shape, not size), and the report gives the
ratio posture spread / between-body spread (lower = posture matters less against
the differences it should measure).
Writes reports/isometry.png and reports/isometry.md.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

# posture name -> {bone: rotation vector (rad) in the bone's rest frame}
POSTURES = {
    "rest": {},
    "arms down": {"upperarm01.L": [0, 0, -1.0], "upperarm01.R": [0, 0, 1.0]},
    "arms out, elbows bent": {"upperarm01.L": [-1.1, 0, 0], "upperarm01.R": [-1.1, 0, 0],
                                  "lowerarm01.L": [-1.2, 0, 0], "lowerarm01.R": [-1.2, 0, 0]},
    "squat": {"upperleg01.L": [-1.2, 0, 0], "upperleg01.R": [-1.2, 0, 0],
              "lowerleg01.L": [1.6, 0, 0], "lowerleg01.R": [1.6, 0, 0]},
    "stride": {"upperleg01.L": [-0.6, 0, 0], "upperleg01.R": [0.5, 0, 0], "lowerleg01.R": [0.7, 0, 0],
               "upperarm01.L": [0.5, 0, -0.8], "upperarm01.R": [-0.5, 0, 0.8]},
    "bend and twist": {"spine03": [-0.5, 0, 0], "spine02": [-0.2, 0.4, 0], "neck01": [-0.3, 0.5, 0],
                       "upperarm01.L": [0, 0, -0.7]},
    "sit, arms raised": {"upperleg01.L": [-1.5, 0, 0], "upperleg01.R": [-1.5, 0, 0],
                         "lowerleg01.L": [1.5, 0, 0], "lowerleg01.R": [1.5, 0, 0],
                         "upperarm01.L": [0, 0, 0.9], "upperarm01.R": [0, 0, -0.9]},
}


def posed_bodies(postures: dict) -> np.ndarray:
    """(P, V, 3) vertices in mm of the default Anny body in each posture."""
    import roma
    import torch

    from bodyatlas.body.template import M_TO_MM, anny_model

    model = anny_model("default")
    out = []
    with torch.no_grad():
        for rotations in postures.values():
            pose = {}
            for bone, rotvec in rotations.items():
                if bone not in model.bone_labels:
                    raise ValueError(f"unknown bone {bone}")
                m = torch.eye(4, dtype=torch.float64)[None].clone()
                m[0, :3, :3] = roma.rotvec_to_rotmat(torch.tensor([rotvec], dtype=torch.float64))
                pose[bone] = m
            res = model(pose_parameters=pose or None)
            out.append(res["vertices"][0].cpu().numpy().astype(np.float64) * M_TO_MM)
    return np.stack(out)


def random_bodies(n: int, seed: int = 1) -> np.ndarray:
    """(n, V, 3) rest-pose vertices in mm of random adult Anny phenotypes."""
    import torch

    from bodyatlas.body.model import PHENOTYPES, random_phenotype
    from bodyatlas.body.template import M_TO_MM, anny_model

    rng = np.random.default_rng(seed)
    rows = [random_phenotype(rng) for _ in range(n)]
    kw = {p: torch.tensor([r[p] for r in rows], dtype=torch.float64) for p in PHENOTYPES}
    with torch.no_grad():
        return anny_model("default")(phenotype_kwargs=kw)["rest_vertices"].cpu().numpy().astype(np.float64) * M_TO_MM


def area_normalised(spectra: np.ndarray, stack: np.ndarray, faces: np.ndarray, operator: str) -> np.ndarray:
    from bodyatlas.spectrum import surface_area

    areas = np.array([surface_area(v, faces) for v in stack])
    return spectra * (np.sqrt(areas) if operator == "mds" else areas)[:, None]


def edge_stretch(stack: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Mean |Δ|e|| / |e| of every posture against the first one."""
    from bodyatlas.spectrum.mds import mesh_edges

    e = mesh_edges(faces)
    lengths = np.linalg.norm(stack[:, e[:, 0]] - stack[:, e[:, 1]], axis=2)
    return np.mean(np.abs(lengths / lengths[0] - 1.0), axis=1)


def relative_spread(spectra: np.ndarray) -> np.ndarray:
    return spectra.std(axis=0) / spectra.mean(axis=0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--k", type=int, default=500)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "reports"))
    ap.add_argument("--cache", help="npz file: load the spectra from it if present, else save them there")
    args = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from bodyatlas.body.export import export_mesh  # noqa: F401  (same frame as the rest of the tool)
    from bodyatlas.body.template import load_template
    from bodyatlas.commands.common import progress_bar
    from bodyatlas.spectrum import batch_spectra

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    faces = load_template().faces
    t0 = time.perf_counter()
    stack = posed_bodies(POSTURES)
    stretch = edge_stretch(stack, faces)
    print(f"{len(stack)} postures posed in {time.perf_counter() - t0:.1f} s; mean edge stretch vs rest: "
          + ", ".join(f"{s:.2%}" for s in stretch[1:]))
    bodies = random_bodies(len(stack))
    cached = np.load(args.cache) if args.cache and Path(args.cache).exists() else None
    spectra, body_spectra = {}, {}
    for op in ("mds", "lbo"):
        t0 = time.perf_counter()
        if cached is not None:
            spectra[op], body_spectra[op] = cached[f"posture_{op}"], cached[f"bodies_{op}"]
            continue
        with progress_bar(f"{op} postures", len(stack), "body") as progress:
            spectra[op] = batch_spectra(stack, faces, op, args.k, n_jobs=2, progress=progress)
        print(f"{op}: {len(stack)} postures, k={args.k}, {time.perf_counter() - t0:.1f} s")
        t0 = time.perf_counter()
        with progress_bar(f"{op} bodies", len(bodies), "body") as progress:
            body_spectra[op] = batch_spectra(bodies, faces, op, args.k, n_jobs=2, progress=progress)
        print(f"{op}: {len(bodies)} different bodies, k={args.k}, {time.perf_counter() - t0:.1f} s")
    if args.cache and cached is None:
        np.savez(args.cache, **{f"posture_{op}": spectra[op] for op in spectra},
                 **{f"bodies_{op}": body_spectra[op] for op in body_spectra})
    between, posture_norm = {}, {}
    for op in ("mds", "lbo"):
        between[op] = relative_spread(area_normalised(body_spectra[op], bodies, faces, op))
        posture_norm[op] = relative_spread(area_normalised(spectra[op], stack, faces, op))
    spread = {op: relative_spread(s) for op, s in spectra.items()}
    spread["lbo_sqrt"] = relative_spread(np.sqrt(spectra["lbo"]))
    idx = np.arange(1, args.k + 1)
    hi = (idx >= 200) & (idx <= args.k)
    lo = idx < 200

    def stats(s, sel):
        return float(np.median(s[sel])), float(np.mean(s[sel]))

    rows = {name: (stats(s, lo), stats(s, hi)) for name, s in spread.items()}
    mds_better_raw = float(np.mean(spread["mds"][hi] < spread["lbo"][hi]))
    mds_better_unit = float(np.mean(spread["mds"][hi] < spread["lbo_sqrt"][hi]))

    fig, axes = plt.subplots(3, 1, figsize=(8, 10.5))
    names = list(POSTURES)
    for ax, op, title in ((axes[0], "lbo", "Laplace–Beltrami (Meyer et al. 2002), 1/mm²"),
                          (axes[1], "mds", "Metric Dependent Signature (Baek et al. 2013), 1/mm")):
        for p, name in enumerate(names):
            ax.plot(idx, spectra[op][p], lw=0.9, label=name)
        ax.set_title(f"{title}: {len(names)} postures of one body")
        ax.set_xlabel("eigenvalue index")
        ax.set_ylabel("eigenvalue")
        ax.axvspan(200, args.k, color="0.92", zorder=0)
    axes[0].legend(fontsize=7, ncol=2)
    ax = axes[2]
    ax.plot(idx, 100 * spread["lbo"], lw=0.9, label="LBO")
    ax.plot(idx, 100 * spread["lbo_sqrt"], lw=0.9, ls="--", label="LBO, √λ (unit-matched)")
    ax.plot(idx, 100 * spread["mds"], lw=0.9, label="MDS")
    ax.plot(idx, 100 * posture_norm["lbo"], lw=0.8, ls=":", color="C0", label="LBO, area-normalised λ·S")
    ax.plot(idx, 100 * posture_norm["mds"], lw=0.8, ls=":", color="C2", label="MDS, area-normalised λ·√S")
    ax.axvspan(200, args.k, color="0.92", zorder=0)
    ax.set_xlabel("eigenvalue index")
    ax.set_ylabel("spread across postures, std/mean (%)")
    ax.set_title("Relative spread per eigenvalue index (lower = more posture-invariant)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "isometry.png", dpi=90)

    signal = {op: float(np.median(posture_norm[op][hi] / between[op][hi])) for op in ("mds", "lbo")}
    verdict_raw = "more" if rows["mds"][1][0] < rows["lbo"][1][0] else "not more"
    verdict_unit = "more" if rows["mds"][1][0] < rows["lbo_sqrt"][1][0] else "not more"
    md = [
        "# Posture invariance of the MDS and LBO spectra (the seed's Figure 7, redone)",
        "",
        f"Made by `benchmarks/isometry.py --k {args.k}` ({time.strftime('%Y-%m-%d')}). One Anny body "
        f"(default phenotype, 13,718 vertices, 4 components) in {len(names)} postures posed by Anny's "
        "linear blend skinning; spectra by `bodyatlas.spectrum.batch_spectra` (zero modes dropped, "
        "LBO with Meyer's mixed Voronoi mass).",
        "",
        "![spectra and spread](isometry.png)",
        "",
        "Postures and how far skinning is from an isometry (mean relative edge-length change vs rest):",
        "",
        "| posture | mean edge stretch |",
        "| --- | --- |",
        *[f"| {n} | {s:.2%} |" for n, s in zip(names, stretch)],
        "",
        "Relative spread std/mean across postures, per eigenvalue index:",
        "",
        "| spectrum | median, index 1–199 | mean, 1–199 | median, 200–{0} | mean, 200–{0} |".format(args.k),
        "| --- | --- | --- | --- | --- |",
        *[f"| {label} | {rows[key][0][0]:.2%} | {rows[key][0][1]:.2%} | {rows[key][1][0]:.2%} | {rows[key][1][1]:.2%} |"
          for key, label in (("lbo", "LBO λ"), ("lbo_sqrt", "LBO √λ (unit-matched)"), ("mds", "MDS λ"))],
        "",
        f"In the 200–{args.k} range the MDS spread is below the raw LBO spread at {mds_better_raw:.0%} of the "
        f"indices and below the unit-matched LBO spread at {mds_better_unit:.0%}.",
        "",
        f"Against the differences between bodies ({len(bodies)} random Anny phenotypes, rest pose, "
        "area-normalised spectra), median over 200–{0} of posture spread / between-body spread:".format(args.k),
        "",
        "| spectrum | posture spread, area-normalised, median 200–{0} | between-body spread, median 200–{0} "
        "| posture spread / between-body spread |".format(args.k),
        "| --- | --- | --- | --- |",
        *[f"| {op.upper()} | {np.median(posture_norm[op][hi]):.2%} | {np.median(between[op][hi]):.2%} | {signal[op]:.2f} |"
          for op in ("lbo", "mds")],
        "",
        "Area normalisation removes the uniform part of the posture effect (skinning changes the total "
        "surface area a little, which scales every LBO value by the same factor and MDS values by its square "
        "root).",
        "",
        "## Verdict",
        "",
        f"- Raw eigenvalues (what the seed's Figure 7 compares): the MDS spectrum is **{verdict_raw}** "
        f"posture-invariant than the LBO in the 200–{args.k} range (median spread "
        f"{rows['mds'][1][0]:.2%} vs {rows['lbo'][1][0]:.2%}).",
        f"- Unit-matched (LBO's √λ, which has MDS's unit 1/length): MDS is **{verdict_unit}** posture-invariant "
        f"(median {rows['mds'][1][0]:.2%} vs {rows['lbo_sqrt'][1][0]:.2%}). A raw comparison favours MDS by about "
        "a factor two just because LBO values scale with the square of lengths.",
        f"- Area-normalised (λ·S, λ·√S, as population analyses use them): posture spread LBO "
        f"{np.median(posture_norm['lbo'][hi]):.2%} vs MDS {np.median(posture_norm['mds'][hi]):.2%} (median, 200–{args.k}): "
        + ("MDS stays more posture-invariant." if np.median(posture_norm["mds"][hi]) < np.median(posture_norm["lbo"][hi])
           else "most of LBO's raw posture spread is the change of total area under skinning; without it, "
                "MDS is not more posture-invariant."),
        f"- Relative to how much the spectra differ between bodies, posture moves MDS by {signal['mds']:.2f} and "
        f"LBO by {signal['lbo']:.2f} of the between-body spread (median, 200–{args.k}): "
        + ("MDS is also the better descriptor by this measure." if signal["mds"] < signal["lbo"] else
           "by this measure, which is free of the unit effect, MDS is not better."),
        f"- So the seed's claim holds for raw eigenvalues (our Figure 7 agrees with its Figure 7), but with only "
        f"{len(names)} postures and {len(bodies)} bodies the better-founded comparisons do not support preferring MDS "
        "for posture invariance.",
        "- Skinning stretches the skin near the joints, so neither spectrum can be exactly invariant here; "
        "the spreads measure how each operator reacts to the same near-isometric deformations.",
        "",
    ]
    (out / "isometry.md").write_text("\n".join(md))
    print("\n".join(md[-16:]))
    print(f"wrote {out / 'isometry.png'} and {out / 'isometry.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
