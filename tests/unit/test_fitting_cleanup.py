"""Scan clean-up: the floor, stray points and small pieces go, the body stays, in any unit and pose."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from bodyatlas.fitting.cleanup import clean_scan


def _body_points(template, n, rng):
    skin = template.component_labels == 0
    mesh = trimesh.Trimesh(template.vertices, template.faces[skin[template.faces].all(axis=1)], process=False)
    pts, _ = trimesh.sample.sample_surface_even(mesh, n, seed=int(rng.integers(1 << 30)))
    return pts + rng.normal(0, 1.0, pts.shape)


def _cluttered(template, seed, unit_mm):
    rng = np.random.default_rng(seed)
    body = _body_points(template, 40_000, rng)
    g = np.linspace(-600, 600, 200)
    gx, gy = np.meshgrid(g, g)
    floor = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, body[:, 2].min() - 2.0)])
    floor += rng.normal(0, 1.0, floor.shape)
    lo, hi = body.min(axis=0), body.max(axis=0)
    strays = rng.uniform(lo - 300, hi + 300, size=(120, 3))
    piece = trimesh.creation.icosphere(3, radius=40).vertices + np.array([hi[0] + 250, 0, 0])
    pts = np.vstack([body, floor, strays, piece])
    label = np.repeat([0, 1, 2, 3], [len(body), len(floor), len(strays), len(piece)])
    rot = Rotation.random(random_state=seed).as_matrix()
    return (pts @ rot.T + rng.uniform(-1000, 1000, 3)) / unit_mm, label


@pytest.mark.parametrize("seed,unit_mm", [(1, 1000.0), (2, 25.4)])
def test_floor_strays_and_pieces_removed_body_kept(template, seed, unit_mm):
    pts, label = _cluttered(template, seed, unit_mm)
    c = clean_scan(pts)
    kept = c.kept
    assert kept[label == 0].mean() > 0.97  # the body stays (its soles, within 3 spacings of the floor, go: 2 %)
    assert kept[label == 1].mean() < 0.02  # the floor goes
    assert kept[label == 2].mean() < 0.10  # stray points go
    assert not kept[label == 3].any()  # the small piece goes
    assert len(c.removed["floors"]) == 1 and c.removed["floor_points"] >= (label == 1).sum() * 0.98
    assert c.removed["points_kept"] == kept.sum() == len(c.points)


def test_clean_body_loses_nothing_and_finds_no_floor(template):
    rng = np.random.default_rng(3)
    body = _body_points(template, 30_000, rng)
    c = clean_scan(body)
    assert c.removed["floors"] == []  # a flat back or a sole is not a floor
    assert c.kept.mean() > 0.995


def test_mesh_faces_follow_the_kept_points(template):
    skin = template.component_labels == 0
    faces = template.faces[skin[template.faces].all(axis=1)]
    mesh = trimesh.Trimesh(template.vertices, faces, process=False)
    mesh.remove_unreferenced_vertices()
    blob = trimesh.creation.icosphere(2, radius=30).apply_translation([900, 0, 0])
    both = trimesh.util.concatenate([mesh, blob])
    c = clean_scan(both.vertices, both.faces)
    assert len(c.points) == len(mesh.vertices)
    assert c.faces is not None and c.faces.max() < len(c.points) and len(c.faces) == len(mesh.faces)
