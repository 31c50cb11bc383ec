"""Synthesis fidelity on real ANSUR II rows, the demo distribution, bad rows, export and the CLI."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

from bodyatlas.body.names import CANONICAL_MEASUREMENTS

KEY_TOLERANCE = {"stature": 10.0, "chest_girth": 10.0, "waist_girth": 10.0, "hip_girth": 10.0,
                 "neck_girth": 15.0, "sleeve_length": 15.0}


def _ansur_rows(ansur_dir, per_gender: int, seed: int, names=None):
    """(targets {name: (2n,)}, genders): `per_gender` random men then women of the ANSUR II training split."""
    from bodyatlas.body.tables import read_population_table

    parts = []
    for g in ("MALE", "FEMALE"):
        t = read_population_table(ansur_dir / f"ANSUR_II_{g}_train.csv")
        idx = np.random.default_rng(seed).choice(len(t), per_gender, replace=False)
        parts.append(({m: v[idx] for m, v in t.values.items()}, [t.genders[i] for i in idx]))
    targets = {m: np.concatenate([p[0][m] for p in parts]) for m in (names or parts[0][0])}
    return targets, parts[0][1] + parts[1][1]


@pytest.fixture(scope="module")
def ansur_sample(ansur_dir):
    return _ansur_rows(ansur_dir, 14, 7, CANONICAL_MEASUREMENTS)


@pytest.fixture(scope="module")
def synthesized(ansur_sample):
    from bodyatlas.body.synthesis import synthesize

    targets, genders = ansur_sample
    return synthesize(targets, genders)


@pytest.fixture(scope="module")
def synthesized_without_prior(ansur_sample):
    from bodyatlas.body.synthesis import synthesize

    targets, genders = ansur_sample
    return synthesize({m: v[:3] for m, v in targets.items()}, genders[:3], population_prior=0)


def test_fidelity_on_ansur_rows(synthesized, ansur_sample):
    """Most people within the issue's tolerances (the 90 % figure is measured on hundreds in the benchmark)."""
    targets, genders = ansur_sample
    res = synthesized
    assert res.vertices.shape == (len(genders), 13718, 3)
    for m, tol in KEY_TOLERANCE.items():
        err = np.abs(res.achieved[m] - targets[m])
        assert np.mean(err <= tol) >= 0.85, (m, np.sort(err)[-5:])
        assert np.median(err) < tol / 2, m
    for g in ("male", "female"):
        sel = np.array(genders) == g
        assert np.mean(res.success[sel]) >= 0.6, g


def test_achieved_values_are_the_tape_measure_of_the_bodies(synthesized):
    from bodyatlas.body.measurements import measure

    for i in (0, len(synthesized) - 1):
        m = measure(synthesized.vertices[i])
        for k, v in synthesized.achieved.items():
            assert m[k] == pytest.approx(v[i], abs=1e-3)


def test_parameters_are_json_and_rebuild_the_body(synthesized):
    from bodyatlas.body.heights import apply_height_map
    from bodyatlas.body.model import rest_vertices

    p = json.loads(json.dumps(synthesized.params[0]))
    assert p["phenotype"]["gender"] in (0.0, 1.0)
    assert all(-1.0 <= x <= 1.0 for x in p["local_changes"].values())
    v = rest_vertices(p["phenotype"], p["local_changes"])
    assert "height_remap" in p  # the prior's predicted heights are re-map knots: part of the body
    v = apply_height_map(v, p["height_remap"]["body_mm"], p["height_remap"]["person_mm"])[0]
    assert np.abs(v - synthesized.vertices[0]).max() < 0.5  # params rounded to 1e-5


def test_genders_follow_the_rows(synthesized, ansur_sample):
    from bodyatlas.body.measurements import measure

    _, genders = ansur_sample
    g = np.array([p["phenotype"]["gender"] for p in synthesized.params])
    assert np.all(g[np.array(genders) == "male"] == 0.0)  # Anny: 0 is male
    assert np.all(g[np.array(genders) == "female"] == 1.0)


def test_proxies_agree_with_the_tape_measure():
    import torch

    from bodyatlas.body import synthesis as S
    from bodyatlas.body.measurements import measure

    rng = np.random.default_rng(3)
    phen = rng.uniform(0.1, 0.9, (4, 6))
    phen[:, 1] = rng.uniform(0.6, 0.95, 4)  # adults, as synthesis fits them
    lc = rng.uniform(-0.6, 0.6, (4, len(S.ALL_LOCAL_CHANGES)))
    full = S.full_vertices(phen, lc, S.ALL_LOCAL_CHANGES)
    sub = S._subset_model()
    vs = sub(torch.as_tensor(phen, dtype=sub.dtype), torch.as_tensor(lc, dtype=sub.dtype))
    pm = S.proxy_measure(torch, vs, CANONICAL_MEASUREMENTS)
    for i in range(4):
        m = measure(full[i])
        for k in CANONICAL_MEASUREMENTS:
            assert float(pm[k][i]) == pytest.approx(m[k], abs=0.01), k  # measured: <= 0.0004 mm (seeds 3-6)


def test_synthesize_rejects_bad_targets():
    from bodyatlas.body.synthesis import synthesize

    with pytest.raises(ValueError, match="unknown target"):
        synthesize({"bust": np.array([900.0])}, ["female"])
    with pytest.raises(ValueError, match="non-finite"):
        synthesize({"stature": np.array([np.nan])}, ["female"])
    with pytest.raises(ValueError, match="one value per body"):
        synthesize({"stature": np.array([1700.0, 1600.0])}, ["female"])


def test_demo_population_is_reproducible_and_plausible():
    from bodyatlas.body.demo import ANSUR_II_SUMMARY, sample_demo_population
    from bodyatlas.body.names import PLAUSIBLE_RANGE_MM

    a, ga = sample_demo_population(2000, seed=5)
    b, gb = sample_demo_population(2000, seed=5)
    c, _ = sample_demo_population(2000, seed=6)
    assert ga == gb and all(np.array_equal(a[k], b[k]) for k in a)
    assert not np.array_equal(a["stature"], c["stature"])
    assert 0.45 < np.mean(np.array(ga) == "male") < 0.55
    for g in ("male", "female"):
        sel = np.array(ga) == g
        s = ANSUR_II_SUMMARY[g]
        for j, m in enumerate(CANONICAL_MEASUREMENTS):
            x = a[m][sel]
            lo, hi = PLAUSIBLE_RANGE_MM[m]
            assert lo <= x.min() and x.max() <= hi
            assert abs(x.mean() - s["mean"][j]) < 0.15 * s["sd"][j] + 1, (g, m)
        r = np.corrcoef(a["stature"][sel], a["inseam"][sel])[0, 1]
        assert r > 0.75  # the correlations are kept, not just the marginals


def test_bad_rows_are_reported_and_skipped(tmp_path):
    from bodyatlas.cli import main

    csv = ("id,gender,unit,stature,chest_girth,waist_girth,hip_girth,neck_girth,sleeve_length\n"
           "ok,female,cm,163,92,78,100,33,80\n"
           "tiny-chest,female,mm,1630,5,780,1000,330,800\n"
           "giant,male,mm,4000,1000,900,1000,400,900\n"
           "text,male,cm,175,abc,90,100,40,90\n"
           "missing,male,cm,175,100,,100,40,90\n")
    src = tmp_path / "people.csv"
    src.write_text(csv)
    out = tmp_path / "out"
    assert main(["synth", "--from", str(src), "--out", str(out)]) == 0
    pop = json.loads((out / "population.json").read_text())
    assert [b["id"] for b in pop["bodies"]] == ["ok"]
    reasons = {s["row"]: s["reason"] for s in pop["skipped"]}
    assert set(reasons) == {2, 3, 4, 5}
    assert "chest_girth" in reasons[2] and "stature" in reasons[3]
    assert "not a number" in reasons[4] and "missing" in reasons[5]
    body = pop["bodies"][0]
    assert body["mesh"] == "bodies/ok.ply" and (out / body["mesh"]).exists()
    assert body["target"]["stature"] == 1630.0
    assert abs(body["achieved"]["stature"] - 1630.0) < 10
    # the measure command reads the body back, in cm
    import contextlib

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["measure", str(out / body["mesh"]), "--json", "--unit", "cm"]) == 0
    got = json.loads(buf.getvalue())["measurements"][str(out / body["mesh"])]
    assert got["stature"] == pytest.approx(body["achieved"]["stature"] / 10, abs=0.01)


def test_cli_errors_are_one_sentence(tmp_path, capsys):
    from bodyatlas.cli import main

    assert main(["synth", "--from", str(tmp_path / "nope.csv"), "--out", str(tmp_path)]) == 1
    assert "no such CSV" in capsys.readouterr().err
    (tmp_path / "small.ply").write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                                        "property float y\nproperty float z\nelement face 1\n"
                                        "property list uchar int vertex_indices\nend_header\n"
                                        "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")
    assert main(["measure", str(tmp_path / "small.ply")]) == 1
    assert "template topology" in capsys.readouterr().err


def test_estimated_joints_follow_the_body(synthesized):
    from bodyatlas.body.export import estimate_bone_heads

    for i in (0, len(synthesized) - 1):
        est = estimate_bone_heads(synthesized.vertices[i].astype(float))
        err = np.linalg.norm(est - synthesized.bone_heads[i], axis=1)
        assert np.median(err) < 10.0 and err.max() < 60.0  # mm, against Anny's exact joints
        labels = __import__("bodyatlas.body.template", fromlist=["x"]).load_template().bone_labels
        # the regressed joints stay close on real bodies; the hip's 25 mm: the re-map (every body has one now that
        # the prior predicts the heights) squashes the crotch-buttock band up to 2x, the bone head moves with
        # f(z) at its own height, the regression follows the surface (22 mm on the first body here)
        for bone, tol in (("upperleg01.L", 25.0), ("lowerleg01.R", 20.0), ("upperarm01.L", 20.0), ("wrist.R", 20.0)):
            assert err[labels.index(bone)] < tol, bone


def test_glb_keeps_skeleton_and_skin(template, synthesized):
    import pygltflib
    import trimesh

    from bodyatlas.body.export import EXPORT_PRESETS, estimate_bone_heads, export_mesh

    v = synthesized.vertices[0].astype(float)
    data = export_mesh(v, template.faces, "glb", options=EXPORT_PRESETS["native"]["glb"])  # the body frame
    assert len(data) < 1.5e6
    g = pygltflib.GLTF2.load_from_bytes(data)
    skin = g.skins[0]
    assert len(skin.joints) == len(template.bone_labels) == 104
    names = [g.nodes[j].name for j in skin.joints]
    assert names == list(template.bone_labels)
    prim = g.meshes[0].primitives[0]
    assert prim.attributes.JOINTS_0 is not None and prim.attributes.WEIGHTS_0 is not None
    blob = g.binary_blob()

    def read(acc_idx, dtype, width):
        acc = g.accessors[acc_idx]
        view = g.bufferViews[acc.bufferView]
        return np.frombuffer(blob, dtype=dtype, count=acc.count * width, offset=view.byteOffset).reshape(acc.count, width)

    w = read(prim.attributes.WEIGHTS_0, np.float32, 4) + read(prim.attributes.WEIGHTS_1, np.float32, 4)
    assert np.allclose(w.sum(1), 1.0, atol=1e-5)
    ibm = read(skin.inverseBindMatrices, np.float32, 16).reshape(-1, 4, 4).transpose(0, 2, 1)
    heads = estimate_bone_heads(v)
    # inverse bind matrix of each joint undoes its rest world position (Y-up metres)
    world = np.column_stack([heads[:, 0], heads[:, 2], -heads[:, 1]]) / 1000.0
    assert np.allclose(ibm[:, :3, 3], -world, atol=1e-5)
    # node translations chain to the same world positions
    pos = np.zeros((104, 3))
    for b, p in enumerate(template.bone_parents):
        pos[b] = np.array(g.nodes[b].translation) + (pos[p] if p >= 0 else 0)
    assert np.allclose(pos, world, atol=1e-5)
    # trimesh reloads it with the vertices in order (Y-up metres)
    scene = trimesh.load(io.BytesIO(data), file_type="glb")
    mesh = list(scene.geometry.values())[0]
    assert np.allclose(mesh.vertices, np.column_stack([v[:, 0], v[:, 2], -v[:, 1]]) / 1000.0, atol=1e-6)
    for fmt in ("ply", "obj"):
        back = trimesh.load(io.BytesIO(export_mesh(v, template.faces, fmt)), file_type=fmt, process=False)
        assert np.allclose(back.vertices, v, atol=1e-4)


# ---------------------------------------------------------------- optional limb girths (issue 11)

LIMBS = ("thigh_girth", "calf_girth", "lower_thigh_girth", "wrist_girth", "forearm_girth", "foot_length", "hand_length")


def test_tables_read_the_optional_limb_girths(ansur_dir):
    import csv

    from bodyatlas.body.tables import read_population_table

    path = ansur_dir / "ANSUR_II_FEMALE_train.csv"
    t = read_population_table(path)
    with open(path, newline="", encoding="utf-8") as f:
        raw = list(csv.DictReader(f))[:5]
    assert t.values["thigh_girth"][:5].tolist() == [float(r["thighcircumference"]) for r in raw]
    assert t.values["calf_girth"][:5].tolist() == [float(r["calfcircumference"]) for r in raw]
    assert t.values["lower_thigh_girth"][:5].tolist() == [float(r["lowerthighcircumference"]) for r in raw]
    assert t.values["wrist_girth"][:5].tolist() == [float(r["wristcircumference"]) for r in raw]
    assert t.values["forearm_girth"][:5].tolist() == [float(r["forearmcircumferenceflexed"]) for r in raw]
    assert t.values["foot_length"][:5].tolist() == [float(r["footlength"]) for r in raw]
    assert t.values["hand_length"][:5].tolist() == [float(r["handlength"]) for r in raw]
    assert not set(LIMBS) & set(read_population_table(path, measurements=CANONICAL_MEASUREMENTS).values)

    head = "id,gender,unit,stature,chest_girth,waist_girth,hip_girth,thigh_girth,calf_girth\n"
    table = read_population_table(head + "ok,male,cm,175,100,90,100,62,39\n"
                                         "no-calf,male,cm,175,100,90,100,62,\n"
                                         "tiny-thigh,male,cm,175,100,90,100,5,39\n"
                                         "text,male,cm,175,100,90,100,62,abc\n")
    assert table.ids == ["ok", "no-calf"]
    assert table.values["thigh_girth"].tolist() == [620.0, 620.0]
    assert table.values["calf_girth"][0] == 390.0 and np.isnan(table.values["calf_girth"][1])  # optional: kept
    reasons = {s.row: s.reason for s in table.skipped}
    assert "thigh_girth" in reasons[3] and "implausible" in reasons[3] and "not a number" in reasons[4]
    lower = read_population_table("id,unit,stature,lower_thigh_girth\nok,cm,175,41\nempty,cm,175,\n"
                                  "tiny,cm,175,3\n")
    assert lower.ids == ["ok", "empty"] and lower.values["lower_thigh_girth"][0] == 410.0
    assert np.isnan(lower.values["lower_thigh_girth"][1]) and "lower_thigh_girth" in lower.skipped[0].reason
    wrist = read_population_table("id,unit,stature,wrist_girth\nok,cm,175,16.5\nempty,cm,175,\nthick,cm,175,45\n")
    assert wrist.ids == ["ok", "empty"] and wrist.values["wrist_girth"][0] == 165.0
    assert np.isnan(wrist.values["wrist_girth"][1]) and "wrist_girth" in wrist.skipped[0].reason
    without = read_population_table("id,unit,stature,chest_girth\na,mm,1750,1000\n")
    assert set(without.values) == {"stature", "chest_girth"} and not without.skipped


def test_limb_proxies_agree_with_the_tape_measure():
    import torch

    from bodyatlas.body import synthesis as S
    from bodyatlas.body.measurements import measure
    from bodyatlas.body.names import MEASUREMENTS

    rng = np.random.default_rng(4)
    phen = rng.uniform(0.1, 0.9, (4, 6))
    phen[:, 1] = rng.uniform(0.6, 0.95, 4)
    lc = rng.uniform(-0.6, 0.6, (4, len(S.ALL_LOCAL_CHANGES)))
    n_limb = len(S.ALL_LOCAL_CHANGES) - len(S.LOCAL_CHANGES)
    lc[:, -n_limb:] = rng.uniform(-1.0, 1.0, (4, n_limb))  # the limbs' local changes, over their whole range
    full = S.full_vertices(phen, lc, S.ALL_LOCAL_CHANGES)
    sub = S._subset_model(True, True)
    vs = sub(torch.as_tensor(phen, dtype=sub.dtype), torch.as_tensor(lc, dtype=sub.dtype))
    pm = S.proxy_measure(torch, vs, MEASUREMENTS)
    for i in range(4):
        m = measure(full[i], names=MEASUREMENTS)
        for k in MEASUREMENTS:
            assert float(pm[k][i]) == pytest.approx(m[k], abs=0.01), k  # measured: <= 0.0004 mm (seeds 3-6)


@pytest.fixture(scope="module")
def limb_sample(ansur_dir):
    targets, genders = _ansur_rows(ansur_dir, 6, 11, CANONICAL_MEASUREMENTS + LIMBS)  # the heights: test_body_heights
    return targets, genders


@pytest.fixture(scope="module")
def limb_synthesized(limb_sample):
    from bodyatlas.body.synthesis import synthesize

    targets, genders = limb_sample
    return synthesize(targets, genders)


def test_limb_girth_targets_are_hit(limb_synthesized, limb_sample):
    from bodyatlas.body.measurements import measure
    from bodyatlas.body.names import MEASUREMENTS

    targets, _ = limb_sample
    res = limb_synthesized
    for m in LIMBS:
        err = np.abs(res.achieved[m] - targets[m])
        assert np.mean(err <= 15.0) >= 0.9, (m, np.sort(err)[-3:])
    for m, tol in KEY_TOLERANCE.items():  # the ten are still met with two more targets
        assert np.mean(np.abs(res.achieved[m] - targets[m]) <= tol) >= 0.85, m
    assert np.mean(res.success) >= 0.6
    for i in (0, len(res) - 1):  # achieved = the tape measure of the returned body
        m = measure(res.vertices[i], names=MEASUREMENTS)
        for k in targets:
            assert m[k] == pytest.approx(res.achieved[k][i], abs=1e-3), k
    lcs = res.params[0]["local_changes"]
    assert "measure-thigh-circ-incr" in lcs and "measure-calf-circ-incr" in lcs and "measure-knee-circ-incr" in lcs
    assert "measure-wrist-circ-incr" in lcs
    for change in ("lowerarm-fat", "lowerarm-muscle", "foot-scale-depth", "hand-scale"):  # tied left = right
        assert lcs[f"l-{change}-incr"] == lcs[f"r-{change}-incr"]
    # the tied thigh width sets both legs alike, and the parameters (Anny's names) rebuild the body
    assert lcs["l-upperleg-scale-horiz-incr"] == lcs["r-upperleg-scale-horiz-incr"]
    from bodyatlas.body.heights import apply_height_map
    from bodyatlas.body.model import rest_vertices

    p = json.loads(json.dumps(res.params[0]))
    v = apply_height_map(rest_vertices(p["phenotype"], p["local_changes"]), p["height_remap"]["body_mm"],
                         p["height_remap"]["person_mm"])[0]
    assert np.abs(v - res.vertices[0]).max() < 0.5


def test_wrist_target_thickens_the_thin_wrists(synthesized, synthesized_without_prior, limb_synthesized, limb_sample,
                                              ansur_dir):
    """Ten targets only and no prior, the men's wrists come out ~2 cm thinner than ANSUR's wrist circumference of
    the same people; with the prior's predicted wrist (the default) within 10 mm on average; with the wrist target
    within 15 mm (most within 1 mm) and the rest still fits."""
    from bodyatlas.body.measurements import measure

    wrist, genders = _ansur_rows(ansur_dir, 14, 7, ["wrist_girth"])  # the people of `synthesized`
    bare = np.array([measure(v, names=["wrist_girth"])["wrist_girth"] for v in synthesized_without_prior.vertices])
    assert genders[:3] == ["male"] * 3
    assert np.mean(bare - wrist["wrist_girth"][:3]) < -10.0  # the men's arms are thin without it
    free = np.array([measure(v, names=["wrist_girth"])["wrist_girth"] for v in synthesized.vertices])
    men = np.array(genders) == "male"
    assert abs(np.mean(free[men] - wrist["wrist_girth"][men])) < 10.0  # the prior's prediction
    targets, _ = limb_sample
    err = np.abs(limb_synthesized.achieved["wrist_girth"] - targets["wrist_girth"])
    # measured at 6b79234 (no prior): 11 of 12 within 1.44 mm, the 12th 13.05 mm; every one within 5 mm below
    assert np.median(err) <= 1.0 and np.sort(err)[-2] <= 2.0 and err.max() <= 15.0, err
    assert all(p["local_changes"]["measure-wrist-circ-incr"] != 0.0 for p in limb_synthesized.params)


def test_every_wrist_within_5_mm(limb_synthesized, limb_sample):
    """Every wrist within 5 mm. Without the population prior man 1 of `limb_sample` (1678 mm, chest 1179,
    wrist 172, forearm 312) ended wrist +13.1, forearm -13.0, stature -14.8 mm once the forearm target came in
    (0e08d27); the prior's weak targets for what his row lacks bring him back inside."""
    targets, _ = limb_sample
    err = np.abs(limb_synthesized.achieved["wrist_girth"] - targets["wrist_girth"])
    assert err.max() <= 5.0, err


def test_forearm_target_thickens_the_thin_forearms(synthesized, synthesized_without_prior, limb_synthesized,
                                                  limb_sample, ansur_dir):
    """Without the target or the prior the forearms come out 15-20 % thinner than ANSUR's forearm circumference of
    the same people (ANSUR's is taken with the fist clenched, ours relaxed, but the gap is far larger); with the
    prior's prediction within 5 % on average; with the target every forearm is within the 15 mm tolerance, most
    within 1 mm."""
    from bodyatlas.body.measurements import measure

    forearm, _ = _ansur_rows(ansur_dir, 14, 7, ["forearm_girth"])  # the people of `synthesized`
    bare = np.array([measure(v, names=["forearm_girth"])["forearm_girth"] for v in synthesized_without_prior.vertices])
    assert np.mean(bare / forearm["forearm_girth"][:3]) < 0.88
    free = np.array([measure(v, names=["forearm_girth"])["forearm_girth"] for v in synthesized.vertices])
    assert abs(np.mean(free / forearm["forearm_girth"]) - 1.0) < 0.05
    targets, _ = limb_sample
    err = np.abs(limb_synthesized.achieved["forearm_girth"] - targets["forearm_girth"])
    assert err.max() <= 15.0 and np.median(err) <= 1.0, err  # the optional targets' tolerance; most are exact
    assert all(p["local_changes"]["l-lowerarm-fat-incr"] != 0.0 for p in limb_synthesized.params)


def test_foot_and_hand_targets_pin_the_extremities(synthesized, limb_synthesized, limb_sample, ansur_dir):
    """Without targets the feet and hands follow whatever the rest of the fit leaves them (the men's feet
    come out long); with them every foot and hand is within 5 mm of ANSUR's foot and hand length."""
    from bodyatlas.body.measurements import measure

    ends, genders = _ansur_rows(ansur_dir, 14, 7, ["foot_length", "hand_length"])  # the people of `synthesized`
    men = np.array(genders) == "male"
    free = np.array([measure(v, names=["foot_length"])["foot_length"] for v in synthesized.vertices])
    assert np.mean(free[men] - ends["foot_length"][men]) > 5.0
    targets, _ = limb_sample
    for m in ("foot_length", "hand_length"):
        err = np.abs(limb_synthesized.achieved[m] - targets[m])
        assert err.max() <= 5.0, (m, err)


def test_bodies_without_limb_targets_are_unchanged(synthesized_without_prior, limb_sample):
    """Ten targets: the same 17 local changes as before; a NaN limb target: that body is fitted as without it."""
    from bodyatlas.body.synthesis import LOCAL_CHANGES, synthesize

    assert all(tuple(p["local_changes"]) == LOCAL_CHANGES for p in synthesized_without_prior.params)
    targets, genders = limb_sample
    rows = [0, 7]
    mixed = {m: v[rows].copy() for m, v in targets.items()}
    for m in LIMBS:
        mixed[m][0] = np.nan  # row 0: no limb girths
    # without the population prior (which would fill row 0's missing limbs with predictions)
    res = synthesize(mixed, [genders[i] for i in rows], population_prior=0)
    alone = synthesize({m: targets[m][rows[:1]] for m in CANONICAL_MEASUREMENTS}, [genders[0]], population_prior=0)
    assert tuple(res.params[0]["local_changes"]) == LOCAL_CHANGES  # its limb changes stayed out
    assert "measure-thigh-circ-incr" in res.params[1]["local_changes"]
    assert np.abs(res.vertices[0] - alone.vertices[0]).max() < 0.5  # mm
    assert bool(res.success[0]) == bool(alone.success[0])  # judged on the targets it has
    assert abs(res.achieved["thigh_girth"][1] - targets["thigh_girth"][7]) <= 15.0
    assert abs(res.achieved["lower_thigh_girth"][1] - targets["lower_thigh_girth"][7]) <= 15.0
    assert abs(res.achieved["wrist_girth"][1] - targets["wrist_girth"][7]) <= 15.0
    assert abs(res.achieved["forearm_girth"][1] - targets["forearm_girth"][7]) <= 15.0
    assert abs(res.achieved["foot_length"][1] - targets["foot_length"][7]) <= 15.0


def test_cli_synth_writes_the_limb_targets(tmp_path, limb_sample):
    from bodyatlas.cli import main

    targets, genders = limb_sample
    names = list(targets)
    lines = ["id,gender,unit," + ",".join(names)]
    for i in (0, 6):
        lines.append(f"p{i},{genders[i]},mm," + ",".join(f"{targets[m][i]:.1f}" for m in names))
    assert names[-1] == "hand_length"
    lines[-1] = lines[-1].rsplit(",", 1)[0] + ","  # the second person has no hand length
    src = tmp_path / "people.csv"
    src.write_text("\n".join(lines) + "\n")
    out = tmp_path / "out"
    assert main(["synth", "--from", str(src), "--out", str(out)]) == 0
    first, second = json.loads((out / "population.json").read_text())["bodies"]
    assert set(first["target"]) == set(first["achieved"]) == set(names)
    assert abs(first["achieved"]["thigh_girth"] - first["target"]["thigh_girth"]) <= 15.0
    assert abs(first["achieved"]["wrist_girth"] - first["target"]["wrist_girth"]) <= 15.0
    assert abs(first["achieved"]["forearm_girth"] - first["target"]["forearm_girth"]) <= 15.0
    assert abs(first["achieved"]["hand_length"] - first["target"]["hand_length"]) <= 15.0
    assert "hand_length" not in second["target"] and "hand_length" not in second["achieved"]
    assert "forearm_girth" in second["target"] and "foot_length" in second["target"]
    assert "thigh_girth" in second["target"] and "lower_thigh_girth" in second["target"]


def test_synthesis_reports_increasing_progress_through_its_callback(ansur_sample):
    """Two batches of one body, a short optimisation: the fractions rise step by step to 1 (the worker's job progress)."""
    from bodyatlas.body.synthesis import synthesize

    targets, genders = ansur_sample
    told = []
    synthesize({m: v[:2] for m, v in targets.items()}, genders[:2], steps=3, rounds=2, refine_steps=1, batch_size=1,
               population_prior=0, return_vertices=False, progress=lambda f, m: told.append((f, m)))
    fractions = [f for f, _ in told]
    units = 3 + 1 + 2  # steps, refine steps, one measuring per round
    assert fractions == sorted(fractions) and len(fractions) == 2 * units
    assert fractions[units - 1] == pytest.approx(0.5) and fractions[-1] == pytest.approx(1.0)
    assert told[0][1] == "0 of 2 bodies" and told[-1][1] == "2 of 2 bodies"
