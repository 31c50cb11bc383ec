"""Raw-scan-like test data: bodies outside the body model, as a scanner delivers them.

`make_hard_scan(seed)` makes one scan and its ground truth in eight steps, each one a way
real scans differ from the fitter's model and from `make_scans.make_scan`'s clean meshes:

1. an Anny body with a random phenotype, local changes and pose jitter (`make_scans.random_body`);
2. deviations no body model spans, all along the surface normal n(x), with the displaced
   template vertices kept as the ground truth (13,718 vertices, mm, Anny's frame):
   * a smooth field sum_k a_k sin(w_k . x + phi_k), max 6 mm (wavelengths 120-500 mm);
   * 6-10 local bumps a_b exp(-|x - c_b|^2 / 2 r_b^2) max(n . n_b, 0)^2 with |a_b| in
     10-20 mm (signs random) and r_b in 40-110 mm, centred on the trunk and limbs;
   * asymmetric limbs: each arm and leg (left and right drawn independently) swells or
     shrinks by d_limb in -7..7 mm weighted by the limb's skin weights (a 7 mm radius change
     is a ~45 mm girth change);
   * an asymmetric trunk: a_t sigmoid(x / 40 mm) on the trunk, |a_t| in 5-12 mm (one side
     of the chest and hip fuller than the other);
3. re-tessellation: marching cubes of the signed distance (`make_scans.retessellate`),
   60k-200k vertices, so connectivity is unrelated to the template's;
4. occlusions: armpits (r 50-80 mm), the crotch (r 60-90 mm), the inner thighs down to the
   knees and the inner upper arms (facing the body's midline), the soles, the top of the
   head and one random shadowed patch (r 50-90 mm);
5. scanner noise: Gaussian, sigma 0.5-1.5 mm;
6. clutter: a floor the person stands on (a noisy square grid 0.8-1.6 m a side, 0-4 mm
   below the soles, 70 % of scans), 0.3 % stray points in the scan's box enlarged by 30 %,
   and 2-5 small disconnected pieces (spheres of 15-50 mm radius) within 40 cm of the body;
7. format: a mesh, a bare point cloud (no faces) or a scene of several meshes (body,
   floor, pieces as separate geometries);
8. placement: a uniformly random rotation (any axis up), a random translation (<= 2 m per
   axis) and a random unit (mm, cm, m or in): x_scan = (R x + t) / unit_mm.

Landmarks (for the with-landmarks benchmark): 23 of the template's landmarks drawn at
random, at the ground-truth vertices plus 4 mm isotropic placement noise, moved like the scan.

    python benchmarks/hard_scans.py --n 20 --out /tmp/hard   # scan_XX.{ply,glb} + .npz + .landmarks.json
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parent))

import make_scans  # noqa: E402

UNIT_MM = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "in": 25.4}
KINDS = ("mesh", "points", "scene")
N_LANDMARKS = 23
STRAY_FRACTION = 0.003


def _template():
    from bodyatlas.body.template import load_template

    return load_template()


def _weights(template, prefixes, side=None):
    from bodyatlas.body.landmarks import bone_weight

    return bone_weight(template, prefixes, side)


def out_of_model_deviation(verts: np.ndarray, normals: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, dict]:
    """(V, 3) displacement of step 2 (see the module docstring) and what was drawn."""
    t = _template()
    body = t.component_labels == 0
    d = make_scans.smooth_displacement(verts, normals, rng, amplitude_mm=6.0)
    hands_face = _weights(t, ("wrist", "finger", "metacarpal", "head", "eye", "jaw", "tongue", "foot", "toe"))
    eligible = np.flatnonzero(body & (hands_face < 0.2))
    bumps = []
    for _ in range(int(rng.integers(6, 11))):
        c = int(rng.choice(eligible))
        amp = float(rng.uniform(10.0, 20.0) * rng.choice([-1, 1]))
        r = float(rng.uniform(40.0, 110.0))
        w = np.exp(-np.sum((verts - verts[c]) ** 2, axis=1) / (2 * r * r)) * np.clip(normals @ normals[c], 0, 1) ** 2
        d += (amp * w)[:, None] * normals
        bumps.append({"vertex": c, "amplitude_mm": amp, "radius_mm": r})
    limbs = {}
    for name, prefixes in (("arm", ("upperarm", "lowerarm")), ("leg", ("upperleg", "lowerleg"))):
        for side in "LR":
            a = float(rng.uniform(-7.0, 7.0))
            d += (a * np.clip(_weights(t, prefixes, side), 0, 1))[:, None] * normals
            limbs[f"{name}.{side}"] = a
    trunk = np.clip(_weights(t, ("spine", "pelvis", "clavicle", "breast", "neck")), 0, 1)
    a_t = float(rng.uniform(5.0, 12.0) * rng.choice([-1, 1]))
    d += (a_t * trunk / (1 + np.exp(-verts[:, 0] / 40.0)))[:, None] * normals
    d[~body] = 0.0
    # eyes and teeth move with their nearest skin vertex
    others = np.flatnonzero(~body)
    _, nn = cKDTree(verts[body]).query(verts[others])
    d[others] = d[np.flatnonzero(body)[nn]]
    return d, {"bumps": bumps, "limbs_mm": limbs, "trunk_asymmetry_mm": a_t}


def occlude(mesh: trimesh.Trimesh, gt: np.ndarray, rng: np.random.Generator) -> trimesh.Trimesh:
    """Step 4: remove what a scanner misses (see the module docstring)."""
    t = _template()
    body = t.component_labels == 0
    v = mesh.vertices
    n = mesh.vertex_normals
    ids = np.flatnonzero(body)
    _, nn = cKDTree(gt[ids]).query(v, workers=2)
    src = ids[nn]  # the template vertex each scan vertex lies on
    drop = np.zeros(len(v), bool)
    sets = make_scans._hole_vertex_sets()
    for name, sel in sets.items():
        r = rng.uniform(60.0, 90.0) if name == "crotch" else rng.uniform(50.0, 80.0)
        drop |= np.linalg.norm(v - gt[sel].mean(axis=0), axis=1) < r
    leg = _weights(t, ("upperleg",))[src] > 0.5
    knee_z = t.bone_heads[t.bone_labels.index("lowerleg01.L")][2]
    medial = n[:, 0] * np.sign(v[:, 0]) < -rng.uniform(0.55, 0.75)
    drop |= leg & medial & (t.vertices[src, 2] > knee_z + rng.uniform(0, 80))
    upper_arm = _weights(t, ("upperarm",))[src] > 0.5
    drop |= upper_arm & (n[:, 0] * np.sign(v[:, 0]) < -rng.uniform(0.6, 0.8))
    z = v[:, 2]
    drop |= z < gt[body, 2].min() + rng.uniform(8.0, 15.0)
    drop |= z > gt[body, 2].max() - rng.uniform(18.0, 30.0)
    centre = gt[int(rng.choice(ids))]
    drop |= np.linalg.norm(v - centre, axis=1) < rng.uniform(50.0, 90.0)
    out = trimesh.Trimesh(v, mesh.faces[~drop[mesh.faces].any(axis=1)], process=False)
    out.remove_unreferenced_vertices()
    return out


def floor_patch(gt: np.ndarray, spacing: float, rng: np.random.Generator) -> trimesh.Trimesh:
    """A noisy square grid (the floor or platform) just under the soles, in the body's frame."""
    side = rng.uniform(800.0, 1600.0)
    k = max(int(side / spacing), 10)
    g = np.linspace(-side / 2, side / 2, k)
    gx, gy = np.meshgrid(g, g, indexing="ij")
    centre = gt[:, :2].mean(axis=0) + rng.uniform(-150, 150, size=2)
    z0 = gt[:, 2].min() - rng.uniform(0.0, 4.0)
    pts = np.column_stack([gx.ravel() + centre[0], gy.ravel() + centre[1], np.full(gx.size, z0)])
    idx = np.arange(k * k).reshape(k, k)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    faces = np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return trimesh.Trimesh(pts, faces, process=False)


def small_pieces(gt: np.ndarray, rng: np.random.Generator) -> list[trimesh.Trimesh]:
    """2-5 small spheres (cables, a stool's knob, another person's hand) near the body."""
    out = []
    lo, hi = gt.min(axis=0), gt.max(axis=0)
    for _ in range(int(rng.integers(2, 6))):
        r = rng.uniform(15.0, 50.0)
        c = rng.uniform(lo - 300, hi + 300)
        c[2] = rng.uniform(lo[2] + 100, hi[2])
        _, j = cKDTree(gt).query(c)
        if np.linalg.norm(c - gt[j]) < r + 40:  # keep it disconnected from the body
            c = gt[j] + (c - gt[j]) / max(np.linalg.norm(c - gt[j]), 1e-9) * (r + 80)
        out.append(trimesh.creation.icosphere(subdivisions=3, radius=r).apply_translation(c))
    return out


def make_hard_scan(seed: int, n_vertices: int | None = None, kind: str | None = None, unit: str | None = None,
                   floor: bool | None = None, landmark_noise_mm: float = 4.0):
    """One raw-scan-like input and its ground truth.

    Returns (scan, ground_truth, meta): scan a trimesh Trimesh, PointCloud or Scene in
    `meta["unit"]` at a random pose; ground_truth the (13718, 3) displaced template
    vertices in mm in Anny's frame; meta has `rotation`, `translation_mm`, `unit`, `unit_mm`
    (x_scan = (R x + t) / unit_mm), `landmarks` {name: xyz in scan units}, `kind`, the
    number of clutter points, and what deviations were drawn.
    """
    rng = np.random.default_rng(seed)
    t = _template()
    body_mask = t.component_labels == 0
    verts, params = make_scans.random_body(rng)
    normals = trimesh.Trimesh(verts, t.faces, process=False).vertex_normals
    dev, dev_info = out_of_model_deviation(verts, normals, rng)
    gt = verts + dev
    body_faces = t.faces[body_mask[t.faces].all(axis=1)]
    body = trimesh.Trimesh(gt, body_faces, process=False)
    body.remove_unreferenced_vertices()
    n_vertices = int(n_vertices or rng.integers(60_000, 200_001))
    scan = make_scans.retessellate(body, n_vertices)
    scan = occlude(scan, gt, rng)
    scan.vertices = scan.vertices + rng.normal(0.0, rng.uniform(0.5, 1.5), size=scan.vertices.shape)
    spacing = float(np.sqrt(scan.area / len(scan.vertices)) * 1.2)

    floor = bool(rng.random() < 0.7) if floor is None else floor
    parts = [scan]
    if floor:
        fl = floor_patch(gt[body_mask], spacing * 1.5, rng)
        fl.vertices = fl.vertices + rng.normal(0.0, 1.0, size=fl.vertices.shape)
        parts.append(fl)
    parts += small_pieces(gt[body_mask], rng)
    kind = kind or str(rng.choice(KINDS))
    n_body = len(scan.vertices)
    lo, hi = scan.bounds
    pad = 0.15 * (hi - lo)
    n_stray = int(round(STRAY_FRACTION * n_body))
    strays = rng.uniform(lo - pad, hi + pad, size=(n_stray, 3))

    rot = Rotation.random(random_state=int(rng.integers(1 << 31))).as_matrix()
    trans = rng.uniform(-2000, 2000, size=3)
    unit = unit or str(rng.choice(list(UNIT_MM)))
    s = UNIT_MM[unit]
    move = lambda x: (np.asarray(x) @ rot.T + trans) / s  # noqa: E731
    if kind == "points":
        pts = np.vstack([p.vertices for p in parts] + [strays])
        out = trimesh.PointCloud(move(rng.permutation(pts)))
    else:
        meshes = [trimesh.Trimesh(move(p.vertices), p.faces, process=False) for p in parts]
        if kind == "mesh":
            out = trimesh.util.concatenate(meshes)
            # strays as tiny degenerate-free triangles (a scanner's flying pixels are meshed too)
            tri = strays[:, None, :] + rng.normal(0, 1.0, size=(n_stray, 3, 3))
            flying = trimesh.Trimesh(move(tri.reshape(-1, 3)), np.arange(3 * n_stray).reshape(-1, 3), process=False)
            out = trimesh.util.concatenate([out, flying])
        else:
            out = trimesh.Scene()
            for k, m in enumerate(meshes):
                out.add_geometry(m, geom_name=["body", "floor"][k] if k < 1 + floor else f"piece_{k}")
            out.add_geometry(trimesh.PointCloud(move(strays)), geom_name="strays")
    lm_ids = make_scans._landmark_ids()
    names = sorted(lm_ids)
    chosen = sorted(rng.choice(names, size=min(N_LANDMARKS, len(names)), replace=False))
    landmarks = {n: move(gt[lm_ids[n]] + rng.normal(0, landmark_noise_mm, 3)).tolist() for n in chosen}
    meta = {"seed": seed, "rotation": rot, "translation_mm": trans, "unit": unit, "unit_mm": s, "kind": kind,
            "floor": floor, "n_body_points": n_body, "n_stray": n_stray,
            "n_clutter_points": int(sum(len(p.vertices) for p in parts[1:]) + n_stray),
            "n_vertices": int(sum(len(p.vertices) for p in parts) + n_stray),
            "landmarks": landmarks, "deviation": dev_info, **params}
    return out, gt, meta


def to_canonical(points_scan: np.ndarray, meta: dict) -> np.ndarray:
    """Undo the placement: x = R^T (x_scan unit_mm - t), mm, Anny's frame."""
    return make_scans.to_canonical(points_scan, meta)


def similarity_aligned_errors(vertices: np.ndarray, gt: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Per-vertex |s R v + t - gt| over `mask` after the least-squares similarity (Umeyama) of v onto gt.

    Written here, not imported from the fitter, so that the score does not share code with it.
    """
    a, b = vertices[mask], gt[mask]
    ma, mb = a.mean(axis=0), b.mean(axis=0)
    a0, b0 = a - ma, b - mb
    u, sig, vt = np.linalg.svd(b0.T @ a0 / len(a))
    d = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))])
    rot = u @ d @ vt
    s = float(np.trace(np.diag(sig) @ d) / (a0 ** 2).sum(axis=1).mean())
    return np.linalg.norm(s * a0 @ rot.T + mb - b, axis=1)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=20)
    p.add_argument("--seed", type=int, default=5000)
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    make_scans.write_scan_set(args.out, args.n, args.seed, make_hard_scan,
                              lambda path, scan, meta: f"{path.name}: {meta['kind']}, {meta['n_vertices']} points "
                                                       f"({meta['n_clutter_points']} clutter), unit {meta['unit']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
