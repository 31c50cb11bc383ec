"""Anatomical joint limits of the segment skeleton, as hinge axes, ranges and rest angles (MJCF export).

Each joint of the segment tree (`inertia/segments.py`) is a chain of hinges at the joint centre,
one per anatomical motion, with its range of motion from the American Academy of Orthopaedic
Surgeons' table (AAOS, *Joint Motion: Method of Measuring and Recording*, 1965, as reprinted by
Greene & Heckman, *The Clinical Measurement of Joint Motion*, AAOS 1994, and Norkin & White,
*Measurement of Joint Motion*, Table of AAOS averages), in degrees from the anatomical zero.

Axes come from the body itself, never from the world: l the left-right axis (right to left hip
joint centre), up (mid-hip to neck, orthogonal to l), a = l x up the anterior one (the face
looks along a); per side the lateral direction is +l (left) or -l (right), the medial one its
opposite. For a segment from joint centre to its distal end, unit u, a hinge that moves u
towards a direction d turns about n = u x d (normalised): a positive angle is the motion named:

    flexion (shoulder, elbow, hip, neck)  d = a          knee flexion        d = -a
    abduction (shoulder, hip)             d = lateral    ankle dorsiflexion  d = up
    internal rotation, pronation          about +-u, the anterior (palm) face turning medially
    wrist flexion                         d = the palm's normal; radial deviation d = the thumb side

The range is then [-extension, flexion] etc. The hinge's `ref` is the angle the body's own
pose already has, so the limits bound anatomical angles, not angles from the export's pose:
the template stands with its arms in an A (shoulders abducted about 42 deg, elbows flexed about
43 deg, forearms half pronated), measured per body from its joint centres and, for the forearm,
its palm (the hand's thinnest principal axis); the joints whose anatomical zero is the standing
posture itself (neck, hip, knee, ankle; shoulder and hip rotation) have ref 0. Each hinge bounds
one angle: combined motions (a flexed and abducted shoulder) are not coupled, as in MuJoCo's
own humanoid.
"""

from __future__ import annotations

import math

import numpy as np

# (motion, lower, upper) in degrees from the anatomical zero (AAOS averages, see the docstring).
RANGES_DEG = {
    "neck": (("flexion", -45, 45), ("lateral_flexion", -45, 45), ("rotation", -60, 60)),
    "shoulder": (("flexion", -60, 180), ("abduction", 0, 180), ("internal_rotation", -90, 70)),
    "elbow": (("flexion", 0, 150), ("pronation", -80, 80)),  # forearm supination -80 .. pronation 80
    "wrist": (("flexion", -70, 80), ("radial_deviation", -30, 20)),
    "hip": (("flexion", -30, 120), ("abduction", -30, 45), ("internal_rotation", -45, 45)),
    "knee": (("flexion", 0, 135),),
    "ankle": (("dorsiflexion", -50, 20), ("inversion", -15, 35)),  # plantarflexion 50; eversion 15
}
SEGMENT_JOINT = {"head": "neck", "upper_arm": "shoulder", "forearm": "elbow", "hand": "wrist", "thigh": "hip",
                 "shank": "knee", "foot": "ankle"}
SOURCE = ("AAOS (1965) Joint Motion: Method of Measuring and Recording; Greene & Heckman (1994) The Clinical "
          "Measurement of Joint Motion, AAOS: average ranges of motion, degrees from the anatomical zero")


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-12 else v


def _signed_angle(v, w, axis) -> float:
    """The angle (radians) turning v into w about `axis` (both projected on the plane normal to it)."""
    axis = _unit(axis)
    v = _unit(v - np.dot(v, axis) * axis)
    w = _unit(w - np.dot(w, axis) * axis)
    return math.atan2(float(np.dot(np.cross(v, w), axis)), float(np.dot(v, w)))


def _half_turn(theta: float) -> float:
    """A direction known up to its sign: the angle of the two that lies within [-90, 90] degrees."""
    if theta > math.pi / 2:
        return theta - math.pi
    if theta < -math.pi / 2:
        return theta + math.pi
    return theta


def joint_hinges(joints: dict, segment_of: dict, palm_normals: dict | None = None) -> dict[str, list[dict]]:
    """{segment: [{"name", "axis" (3,), "range" (lo, hi) rad, "ref" rad}]} for every non-root segment.

    `joints`: {bone: (3,) position}; `segment_of`: {segment: (joint bone, end bone, parent segment)};
    `palm_normals`: {hand segment: (3,) normal of the palm, either sign} (the forearm's pronation and the
    wrist's axes; without it the forearm is taken in mid-position, the palm facing medially).
    """
    from bodyatlas.inertia.segments import _body_axes  # noqa: PLC0415

    lat_axis, up = _body_axes(joints)
    ant = _unit(np.cross(lat_axis, up))

    def along(seg):
        b, e, _ = segment_of[seg]
        return _unit(np.asarray(joints[e]) - np.asarray(joints[b]))

    out = {}
    for seg, (_, _, parent) in segment_of.items():
        if parent is None:
            continue
        kind = seg.rsplit("_", 1)[0] if seg.endswith(("_l", "_r")) else seg
        side = 1.0 if seg.endswith("_l") else -1.0
        lateral, medial = side * lat_axis, -side * lat_axis
        u = along(seg)
        pu = along(parent)
        joint = SEGMENT_JOINT[kind]
        rotation_axis = u * (1.0 if np.dot(u, np.cross(ant, medial)) >= 0 else -1.0)  # anterior face -> medial
        refs = {}
        if kind == "head":
            axes = [np.cross(u, ant), np.cross(u, lat_axis), u]
        elif kind in ("upper_arm", "thigh"):
            axes = [np.cross(u, ant), np.cross(u, lateral), rotation_axis]
            if kind == "upper_arm":  # the A pose: measured in the body's sagittal and frontal planes
                refs = {0: math.atan2(float(np.dot(u, ant)), float(-np.dot(u, up))),
                        1: math.atan2(float(np.dot(u, lateral)), float(-np.dot(u, up)))}
        elif kind == "forearm":
            flex = _unit(np.cross(pu, ant))  # the elbow's hinge is the humerus's: across it, moving forward
            # pronation: hanging, the palm turns from the front to the medial side; flexed, from medial to the floor
            toward = np.dot(u, np.cross(ant, medial)) + np.dot(u, np.cross(medial, -up))
            pronation = u * (1.0 if toward >= 0 else -1.0)
            axes = [flex, pronation]
            refs = {0: max(0.0, _signed_angle(pu, u, flex))}
            palm = (palm_normals or {}).get("hand" + seg[len("forearm"):])
            if palm is not None:  # mid-position: the palm faces medially; pronation turns it towards the floor
                refs[1] = _half_turn(_signed_angle(medial, np.asarray(palm, dtype=float), pronation))
        elif kind == "hand":
            fu = pu  # the forearm's axis
            palm = (palm_normals or {}).get(seg)
            palm = medial if palm is None else _unit(palm)
            if np.dot(palm, medial) + np.dot(palm, -up) < 0:  # either sign is given: the palm's side is medial/down
                palm = -palm
            thumb = side * _unit(np.cross(palm, fu))
            axes = [np.cross(fu, palm), np.cross(fu, thumb)]
        elif kind == "shank":
            axes = [np.cross(pu, -ant)]
        else:  # foot: inversion turns the sole (facing the floor) towards the medial side
            axes = [np.cross(u, up), u * (1.0 if np.dot(u, np.cross(-up, medial)) >= 0 else -1.0)]
        hinges = []
        for k, ((motion, lo, hi), axis) in enumerate(zip(RANGES_DEG[joint], axes)):
            lo_r, hi_r = math.radians(lo), math.radians(hi)
            ref = min(max(refs.get(k, 0.0), lo_r), hi_r)
            hinges.append({"name": f"{seg}_{motion}", "axis": _unit(axis), "range": (lo_r, hi_r), "ref": ref})
        out[seg] = hinges
    return out


def palm_normal(hand_vertices: np.ndarray) -> np.ndarray:
    """The palm's normal (either sign): the hand's axis of least spread (its thickness)."""
    c = np.asarray(hand_vertices, dtype=float)
    c = c - c.mean(axis=0)
    _, vecs = np.linalg.eigh(c.T @ c)
    return vecs[:, 0]
