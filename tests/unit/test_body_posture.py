"""Arms down (body/posture.py): Anny's linear blend skinning of the lowered arm, and the acromial height on it."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

import independent_tape as tape  # noqa: E402


def _heads(template, s="R"):
    L = template.bone_labels
    return {"sternoclavicular": template.bone_heads[L.index(f"clavicle.{s}")],
            "shoulder": template.bone_heads[L.index(f"upperarm01.{s}")],
            "elbow": template.bone_heads[L.index(f"lowerarm01.{s}")]}


def _rigid(R, centre):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, np.asarray(centre) - R @ np.asarray(centre)
    return T


def test_arms_down_is_annys_linear_blend_skinning_of_the_lowered_arm(template):
    """Anny's own skinning function, given the bones' transforms (the girdle turned about the clavicle's head, the
    arm then about the moved shoulder joint, every other bone still), moves the vertices where arms_down does."""
    import torch
    from anny.skinning.skinning import dense_linear_blend_skinning

    from bodyatlas.body import posture

    v, J = template.vertices, _heads(template)
    a = posture.arm_elevation(J["shoulder"], J["elbow"])
    assert -50 < a < -35  # the right arm is ~42 deg out in the A-pose
    g = np.sign(a) * posture.girdle_angle(abs(a))
    rg, ra = posture._rotation_y(g), posture._rotation_y(a - g)
    tg = _rigid(rg, J["sternoclavicular"])
    ta = _rigid(ra, rg @ (J["shoulder"] - J["sternoclavicular"]) + J["sternoclavicular"]) @ tg
    T = np.tile(np.eye(4), (len(template.bone_labels), 1, 1))
    for b in posture._subtree(template, "clavicle.R"):
        T[b] = tg
    for b in posture._subtree(template, "upperarm01.R"):
        T[b] = ta
    W = torch.as_tensor(template.skin_weight_matrix.toarray())
    anny = dense_linear_blend_skinning(torch.as_tensor(v)[None], W, torch.as_tensor(T)[None])[0].numpy()
    ours = posture.arms_down(v, joints=J)
    assert np.abs(ours - anny).max() < 1e-6
    # the other side and the trunk away from the shoulder do not move; the arm does
    still = np.asarray(template.skin_weight_matrix[:, posture._subtree(template, "clavicle.R")].sum(axis=1)).ravel() == 0
    assert still.sum() > 10000 and np.abs(ours[still] - v[still]).max() == 0.0
    hand = template.bone_labels.index("wrist.R")
    assert ours[np.asarray(template.skin_weight_matrix[:, hand].todense()).ravel() > 0.5, 0].max() > -300  # in


def test_girdle_share_is_the_published_rhythm():
    from bodyatlas.body.posture import girdle_angle

    assert girdle_angle(0.0) == 0.0
    assert girdle_angle(30.0) == pytest.approx(0.759)  # 2.53 % of the first 30 deg
    assert girdle_angle(42.0) == pytest.approx(0.759 + 12 * 0.2087)
    assert girdle_angle(90.0) == pytest.approx(0.759 + 30 * 0.2087)  # clamped past 60 deg


def test_the_lowered_arm_hangs_and_the_acromion_comes_down(template):
    from bodyatlas.body import posture
    from bodyatlas.body.landmarks import LANDMARKS
    from bodyatlas.body.measurements import measure

    v = template.vertices
    down = posture.arms_down(v)
    # the joints re-estimated on the lowered body: the upper arm within 4 deg of vertical
    assert abs(posture.arm_elevation(posture.joint_centre(down, "shoulder"), posture.joint_centre(down, "elbow"))) < 4
    acr = LANDMARKS["right_acromion"]
    floor = v[template.component_labels == 0, 2].min()
    assert 5.0 < v[acr, 2] - down[acr, 2] < 30.0
    assert measure(v, names=["acromial_height"])["acromial_height"] == pytest.approx(down[acr, 2] - floor, abs=1e-9)
    # the independent tape's own rule (the shoulder's 45 deg corner, not a vertex id) on the lowered body: within
    # 20 mm (18 mm on the template, 0-9 mm median on fitted ANSUR bodies: reports/synthesis.md)
    assert tape.acromion_height(down) == pytest.approx(down[acr, 2] - floor, abs=20.0)
    with pytest.raises(ValueError):
        posture.arms_down(v[:100])


def test_joint_estimates_follow_annys_bone_heads(template):
    """On bodies far from the template, the joints estimated from the vertices are near Anny's own bone heads, and
    the lowered acromion is where lowering about Anny's heads puts it."""
    from bodyatlas.body import posture
    from bodyatlas.body.landmarks import LANDMARKS
    from bodyatlas.body.synthesis import LOCAL_CHANGES, full_body
    from bodyatlas.body.template import anny_model

    labels = list(anny_model("default").phenotype_labels)
    bodies = ({"gender": 0.0, "age": 0.7, "muscle": 0.8, "weight": 0.7, "height": 0.8, "proportions": 0.5},
              {"gender": 1.0, "age": 0.7, "muscle": 0.3, "weight": 0.3, "height": 0.2, "proportions": 0.5})
    phen = np.array([[b.get(k, 0.5) for k in labels] for b in bodies])
    verts, heads = full_body(phen, np.zeros((2, len(LOCAL_CHANGES))))
    L = template.bone_labels
    for v, h in zip(verts.astype(float), heads.astype(float)):
        J = {"sternoclavicular": h[L.index("clavicle.R")], "shoulder": h[L.index("upperarm01.R")],
             "elbow": h[L.index("lowerarm01.R")]}
        for k, head in J.items():
            assert np.linalg.norm(posture.joint_centre(v, k) - head) < 25.0, k
        acr = LANDMARKS["right_acromion"]
        assert posture.arms_down(v)[acr, 2] == pytest.approx(posture.arms_down(v, joints=J)[acr, 2], abs=8.0)
