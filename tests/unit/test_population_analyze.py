"""`bodyatlas analyze` end to end on a small population folder of real Anny bodies (real spectra)."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest

from bodyatlas.cli import main

K = 12  # eigenvalues: enough to separate these bodies, small enough to keep the test short


@pytest.fixture(scope="module")
def population_dir(tmp_path_factory, template):
    import torch

    from bodyatlas.body.export import export_mesh
    from bodyatlas.body.template import anny_model

    rng = np.random.default_rng(7)
    n = 14
    gender = np.repeat([0.0, 1.0], n // 2)  # Anny: 0 = male, 1 = female
    phen = {"gender": torch.tensor(gender), "height": torch.tensor(rng.uniform(0.2, 0.8, n)),
            "weight": torch.tensor(rng.uniform(0.2, 0.8, n)), "age": torch.tensor(rng.uniform(0.5, 0.8, n))}
    with torch.no_grad():
        verts = anny_model("default")(phenotype_kwargs=phen)["rest_vertices"].cpu().numpy() * 1000.0
    d = tmp_path_factory.mktemp("pop")
    (d / "bodies").mkdir()
    bodies = []
    for i, v in enumerate(verts):
        (d / "bodies" / f"p{i:02d}.ply").write_bytes(export_mesh(v, template.faces, "ply"))
        bodies.append({"id": f"p{i:02d}", "gender": "male" if gender[i] == 0 else "female",
                       "mesh": f"bodies/p{i:02d}.ply", "target": {}, "achieved": {}})
    (d / "population.json").write_text(json.dumps({"bodies": bodies, "skipped": []}))
    return d


def test_analyze_writes_the_contract(population_dir, tmp_path, capsys, template):
    out = tmp_path / "a"
    code = main(["analyze", str(population_dir), "--embed", "sammon", "--clusters", "2", "--by-gender",
                 "--k", str(K), "--out", str(out), "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["n_bodies"] == 14
    doc = json.loads((out / "analysis.json").read_text())
    assert doc["method"] == "sammon" and doc["by_gender"] is True
    assert doc["params"]["k"] == K and doc["params"]["operator"] == "mds"
    assert set(doc["quality"]) == {"male", "female"}
    for q in doc["quality"].values():
        assert 0.5 < q["trustworthiness"] <= 1 and 0 <= q["sammon_stress"] < 0.5
    labels = {b["cluster"] for b in doc["bodies"]}
    assert labels == {"M1", "M2", "F1", "F2"}
    by_id = {b["id"]: b for b in doc["bodies"]}
    for b in doc["bodies"]:
        assert len(b["coords"]) == 2 and b["cluster"][0] == b["gender"][0].upper()
        assert 1200 < b["measurements"]["stature"] < 2300
    assert [c["label"] for c in doc["clusters"]] == ["M1", "M2", "F1", "F2"]
    assert sum(c["size"] for c in doc["clusters"]) == 14
    for prefix in "MF":
        chest = [c["mean"]["chest_girth"] for c in doc["clusters"] if c["label"][0] == prefix]
        assert chest == sorted(chest)  # labels ordered by mean chest girth
    for c in doc["clusters"]:
        assert (out / c["representative"]).stat().st_size > 100_000
        glb = (out / "representatives" / f"{c['label']}.glb").read_bytes()
        gltf = json.loads(glb[20:20 + struct.unpack("<I", glb[12:16])[0]])  # the GLB's JSON chunk
        assert len(gltf["skins"][0]["joints"]) == len(template.bone_labels)  # posable: skeleton and skin
        assert by_id[c["medoid"]]["cluster"] == c["label"]
        members = [b["measurements"]["stature"] for b in doc["bodies"] if b["cluster"] == c["label"]]
        assert min(members) - 5 <= c["representative_measurements"]["stature"] <= max(members) + 5
    for name in ("map.png", "measurements.png", "representatives.png", "cluster_sizes.md"):
        assert (out / name).stat().st_size > 0
    assert "| total | 7 | 7 |" in (out / "cluster_sizes.md").read_text()

    # a second run with another map reuses the cached spectra and keeps the same clusters
    again = tmp_path / "b"
    (again).mkdir()
    for f in out.glob("spectra-*.npz"):
        (again / f.name).write_bytes(f.read_bytes())
    assert main(["analyze", str(population_dir), "--embed", "pca", "--clusters", "2", "--by-gender", "--k", str(K),
                 "--no-glb", "--out", str(again)]) == 0
    doc2 = json.loads((again / "analysis.json").read_text())
    assert doc2["seconds"]["spectra"] < 1.0
    assert [b["cluster"] for b in doc2["bodies"]] == [b["cluster"] for b in doc["bodies"]]


def test_analyze_errors_are_one_sentence(tmp_path, capsys, population_dir):
    assert main(["analyze", str(tmp_path / "nowhere"), "--out", str(tmp_path / "x")]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("bodyatlas analyze:") and "does not exist" in err and "\n" not in err
    assert main(["analyze", str(population_dir), "--embed", "nosuch", "--out", str(tmp_path / "y")]) == 1
    assert "unknown map method" in capsys.readouterr().err
    assert main(["analyze", str(population_dir), "--clusters", "9", "--by-gender", "--out", str(tmp_path / "z")]) == 1
    assert "too few bodies" in capsys.readouterr().err


@pytest.mark.parametrize("by_gender", [True, False])
def test_the_cli_and_the_service_give_the_same_analysis(population_dir, tmp_path, monkeypatch, by_gender):
    """The same bodies, spectra and parameters: `bodyatlas analyze` and the worker's analysis agree body by body."""
    from bodyatlas import settings as settings_mod
    from bodyatlas.jobs import new_analysis_with_job
    from bodyatlas.store.models import Body
    from bodyatlas.store.repositories import DatasetRepository
    from bodyatlas.worker.analysis import analyse_dataset
    from bodyatlas.worker.context import blobs, store, store_mesh

    out = tmp_path / "cli"
    flags = ["--by-gender"] if by_gender else []
    assert main(["analyze", str(population_dir), "--embed", "sammon", "--clusters", "2", *flags,
                 "--k", str(K), "--no-glb", "--out", str(out)]) == 0
    doc = json.loads((out / "analysis.json").read_text())
    spectra = np.load(out / f"spectra-mds-{K}.npz")["spectra"]

    monkeypatch.setenv("BODYATLAS_DATA_DIR", str(tmp_path / "store"))
    settings_mod.get_settings.cache_clear()
    try:
        from bodyatlas.body.export import load_body_vertices
        from bodyatlas.body.template import load_template

        n_vertices = load_template().n_vertices
        index = json.loads((population_dir / "population.json").read_text())["bodies"]
        with store() as s:  # the CLI's bodies as finished bodies of a dataset, in the same order
            ds = DatasetRepository(s).create(name="same", kind="scans", spectrum_operator="mds", spectrum_k=K)
            ids = {}
            for i, (b, row) in enumerate(zip(index, doc["bodies"])):
                vertices = load_body_vertices((population_dir / b["mesh"]).read_bytes(), n_vertices)
                body = Body(dataset_id=ds.id, source="scan", name=row["id"], gender=row["gender"], state="SUCCESS",
                            mesh_key=store_mesh(vertices), measurements=row["measurements"],
                            spectrum_key=blobs().put(json.dumps({"eigenvalues": spectra[i].tolist()}).encode()))
                s.add(body)
                s.commit()  # one by one: created_at orders them as the CLI's list
                ids[body.id] = row["id"]
            analysis_id, _ = new_analysis_with_job(s, ds, {})
            s.commit()
            ds_id = ds.id
        seen = []
        result = analyse_dataset(ds_id, analysis_id, {"method": "sammon", "clusters": 2, "by_gender": by_gender,
                                                      "map_per_gender": by_gender, "features": "spectrum"},
                                 lambda f, m: seen.append(f))
    finally:
        settings_mod.get_settings.cache_clear()

    cli = {b["id"]: b for b in doc["bodies"]}
    assert [ids[p["body_id"]] for p in result["points"]] == [b["id"] for b in doc["bodies"]]
    for p in result["points"]:
        b = cli[ids[p["body_id"]]]
        assert p["cluster"] == b["cluster"]
        assert np.allclose([p["x"], p["y"]], b["coords"], atol=1e-5)
    assert [c["label"] for c in result["clusters"]] == [c["label"] for c in doc["clusters"]]
    for mine, theirs in zip(result["clusters"], doc["clusters"]):
        assert mine["size"] == theirs["size"]
        assert ids[mine["medoid_body_id"]] == theirs["medoid"]
        for name, value in theirs["representative_measurements"].items():
            assert abs(mine["measurements"][name] - value) < 0.01, name
    quality = result["quality"] if by_gender else {"all": result["quality"]}
    assert set(quality) == set(doc["quality"])
    for g, q in doc["quality"].items():
        assert quality[g] == pytest.approx(q, abs=1e-9)
    assert seen == sorted(seen) and 0.05 <= seen[0] and seen[-1] <= 0.95 + 1e-9  # the job's progress moves forward
