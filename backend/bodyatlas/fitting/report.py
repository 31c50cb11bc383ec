"""The fit report: how well the registered body explains the scan, and whether to trust it.

* scan -> body: distance of each scan point to the registered surface. The surface is
  sampled densely (spacing s ~ 2 mm); the distance is the point-to-plane distance to the
  nearest sample when the point projects within s of it, else the distance to the sample.
* body -> scan: distance of each skin vertex to the scan (nearest scan point, point-to-plane
  with the scan's normal likewise). Vertices in the scan's holes have no counterpart, so
  this is given over all skin vertices and over the observed ones (within 20 mm).
* coverage: the fraction of scan points within 10 mm of the body (the scan explained) and
  the fraction of the body's skin within 10 mm of the scan (the body observed).
* quality: "good" when every figure of `quality_flag`'s evidence passes (scan -> body p95
  <= 10 mm, >= 97 % of the scan explained, and the model-stage, non-rigid, coverage and
  orientation figures), "poor" when p95 <= 25 mm and >= 90 % is explained, else "failed";
  the reasons say which figure failed.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree

# model_median_mm and nonrigid_p95_mm: 1.2 x the largest among the fits meeting the targets on 10 calibration
# scans (benchmarks/fit_hard.py, seeds 5000-5009); reports/fitting.md gives the precision on 10 held-out scans
GOOD = {"p95_mm": 10.0, "explained": 0.97, "model_median_mm": 11.3, "nonrigid_p95_mm": 11.2, "body_observed": 0.6,
        "orientation_margin": 1.3}
POOR = {"p95_mm": 25.0, "explained": 0.90}
COVERED_MM = 10.0
OBSERVED_MM = 20.0


def stats(d: np.ndarray) -> dict[str, float]:
    d = np.asarray(d, float)
    if len(d) == 0:
        return {"mean_mm": float("nan"), "median_mm": float("nan"), "p95_mm": float("nan")}
    return {"mean_mm": float(d.mean()), "median_mm": float(np.median(d)), "p95_mm": float(np.percentile(d, 95))}


def point_to_surface(query: np.ndarray, surf_pts: np.ndarray, surf_nrm: np.ndarray, spacing: float,
                     tree: cKDTree | None = None) -> np.ndarray:
    """Distance of query points to a densely sampled surface (see the module docstring)."""
    tree = tree or cKDTree(surf_pts)
    d, j = tree.query(query, workers=2)
    off = query - surf_pts[j]
    normal = np.abs(np.einsum("ij,ij->i", off, surf_nrm[j]))
    tangential = np.sqrt(np.maximum(d ** 2 - normal ** 2, 0))
    return np.where(tangential <= spacing, normal, d)


def fit_report(vertices: np.ndarray, faces: np.ndarray, skin_mask: np.ndarray, points: np.ndarray,
               normals: np.ndarray, landmark_vids=None, landmark_targets=None, landmark_names=None,
               n_query: int = 50_000, seed: int = 0, evidence: dict | None = None) -> dict:
    """Residuals, coverage, landmark errors and the quality flag of a registered body (all in mm)."""
    rng = np.random.default_rng(seed)
    skin_faces = faces[skin_mask[faces].all(axis=1)]
    mesh = trimesh.Trimesh(vertices, skin_faces, process=False)
    n_samples = int(min(200_000, max(50_000, mesh.area / 6.0)))
    spacing = float(np.sqrt(mesh.area / n_samples))
    samples, fid = trimesh.sample.sample_surface(mesh, n_samples, seed=seed)
    sn = mesh.face_normals[fid]
    q = points if len(points) <= n_query else points[rng.choice(len(points), n_query, replace=False)]
    s2b = point_to_surface(q, samples, sn, spacing)
    skin = vertices[skin_mask]
    scan_spacing = float(np.sqrt(mesh.area / max(len(points), 1)))
    b2s = point_to_surface(skin, points, normals, max(scan_spacing, 1.0))
    observed = b2s <= OBSERVED_MM
    report = {
        "scan_to_body": stats(s2b),
        "body_to_scan": stats(b2s),
        "body_to_scan_observed": stats(b2s[observed]),
        "coverage": {"scan_explained": float((s2b <= COVERED_MM).mean()),
                     "body_observed": float((b2s <= COVERED_MM).mean()),
                     "within_mm": COVERED_MM},
        "n_scan_points": int(len(points)),
        "evidence": {**(evidence or {}), "body_observed": float((b2s <= COVERED_MM).mean())},
    }
    if landmark_vids is not None and len(landmark_vids):
        err = np.linalg.norm(vertices[np.asarray(landmark_vids)] - np.asarray(landmark_targets), axis=1)
        report["landmarks"] = {"per_landmark_mm": {str(n): float(e) for n, e in zip(landmark_names, err)},
                               **stats(err)}
    report.update(quality_flag(report))
    return report


def quality_flag(report: dict) -> dict:
    """"good" only when every piece of the fit's own evidence says the correspondence is right.

    A non-rigid stage can lay any body onto any scan (small distances, wrong correspondence: a
    leg slid along itself), so the distances after it are not enough. The evidence, all of it
    the fit's own (no ground truth):

    * scan -> body p95 and the share of the scan within 10 mm (the scan is explained);
    * the body model's median scan distance before the non-rigid stage (`model_median_mm`):
      a model that already lies on the scan leaves the non-rigid stage only detail to add;
    * the non-rigid displacement's p95 (`nonrigid_p95_mm`): large where the model missed;
    * the share of the body's skin with scan data within 10 mm (`body_observed`): the rest is
      only the model's guess;
    * without landmarks, the orientation margin (second-best / best ICP score).

    Thresholds (GOOD, POOR) were calibrated on generated scans with ground truth
    (benchmarks/fit_hard.py, reports/fitting.md gives the precision on held-out scans).
    """
    ev = report.get("evidence", {})
    p95 = report["scan_to_body"]["p95_mm"]
    explained = report["coverage"]["scan_explained"]
    reasons = []
    if not np.isfinite(p95) or p95 > GOOD["p95_mm"]:
        reasons.append(f"scan-to-body p95 {p95:.1f} mm > {GOOD['p95_mm']:.0f} mm")
    if explained < GOOD["explained"]:
        reasons.append(f"only {100 * explained:.1f} % of the scan is within {COVERED_MM:.0f} mm of the body")
    checks = [("model_median_mm", ">", "the body model's median distance to the scan before the non-rigid stage is "
               "{v:.1f} mm (> {t:g} mm)"),
              ("nonrigid_p95_mm", ">", "the non-rigid stage moved the body by up to {v:.1f} mm (p95 > {t:g} mm)"),
              ("body_observed", "<", "only {pct:.0f} % of the body has scan data within 10 mm (< {tpct:.0f} %)"),
              ("orientation_margin", "<", "the orientation is ambiguous (margin {v:.2f} < {t:g})")]
    for key, op, text in checks:
        v, thr = ev.get(key), GOOD.get(key)
        if v is None or thr is None:
            continue
        if (op == ">" and v > thr) or (op == "<" and v < thr):
            reasons.append(text.format(v=v, t=thr, pct=100 * v, tpct=100 * thr))
    if not reasons:
        quality = "good"
    elif np.isfinite(p95) and p95 <= POOR["p95_mm"] and explained >= POOR["explained"]:
        quality = "poor"
    else:
        quality = "failed"
    return {"quality": quality, "quality_reasons": reasons}
