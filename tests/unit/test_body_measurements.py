"""Tape-measure code against independent values: analytic shapes, the bounding box, convex sections."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from bodyatlas.body.measurements import (SLEEVE_POSTURE_ALLOWANCE_MM, convex_perimeter, girth_at_height, girth_at_plane, measure, mesh_edges,
                                         section_points)
from bodyatlas.body.names import CANONICAL_MEASUREMENTS


def ramanujan(a: float, b: float) -> float:
    h = ((a - b) / (a + b)) ** 2
    return math.pi * (a + b) * (1 + 3 * h / (10 + math.sqrt(4 - 3 * h)))


def test_cylinder_girth_is_its_circumference():
    cyl = trimesh.creation.cylinder(radius=150.0, height=400.0, sections=512)
    g = girth_at_height(cyl.vertices, cyl.faces, 37.0)
    # the 512-gon's perimeter, and within 0.01 % of 2 pi r
    assert g == pytest.approx(2 * 512 * 150.0 * math.sin(math.pi / 512), rel=1e-9)
    assert g == pytest.approx(2 * math.pi * 150.0, rel=1e-4)


def test_ellipse_prism_girth_matches_ramanujan():
    a, b = 170.0, 110.0
    cyl = trimesh.creation.cylinder(radius=1.0, height=300.0, sections=2048)
    v = cyl.vertices * [a, b, 1.0]
    g = girth_at_height(v, cyl.faces, -20.0)
    assert g == pytest.approx(ramanujan(a, b), rel=2e-5)


def test_convex_hull_girth_equals_section_perimeter_on_convex_sections():
    box = trimesh.creation.box(extents=(300.0, 200.0, 500.0))
    box = box.subdivide().subdivide()
    for z in (-120.0, 0.0, 55.5):
        path = box.section(plane_origin=(0, 0, z), plane_normal=(0, 0, 1))
        assert girth_at_height(box.vertices, box.faces, z) == pytest.approx(path.length, rel=1e-9)
        assert path.length == pytest.approx(1000.0, rel=1e-9)


def test_convex_hull_bridges_concavities():
    # a star-shaped (non-convex) prism: the tape is the hull, shorter than the zig-zag outline
    k = 10
    ang = np.linspace(0, 2 * np.pi, 2 * k, endpoint=False)
    r = np.where(np.arange(2 * k) % 2 == 0, 100.0, 60.0)
    ring = np.column_stack([r * np.cos(ang), r * np.sin(ang)])
    outline = np.linalg.norm(ring - np.roll(ring, 1, 0), axis=1).sum()
    hull = convex_perimeter(ring)
    outer = ring[::2]
    assert hull == pytest.approx(np.linalg.norm(outer - np.roll(outer, 1, 0), axis=1).sum())
    assert hull < outline


def test_tilted_plane_section_of_cylinder_is_an_ellipse():
    r, tilt = 100.0, math.radians(30)
    cyl = trimesh.creation.cylinder(radius=r, height=600.0, sections=1024)
    n = (0.0, math.sin(tilt), math.cos(tilt))
    g = girth_at_plane(cyl.vertices, mesh_edges(cyl.faces), (0, 0, 0), n)
    assert g == pytest.approx(ramanujan(r, r / math.cos(tilt)), rel=1e-4)
    assert len(section_points(cyl.vertices, mesh_edges(cyl.faces), (0, 0, 0), n)) >= 1024


def test_template_measurements(template):
    m = measure(template.vertices)
    assert set(m) == set(CANONICAL_MEASUREMENTS)
    body = template.vertices[template.component_labels == 0]
    assert m["stature"] == pytest.approx(body[:, 2].max() - body[:, 2].min())
    # the body component spans the whole mesh vertically (eyes and mouth are inside the head)
    assert m["stature"] == pytest.approx(np.ptp(template.vertices[:, 2]))
    # plausible adult proportions (ANSUR II ratios: chest/stature ~0.6, neck < neck base < chest)
    assert 0.4 < m["chest_girth"] / m["stature"] < 0.7
    assert m["neck_girth"] < m["neck_base_girth"] < m["chest_girth"]
    assert m["sleeve_outseam"] < m["sleeve_length"]
    assert m["inseam"] < 0.55 * m["stature"]


def test_measurements_scale_and_translate(template):
    v = template.vertices
    m = measure(v)
    moved = measure(v * 1.1 + [5.0, -30.0, 800.0])
    extra = {"sleeve_length": SLEEVE_POSTURE_ALLOWANCE_MM}  # a constant, not a length of the body
    for k in m:
        e = extra.get(k, 0.0)
        assert moved[k] - e == pytest.approx(1.1 * (m[k] - e), rel=1e-6), k


def test_measure_rejects_other_topologies(template):
    with pytest.raises(ValueError, match="template topology"):
        measure(template.vertices[:-1])
    with pytest.raises(ValueError, match="unknown measurements"):
        measure(template.vertices, names=["bust_girth"])
    bad = template.vertices.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        measure(bad)


def test_measure_is_fast(template):
    import time

    measure(template.vertices)
    t0 = time.process_time()
    for _ in range(20):
        measure(template.vertices)
    assert (time.process_time() - t0) / 20 < 0.05  # milliseconds per body, not seconds


# ---------------------------------------------------------------- optional leg girths

def _right_leg_as_cylinders(template, radius):
    """The template with its right leg (below the crotch, above the ankle) made into a tube whose
    horizontal sections are circles of `radius(z)` around the leg's centre line."""
    from bodyatlas.body.landmarks import ARM_BONE_PREFIXES, LANDMARKS, bone_weight

    v = template.vertices.copy()
    z = v[:, 2]
    ankle = template.bone_heads[template.bone_labels.index("foot.R")][2]
    leg = ((template.component_labels == 0) & (bone_weight(template, ARM_BONE_PREFIXES) < 0.5) & (v[:, 0] < 0)
           & (z < v[LANDMARKS["crotch"], 2] - 1.0) & (z > ankle + 20.0))
    # the centre line: through the hip, knee and ankle joints (a limb's sections are star-shaped around it)
    joints = np.array([template.bone_heads[template.bone_labels.index(b)]
                       for b in ("foot.R", "lowerleg01.R", "upperleg01.R")])
    c = np.column_stack([np.interp(z[leg], joints[:, 2], joints[:, k]) for k in (0, 1)])
    phi = np.arctan2(*(v[leg, :2] - c).T[::-1])
    v[leg, :2] = c + radius(z[leg])[:, None] * np.column_stack([np.cos(phi), np.sin(phi)])
    return v


def test_leg_girths_of_a_cylinder_leg(template):
    """Thigh girth = 2 pi r at the gluteal furrow; calf girth = the largest 2 pi r(z) over the calf levels;
    lower thigh girth = 2 pi r(z) at the suprapatella: on a leg made of a cylinder (upper thigh) and a
    cone (lower thigh and calf) widening upwards, then downwards."""
    from bodyatlas.body.landmarks import LANDMARKS
    from bodyatlas.body.measurements import definitions

    z_calf = template.vertices[definitions()["calf_levels"], 2]
    z_furrow = template.vertices[LANDMARKS["right_gluteal_furrow"], 2]
    z_supra = template.vertices[LANDMARKS["right_suprapatella"], 2]
    assert z_supra < -250.0 < z_furrow  # the lower thigh is cut in the cone, the thigh in the cylinder
    mid = z_calf.mean()
    for slope, widest in ((0.1, z_calf.max()), (-0.1, z_calf.min())):
        def radius(z, slope=slope):
            return np.where(z > -250.0, 95.0, 60.0 + slope * (z - mid))

        m = measure(_right_leg_as_cylinders(template, radius),
                    names=["thigh_girth", "calf_girth", "lower_thigh_girth"])
        # the section points lie on the facets' chords, inside the circle: the hull is at most 2 pi r
        # (a convex set in a disc), and short of it by the chords' sag, (edge angle)^2 / 8 < 1 %
        for name, r in (("thigh_girth", 95.0), ("calf_girth", float(radius(np.array([widest]))[0])),
                        ("lower_thigh_girth", float(radius(np.array([z_supra]))[0]))):
            assert 0.99 * 2 * math.pi * r <= m[name] <= 2 * math.pi * r * (1 + 1e-9), name
    assert z_furrow < template.vertices[LANDMARKS["crotch"], 2] - 10.0


def test_leg_girths_measure_one_leg_only(template):
    from bodyatlas.body.landmarks import ARM_BONE_PREFIXES, LANDMARKS, bone_weight

    v = template.vertices
    legs = ["thigh_girth", "calf_girth", "lower_thigh_girth"]
    m = measure(v, names=legs)
    # a 30 % wider left leg, and the right hand pushed into the right thigh's plane, change nothing
    other = v.copy()
    left = (template.component_labels == 0) & (v[:, 0] > 0) & (v[:, 2] < v[LANDMARKS["crotch"], 2])
    centre = v[left, :2].mean(0)
    other[left, :2] = centre + 1.3 * (v[left, :2] - centre)
    hand = (bone_weight(template, ("wrist", "finger", "metacarpal"), "R") > 0.5)
    other[hand] += [60.0, 0.0, v[LANDMARKS["right_gluteal_furrow"], 2] - v[hand, 2].mean()]
    assert measure(other, names=legs) == pytest.approx(m, abs=1e-9)
    # on the template: the thigh is wider than the calf, both within adult ranges
    assert 400 < m["thigh_girth"] < 700 and 250 < m["calf_girth"] < 500
    assert m["calf_girth"] < m["thigh_girth"]
    assert 250 < m["lower_thigh_girth"] < 0.85 * m["thigh_girth"]  # just above the knee: much narrower


def test_optional_girths_only_when_asked(template):
    from bodyatlas.body.names import MEASUREMENTS, OPTIONAL_MEASUREMENTS

    assert set(measure(template.vertices)) == set(CANONICAL_MEASUREMENTS)  # the contract's ten, as before
    m = measure(template.vertices, names=MEASUREMENTS)
    assert set(OPTIONAL_MEASUREMENTS) <= set(m)
    moved = measure(template.vertices * 1.1 + [5.0, -30.0, 800.0], names=OPTIONAL_MEASUREMENTS)
    for k in OPTIONAL_MEASUREMENTS:
        # the wrist's plane follows the forearm's joint estimates (template heads moved by their vertices'
        # mean displacement): exact under a translation, not under a scaling (3e-5 off at 10 %); the forearm's
        # levels are placed along that axis by both joint estimates, 1.2e-3 off at 10 %
        rel = {"wrist_girth": 1e-4, "forearm_girth": 2e-3}.get(k, 1e-6)
        assert moved[k] == pytest.approx(1.1 * m[k], rel=rel), k
        assert measure(template.vertices + [5.0, -30.0, 800.0], names=[k])[k] == pytest.approx(m[k], abs=1e-6), k


# ---------------------------------------------------------------- optional wrist girth

def _right_forearm_as_cylinder(template, radius):
    """The template with its right forearm and wrist made into a round tube of `radius` around the
    line through the elbow's and wrist's joint estimates."""
    from bodyatlas.body.landmarks import bone_weight
    from bodyatlas.body.measurements import arm_joint

    v = template.vertices.copy()
    fore = (template.component_labels == 0) & (bone_weight(template, ("lowerarm", "wrist"), "R") > 0.5)
    e, w = arm_joint(v, "elbow"), arm_joint(v, "wrist")
    a = (w - e) / np.linalg.norm(w - e)
    rel = v[fore] - e
    along = rel @ a
    radial = rel - along[:, None] * a
    v[fore] = e + along[:, None] * a + radius * radial / np.linalg.norm(radial, axis=1, keepdims=True)
    return v


def test_wrist_girth_of_a_cylinder_forearm(template):
    """Wrist girth = 2 pi r on a forearm made round around its axis (the plane is perpendicular to the
    axis, so the section is a circle; a horizontal or a badly tilted plane would give an ellipse)."""
    from bodyatlas.body.measurements import forearm_axis

    for r in (25.0, 32.0):
        v = _right_forearm_as_cylinder(template, r)
        g = measure(v, names=["wrist_girth"])["wrist_girth"]
        assert 0.98 * 2 * math.pi * r <= g <= 2 * math.pi * r * (1 + 1e-9), r  # chords' sag only
    # the forearm axis is the elbow-to-wrist direction, pointing down and out (the A-pose's arm) on the right
    a = forearm_axis(template.vertices)
    assert a[0] < -0.3 and a[2] < -0.3 and np.linalg.norm(a) == pytest.approx(1.0)
    # the wrist is much narrower than the thigh, and within adult ranges on the template
    m = measure(template.vertices, names=["wrist_girth", "thigh_girth"])
    assert 120 < m["wrist_girth"] < 200 and m["wrist_girth"] < 0.4 * m["thigh_girth"]


def test_wrist_girth_measures_the_right_wrist_only(template):
    from bodyatlas.body.landmarks import LANDMARKS, bone_weight

    v = template.vertices
    g = measure(v, names=["wrist_girth"])["wrist_girth"]
    other = v.copy()
    left_arm = (template.component_labels == 0) & (bone_weight(template, ("lowerarm", "wrist", "finger"), "L") > 0.5)
    other[left_arm] *= [1.0, 1.3, 1.3]  # a thicker left forearm and hand
    fingers = bone_weight(template, ("finger",), "R") > 0.5
    other[fingers] = v[LANDMARKS["right_stylion"]] + 0.2 * (v[fingers] - v[fingers].mean(0))  # right fingers in its plane
    # (the wrist joint's estimate gives the fingers' vertices a little weight: 0.01 mm here)
    assert measure(other, names=["wrist_girth"])["wrist_girth"] == pytest.approx(g, abs=0.05)
    # a 10 % thicker right forearm (about its axis) gives a 10 % larger wrist girth
    fore = (template.component_labels == 0) & (bone_weight(template, ("lowerarm", "wrist"), "R") > 0.5)
    from bodyatlas.body.measurements import arm_joint, forearm_axis

    e, a = arm_joint(v, "elbow"), forearm_axis(v)
    thick = v.copy()
    rel = v[fore] - e
    along = (rel @ a)[:, None] * a
    thick[fore] = e + along + 1.1 * (rel - along)
    assert measure(thick, names=["wrist_girth"])["wrist_girth"] == pytest.approx(1.1 * g, rel=0.01)


# ---------------------------------------------------------------- optional forearm girth

def test_forearm_girth_of_a_cylinder_and_of_a_cone(template):
    """On a round forearm the forearm girth is 2 pi r (its planes are perpendicular to the axis); on a
    forearm tapering from the elbow it is the widest of its levels, the one 10 % of the way down."""
    from bodyatlas.body.landmarks import bone_weight
    from bodyatlas.body.measurements import FOREARM_LEVELS, arm_joint

    for r in (38.0, 50.0):
        g = measure(_right_forearm_as_cylinder(template, r), names=["forearm_girth"])["forearm_girth"]
        assert 0.98 * 2 * math.pi * r <= g <= 2 * math.pi * r * (1 + 1e-9), r
    v = _right_forearm_as_cylinder(template, 40.0)
    fore = (template.component_labels == 0) & (bone_weight(template, ("lowerarm", "wrist"), "R") > 0.5)
    e, w = arm_joint(v, "elbow"), arm_joint(v, "wrist")
    length = np.linalg.norm(w - e)
    a = (w - e) / length
    along = (v[fore] - e) @ a
    radius = 50.0 - 20.0 * np.clip(along / length, 0.0, 1.0)  # 50 mm at the elbow, 30 mm at the wrist
    radial = v[fore] - e - along[:, None] * a
    v[fore] = e + along[:, None] * a + radius[:, None] * radial / np.linalg.norm(radial, axis=1, keepdims=True)
    g = measure(v, names=["forearm_girth"])["forearm_girth"]
    widest = 2 * math.pi * (50.0 - 20.0 * FOREARM_LEVELS[0])
    assert 0.97 * widest <= g <= widest * (1 + 1e-6)


def test_forearm_girth_measures_the_right_forearm_below_the_elbow(template):
    from bodyatlas.body.landmarks import bone_weight

    v = template.vertices
    m = measure(v, names=["forearm_girth", "wrist_girth"])
    # on the template: thicker than the wrist, within adult ranges (ANSUR II: 217-402 mm)
    assert 180 < m["forearm_girth"] < 320 and m["forearm_girth"] > 1.3 * m["wrist_girth"]
    other = v.copy()
    left_arm = (template.component_labels == 0) & (bone_weight(template, ("lowerarm", "wrist", "finger"), "L") > 0.5)
    other[left_arm] *= [1.0, 1.3, 1.3]  # a thicker left forearm changes nothing
    assert measure(other, names=["forearm_girth"])["forearm_girth"] == pytest.approx(m["forearm_girth"], abs=1e-9)
    thick = v.copy()
    right_fore = (template.component_labels == 0) & (bone_weight(template, ("lowerarm",), "R") > 0.5)
    centre = thick[right_fore].mean(0)
    thick[right_fore] = centre + 1.2 * (thick[right_fore] - centre)  # 20 % larger right forearm
    assert measure(thick, names=["forearm_girth"])["forearm_girth"] > 1.1 * m["forearm_girth"]


# ---------------------------------------------------------------- optional foot and hand length

def test_foot_length_is_the_right_foot_heel_to_toe(template):
    from bodyatlas.body.landmarks import LANDMARKS, bone_weight
    from bodyatlas.body.measurements import definitions

    v = template.vertices
    m = measure(v, names=["foot_length", "hand_length"])
    # on the template: adult sizes (ANSUR II: foot 198-316, hand 145-235 mm), a little more than the
    # foot's extent straight ahead (its axis turns 6.5 deg inwards)
    right_foot = (template.component_labels == 0) & (bone_weight(template, ("foot", "toe"), "R") > 0.5)
    assert 200 < m["foot_length"] < 300 and 150 < m["hand_length"] < 220
    assert np.ptp(v[right_foot, 1]) <= m["foot_length"] <= np.ptp(v[right_foot, 1]) / math.cos(math.radians(8))
    axis = definitions()["foot_axis"]
    assert axis[2] == 0.0 and axis[1] < -0.99  # horizontal, pointing forwards (-Y)
    # a right foot 10 % longer about its heel is 10 % longer; a longer left foot changes nothing
    longer = v.copy()
    heel = v[right_foot] @ axis
    longer[right_foot] += 0.1 * (heel - heel.min())[:, None] * axis
    assert measure(longer, names=["foot_length"])["foot_length"] == pytest.approx(1.1 * m["foot_length"], rel=1e-9)
    left = v.copy()
    left_foot = (template.component_labels == 0) & (bone_weight(template, ("foot", "toe"), "L") > 0.5)
    left[left_foot, 1] *= 1.2
    assert measure(left, names=["foot_length"])["foot_length"] == pytest.approx(m["foot_length"], abs=1e-9)
    # the hand length is the stylion-dactylion distance
    d = np.linalg.norm(v[LANDMARKS["right_stylion"]] - v[LANDMARKS["right_dactylion"]])
    assert m["hand_length"] == pytest.approx(d, abs=1e-9)


def test_measurement_loops_are_the_tapes_measure_takes(template):
    """Each loop lies in its plane, closes around the section, and its own perimeter is measure's girth."""
    from bodyatlas.body.measurements import GIRTHS, measure, measurement_loops

    v = template.vertices.astype(float) * np.array([1.04, 0.97, 1.0])  # not the template itself
    loops = measurement_loops(v, GIRTHS)
    measured = measure(v, names=GIRTHS)
    for name, tape in loops.items():
        ring = tape["loop"]
        assert len(ring) >= 8, name
        assert np.abs((ring - tape["origin"]) @ tape["normal"]).max() < 1e-6, name  # in the tape's plane
        perimeter = np.linalg.norm(ring - np.roll(ring, 1, axis=0), axis=1).sum()
        assert abs(perimeter - measured[name]) < 1e-6 * measured[name], (name, perimeter, measured[name])
    neck = loops["neck_girth"]
    assert abs(neck["normal"][2]) < 0.99  # perpendicular to the neck, not a horizontal cut across the shoulders
    with pytest.raises(ValueError, match="no tape loop"):
        measurement_loops(v, ["stature"])
