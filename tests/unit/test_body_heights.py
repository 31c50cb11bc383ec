"""Landmark heights: the vertical re-map, and bodies that are the people where ANSUR II measured them,
checked by an independent tape (benchmarks/independent_tape.py: no bodyatlas code) on ANSUR II rows."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

import independent_tape as tape  # noqa: E402

TRUNK = {"chest_girth": "chest_height", "waist_girth": "waist_height", "hip_girth": "buttock_height"}


def _rows(ansur_dir, per_gender, seed, names):
    from bodyatlas.body.tables import read_population_table

    targets, genders = {m: [] for m in names}, []
    for g in ("MALE", "FEMALE"):
        t = read_population_table(ansur_dir / f"ANSUR_II_{g}_train.csv")
        idx = np.random.default_rng(seed).choice(len(t), per_gender, replace=False)
        for m in names:
            targets[m].append(t.values[m][idx])
        genders += [t.genders[i] for i in idx]
    return {m: np.concatenate(v) for m, v in targets.items()}, genders


# ---------------------------------------------------------------- the re-map on the template

def test_remap_puts_the_landmarks_at_the_heights_and_keeps_horizontal_sections(template):
    from bodyatlas.body.heights import HEIGHT_KNOTS, landmark_heights, remap_heights
    from bodyatlas.body.measurements import measure

    v = template.vertices
    before = landmark_heights(v)
    m0 = measure(v)
    # a person whose waist is 30 mm lower, bust 20 mm higher, knee 25 mm lower, same stature and crotch
    person = {"stature": m0["stature"], "inseam": m0["inseam"], "waist_height": before["waist_height"] - 30,
              "chest_height": before["chest_height"] + 20, "knee_height": before["knee_height"] - 25}
    w, heads, (zk, hk, used) = remap_heights(v, person, template.bone_heads)
    assert set(used) == set(person) and list(used) == [k for k in HEIGHT_KNOTS if k in person]
    after = landmark_heights(w)
    for k in ("waist_height", "chest_height", "knee_height"):
        assert after[k] == pytest.approx(person[k], abs=1e-6)
    m1 = measure(w)
    assert m1["stature"] == pytest.approx(m0["stature"], abs=1e-6) and m1["inseam"] == pytest.approx(m0["inseam"])
    assert np.allclose(w[:, :2], v[:, :2])  # only heights move
    # a horizontal plane is carried onto a horizontal plane: the girth at the new omphalion height is
    # the template's at its own (edges crossing a knot bend by a hair)
    for k in ("waist_height", "chest_height"):  # the trunk's section (the arms moved with the shoulder)
        assert tape.trunk_girth(w, template.faces, person[k]) == pytest.approx(
            tape.trunk_girth(v, template.faces, before[k]), rel=2e-3)
    assert m1["waist_girth"] == pytest.approx(m0["waist_girth"], rel=2e-3)
    # the trunk's heights stay in order (a monotone map), the arms move rigidly with the shoulder
    from bodyatlas.body.landmarks import ARM_BONE_PREFIXES, bone_weight

    arm = bone_weight(template, ARM_BONE_PREFIXES)
    trunk = np.flatnonzero(arm < 1e-6)
    order = trunk[np.argsort(v[trunk, 2])]
    assert np.all(np.diff(w[order, 2]) >= -1e-9)
    hand = arm > 0.999
    shift = w[hand, 2] - v[hand, 2]
    assert np.ptp(shift) < 1e-6
    assert m1["sleeve_outseam"] == pytest.approx(m0["sleeve_outseam"], abs=0.5)
    assert heads.shape == template.bone_heads.shape


def test_remap_clamps_impossible_knots(template):
    from bodyatlas.body.heights import MAX_STRETCH, landmark_heights, remap_heights
    from bodyatlas.body.landmarks import LANDMARKS

    v = template.vertices
    h = landmark_heights(v)
    # a buttock 1 mm above the crotch would squash the hips 70-fold: that knot goes as low as MAX_STRETCH
    # allows (the band crotch-buttock squashed exactly MAX_STRETCH-fold), the rest are reached
    crotch = float(v[LANDMARKS["crotch"], 2] - v[:, 2].min())
    person = {"inseam": crotch, "buttock_height": crotch + 1.0, "waist_height": h["waist_height"] + 10}
    w, _, (zk, hk, used) = remap_heights(v, person)
    assert used == ["inseam", "buttock_height", "waist_height"]
    slopes = np.diff(hk) / np.diff(zk)
    assert np.all(slopes >= 1 / MAX_STRETCH - 1e-9) and np.all(slopes <= MAX_STRETCH + 1e-9)
    after = landmark_heights(w)
    assert after["buttock_height"] - crotch == pytest.approx((h["buttock_height"] - crotch) / MAX_STRETCH, abs=1e-6)
    assert after["waist_height"] == pytest.approx(h["waist_height"] + 10, abs=1e-6)
    same, _, (_, _, none) = remap_heights(v, {})  # no knot: the body is unchanged
    assert none == [] and np.allclose(same, v)


def test_independent_tape_agrees_with_measure_on_the_template(template):
    """The two tapes share no code; on the template they read the same trunk girths and heights."""
    from bodyatlas.body.heights import landmark_heights
    from bodyatlas.body.measurements import measure

    v, f = template.vertices, template.faces
    m = measure(v)
    h = landmark_heights(v)
    for g, k in TRUNK.items():
        assert tape.trunk_girth(v, f, h[k]) == pytest.approx(m[g], abs=0.5), g
    th = tape.heights(v, f)
    assert th["stature"] == pytest.approx(m["stature"], abs=0.1)
    assert th["crotchheight"] == pytest.approx(m["inseam"], abs=tape.STEP_MM + 0.5)
    for k, ours in (("buttockheight", "buttock_height"), ("chestheight", "chest_height"),
                    ("waistheightomphalion", "waist_height")):
        assert th[k] == pytest.approx(h[ours], abs=5.0), k
    with pytest.raises(ValueError, match="cuts no trunk"):
        tape.trunk_girth(v, f, 5000.0)


# ---------------------------------------------------------------- ANSUR II bodies, the independent tape

@pytest.fixture(scope="module")
def people(ansur_dir):
    from bodyatlas.body.names import MEASUREMENTS

    return _rows(ansur_dir, 5, 3, MEASUREMENTS)


@pytest.fixture(scope="module")
def bodies(people):
    from bodyatlas.body.synthesis import synthesize

    targets, genders = people
    return synthesize(targets, genders)


def test_trunk_girths_at_ansur_heights_by_the_independent_tape(bodies, people, template):
    """The fidelity check: the chest, waist and buttock girths taken by the independent tape at the heights the
    ANSUR II row gives are the person's; and the tape and the optimiser's `measure` agree on every body."""
    targets, _ = people
    for g, k in TRUNK.items():
        tape_g = np.array([tape.trunk_girth(v, template.faces, targets[k][i]) for i, v in enumerate(bodies.vertices)])
        assert np.mean(np.abs(tape_g - targets[g]) <= 15.0) >= 0.9, (g, np.round(tape_g - targets[g]))
        # where the re-map placed the landmark at the row's height, the two tapes agree; a knot is clamped short
        # of it when the person's height would squash the body more than MAX_STRETCH (a man whose buttock point
        # ANSUR puts 5-25 mm above his crotch), and there they may not
        placed = bodies.height_reached[k]
        assert placed.mean() >= 0.8, k
        assert np.max(np.abs(tape_g - bodies.achieved[g])[placed]) <= 5.0, (g, np.round(tape_g - bodies.achieved[g], 1))


def test_trunk_breadths_and_depths_by_the_independent_tape(bodies, people, template):
    """The independent tape's caliper (the trunk piece's x / y extent at the row's height) reads the breadths and
    depths `measure` reads where the re-map placed the landmark there (they are measured, not fitted)."""
    from bodyatlas.body.measurements import measure

    targets, _ = people
    for name, k, axis in (("chest_depth", "chest_height", 1), ("waist_breadth", "waist_height", 0),
                          ("waist_depth", "waist_height", 1), ("buttock_depth", "buttock_height", 1)):
        ours = np.array([measure(v, names=[name])[name] for v in bodies.vertices])
        caliper = np.array([tape.trunk_extent(v, template.faces, targets[k][i])[axis]
                            for i, v in enumerate(bodies.vertices)])
        placed = bodies.height_reached[k]
        assert np.max(np.abs(caliper - ours)[placed]) <= 5.0, (name, np.round(caliper - ours, 1))


def test_landmark_heights_are_the_persons(bodies, people, template):
    from bodyatlas.body.heights import HEIGHT_KNOTS, landmark_heights
    from bodyatlas.body.names import HEIGHT_TARGETS

    targets, _ = people
    h = landmark_heights(bodies.vertices)
    for k in HEIGHT_TARGETS:
        err = np.abs(h[k] - targets[k])
        assert np.mean(err <= 15.0) >= 0.9, (k, np.round(err))
        if k in HEIGHT_KNOTS and k != "axilla_height":  # the axilla is an arm vertex: it moves with the shoulder
            assert np.median(err) < 1.0, k
        assert np.allclose(h[k], bodies.achieved[k], atol=1e-3)
    # the independent tape's own rules: stature and crotch height on the bodies
    for i, v in enumerate(bodies.vertices):
        th = tape.heights(v, template.faces)
        assert th["stature"] == pytest.approx(targets["stature"][i], abs=10.0)
        assert th["crotchheight"] == pytest.approx(targets["inseam"][i], abs=15.0)


def test_without_height_targets_the_women_are_wrong_where_ansur_measured(ansur_dir, template):
    """The failure the check exists for (issue 18): fitted to the ten only and without the population prior, the
    women's girths are right at the template's landmarks but far off at ANSUR's heights, and the independent
    tape says so; with the prior (the default: the missing heights predicted from the ten and re-mapped to)
    fewer are off (4 of 10 here, against 5 or more without)."""
    from bodyatlas.body.names import CANONICAL_MEASUREMENTS
    from bodyatlas.body.synthesis import synthesize

    targets, genders = _rows(ansur_dir, 5, 3, CANONICAL_MEASUREMENTS + ("waist_height", "chest_height"))
    women = slice(5, 10)
    ten = {m: targets[m][women] for m in CANONICAL_MEASUREMENTS}

    def misses(res):
        bad = 0
        for g, k in (("waist_girth", "waist_height"), ("chest_girth", "chest_height")):
            tape_g = np.array([tape.trunk_girth(v, template.faces, targets[k][women][i])
                               for i, v in enumerate(res.vertices)])
            bad += np.sum(np.abs(tape_g - targets[g][women]) > 15.0)
        return bad

    res = synthesize(ten, genders[women], population_prior=0)
    assert not res.height_shift  # no height target, no re-map
    without = misses(res)
    assert without >= 5  # of 10 girths
    with_prior = synthesize(ten, genders[women])
    assert set(with_prior.height_shift) >= {"waist_height", "chest_height"}  # predicted heights are knots
    assert set(with_prior.achieved) == set(CANONICAL_MEASUREMENTS)  # judged on the given ten only
    # fewer, not none: the predicted chest height has a conditional std of ~20 mm for women (body/prior.py)
    assert misses(with_prior) < without, (misses(with_prior), without)


def test_height_targets_are_validated():
    from bodyatlas.body.synthesis import synthesize
    from bodyatlas.body.tables import read_population_table

    t = read_population_table("id,unit,stature,chest_girth,waist_height\na,mm,1750,1000,1050\nb,mm,1750,1000,20\n")
    assert t.ids == ["a"] and "waist_height" in t.skipped[0].reason
    with pytest.raises(ValueError, match="unknown target"):
        # measured, never fitted (names.REPORTED_MEASUREMENTS)
        synthesize({"stature": np.array([1750.0]), "acromial_height": np.array([1450.0])}, ["male"])


def test_acromial_height_by_the_independent_tape_on_the_lowered_arm(bodies, people):
    """The acromial height (measured, never fitted) on the body with the arm lowered (`posture.arms_down`, as
    ANSUR stands): `measure` (the acromion vertex) and the independent tape's own rule (the shoulder's 45 deg
    corner) agree, and both are below the A-pose vertex's height."""
    from bodyatlas.body.landmarks import LANDMARKS
    from bodyatlas.body.measurements import measure
    from bodyatlas.body.posture import arms_down

    ours = np.array([measure(v, names=["acromial_height"])["acromial_height"] for v in bodies.vertices])
    corner = np.array([tape.acromion_height(arms_down(v)) for v in bodies.vertices])
    apose = np.array([v[LANDMARKS["right_acromion"], 2] - v[:, 2].min() for v in bodies.vertices])
    assert np.median(np.abs(corner - ours)) <= 10.0, np.round(corner - ours, 1)
    assert np.all(ours < apose - 5.0), np.round(apose - ours, 1)
