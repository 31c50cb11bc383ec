"""Landmark semantics on the template and on Anny bodies (not hard-coded vertex ids)."""

from __future__ import annotations

import numpy as np
import pytest

from bodyatlas.body.landmarks import LANDMARKS, find_landmarks, landmark_positions

REQUIRED = ["top_of_head", "cervicale", "suprasternale", "omphalion", "crotch", "buttock_point",
            "laryngeal_prominence"] + [f"{s}_{n}" for s in ("left", "right") for n in (
                "acromion", "radiale", "olecranon", "stylion", "ulnar_stylion", "bust_point", "trochanterion",
                "patella", "lateral_malleolus", "medial_malleolus", "neck_point", "iliocristale", "dactylion",
                "gluteal_furrow", "suprapatella")]


def test_at_least_24_named_landmarks_on_the_body(template):
    assert len(LANDMARKS) >= 24
    assert set(REQUIRED) <= set(LANDMARKS)
    ids = np.array(list(LANDMARKS.values()))
    assert (template.component_labels[ids] == 0).all()  # all on the skin, none on the eyes or teeth


def test_components_are_body_mouth_and_eyes(template):
    counts = np.bincount(template.component_labels)
    assert counts.tolist() == [13348, 226, 72, 72]
    left_eye_bone = template.bone_heads[template.bone_labels.index("eye.L")]
    eye2 = template.vertices[template.component_labels == 2].mean(0)
    assert np.linalg.norm(eye2 - left_eye_bone) < 20  # component 2 is the left eye


def _semantics(p, left_sign):
    z = {k: v[2] for k, v in p.items()}
    assert z["top_of_head"] > z["cervicale"] > z["suprasternale"] > z["left_bust_point"] > z["omphalion"] > z["crotch"]
    for s in ("left", "right"):
        assert z[f"{s}_acromion"] > z[f"{s}_radiale"] > z[f"{s}_stylion"] > z[f"{s}_dactylion"]
        assert z[f"{s}_trochanterion"] > z[f"{s}_patella"] > z[f"{s}_lateral_malleolus"]
        # the gluteal furrow: on the back of the thigh, just below the crotch
        assert z["crotch"] > z[f"{s}_gluteal_furrow"] > z["crotch"] - 60 > z[f"{s}_patella"]
        assert p[f"{s}_gluteal_furrow"][1] > p["crotch"][1] + 40
        # the suprapatella: on the front of the thigh, 30-100 mm above the mid-patella, below mid-thigh
        assert z[f"{s}_patella"] + 30 < z[f"{s}_suprapatella"] < z[f"{s}_patella"] + 100
        assert z[f"{s}_suprapatella"] < 0.5 * (z[f"{s}_patella"] + z["crotch"])
        assert p[f"{s}_suprapatella"][1] < p[f"{s}_gluteal_furrow"][1] - 100
        sign = left_sign if s == "left" else -left_sign
        for n in ("acromion", "radiale", "stylion", "bust_point", "trochanterion", "patella", "gluteal_furrow",
                  "suprapatella"):
            assert sign * p[f"{s}_{n}"][0] > 0, f"{s}_{n} is on the wrong side"
        assert sign * (p[f"{s}_lateral_malleolus"][0] - p[f"{s}_medial_malleolus"][0]) > 0
        assert sign * (p[f"{s}_acromion"][0] - p[f"{s}_neck_point"][0]) > 0
        # the olecranon is behind the radiale (the face looks towards -Y)
        assert p[f"{s}_olecranon"][1] > p[f"{s}_radiale"][1]
    assert p["cervicale"][1] > p["suprasternale"][1]  # back of the neck behind the jugular notch
    assert p["left_bust_point"][1] < p["omphalion"][1] + 30  # bust in front
    assert p["buttock_point"][1] > p["crotch"][1]
    assert abs(p["crotch"][0]) < 1 and abs(p["omphalion"][0]) < 1 and abs(p["cervicale"][0]) < 1


def test_landmark_semantics_on_the_template(template):
    p = landmark_positions(template.vertices)
    left_sign = np.sign(template.bone_heads[template.bone_labels.index("upperarm01.L")][0])
    assert left_sign > 0  # +X is the body's left
    _semantics(p, left_sign)


def test_landmark_semantics_on_anny_bodies():
    from bodyatlas.body.model import rest_vertices

    for g in (0.0, 1.0):
        v = rest_vertices({"gender": g, "age": 0.8, "weight": 0.8 - 0.6 * g, "height": 0.3 + 0.4 * g})
        _semantics(landmark_positions(v), 1.0)


def test_left_and_right_are_mirror_images(template):
    v = template.vertices
    for k in LANDMARKS:
        if k.startswith("left_"):
            left, right = v[LANDMARKS[k]], v[LANDMARKS["right_" + k[5:]]]
            assert np.allclose(left * [-1, 1, 1], right, atol=0.5), k


def test_derivation_is_deterministic_and_matches(template):
    assert find_landmarks(template) == dict(LANDMARKS)


def test_landmark_positions_validates(template):
    with pytest.raises(ValueError, match="template topology"):
        landmark_positions(template.vertices[:100])
    with pytest.raises(ValueError, match="unknown landmarks"):
        landmark_positions(template.vertices, ["nose_tip"])
