"""Body exports load right in Blender, CLO/Browzwear and Unity (issue 23).

Every file is reloaded with a third-party reader (trimesh for OBJ/PLY, pygltflib for
GLB) and the frame is checked against the template's own geometry, not against the
export code: the top of the skull and the sole are template vertices found here by
argmax/argmin of the stored Z-up coordinates, stature comes from their distance.
"""

from __future__ import annotations

import io

import numpy as np
import pytest

from bodyatlas.body.export import EXPORT_PRESETS, export_mesh, export_options

N_SKIN = 13348
MM = {"m": 1000.0, "cm": 10.0, "mm": 1.0}


def _reload(data: bytes, fmt: str):
    """(vertices, normals or None, faces) as a third-party reader sees the file."""
    import trimesh

    if fmt == "glb":
        g = _gltf(data)
        prim = g.meshes[0].primitives[0]
        faces = _accessor(g, prim.indices).reshape(-1, 3)
        return _accessor(g, prim.attributes.POSITION), _accessor(g, prim.attributes.NORMAL), faces
    mesh = trimesh.load(io.BytesIO(data), file_type=fmt, process=False)
    has_normals = b"\nvn " in data if fmt == "obj" else b"property float nx" in data[:2000]
    normals = np.asarray(mesh.vertex_normals) if has_normals else None
    return np.asarray(mesh.vertices), normals, np.asarray(mesh.faces)


def _unit(d: np.ndarray) -> np.ndarray:
    return d / np.clip(np.linalg.norm(d, axis=1, keepdims=True), 1e-12, None)


def _gltf(data: bytes):
    import pygltflib

    return pygltflib.GLTF2.load_from_bytes(data)


def _accessor(g, index: int) -> np.ndarray:
    acc = g.accessors[index]
    view = g.bufferViews[acc.bufferView]
    dtype = {5126: np.float32, 5123: np.uint16, 5121: np.uint8}[acc.componentType]
    width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}[acc.type]
    return np.frombuffer(g.binary_blob(), dtype=dtype, count=acc.count * width,
                         offset=view.byteOffset).reshape(acc.count, width).squeeze()


CASES = [(p, f) for p in EXPORT_PRESETS for f in ("obj", "ply", "glb")] + [(None, f) for f in ("obj", "ply", "glb")]


@pytest.mark.parametrize("preset,fmt", CASES)
def test_export_conventions_survive_a_third_party_reader(template, preset, fmt):
    opts = export_options(fmt, preset)
    data = export_mesh(template.vertices, template.faces, fmt, options=opts)
    v, normals, faces = _reload(data, fmt)
    up = 1 if opts.up == "y" else 2
    top, sole = int(np.argmax(template.vertices[:, 2])), int(np.argmin(template.vertices[:, 2]))
    assert top < N_SKIN and sole < N_SKIN  # both on the skin: kept (same index) by skin_only
    assert len(v) == (N_SKIN if opts.skin_only else template.n_vertices)
    # the head is up, the sole down, and the up axis is the longest extent (stature)
    assert v[top, up] == pytest.approx(v[:, up].max()) and v[sole, up] == pytest.approx(v[:, up].min())
    assert np.ptp(v[:, up]) == pytest.approx(np.ptp(v, axis=0).max())
    stature_m = (v[top, up] - v[sole, up]) * MM[opts.unit] / 1000.0
    assert 1.5 < stature_m < 2.0
    skin = v[:N_SKIN]
    if opts.floor:
        assert skin[:, up].min() == pytest.approx(0.0, abs=1e-6)
        for h in {0, 1, 2} - {up}:  # horizontally centred on the body
            assert (skin[:, h].min() + skin[:, h].max()) / 2 == pytest.approx(0.0, abs=1e-4 * 1000 / MM[opts.unit])
    else:
        assert skin[:, up].min() < 0  # the body frame: origin near the hips
    if opts.up == "y":  # faces +Z, its left (.L bones, +X in the body frame) at +X
        nose = int(np.argmin(template.vertices[:N_SKIN, 1]))
        assert v[nose, 2] == pytest.approx(v[:, 2].max())
    if opts.normals or fmt == "glb":
        assert normals is not None and normals.shape == v.shape
        assert np.mean(np.sum(normals * _unit(v - v.mean(0)), axis=1)) > 0  # outward from the centroid
        # and from each body part's own centroid (vertices grouped by their dominant bone): limbs are thin
        part = template.skin_indices[np.arange(len(v)), np.argmax(template.skin_weights[:len(v)], axis=1)]
        centre = np.stack([np.bincount(part, v[:, k]) / np.maximum(np.bincount(part), 1) for k in range(3)], 1)
        assert np.mean(np.sum(normals * _unit(v - centre[part]), axis=1)) > 0.5
    else:
        assert normals is None
    assert faces.max() < len(v)
    if opts.skin_only:  # only the skin's faces, in template indices
        skin_faces = template.faces[(template.faces < N_SKIN).all(axis=1)]
        assert len(faces) == len(skin_faces) and np.array_equal(np.sort(faces, 1), np.sort(skin_faces, 1))


def test_default_ply_and_obj_are_the_stored_frame_and_the_glb_stands_on_the_floor(template):
    for fmt in ("ply", "obj"):
        v, normals, _ = _reload(export_mesh(template.vertices, template.faces, fmt), fmt)
        np.testing.assert_allclose(v, template.vertices, atol=1e-4)  # Z up, mm, vertex order kept
    v, _, _ = _reload(export_mesh(template.vertices, template.faces, "glb"), "glb")
    assert v[:N_SKIN, 1].min() == pytest.approx(0.0, abs=1e-6) and len(v) == template.n_vertices


def _blender_import(v: np.ndarray, fmt: str) -> np.ndarray:
    """Where Blender's importers put a file's points with their default axes (Blender is Z up).

    OBJ (wm.obj_import: forward -Z, up Y) and glTF (Y up by spec): (x, y, z) -> (x, -z, y);
    PLY (wm.ply_import: forward Y, up Z): unchanged.
    """
    return v if fmt == "ply" else np.column_stack([v[:, 0], -v[:, 2], v[:, 1]])


def test_blender_preset_lands_the_same_in_blender_from_obj_ply_and_glb(template):
    placed = {}
    for fmt in ("obj", "ply", "glb"):
        v, _, _ = _reload(export_mesh(template.vertices, template.faces, fmt,
                                      options=export_options(fmt, "blender")), fmt)
        placed[fmt] = _blender_import(np.asarray(v, dtype=np.float64), fmt)
    np.testing.assert_allclose(placed["obj"], placed["ply"], atol=1e-6)
    np.testing.assert_allclose(placed["glb"], placed["ply"], atol=1e-6)
    b = placed["ply"]
    assert b[:, 2].min() == pytest.approx(0.0, abs=1e-6) and 1.5 < b[:, 2].max() < 2.0  # Z up, metres, on the floor
    nose = int(np.argmin(template.vertices[:N_SKIN, 1]))
    assert b[nose, 1] == pytest.approx(b[:, 1].min())  # faces -Y: Blender's front view sees the face


@pytest.mark.parametrize("skin_only", [False, True])
def test_glb_skeleton_and_skin_stay_valid_in_the_floor_frame(template, skin_only):
    opts = export_options("glb", skin_only=skin_only)
    g = _gltf(export_mesh(template.vertices, template.faces, "glb", options=opts))
    prim, skin = g.meshes[0].primitives[0], g.skins[0]
    n = N_SKIN if skin_only else template.n_vertices
    assert [g.nodes[j].name for j in skin.joints] == list(template.bone_labels)
    joints = np.concatenate([_accessor(g, prim.attributes.JOINTS_0), _accessor(g, prim.attributes.JOINTS_1)], 1)
    weights = np.concatenate([_accessor(g, prim.attributes.WEIGHTS_0), _accessor(g, prim.attributes.WEIGHTS_1)], 1)
    assert joints.shape == (n, 8) and joints.max() < len(skin.joints)
    np.testing.assert_allclose(weights.sum(1), 1.0, atol=1e-5)
    world = np.zeros((len(template.bone_labels), 3))  # joints' rest positions from the node tree
    for b, p in enumerate(template.bone_parents):
        world[b] = np.array(g.nodes[b].translation) + (world[p] if p >= 0 else 0)
    ibm = _accessor(g, skin.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)
    np.testing.assert_allclose(ibm[:, :3, :3] @ world[:, :, None] + ibm[:, :3, 3:], 0, atol=1e-5)  # bind = rest
    v = _accessor(g, prim.attributes.POSITION)
    hips = template.bone_labels.index("root")
    assert 0.7 < world[hips, 1] < 1.2 and abs(world[hips, 0]) < 0.05  # the skeleton moved with the mesh
    assert g.accessors[prim.attributes.POSITION].count == n and v[:, 1].min() == pytest.approx(0.0, abs=1e-6)
    mapping = g.scenes[g.scene].extras["humanoid_bone_map"]["unity"]
    assert mapping["Hips"] == "root" and set(mapping.values()) <= set(template.bone_labels)


UNITY_REQUIRED = ["Hips", "Spine", "Head"] + [f"{s}{b}" for s in ("Left", "Right") for b in (
    "UpperLeg", "LowerLeg", "Foot", "UpperArm", "LowerArm", "Hand")]
UNITY_PARENT = {"Spine": "Hips", "Chest": "Spine", "UpperChest": "Chest", "Neck": "UpperChest", "Head": "Neck",
                "UpperLeg": "Hips", "LowerLeg": "UpperLeg", "Foot": "LowerLeg", "Toes": "Foot",
                "Shoulder": "UpperChest", "UpperArm": "Shoulder", "LowerArm": "UpperArm", "Hand": "LowerArm",
                "Eye": "Head"}


def _unity_parent(name: str) -> str | None:
    side = next((s for s in ("Left", "Right") if name.startswith(s)), "")
    part = name[len(side):]
    for finger in ("Thumb", "Index", "Middle", "Ring", "Little"):
        if part.startswith(finger):
            step = {"Proximal": None, "Intermediate": "Proximal", "Distal": "Intermediate"}[part[len(finger):]]
            return f"{side}{finger}{step}" if step else f"{side}Hand"
    parent = UNITY_PARENT.get(part)
    return None if parent is None else (f"{side}{parent}" if parent not in _CENTRE else parent)


_CENTRE = {"Hips", "Spine", "Chest", "UpperChest", "Neck", "Head"}


def test_humanoid_map_names_real_bones_in_unitys_hierarchy_and_sides(template):
    from bodyatlas.body.humanoid import humanoid_bone_map

    m = humanoid_bone_map()
    unity, labels, parents = m["unity"], list(template.bone_labels), template.bone_parents
    assert set(UNITY_REQUIRED) <= set(unity) and len(set(unity.values())) == len(unity)
    assert sorted(m["mixamo"].values()) == sorted(unity.values())
    assert {"mixamorig:Hips", "mixamorig:LeftUpLeg", "mixamorig:RightHandPinky3"} <= set(m["mixamo"])

    def ancestors(b):
        out, p = set(), parents[b]
        while p >= 0:
            out.add(p)
            p = parents[p]
        return out

    for name, bone in unity.items():
        parent = _unity_parent(name)
        if parent is not None:
            assert labels.index(unity[parent]) in ancestors(labels.index(bone)), (name, bone, unity[parent])
        x = template.bone_heads[labels.index(bone), 0]  # the body frame's +X is the body's left
        if name.startswith("Left"):
            assert x > 0, name
        elif name.startswith("Right"):
            assert x < 0, name


@pytest.mark.parametrize("fmt,kw,message", [
    ("glb", {"up": "z"}, "glTF spec"), ("glb", {"unit": "mm"}, "glTF spec"), ("obj", {"unit": "in"}, "unknown unit"),
    ("ply", {"up": "x"}, "unknown up axis")])
def test_bad_export_options_are_refused_with_a_sentence(fmt, kw, message):
    with pytest.raises(ValueError, match=message):
        export_options(fmt, **kw)
    with pytest.raises(ValueError, match="unknown export preset"):
        export_options(fmt, "maya")


def test_skin_only_needs_template_topology():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    with pytest.raises(ValueError, match="template topology"):
        export_mesh(v, np.array([[0, 1, 2]]), "obj", options=export_options("obj", skin_only=True))


def test_mesh_routes_take_the_options_as_typed_query_params(app_with, template):
    from fastapi.testclient import TestClient

    from bodyatlas import settings as settings_mod
    from bodyatlas.store.blobs import FolderBlobStore
    from bodyatlas.store.db import session_factory
    from bodyatlas.store.repositories import BodyRepository

    app = app_with()
    settings = settings_mod.get_settings()
    stored = export_mesh(template.vertices, template.faces, "ply")
    s = session_factory(settings.resolved_database_url)()
    body = BodyRepository(s).create(source="demo", state="SUCCESS", stage="done",
                                    mesh_key=FolderBlobStore(settings.resolved_blob_dir).put(stored)).id
    s.close()
    with TestClient(app, base_url="http://127.0.0.1", client=("127.0.0.1", 50000)) as c:
        assert c.get(f"/api/v1/bodies/{body}/mesh.ply").content == stored  # the default is the stored file
        r = c.get(f"/api/v1/bodies/{body}/mesh.obj", params={"preset": "clo"})
        v, normals, _ = _reload(r.content, "obj")
        assert r.status_code == 200 and len(v) == N_SKIN and normals is not None
        assert v[:, 1].min() == pytest.approx(0) and 150 < v[:, 1].max() < 200  # Y up, cm, on the floor
        r = c.get("/api/v1/template/mesh.ply", params={"up": "y", "unit": "m", "floor": "true", "skin_only": "true"})
        v, _, _ = _reload(r.content, "ply")
        assert r.status_code == 200 and len(v) == N_SKIN and 1.5 < v[:, 1].max() < 2.0
        for path, params in ((f"/api/v1/bodies/{body}/mesh.glb", {"up": "z"}),
                             ("/api/v1/template/mesh.glb", {"unit": "cm"}),
                             ("/api/v1/template/mesh.obj", {"preset": "maya"})):
            r = c.get(path, params=params)
            assert r.status_code == 422, (path, params, r.status_code)
        assert "glTF spec" in c.get("/api/v1/template/mesh.glb", params={"up": "z"}).text
        assert c.get("/api/v1/template/mesh.stl", params={"preset": "unity"}).status_code == 404
        humanoid = c.get("/api/v1/template/humanoid").json()
        assert humanoid["unity"]["LeftUpperLeg"] == "upperleg01.L"
        spec = c.get("/openapi.json").json()
        params = {p["name"]: p for p in spec["paths"]["/api/v1/bodies/{body_id}/mesh.{fmt}"]["get"]["parameters"]}

        def enum(name):
            schema = params[name]["schema"]
            return next(o["enum"] for o in schema.get("anyOf", [schema]) if "enum" in o)

        assert enum("preset") == ["native", "blender", "clo", "unity"]
        assert enum("up") == ["y", "z"] and enum("unit") == ["m", "cm", "mm"]
        assert {"floor", "normals", "skin_only"} <= set(params)


def test_fit_cli_refuses_a_glb_frame_before_fitting(tmp_path, capsys):
    from bodyatlas.cli import main

    scan = tmp_path / "scan.obj"
    scan.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")  # a fit would fail with "1 triangle"
    assert main(["fit", str(scan), "--out", str(tmp_path / "body.glb"), "--up", "z"]) == 2
    err = capsys.readouterr().err
    assert "glTF spec" in err and "triangle" not in err and not (tmp_path / "body.glb").exists()
