"""The living-body density model: Dempster's tissue, the trunk less the ERS 1993 functional residual capacity."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bodyatlas.body.export import export_mesh
from bodyatlas.inertia.inertia import (DEFAULT_DENSITY, DEMPSTER_DENSITY_KG_M3, body_inertia, density_model,
                                    functional_residual_capacity_l, segment_densities)
from bodyatlas.cli import main


@pytest.fixture(scope="module")
def pair(template):
    v = template.vertices
    return v, body_inertia(v, "dempster"), body_inertia(v, "living", gender="female", age_years=40)


def test_frc_is_the_ers_1993_equation_with_its_age_rules():
    # Quanjer et al. 1993: men 2.34 H + 0.009 A - 1.09, women 2.24 H + 0.001 A - 1.00 (l; m, years)
    assert functional_residual_capacity_l(1.80, "male", 40) == pytest.approx(2.34 * 1.80 + 0.009 * 40 - 1.09)
    assert functional_residual_capacity_l(1.65, "female", 50) == pytest.approx(2.24 * 1.65 + 0.001 * 50 - 1.00)
    # 18-25 years: the plateau, 25 is used; above 70 not extrapolated
    assert functional_residual_capacity_l(1.80, "male", 19) == functional_residual_capacity_l(1.80, "male", 25)
    assert functional_residual_capacity_l(1.80, "male", 90) == functional_residual_capacity_l(1.80, "male", 70)
    # no age: 30 years; no gender: the mean of the two equations
    assert functional_residual_capacity_l(1.70, "male") == functional_residual_capacity_l(1.70, "male", 30)
    both = [functional_residual_capacity_l(1.70, g, 30) for g in ("male", "female")]
    assert functional_residual_capacity_l(1.70, None, 30) == pytest.approx(np.mean(both))
    assert both[0] > both[1]  # men's lungs are larger at the same stature
    for bad in (float("nan"), -3, 200):
        with pytest.raises(ValueError, match="implausible"):
            functional_residual_capacity_l(1.70, "male", bad)
    with pytest.raises(ValueError, match="implausible"):
        functional_residual_capacity_l(17.0, "male", 30)  # mm or cm given where m is expected


def test_living_mass_is_dempster_less_the_lung_air_at_trunk_density(pair):
    v, dead, alive = pair
    d = alive["density"]
    assert d["model"] == "living" and d["gender"] == "female" and d["age_years"] == 40
    stature = (v[:, 2].max() - v[:, 2].min()) / 1000
    assert d["stature_m"] == pytest.approx(stature, abs=1e-4)
    assert d["lung_air_l"] == pytest.approx(2.24 * stature + 0.001 * 40 - 1.00, abs=1e-4)
    lost = DEMPSTER_DENSITY_KG_M3["trunk"] * d["lung_air_l"] * 1e-3
    assert dead["mass_kg"] - alive["mass_kg"] == pytest.approx(lost, abs=2e-3)
    assert alive["volume_l"] == pytest.approx(dead["volume_l"], rel=1e-12)  # the same mesh, the same volume
    t0, t1 = dead["segments"]["trunk"], alive["segments"]["trunk"]
    assert t1["density_kg_m3"] < t0["density_kg_m3"] == DEMPSTER_DENSITY_KG_M3["trunk"]
    assert t1["com_mm"] == pytest.approx(t0["com_mm"], abs=1e-3)  # the air is spread over the trunk
    ratio = t1["mass_kg"] / t0["mass_kg"]
    np.testing.assert_allclose(t1["inertia_kg_m2"], np.asarray(t0["inertia_kg_m2"]) * ratio, rtol=1e-5, atol=1e-8)
    for s, e in dead["segments"].items():
        if s != "trunk":
            assert alive["segments"][s]["mass_kg"] == e["mass_kg"]
    # the whole body's COM moves down and away from the trunk: lighter trunk, same limbs
    assert alive["com_mm"] != dead["com_mm"]


def test_density_models_are_named_and_checked():
    assert density_model("Living ") == "living" and density_model("dempster") == "dempster"
    assert density_model("1050") == "1050" and density_model(1040.0) == "1040"
    assert segment_densities("living") == segment_densities("dempster")  # tissue; the trunk is lowered per body
    with pytest.raises(ValueError, match="'living', 'dempster'"):
        segment_densities("alive")
    assert DEFAULT_DENSITY in ("living", "dempster")


def test_the_api_and_cli_defaults_are_the_library_default():
    from bodyatlas.api.routes import bodies

    assert bodies.DEFAULT_DENSITY == DEFAULT_DENSITY


def test_cli_living_model_with_gender_and_age(template, tmp_path, capsys):
    ply = tmp_path / "t.ply"
    ply.write_bytes(export_mesh(template.vertices, template.faces, "ply"))
    assert main(["inertia", str(ply), "--json", "--density", "living", "--gender", "male", "--age", "45"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["density"]["model"] == "living" and out["density"]["gender"] == "male"
    assert out["density"]["lung_air_l"] == pytest.approx(2.34 * out["density"]["stature_m"] + 0.009 * 45 - 1.09,
                                                         abs=1e-3)
    assert main(["inertia", str(ply), "--density", "living"]) == 0
    assert "unknown (the mean of both equations)" in capsys.readouterr().out
    assert main(["inertia", str(ply), "--density", "living", "--age", "-4"]) == 2
    err = capsys.readouterr().err
    assert "implausible" in err and "Traceback" not in err
