"""`bodyatlas inertia`, the MJCF export (loaded by MuJoCo itself) and the GLB extras payload."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bodyatlas.body.export import export_mesh
from bodyatlas.inertia.inertia import inertia_extras, to_mjcf
from bodyatlas.inertia.segments import SEGMENTS
from bodyatlas.cli import main


@pytest.fixture(scope="module")
def template_ply(template, tmp_path_factory):
    path = tmp_path_factory.mktemp("inertia") / "template.ply"
    path.write_bytes(export_mesh(template.vertices, template.faces, "ply"))
    return path


def test_cli_prints_json_and_writes_mjcf(template_ply, tmp_path, capsys):
    mjcf = tmp_path / "body.xml"
    assert main(["inertia", str(template_ply), "--json", "--mjcf", str(mjcf)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["segments"]) == set(SEGMENTS)
    assert 40 < out["mass_kg"] < 80
    assert out["mjcf"] == str(mjcf) and mjcf.read_text().startswith("<mujoco")


def test_cli_whole_body_density_scales_the_mass(template_ply, capsys):
    assert main(["inertia", str(template_ply), "--json", "--density", "1000"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["mass_kg"] == pytest.approx(out["volume_l"], rel=1e-6)  # 1000 kg/m^3: 1 kg per litre


def test_cli_bad_input_is_one_sentence_and_an_exit_code(template_ply, tmp_path, capsys):
    assert main(["inertia", str(tmp_path / "missing.ply")]) == 1
    assert "does not exist" in capsys.readouterr().err
    assert main(["inertia", str(template_ply), "--density", "1.05"]) == 2
    err = capsys.readouterr().err
    assert "implausible" in err and "Traceback" not in err
    small = tmp_path / "small.ply"
    import trimesh

    small.write_bytes(trimesh.creation.box().export(file_type="ply"))
    assert main(["inertia", str(small)]) == 1
    assert "template topology" in capsys.readouterr().err


def test_mjcf_loads_in_mujoco_with_the_same_masses_and_inertias(template):
    import mujoco  # a dev dependency (backend[dev]): missing it fails, it does not skip
    from bodyatlas.inertia.inertia import body_inertia

    inertia = body_inertia(template.vertices)
    model = mujoco.MjModel.from_xml_string(to_mjcf(template.vertices, inertia))
    assert model.nbody == len(SEGMENTS) + 1  # + world
    assert float(model.body_mass[1:].sum()) == pytest.approx(inertia["mass_kg"], rel=1e-5)
    for s in SEGMENTS:
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, s)
        assert model.body_mass[b] == pytest.approx(inertia["segments"][s]["mass_kg"], rel=1e-5)
        np.testing.assert_allclose(np.sort(model.body_inertia[b]), inertia["segments"][s]["principal_moments_kg_m2"],
                                   rtol=1e-4, atol=1e-9)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    # MuJoCo's whole-body COM (subtree of the root) equals ours
    np.testing.assert_allclose(data.subtree_com[1] * 1000.0, inertia["com_mm"], atol=0.05)


def test_glb_extras_round_trip_in_the_glb_frame(template):
    """The extras payload survives a GLB round trip as glTF mesh extras, in the GLB frame."""
    import io
    import struct

    import trimesh

    from bodyatlas.body.export import zup_mm_to_gltf
    from bodyatlas.inertia.inertia import body_inertia

    r = body_inertia(template.vertices)
    extras = inertia_extras(template.vertices, inertia=r)
    mesh = trimesh.Trimesh(zup_mm_to_gltf(template.vertices), template.faces, process=False)
    mesh.metadata.update(extras)
    glb = trimesh.Scene(mesh).export(file_type="glb")
    length = struct.unpack_from("<I", glb, 12)[0]
    tree = json.loads(glb[20:20 + length])
    got = tree["meshes"][0]["extras"]["bodyatlas_inertia"]
    assert got["mass_kg"] == pytest.approx(r["mass_kg"])
    # the COM in the GLB frame is the COM of the GLB's own vertices' body (Y up, metres)
    np.testing.assert_allclose(got["com_m"], zup_mm_to_gltf(np.asarray([r["com_mm"]]))[0], atol=1e-6)
    # tensors rotate with the frame: the vertical axis is Y in glTF, Z in the body frame
    assert got["inertia_kg_m2"][1][1] == pytest.approx(r["inertia_kg_m2"][2][2], rel=1e-6)
    loaded = trimesh.load(io.BytesIO(glb), file_type="glb", process=False)
    geom = next(iter(loaded.geometry.values()))
    assert "bodyatlas_inertia" in geom.metadata
