"""The inertia endpoints on the real app and store: GET /bodies/{id}/inertia, /inertia.xml, /mesh.glb?inertia=true.

Bodies are stored as the worker stores them (a PLY blob in template topology, `mesh_key` on the
body row), here the template body itself, so no worker is needed.
"""

from __future__ import annotations

import io
import json
import time
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from fastapi.testclient import TestClient

from bodyatlas.body.export import export_mesh
from bodyatlas.inertia.segments import SEGMENTS

API = "/api/v1"


@pytest.fixture(scope="module")
def app_env(tmp_path_factory, template):
    """The real app on a temporary store, with bodies as the worker leaves them."""
    from bodyatlas import settings as settings_mod
    from bodyatlas.api.app import create_app
    from bodyatlas.store.blobs import FolderBlobStore
    from bodyatlas.store.db import session_factory
    from bodyatlas.store.repositories import BodyRepository

    data = tmp_path_factory.mktemp("inertia-api")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("BODYATLAS_DATA_DIR", str(data))
        mp.setenv("BODYATLAS_DEMO_ON_START", "false")
        settings_mod.get_settings.cache_clear()
        settings = settings_mod.get_settings()
        app = create_app(settings)
        blobs = FolderBlobStore(settings.resolved_blob_dir)
        s = session_factory(settings.resolved_database_url)()
        repo = BodyRepository(s)

        def stored_body(vertices, **fields):
            key = blobs.put(export_mesh(vertices, template.faces, "ply"))
            return repo.create(source="demo", state="SUCCESS", stage="done", mesh_key=key, **fields).id

        ids = {
            "body": stored_body(template.vertices),
            "woman": stored_body(template.vertices, gender="female"),
            # a body with no height: no joint plane separates anything
            "flat": stored_body(template.vertices * np.array([1.0, 1.0, 0.0])),
            "pending": repo.create(source="demo", state="PENDING").id,
        }
        s.close()
        with TestClient(app, base_url="http://127.0.0.1", client=("127.0.0.1", 50000)) as client:
            yield {"client": client, "ids": ids, "blob_root": settings.resolved_blob_dir}
        settings_mod.get_settings.cache_clear()


def _derived_files(blob_root):
    root = blob_root / "derived"
    return sorted(p for p in root.rglob("*") if p.is_file() and not p.name.startswith(".")) if root.exists() else []


def test_inertia_json_is_computed_once_then_served_from_the_blob_store(app_env):
    c, body = app_env["client"], app_env["ids"]["body"]
    before = _derived_files(app_env["blob_root"])
    t0 = time.perf_counter()
    r = c.get(f"{API}/bodies/{body}/inertia")
    first = time.perf_counter() - t0
    assert r.status_code == 200, r.text
    doc = r.json()
    assert doc["body_id"] == body and doc["unit"] == "mm"
    assert set(doc["segments"]) == set(SEGMENTS) and len(doc["segments"]) == 14
    masses = [seg["mass_kg"] for seg in doc["segments"].values()]
    assert sum(masses) == pytest.approx(doc["mass_kg"], rel=1e-5)
    assert sum(seg["mass_fraction"] for seg in doc["segments"].values()) == pytest.approx(1.0, abs=1e-4)
    assert 40 < doc["mass_kg"] < 90 and len(doc["com_mm"]) == 3
    assert "Dempster" in doc["density"]["source"]

    # one derived blob, keyed by mesh + density + segmentation version; the second answer is read from it
    cached = [p for p in _derived_files(app_env["blob_root"]) if p not in before]
    assert len(cached) == 1 and json.loads(cached[0].read_bytes())["mass_kg"] == doc["mass_kg"]
    t0 = time.perf_counter()
    again = c.get(f"{API}/bodies/{body}/inertia")
    second = time.perf_counter() - t0
    assert again.json() == doc
    print(f"inertia: first request {1000 * first:.0f} ms, cached {1000 * second:.0f} ms")
    # proof that it is the cache that answers: a marked copy of the blob comes back as is
    marked = json.loads(cached[0].read_bytes())
    original = cached[0].read_bytes()
    marked["mass_kg"] = -1.0
    cached[0].write_bytes(json.dumps(marked).encode())
    try:
        assert c.get(f"{API}/bodies/{body}/inertia").json()["mass_kg"] == -1.0
    finally:
        cached[0].write_bytes(original)


def test_a_new_segmentation_version_is_a_new_cache_key(app_env, monkeypatch):
    from bodyatlas.inertia import segments

    c, body = app_env["client"], app_env["ids"]["body"]
    assert c.get(f"{API}/bodies/{body}/inertia").status_code == 200
    n = len(_derived_files(app_env["blob_root"]))
    monkeypatch.setattr(segments, "SEGMENTATION_VERSION", segments.SEGMENTATION_VERSION + 1000)
    assert c.get(f"{API}/bodies/{body}/inertia").status_code == 200
    assert len(_derived_files(app_env["blob_root"])) == n + 1  # recomputed, not the old version's result


def test_one_whole_body_density_gives_mass_equal_density_times_volume(app_env):
    c, body = app_env["client"], app_env["ids"]["body"]
    doc = c.get(f"{API}/bodies/{body}/inertia", params={"density": "1000"}).json()
    assert all(seg["density_kg_m3"] == 1000.0 for seg in doc["segments"].values())
    assert doc["mass_kg"] == pytest.approx(1000.0 * doc["volume_l"] * 1e-3, rel=1e-6)  # kg/m^3 x m^3
    for seg in doc["segments"].values():
        assert seg["mass_kg"] == pytest.approx(seg["volume_l"], rel=1e-4, abs=2e-6)
    dempster = c.get(f"{API}/bodies/{body}/inertia", params={"density": "dempster"}).json()
    assert dempster["mass_kg"] > doc["mass_kg"]  # tissue is denser than water
    assert dempster["volume_l"] == pytest.approx(doc["volume_l"], rel=1e-9)


def test_lengths_follow_the_unit(app_env):
    c, body = app_env["client"], app_env["ids"]["body"]
    mm = c.get(f"{API}/bodies/{body}/inertia").json()
    cm = c.get(f"{API}/bodies/{body}/inertia", params={"unit": "cm"}).json()
    inch = c.get(f"{API}/bodies/{body}/inertia", params={"unit": "in"}).json()
    assert cm["unit"] == "cm" and "com_mm" not in cm
    assert cm["com_cm"] == pytest.approx([x / 10 for x in mm["com_mm"]], abs=1e-4)
    assert inch["com_in"] == pytest.approx([x / 25.4 for x in mm["com_mm"]], abs=1e-4)
    head_mm, head_cm = mm["segments"]["head"], cm["segments"]["head"]
    assert head_cm["frame"]["origin_cm"] == pytest.approx([x / 10 for x in head_mm["frame"]["origin_mm"]], abs=1e-4)
    assert head_cm["joint"]["centre_cm"] == pytest.approx([x / 10 for x in head_mm["joint"]["centre_mm"]], abs=1e-4)
    assert head_cm["mass_kg"] == head_mm["mass_kg"] and head_cm["inertia_kg_m2"] == head_mm["inertia_kg_m2"]


@pytest.mark.parametrize("density,words", [("abc", "density must be"), ("1.05", "implausible"),
                                           ("nan", "implausible"), ("-1000", "implausible")])
def test_a_bad_density_is_a_422_with_its_reason(app_env, density, words):
    c, body = app_env["client"], app_env["ids"]["body"]
    for path, params in (("inertia", {}), ("inertia.xml", {}), ("mesh.glb", {"inertia": "true"})):
        r = c.get(f"{API}/bodies/{body}/{path}", params={**params, "density": density})
        assert r.status_code == 422, (path, r.text)
        assert words in r.json()["detail"], (path, r.json())


def test_missing_body_no_mesh_and_unsegmentable_mesh_are_4xx_with_a_message(app_env):
    c, ids = app_env["client"], app_env["ids"]
    for path in ("inertia", "inertia.xml", "mesh.glb?inertia=true"):
        r = c.get(f"{API}/bodies/nobody/{path}")
        assert r.status_code == 404 and "no body" in r.json()["detail"]
        r = c.get(f"{API}/bodies/{ids['pending']}/{path}")
        assert r.status_code == 409 and "no mesh yet" in r.json()["detail"]
        r = c.get(f"{API}/bodies/{ids['flat']}/{path}")
        assert r.status_code == 422 and r.json()["detail"], (path, r.text)
    r = c.get(f"{API}/bodies/{ids['body']}/mesh.ply", params={"inertia": "true"})
    assert r.status_code == 422 and "GLB only" in r.json()["detail"]


def test_mjcf_parses_and_loads_in_mujoco_with_the_body_mass(app_env):
    import mujoco  # a dev dependency (backend[dev]): missing it fails, it does not skip

    c, body = app_env["client"], app_env["ids"]["body"]
    r = c.get(f"{API}/bodies/{body}/inertia.xml")
    assert r.status_code == 200, r.text
    assert r.headers["content-type"].startswith("application/xml")
    assert r.headers["content-disposition"].startswith("attachment;") and ".xml" in r.headers["content-disposition"]
    root = ET.fromstring(r.text)
    assert root.tag == "mujoco" and len(root.findall(".//body")) == 14
    mass = c.get(f"{API}/bodies/{body}/inertia").json()["mass_kg"]
    model = mujoco.MjModel.from_xml_string(r.text)
    assert model.nbody == 15  # the 14 segments + the world
    assert float(model.body_mass.sum()) == pytest.approx(mass, rel=1e-6)


def template_min_z():
    from bodyatlas.body.template import load_template

    t = load_template()
    return float(t.vertices[t.component_labels == 0, 2].min())


def test_glb_with_inertia_carries_it_in_the_scene_extras(app_env):
    import pygltflib

    c, body = app_env["client"], app_env["ids"]["body"]
    doc = c.get(f"{API}/bodies/{body}/inertia").json()
    plain = pygltflib.GLTF2.load_from_bytes(c.get(f"{API}/bodies/{body}/mesh.glb").content)
    assert "bodyatlas_inertia" not in (plain.scenes[0].extras or {})  # the viewer's GLB stays as it was
    r = c.get(f"{API}/bodies/{body}/mesh.glb", params={"inertia": "true"})
    assert r.status_code == 200 and r.headers["content-type"] == "model/gltf-binary"
    gltf = pygltflib.GLTF2.load_from_bytes(r.content)
    extras = gltf.scenes[gltf.scene].extras["bodyatlas_inertia"]
    assert len(extras["segments"]) == 14 and set(extras["segments"]) == set(SEGMENTS)
    assert extras["mass_kg"] == doc["mass_kg"]
    assert sum(seg["mass_kg"] for seg in extras["segments"].values()) == pytest.approx(extras["mass_kg"], rel=1e-5)
    ox, oy, oz = gltf.scenes[gltf.scene].extras["bodyatlas_export"]["origin_mm_zup"]  # feet on the floor
    x, y, z = np.subtract(doc["com_mm"], [ox, oy, oz])  # the GLB's frame: Y up, metres, from that origin
    assert extras["com_m"] == pytest.approx([x / 1000, z / 1000, -y / 1000], abs=1e-6)
    assert oz == pytest.approx(template_min_z(), abs=1e-3) and 0.8 < extras["com_m"][1] < 1.2  # the COM moved up
    # the same mesh as without inertia
    import trimesh

    with_extras = trimesh.load(io.BytesIO(r.content), file_type="glb", force="mesh", process=False)
    assert len(with_extras.vertices) == 13718


def test_measurement_loops_of_a_stored_body(app_env):
    """GET /bodies/{id}/measurement-loops: the four girths' tapes, each as long as the body's measurement."""
    from bodyatlas.body.measurements import measure

    c, ids = app_env["client"], app_env["ids"]
    r = c.get(f"{API}/bodies/{ids['body']}/measurement-loops")
    assert r.status_code == 200, r.text
    doc = r.json()
    assert doc["unit"] == "mm" and set(doc["loops"]) == {"chest_girth", "waist_girth", "hip_girth", "neck_girth"}
    from bodyatlas.body.template import load_template

    measured = measure(load_template().vertices.astype(float))
    for name, tape in doc["loops"].items():
        ring = np.array(tape["points"])
        perimeter = np.linalg.norm(ring - np.roll(ring, 1, axis=0), axis=1).sum()
        assert abs(perimeter - measured[name]) < 0.05 and abs(tape["length"] - measured[name]) < 0.01, name
    r = c.get(f"{API}/bodies/{ids['pending']}/measurement-loops")
    assert r.status_code == 409 and "no mesh yet" in r.json()["detail"]
    assert c.get(f"{API}/bodies/nosuch/measurement-loops").status_code == 404


def test_template_landmarks(app_env, template):
    """GET /template/landmarks: the ids the browser places the template's girths by (it asked and got a 404)."""
    from bodyatlas.body.landmarks import LANDMARKS

    r = app_env["client"].get(f"{API}/template/landmarks")
    assert r.status_code == 200
    got = r.json()["landmarks"]
    assert got == {k: int(v) for k, v in LANDMARKS.items()} and 0 <= got["omphalion"] < template.n_vertices


def test_living_density_uses_the_bodys_gender_and_has_its_own_cache_entry(app_env):
    c, ids = app_env["client"], app_env["ids"]
    dead = c.get(f"{API}/bodies/{ids['woman']}/inertia", params={"density": "dempster"}).json()
    before = _derived_files(app_env["blob_root"])
    r = c.get(f"{API}/bodies/{ids['woman']}/inertia", params={"density": "living"})
    assert r.status_code == 200, r.text
    alive = r.json()
    assert len(_derived_files(app_env["blob_root"])) == len(before) + 1  # not the Dempster entry
    d = alive["density"]
    assert d["model"] == "living" and d["gender"] == "female" and d["age_years"] == 30  # a body has no age
    assert d["lung_air_l"] == pytest.approx(2.24 * d["stature_m"] + 0.001 * 30 - 1.00, abs=1e-3)
    assert dead["mass_kg"] - alive["mass_kg"] == pytest.approx(1.030 * d["lung_air_l"], abs=2e-3)
    # the same mesh without a gender: the mean of the men's and women's equations, a larger FRC
    other = c.get(f"{API}/bodies/{ids['body']}/inertia", params={"density": "living"}).json()
    assert other["density"]["gender"] is None and other["density"]["lung_air_l"] > d["lung_air_l"]
    glb = c.get(f"{API}/bodies/{ids['woman']}/mesh.glb", params={"inertia": "true", "density": "living"})
    assert glb.status_code == 200 and b"bodyatlas_inertia" in glb.content
