"""Arms down: a body in Anny's A-pose re-posed with an upper arm hanging at the side, as ANSUR II stands.

ANSUR II takes the acromial height standing, arms hanging at the sides; Anny's rest pose holds the
upper arms ~42 deg out (the A-pose), which lifts the shoulder's skin. `arms_down(v, side)` lowers one
arm by linear blend skinning with Anny's own skin weights (what Anny's forward pass does with a pose):

    v' = v + w_g(v) (R_g (v - c) + c - v) + w_a(v) (R_a (R_g (v - c) + c - j') + j' - (R_g (v - c) + c))

* the arm (the `upperarm01` bone and every bone below it, skin weight w_a) turns about the shoulder
  joint centre j by the angle a between the upper arm's direction (shoulder -> elbow joint), projected on
  the coronal x-z plane, and straight down, about the antero-posterior axis: the arm ends vertical;
* the shoulder girdle (the `clavicle` bone and every bone below it, skin weight w_g >= w_a) takes its
  published share of that angle, g(a) = 0.0253 min(a, 30) + 0.2087 clip(a - 30, 0, 30) deg (scapular
  upward rotation is 2.53 % of the arm's elevation over its first 30 deg and 20.87 % over 30-60 deg:
  Scibek & Carcia 2012, World J Orthop 3(6) 87-94), as a rotation R_g about the sternoclavicular joint c
  (the clavicle's head); the arm turns by a - g about the moved joint j' = R_g (j - c) + c (R_a).

The joint centres are estimated from the vertices, so a body needs only them: the template's bone head moved
by the mean displacement of a set of vertices, h = t_b + sum_i w_i (v_i - t_i): for the shoulder and the elbow
the skin ring where the joint blends (the arm's, or forearm's, skin weight between 0.2 and 0.8; equal w_i),
for the sternoclavicular joint the clavicle bone's own vertices weighted by their skin weight. They are within
25 mm of Anny's bone heads on far-from-average Anny bodies (tests/unit/test_body_posture.py); the lowered
acromion's height moves by a few mm with that error (benchmarks/landmark_rules.py: on fitted men it reads 6 mm
lower than with Anny's own joints, on women within 1 mm). The scapula's upward rotation is modelled as a
rotation of the clavicle and every bone below it about the sternoclavicular joint, an approximation.
Nothing is fitted to ANSUR: the arm ends vertical, the girdle's share is the published one.
"""

from __future__ import annotations

import functools

import numpy as np

from bodyatlas.errors import InputError

JOINT_RING = (0.2, 0.8)  # the skin ring where a limb joint blends: the limb's skin weight within these
SCAPULAR_SHARE = ((30.0, 0.0253), (30.0, 0.2087))  # (span deg, share) of the arm's elevation, from 0 up


def girdle_angle(arm_deg: float) -> float:
    """g(a): the shoulder girdle's share (deg) of an arm elevation of `arm_deg` (see the module)."""
    g, start = 0.0, 0.0
    for span, share in SCAPULAR_SHARE:
        g += share * float(np.clip(arm_deg - start, 0.0, span))
        start += span
    return g


def _subtree(template, root: str) -> list[int]:
    labels, parents = template.bone_labels, template.bone_parents
    out = {labels.index(root)}
    grown = True
    while grown:
        grown = False
        for b, p in enumerate(parents):
            if p in out and b not in out:
                out.add(b)
                grown = True
    return sorted(out)


@functools.lru_cache(maxsize=2)
def _side(side: str) -> dict:
    """Skin weights of the girdle's and the arm's bones, and the joint estimators, of one side."""
    from bodyatlas.body.template import load_template

    if side not in ("left", "right"):
        raise InputError(f"side must be 'left' or 'right', got {side!r}")
    t = load_template()
    s = side[0].upper()
    w = t.skin_weight_matrix.tocsc()
    out = {"girdle_w": np.asarray(w[:, _subtree(t, f"clavicle.{s}")].sum(axis=1)).ravel(),
           "arm_w": np.asarray(w[:, _subtree(t, f"upperarm01.{s}")].sum(axis=1)).ravel(),
           "template": t.vertices, "joints": {}}
    b = t.bone_labels.index(f"clavicle.{s}")
    wb = np.asarray(w[:, b].todense()).ravel()
    ids = np.flatnonzero(wb > 0)
    out["joints"]["sternoclavicular"] = (ids, wb[ids] / wb[ids].sum(), t.bone_heads[b].astype(float))
    body = t.component_labels == 0
    for joint, bone in (("shoulder", f"upperarm01.{s}"), ("elbow", f"lowerarm01.{s}")):
        wb = np.asarray(w[:, _subtree(t, bone)].sum(axis=1)).ravel()
        ids = np.flatnonzero(body & (wb > JOINT_RING[0]) & (wb < JOINT_RING[1]))
        out["joints"][joint] = (ids, np.full(len(ids), 1.0 / len(ids)), t.bone_heads[t.bone_labels.index(bone)])
    return out


def joint_centre(vertices: np.ndarray, joint: str, side: str = "right") -> np.ndarray:
    """(3,) estimated centre of 'sternoclavicular' | 'shoulder' | 'elbow' on one body (see the module)."""
    d = _side(side)
    ids, w, head = d["joints"][joint]
    return head + w @ (np.asarray(vertices, dtype=float)[ids] - d["template"][ids])


def _rotation_y(deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def arm_elevation(shoulder: np.ndarray, elbow: np.ndarray) -> float:
    """Signed angle (deg) about +Y that turns the upper arm shoulder -> elbow, projected on the coronal plane,
    straight down (a rotation about +Y by t maps (x, z) to (x cos t + z sin t, -x sin t + z cos t))."""
    d = np.asarray(elbow, dtype=float) - np.asarray(shoulder, dtype=float)
    return float(np.degrees(np.arctan2(d[0], -d[2])))


def arms_down(vertices: np.ndarray, side: str = "right", joints: dict | None = None) -> np.ndarray:
    """(V, 3) the body with the `side` arm hanging vertically at its side (formula in the module docstring).

    `joints` ({'sternoclavicular', 'shoulder', 'elbow': (3,)}, e.g. Anny's bone heads) replaces the joint
    centres estimated from the vertices."""
    v = np.asarray(vertices, dtype=float)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) != len(_side(side)["template"]):
        raise InputError(f"arms_down needs a body in template topology, got shape {v.shape}")
    d = _side(side)
    jt = {k: (np.asarray(joints[k], dtype=float) if joints else joint_centre(v, k, side))
          for k in ("sternoclavicular", "shoulder", "elbow")}
    a = arm_elevation(jt["shoulder"], jt["elbow"])
    g = np.sign(a) * girdle_angle(abs(a))
    c, j = jt["sternoclavicular"], jt["shoulder"]
    rg, ra = _rotation_y(g), _rotation_y(a - g)
    girdle = (v - c) @ rg.T + c
    j2 = rg @ (j - c) + c
    arm = (girdle - j2) @ ra.T + j2
    wg, wa = d["girdle_w"][:, None], d["arm_w"][:, None]
    return v + (wg - wa) * (girdle - v) + wa * (arm - v)
