"""The MJCF export's joints: one limited hinge per anatomical motion, AAOS ranges, each hinge's ref the body's own
pose; reloaded by MuJoCo, and each motion moves the limb the way its name says."""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from bodyatlas.inertia.inertia import to_mjcf
from bodyatlas.inertia.joint_limits import RANGES_DEG, SEGMENT_JOINT
from bodyatlas.inertia.segments import SEGMENTS


@pytest.fixture(scope="module")
def mjcf(template):
    return to_mjcf(template.vertices)


@pytest.fixture(scope="module")
def model(mjcf):
    import mujoco  # a dev dependency (backend[dev]): missing it fails, it does not skip

    return mujoco.MjModel.from_xml_string(mjcf)


def _kind(segment):
    return segment.rsplit("_", 1)[0] if segment.endswith(("_l", "_r")) else segment


def test_every_joint_is_limited_with_the_aaos_ranges_and_cites_them(mjcf):
    assert "AAOS" in mjcf and "Greene & Heckman" in mjcf  # the sources, in a comment
    root = ET.fromstring(mjcf)
    assert root.find("compiler").get("angle") == "radian"
    hinges = {j.get("name"): j for j in root.iter("joint")}
    assert all(j.get("type") == "hinge" and j.get("limited") == "true" for j in hinges.values())
    expected = {f"{s}_{motion}": (lo, hi) for s in SEGMENTS if s != "trunk"
                for motion, lo, hi in RANGES_DEG[SEGMENT_JOINT[_kind(s)]]}
    assert set(hinges) == set(expected)
    for name, (lo, hi) in expected.items():
        got = [float(x) for x in hinges[name].get("range").split()]
        assert got == pytest.approx([math.radians(lo), math.radians(hi)], abs=1e-5), name
        ref = float(hinges[name].get("ref"))
        assert got[0] - 1e-9 <= ref <= got[1] + 1e-9, name
        axis = np.array([float(x) for x in hinges[name].get("axis").split()])
        assert np.linalg.norm(axis) == pytest.approx(1.0, abs=1e-5), name
    assert math.degrees(float(hinges["forearm_l_flexion"].get("ref"))) == pytest.approx(43, abs=5)  # the A pose
    assert math.degrees(float(hinges["upper_arm_r_abduction"].get("ref"))) == pytest.approx(42, abs=5)
    assert float(hinges["shank_l_flexion"].get("ref")) == 0.0  # standing: the anatomical zero
    assert len(re.findall("<freejoint", mjcf)) == 1


def test_mujoco_reloads_the_limits_and_each_motion_moves_the_limb_its_way(model, template):
    import mujoco

    from bodyatlas.inertia.joint_limits import palm_normal
    from bodyatlas.inertia.segments import template_segmentation

    def jid(name):
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)

    def bid(name):
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)

    hinges = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    assert len(hinges) == sum(len(RANGES_DEG[SEGMENT_JOINT[_kind(s)]]) for s in SEGMENTS if s != "trunk") == 29
    assert all(model.jnt_limited[j] for j in hinges)
    rest = mujoco.MjData(model)
    mujoco.mj_kinematics(model, rest)
    forward = np.array([0.0, -1.0, 0.0])  # the body's anterior (the face looks along -Y)

    def moved(joint, degrees, body, point="xpos"):
        """Where `body` (its origin, or its COM with point="xipos") goes when `joint` is set to `degrees`."""
        d = mujoco.MjData(model)
        d.qpos[model.jnt_qposadr[jid(joint)]] = math.radians(degrees)
        mujoco.mj_kinematics(model, d)
        return getattr(d, point)[bid(body)] - getattr(rest, point)[bid(body)]

    assert moved("shank_l_flexion", 90, "foot_l") @ forward < -0.2  # knee flexion: the foot goes back
    assert moved("thigh_r_flexion", 90, "shank_r") @ forward > 0.25  # hip flexion: the knee comes forward
    assert moved("thigh_r_flexion", 90, "shank_r")[2] > 0.25  # ... and up
    assert moved("thigh_l_abduction", 45, "shank_l")[0] > 0.2  # hip abduction: the left knee goes left (+X)
    assert moved("thigh_r_abduction", 45, "shank_r")[0] < -0.2  # and the right one right
    assert moved("upper_arm_l_abduction", 90, "forearm_l")[2] > 0.1  # shoulder abduction lifts the elbow
    assert moved("upper_arm_l_flexion", 90, "forearm_l") @ forward > 0.15  # flexion brings it forward
    elbow = moved("forearm_r_flexion", 140, "hand_r")
    assert elbow[2] > 0.1  # elbow flexion lifts the hand
    assert moved("foot_l_dorsiflexion", 20, "foot_l", "xipos")[2] > 0.005  # dorsiflexion lifts the toes
    assert moved("head_flexion", 45, "head", "xipos") @ forward > 0.03  # neck flexion: the head nods forward
    # pronation turns the palm (the hand's thinnest axis, facing medially and down in the A pose) to the floor,
    # supination up and medially, about the forearm's own axis (the wrist stays put)
    seg = template_segmentation()
    for hand, medial in (("hand_l", -1.0), ("hand_r", 1.0)):
        palm = palm_normal(template.vertices[seg.segment_vertices(hand)])
        palm = palm if palm[0] * medial - palm[2] > 0 else -palm
        down = {}
        for deg in (80, -80):
            d = mujoco.MjData(model)
            d.qpos[model.jnt_qposadr[jid("forearm" + hand[4:] + "_pronation")]] = math.radians(deg)
            mujoco.mj_kinematics(model, d)
            assert np.allclose(d.xpos[bid(hand)], rest.xpos[bid(hand)], atol=1e-9)
            down[deg] = -(d.xmat[bid(hand)].reshape(3, 3) @ palm)[2]
        assert down[80] > -palm[2] + 0.03 and down[-80] < -palm[2] - 0.3, (hand, down, palm)  # +36 deg, -124 deg

    # the limits hold in simulation: gravity on a body pinned at the trunk never takes a joint past its range
    pinned = mujoco.MjData(model)
    for _ in range(400):
        pinned.qvel[:6] = 0.0
        pinned.qpos[:7] = rest.qpos[:7]
        mujoco.mj_step(model, pinned)
    assert np.isfinite(pinned.qpos).all()
    for j in hinges:
        q = pinned.qpos[model.jnt_qposadr[j]]
        lo, hi = model.jnt_range[j]
        assert lo - 0.05 <= q <= hi + 0.05, mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
