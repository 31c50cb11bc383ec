"""Scan-like test meshes made from bodies the fitter has not seen, with their ground truth.

A scan is made in five steps, each one a way real scans differ from the body model:

1. an Anny body with a random phenotype, random local changes and a slightly varied
   pose (arms, elbows, legs, spine, head by a few degrees);
2. a smooth random displacement field along the surface normal,
   d(x) = A * sum_k a_k sin(w_k . x + phi_k) scaled so that max |d| = 10 mm, so the
   answer is not inside the model's own space; the ground truth is this displaced body
   (13,718 vertices, mm, Anny's frame: Z up, face towards -Y);
3. re-tessellation: marching cubes of the body's signed distance on a voxel grid whose
   spacing h gives the requested vertex count (a connectivity that shares nothing with
   the template's), largest component kept;
4. scanner defects: Gaussian noise (sigma = 1 mm, isotropic) and holes where scanners
   miss: both armpits, the crotch, the soles and the top of the head;
5. placement: a random rotation about the up axis with a small tilt (<= 5 deg), a random
   translation (<= 1 m per axis) and a random unit (mm, cm or m):
   x_scan = (R x_canonical + t) / unit_mm.

`make_scan(seed)` returns the scan (a trimesh mesh, or a point cloud with
`as_points=True`), the ground truth and a dict of everything needed to undo step 5.

    python benchmarks/make_scans.py --n 20 --out /tmp/scans   # writes scan_XX.ply + scan_XX.npz
"""

from __future__ import annotations

import argparse
import functools
import json
from pathlib import Path

import numpy as np
import trimesh
from scipy import ndimage
from scipy.spatial import cKDTree

UNIT_MM = {"mm": 1.0, "cm": 10.0, "m": 1000.0}
# Bones varied by the pose perturbation and the largest angle (degrees) for each.
POSE_JITTER_DEG = {"upperarm01.L": 8.0, "upperarm01.R": 8.0, "lowerarm01.L": 10.0, "lowerarm01.R": 10.0,
                   "upperleg01.L": 4.0, "upperleg01.R": 4.0, "lowerleg01.L": 4.0, "lowerleg01.R": 4.0,
                   "spine03": 3.0, "neck01": 4.0, "head": 5.0}
# Random local changes: 30 drawn uniformly in +-0.3 (a third of Anny's range), plus all 20
# measure-* changes ~ N(0, 0.2); bodies outside a plausible adult stature are drawn again.
LOCAL_CHANGE_RANGE = 0.3
STATURE_MM = (1450.0, 2050.0)
# Marching-cubes vertices per (body area / h^2); measured on Anny bodies.
MC_VERTICES_PER_AREA = 1.39


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    axis = np.asarray(axis, float)
    return Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle).as_matrix()


@functools.lru_cache(maxsize=1)
def _hole_vertex_sets():
    """Template vertex sets whose centroid on a body is the centre of a hole region."""
    from bodyatlas.body.template import load_template

    t = load_template()
    v, body = t.vertices, t.component_labels == 0
    ids = np.arange(len(v))
    w = t.skin_weight_matrix
    sets = {}
    for side in "LR":
        b = t.bone_labels.index(f"upperarm01.{side}")
        shoulder = t.bone_heads[b]
        wa = np.asarray(w[:, b].todense()).ravel()
        # the skin shared between arm and trunk, below the shoulder joint: the armpit
        sel = ids[body & (wa > 0.25) & (wa < 0.75) & (v[:, 2] < shoulder[2] - 50)
                  & (np.abs(v[:, 0]) < np.abs(shoulder[0]))]
        sets[f"armpit_{side}"] = sel
    mid = body & (np.abs(v[:, 0]) < 15) & (v[:, 2] < 300) & (v[:, 2] > -300)
    crotch = ids[mid][np.argmin(v[mid, 2])]
    sets["crotch"] = np.array([crotch])
    return sets


def _landmark_ids() -> dict[str, int]:
    from bodyatlas.fitting.landmarks import landmark_ids

    return landmark_ids()


def random_body(rng: np.random.Generator):
    """(V,3) mm posed vertices of a random Anny body, and its parameters."""
    import roma
    import torch

    from bodyatlas.body.model import random_phenotype
    from bodyatlas.body.template import M_TO_MM, anny_model

    model = anny_model()
    phen = random_phenotype(rng)
    labels = list(model.local_change_labels)
    lc = {}
    for i in rng.choice(len(labels), size=30, replace=False):
        if any(s in labels[i] for s in ("eye", "ear", "nose", "mouth", "chin", "cheek", "head", "neck", "hand", "finger", "foot")):
            continue  # face and extremity details: keep the body plausible
        lc[labels[i]] = float(rng.uniform(-LOCAL_CHANGE_RANGE, LOCAL_CHANGE_RANGE))
    for lab in labels:
        if lab.startswith("measure-") and lab not in lc:
            lc[lab] = float(np.clip(rng.normal(0, 0.2), -0.5, 0.5))
    rotvec = np.zeros((model.bone_count, 3))
    for bone, deg in POSE_JITTER_DEG.items():
        d = rng.normal(size=3)
        rotvec[model.bone_labels.index(bone)] = d / np.linalg.norm(d) * np.radians(rng.uniform(0, deg))
    with torch.no_grad():
        pose = torch.eye(4, dtype=torch.float32).repeat(1, model.bone_count, 1, 1)
        pose[0, :, :3, :3] = roma.rotvec_to_rotmat(torch.tensor(rotvec, dtype=torch.float32))
        out = model(pose_parameters=pose, phenotype_kwargs={k: float(v) for k, v in phen.items()},
                    local_changes_kwargs=lc)
    verts = out["vertices"][0].cpu().numpy().astype(np.float64) * M_TO_MM
    stature = np.ptp(verts[:, 2])
    if not STATURE_MM[0] <= stature <= STATURE_MM[1]:
        return random_body(rng)  # implausible adult: draw again (the rng has moved on)
    return verts, {"phenotype": phen, "local_changes": lc, "pose_rotvec": {b: rotvec[model.bone_labels.index(b)].tolist() for b in POSE_JITTER_DEG}}


def smooth_displacement(vertices: np.ndarray, normals: np.ndarray, rng: np.random.Generator,
                        amplitude_mm: float = 10.0, n_waves: int = 16) -> np.ndarray:
    """Normal displacement d(x) n(x), d = sum_k a_k sin(w_k.x + phi_k) rescaled to max |d| = amplitude.

    Wavelengths 120-500 mm: smooth on the scale of a vertex, but not a global scaling.
    """
    dirs = rng.normal(size=(n_waves, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    wavelength = rng.uniform(120.0, 500.0, size=n_waves)
    phase = rng.uniform(0, 2 * np.pi, size=n_waves)
    amp = rng.uniform(0.3, 1.0, size=n_waves)
    d = (amp * np.sin(vertices @ (dirs.T * (2 * np.pi / wavelength)) + phase)).sum(axis=1)
    d *= amplitude_mm / np.abs(d).max()
    return d[:, None] * normals


def retessellate(mesh: trimesh.Trimesh, n_vertices: int) -> trimesh.Trimesh:
    """Marching cubes of the mesh's signed distance on a voxel grid sized to give ~n_vertices.

    Signed distance on a narrow band = (x - p) . n_p for the nearest dense surface sample p
    (point-to-plane, exact to second order); outside the band the sign comes from a flood
    fill of the grid from its border.
    """
    from skimage.measure import marching_cubes

    h = float(np.sqrt(MC_VERTICES_PER_AREA * mesh.area / n_vertices))
    lo = mesh.bounds[0] - 3 * h
    shape = np.ceil((mesh.bounds[1] + 3 * h - lo) / h).astype(int) + 1
    n_samples = int(mesh.area / (0.5 * h) ** 2)
    samples, face_idx = trimesh.sample.sample_surface(mesh, n_samples, seed=0)
    sample_normals = mesh.face_normals[face_idx]
    band = np.zeros(shape, bool)
    idx = np.round((samples - lo) / h).astype(int)
    band[idx[:, 0], idx[:, 1], idx[:, 2]] = True
    band = ndimage.binary_dilation(band, iterations=2)
    cells = np.argwhere(band)
    centres = lo + cells * h
    _, nn = cKDTree(samples).query(centres, workers=2)
    sd = np.einsum("ij,ij->i", centres - samples[nn], sample_normals[nn])
    labels, _ = ndimage.label(~band)
    outside = labels == labels[0, 0, 0]
    vol = np.where(outside, 3 * h, -3 * h).astype(np.float32)
    vol[cells[:, 0], cells[:, 1], cells[:, 2]] = np.clip(sd, -3 * h, 3 * h)
    verts, faces, _, _ = marching_cubes(vol, level=0.0, spacing=(h, h, h))
    out = trimesh.Trimesh(verts + lo, faces[:, ::-1], process=True)  # skimage winds inward for this sign
    parts = out.split(only_watertight=False)
    out = max(parts, key=lambda m: len(m.vertices))
    if out.volume < 0:
        out.invert()
    return out


def punch_holes(mesh: trimesh.Trimesh, body_vertices: np.ndarray, rng: np.random.Generator) -> trimesh.Trimesh:
    """Remove the scan's armpits (r ~ 45 mm), crotch (r ~ 45 mm), soles (12 mm) and top of head (25 mm)."""
    v = mesh.vertices
    drop = np.zeros(len(v), bool)
    for name, ids in _hole_vertex_sets().items():
        centre = body_vertices[ids].mean(axis=0)
        drop |= np.linalg.norm(v - centre, axis=1) < rng.uniform(35.0, 55.0)
    z = v[:, 2]
    drop |= z < body_vertices[:, 2].min() + rng.uniform(8.0, 15.0)
    drop |= z > body_vertices[:, 2].max() - rng.uniform(18.0, 30.0)
    keep_face = ~drop[mesh.faces].any(axis=1)
    out = trimesh.Trimesh(v, mesh.faces[keep_face], process=False)
    out.remove_unreferenced_vertices()
    return out


def make_scan(seed: int, n_vertices: int = 200_000, as_points: bool = False, noise_mm: float = 1.0,
              displacement_mm: float = 10.0, holes: bool = True, unit: str | None = None,
              landmark_noise_mm: float = 3.0):
    """One scan-like mesh and its ground truth.

    Returns (scan, ground_truth, meta): scan is a trimesh.Trimesh (or PointCloud) in
    `meta["unit"]` at a random pose; ground_truth the (13718, 3) generating vertices in mm
    in Anny's frame; meta has `rotation` R (3x3), `translation_mm` t, `unit`, `unit_mm` so
    that x_scan = (R x + t) / unit_mm, and `landmarks` {name: [x, y, z]} in scan units
    (ground-truth landmark vertices, moved like the scan, plus isotropic noise).
    """
    from bodyatlas.body.template import load_template

    rng = np.random.default_rng(seed)
    template = load_template()
    verts, params = random_body(rng)
    body_mask = template.component_labels == 0
    full = trimesh.Trimesh(verts, template.faces, process=False)
    verts = verts + smooth_displacement(verts, full.vertex_normals, rng, displacement_mm)
    body_faces = template.faces[body_mask[template.faces].all(axis=1)]
    body = trimesh.Trimesh(verts, body_faces, process=False)
    body.remove_unreferenced_vertices()
    scan = retessellate(body, n_vertices)
    if holes:
        scan = punch_holes(scan, verts[body_mask], rng)
    scan.vertices = scan.vertices + rng.normal(0.0, noise_mm, size=scan.vertices.shape)

    tilt_axis = np.array([*rng.normal(size=2), 0.0])
    rot = _rotation([0, 0, 1], rng.uniform(0, 2 * np.pi)) @ _rotation(tilt_axis, np.radians(rng.uniform(0, 5)))
    trans = rng.uniform(-1000, 1000, size=3)
    unit = unit or str(rng.choice(list(UNIT_MM)))
    s = UNIT_MM[unit]
    moved = (scan.vertices @ rot.T + trans) / s
    lm_ids = _landmark_ids()
    landmarks = {name: (((verts[i] + rng.normal(0, landmark_noise_mm, 3)) @ rot.T + trans) / s).tolist()
                 for name, i in lm_ids.items()}
    out = trimesh.PointCloud(moved) if as_points else trimesh.Trimesh(moved, scan.faces, process=False)
    meta = {"seed": seed, "rotation": rot, "translation_mm": trans, "unit": unit, "unit_mm": s,
            "landmarks": landmarks, "n_vertices": len(moved), **params}
    return out, verts, meta


def to_canonical(points_scan: np.ndarray, meta: dict) -> np.ndarray:
    """Undo the scan's placement: x = R^T (x_scan * unit_mm - t), in mm, Anny's frame."""
    return (np.asarray(points_scan) * meta["unit_mm"] - meta["translation_mm"]) @ meta["rotation"]


def save_scan(folder: Path, k: int, scan, gt: np.ndarray, meta: dict) -> Path:
    """Write scan number `k` as scan_KK.ply (scan_KK.glb for a scene of several meshes), its landmarks
    (.landmarks.json) and its truth (.npz: the ground-truth vertices and the placement `to_canonical` undoes)."""
    path = folder / f"scan_{k:02d}.{'glb' if meta.get('kind') == 'scene' else 'ply'}"
    scan.export(path)
    (folder / f"scan_{k:02d}.landmarks.json").write_text(json.dumps(meta["landmarks"]))
    np.savez(folder / f"scan_{k:02d}.npz", ground_truth=gt, rotation=meta["rotation"],
             translation_mm=meta["translation_mm"], unit_mm=meta["unit_mm"])
    return path


def write_scan_set(folder: Path, n: int, seed: int, make, describe) -> None:
    """Scans `make(seed)`, ..., `make(seed + n - 1)` saved in `folder`; a line `describe(path, scan, meta)` each."""
    folder.mkdir(parents=True, exist_ok=True)
    for k in range(n):
        scan, gt, meta = make(seed + k)
        print(describe(save_scan(folder, k, scan, gt, meta), scan, meta))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=20)
    p.add_argument("--seed", type=int, default=1000)
    p.add_argument("--vertices", type=int, default=200_000)
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    write_scan_set(args.out, args.n, args.seed, lambda seed: make_scan(seed, args.vertices),
                   lambda path, scan, meta: f"{path.stem}: {len(scan.vertices)} vertices, unit {meta['unit']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
