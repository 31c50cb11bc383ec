"""Segmentation of real bodies: watertight segments that partition the body, masses, frames."""

from __future__ import annotations

import numpy as np
import pytest

from bodyatlas.inertia.inertia import MM_TO_M, body_inertia, mass_properties, parallel_axis
from bodyatlas.inertia.segments import (
    JOINT_BONES,
    SEGMENT_PARENT,
    SEGMENTS,
    body_mesh,
    bone_segment,
    joint_centres,
    segment_meshes,
    template_segmentation,
)


@pytest.fixture(scope="module")
def anny_bodies():
    """Three differently shaped Anny bodies (with their true bone heads), a thin woman to a heavy man."""
    import torch

    from bodyatlas.body.template import M_TO_MM, anny_model

    model = anny_model("default")
    pheno = {"gender": [0.0, 1.0, 1.0], "age": [0.5, 0.6, 0.8], "muscle": [0.3, 0.8, 0.4],
             "weight": [0.1, 0.6, 0.95], "height": [0.2, 0.9, 0.5], "proportions": [0.5, 0.7, 0.3]}
    local = {"measure-waist-circ-incr": [-0.5, 0.0, 0.8], "measure-upperleg-height-incr": [0.4, -0.3, 0.0]}
    with torch.no_grad():
        out = model(phenotype_kwargs={k: torch.tensor(v, dtype=torch.float64) for k, v in pheno.items()},
                    local_changes_kwargs={k: torch.tensor(v, dtype=torch.float64) for k, v in local.items()})
    return (out["rest_vertices"].double().numpy() * M_TO_MM, out["rest_bone_heads"].double().numpy() * M_TO_MM)


@pytest.fixture(scope="module")
def bodies(template, anny_bodies):
    return [template.vertices] + list(anny_bodies[0])


@pytest.fixture(scope="module")
def segmented(bodies):
    return [segment_meshes(v) for v in bodies]


def test_every_bone_maps_to_a_segment(template):
    segs = {bone_segment(b) for b in template.bone_labels}
    assert segs == set(SEGMENTS)
    assert bone_segment("upperarm02.L") == "upper_arm_l"
    assert bone_segment("toe3-2.R") == "foot_r"
    assert bone_segment("spine03") == "trunk"
    assert bone_segment("eye.L") == "head"
    # the template's .L bones are on +X, the side the _l segments are named for
    assert template.bone_heads[template.bone_labels.index("upperarm01.L"), 0] > 0


def test_segmentation_labels_only_the_body_surface(template):
    seg = template_segmentation()
    on_body = template.component_labels == 0
    assert (seg.vertex_segment[~on_body] == -1).all()
    assert (seg.vertex_segment[on_body] >= 0).all()
    for s in SEGMENTS:
        assert len(seg.segment_vertices(s)) > 100, s


def test_segments_are_watertight_and_partition_the_body(bodies, segmented):
    for v, meshes in zip(bodies, segmented):
        assert set(meshes) == set(SEGMENTS)
        for s, m in meshes.items():
            assert m.is_watertight and m.is_winding_consistent, s
            assert m.volume > 0, s
        total = sum(m.volume for m in meshes.values())
        assert total == pytest.approx(body_mesh(v).volume, rel=1e-6)


def test_segment_volumes_are_anatomically_ordered_and_symmetric(template, segmented):
    meshes = segmented[0]  # the template is left-right symmetric
    vol = {s: m.volume for s, m in meshes.items()}
    for side in ("l", "r"):
        assert vol[f"thigh_{side}"] > vol[f"shank_{side}"] > vol[f"foot_{side}"]
        assert vol[f"upper_arm_{side}"] > vol[f"forearm_{side}"] > vol[f"hand_{side}"]
    for kind in ("upper_arm", "forearm", "hand", "thigh", "shank", "foot"):
        assert vol[f"{kind}_l"] == pytest.approx(vol[f"{kind}_r"], rel=0.01), kind
    assert vol["trunk"] == max(vol.values())


def test_joint_regressor_recovers_anny_bone_heads(template, anny_bodies):
    verts, heads = anny_bodies
    for v, h in zip([template.vertices, *verts], [template.bone_heads, *heads]):
        pred = joint_centres(v)
        err = [np.linalg.norm(pred[b] - h[template.bone_labels.index(b)]) for b in JOINT_BONES]
        assert max(err) < 5.0  # mm


def test_body_inertia_masses_add_up_and_parallel_axis_holds(bodies):
    for v in bodies[:2]:
        r = body_inertia(v)
        segs = r["segments"]
        assert sum(s["mass_kg"] for s in segs.values()) == pytest.approx(r["mass_kg"], rel=1e-6)
        assert sum(s["mass_fraction"] for s in segs.values()) == pytest.approx(1.0, abs=1e-5)
        assert r["volume_l"] == pytest.approx(r["closed_body_volume_l"], rel=1e-6)
        # whole-body tensor = sum of segment tensors moved to the body COM (parallel axis)
        com = np.asarray(r["com_mm"])
        moved = sum(parallel_axis(s["inertia_kg_m2"], s["mass_kg"], (np.asarray(s["com_mm"]) - com) * MM_TO_M)
                    for s in segs.values())
        np.testing.assert_allclose(moved, r["inertia_kg_m2"], rtol=1e-5, atol=2e-5)  # JSON rounding
        # body COM = mass-weighted mean of segment COMs
        np.testing.assert_allclose(sum(s["mass_kg"] * np.asarray(s["com_mm"]) for s in segs.values()) / r["mass_kg"],
                                   com, atol=1e-2)
        for name, s in segs.items():
            axes = np.asarray(s["frame"]["axes"])  # rows: the frame's X, Y, Z in body axes
            np.testing.assert_allclose(axes @ axes.T, np.eye(3), atol=1e-6)
            # bone-frame COM maps back to the body-frame COM
            back = np.asarray(s["frame"]["origin_mm"]) + axes.T @ np.asarray(s["com_local_mm"])
            np.testing.assert_allclose(back, s["com_mm"], atol=1e-2)
            # the tensor in bone axes is the same tensor rotated: same principal moments
            np.testing.assert_allclose(np.linalg.eigvalsh(s["inertia_local_kg_m2"]), s["principal_moments_kg_m2"],
                                       rtol=1e-5, atol=1e-10)
            # along-bone COM lies between the joint and beyond, not behind the proximal joint
            if name not in ("trunk", "head"):
                assert s["com_local_mm"][1] > 0, name
            assert (SEGMENT_PARENT[name] is None) == ("joint" not in s)
            assert name.startswith("upper_arm_") == ("shoulder_cap" in s)
        cap = segs["upper_arm_l"]["shoulder_cap"]["acromion_axilla_plane"]
        assert np.linalg.norm(cap["normal"]) == pytest.approx(1.0, abs=1e-5) and cap["normal"][0] > 0.8  # lateral


def test_uniform_density_segments_reassemble_the_whole_body_tensor(bodies):
    """With one density, segments moved to the body COM must give the closed body's own tensor."""
    v = bodies[2]
    r = body_inertia(v, density=1050.0)
    whole = mass_properties(body_mesh(v), 1050.0)
    assert r["mass_kg"] == pytest.approx(whole["mass_kg"], rel=1e-6)
    np.testing.assert_allclose(r["com_mm"], whole["com_mm"], atol=1e-2)
    np.testing.assert_allclose(r["inertia_kg_m2"], whole["inertia_kg_m2"], rtol=1e-5, atol=2e-5)


def test_heavier_body_is_heavier_and_fractions_are_plausible(bodies):
    thin, heavy = body_inertia(bodies[1], "dempster"), body_inertia(bodies[3], "dempster")
    assert heavy["mass_kg"] > thin["mass_kg"] * 1.3
    for r in (thin, heavy):
        f = {s: e["mass_fraction"] for s, e in r["segments"].items()}
        assert 0.35 < f["trunk"] < 0.60
        assert 0.09 < f["thigh_l"] < 0.17
        assert 0.04 < f["head"] < 0.12  # the thin body weighs 35 kg: a 3.7 kg head and neck is 10.6 % of it
        assert 2.5 < r["segments"]["head"]["mass_kg"] < 6.5
        assert 1000 < r["mass_kg"] / r["volume_l"] * 1000 < 1100  # kg/m^3 of Dempster's mix


def test_wrong_vertex_arrays_are_refused(template):
    with pytest.raises(ValueError, match="template topology"):
        segment_meshes(template.vertices[:100])
    bad = template.vertices.copy()
    bad[5] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        segment_meshes(bad)


def test_hip_plane_is_zatsiorskys_brief_line(bodies):
    """The trunk-thigh cut: through the crotch at 37 deg to the sagittal plane, so the lateral hip above
    the hip joint centre goes with the thigh and the midline above the crotch stays with the trunk."""
    from bodyatlas.body.landmarks import LANDMARKS
    from bodyatlas.inertia.segments import iliospinale_plane, segment_manifolds

    for v in bodies:
        solids = segment_manifolds(v)
        j = joint_centres(v)
        lateral = j["upperleg01.L"] - j["upperleg01.R"]
        lateral /= np.linalg.norm(lateral)
        for side, sign in (("l", 1.0), ("r", -1.0)):
            point, normal = iliospinale_plane(v, j, side)
            assert np.allclose(point, v[LANDMARKS["crotch"]])
            # angle between the cut plane and the sagittal plane = angle between their normals
            assert np.degrees(np.arccos(abs(np.dot(normal, lateral)))) == pytest.approx(37.0, abs=1e-6)
            hjc = j[f"upperleg01.{side.upper()}"]
            thigh, trunk = _contains(solids[f"thigh_{side}"]), _contains(solids["trunk"])
            # 30 mm above the hip joint centre and 15 mm out: thigh; on the midline 40 mm above the crotch: trunk
            beside = hjc + 15.0 * sign * lateral + np.array([0.0, 0.0, 30.0])
            above_crotch = point + np.array([0.0, 0.0, 40.0])
            assert thigh(beside) and not trunk(beside)
            assert trunk(above_crotch) and not thigh(above_crotch)


def _contains(solid):
    """point -> whether it lies inside the closed manifold (a 1 mm cube around it is inside its volume)."""
    import manifold3d

    def inside(point):
        probe = manifold3d.Manifold.cube([1.0, 1.0, 1.0], center=True).translate(tuple(float(c) for c in point))
        return (solid ^ probe).volume() > 0.5

    return inside


def test_head_ends_at_the_neck_base(bodies):
    """The head-trunk cut holds the cervicale and the suprasternale: the whole neck goes with the head."""
    from bodyatlas.body.landmarks import LANDMARKS
    from bodyatlas.inertia.segments import neck_base_plane, segment_manifolds

    for v in bodies:
        point, normal = neck_base_plane(v)
        back, front = v[LANDMARKS["cervicale"]], v[LANDMARKS["suprasternale"]]
        assert abs(np.dot(back - point, normal)) < 1e-6 and abs(np.dot(front - point, normal)) < 1e-6
        assert normal[2] > 0.8  # roughly up
        solids = segment_manifolds(v)
        head, trunk = _contains(solids["head"]), _contains(solids["trunk"])
        inside = 0.5 * (back + front)  # the middle of the neck's base, inside the body
        assert head(inside + 15.0 * normal) and not trunk(inside + 15.0 * normal)
        assert trunk(inside - 15.0 * normal) and not head(inside - 15.0 * normal)


def test_crumpled_surfaces_are_refused_at_once(template):
    """Noise or shuffled vertices make a surface whose plane cuts could run for minutes: refused in a moment."""
    import time

    from bodyatlas.inertia.segments import folded_edge_fraction

    rng = np.random.default_rng(3)
    assert folded_edge_fraction(template.vertices) < 1e-3
    for v in (template.vertices + rng.normal(0.0, 40.0, template.vertices.shape),
              template.vertices[rng.permutation(template.n_vertices)]):
        t0 = time.perf_counter()
        with pytest.raises(ValueError, match="not a body surface"):
            body_inertia(v)
        assert time.perf_counter() - t0 < 5.0


def test_upper_arm_begins_at_the_acromion_axilla_plane_above_the_armpit(bodies):
    """Zatsiorsky's shoulder cut: the deltoid lateral of the acromion-axilla plane goes with the arm, the
    tissue medial of it with the trunk, and below the armpit the plane takes nothing from the trunk."""
    from bodyatlas.body.landmarks import LANDMARKS
    from bodyatlas.inertia.segments import half_space_solid, segment_manifolds, shoulder_cap_planes

    for v in bodies:
        solids = segment_manifolds(v)
        j = joint_centres(v)
        trunk = _contains(solids["trunk"])
        assert len(solids["trunk"].decompose()) == 1  # nothing of the arm is left stranded on the trunk
        for side in ("l", "r"):
            (mid, normal), (axilla, up) = shoulder_cap_planes(v, j, side)
            acromion = v[LANDMARKS["left_acromion" if side == "l" else "right_acromion"]]
            assert abs(np.dot(acromion - mid, normal)) < 1e-6 and abs(np.dot(axilla - mid, normal)) < 1e-6
            arm = _contains(solids[f"upper_arm_{side}"])
            assert arm(mid + 10.0 * normal) and not trunk(mid + 10.0 * normal)
            assert trunk(mid - 10.0 * normal) and not arm(mid - 10.0 * normal)
            # the trunk keeps no tissue in the cap: above the armpit and lateral of the plane
            cap = solids["trunk"] ^ half_space_solid(((mid, normal), (axilla, up)), solids["trunk"])
            assert abs(cap.volume()) < 1e-6 * solids["trunk"].volume()
            # and the chest wall 40 mm below the armpit stays with the trunk
            assert trunk(axilla - 40.0 * up - 15.0 * normal)
