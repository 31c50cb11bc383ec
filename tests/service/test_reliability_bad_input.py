"""The bad-input corpus: every file or table is refused with a reason (4xx, or a per-file /
per-row error inside an accepted upload, or a FAILURE with its message) — never a 500,
never a dead worker, and what was stored before is still there afterwards."""

import hashlib
import io
import struct
import zipfile

import numpy as np
import pytest
import trimesh

from .conftest import Services, _flush_redis, service_env

pytestmark = pytest.mark.service


def _ply(vertices: np.ndarray, faces: np.ndarray | None) -> bytes:
    mesh = trimesh.Trimesh(vertices, faces, process=False) if faces is not None else trimesh.PointCloud(vertices)
    return mesh.export(file_type="ply")


def _zip(entries: dict[str, bytes], compression=zipfile.ZIP_DEFLATED) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression) as z:
        for name, data in entries.items():
            z.writestr(name, data)
    return buf.getvalue()


def scan_corpus() -> dict[str, bytes]:
    box = trimesh.creation.box((400, 300, 1700))
    good_ply = box.export(file_type="ply")
    good_stl = box.export(file_type="stl")
    good_glb = trimesh.Scene(box).export(file_type="glb")
    nan = box.vertices.copy()
    nan[3] = np.nan
    inf = box.vertices.copy()
    inf[5] = np.inf
    rng = np.random.default_rng(0)
    return {
        "truncated.ply": good_ply[: len(good_ply) // 2],
        "truncated.stl": good_stl[:100],
        "truncated.glb": good_glb[:60],
        "malformed.obj": b"v 1 2\nv a b c\nf 1 2 99\n",
        "garbage.ply": rng.bytes(4096),
        "garbage.stl": rng.bytes(4096),
        "garbage.glb": b"glTF" + rng.bytes(200),
        "garbage.obj": rng.bytes(2048),
        "nan.ply": _ply(nan, box.faces),
        "inf.ply": _ply(inf, box.faces),
        "no_faces.obj": "".join(f"v {x} {y} {z}\n" for x, y, z in box.vertices).encode(),
        "a_box.stl": good_stl,  # a valid mesh, but not a human body
        "over_vertex_limit.ply": _ply(rng.normal(size=(60_000, 3)) * 300, None),
        "zip_bomb.zip": _zip({"bomb.ply": b"\0" * 40_000_000}),
        "traversal.zip": _zip({"../../escape.ply": good_ply, "/abs/escape2.ply": good_ply}),
        # text meshes cost 11-54x their size while parsed: over BODYATLAS_MAX_TEXT_MESH_MB they never reach the parser
        "ascii_over_text_limit.ply": trimesh.Trimesh(rng.normal(size=(40_000, 3)) * 300,
                                                     rng.integers(0, 40_000, size=(40_000, 3)),
                                                     process=False).export(file_type="ply", encoding="ascii"),
        "many_members.zip": _zip({f"m{i}.ply": good_ply for i in range(150)}),  # over 100 files in one upload
        "landmarks_bomb.zip": _zip({"x.landmarks.json": b" " * 30_000_000}),  # 30 MB of JSON in 30 kB
        "header_lies.ply": b"ply\nformat binary_little_endian 1.0\nelement vertex 999999999\nproperty float x\n"
                           b"property float y\nproperty float z\nend_header\n" + struct.pack("<3f", 1, 2, 3),
    }


CSV_CORPUS = {
    "wrong_columns.csv": (b"foo,bar\n1,2\n", "no measurement columns"),
    "wrong_unit.csv": (b"stature,chest_girth,unit\n170,90,furlong\n", "unknown unit"),
    "latin1.csv": ("stature,chest_girth,unit,name\n1700,900,mm,Jos\xe9\n".encode("latin-1"), "UTF-8"),
    "absurd.csv": (b"id,stature,chest_girth,waist_girth,unit\n1,-1700,900,800,mm\n2,4000,900,800,mm\n"
                   b"3,1700,5,800,mm\n4,1700,abc,800,mm\n5,1750,980,850,mm\n", "implausible"),
    "too_many_rows.csv": (b"stature,chest_girth,unit\n" + b"1700,900,mm\n" * 60, "more than 50 rows"),
}


@pytest.fixture(scope="module")
def strict_api(redis_url, tmp_path_factory):
    data = tmp_path_factory.mktemp("bad-input")
    _flush_redis()
    svc = Services(service_env(data, None, BODYATLAS_MAX_UPLOAD_MB=20, BODYATLAS_MAX_VERTICES=50_000,
                               BODYATLAS_MAX_ROWS=50, BODYATLAS_MAX_TEXT_MESH_MB=1), data)
    svc.start_api()
    svc.start_worker(concurrency=1)
    yield svc
    svc.stop()


def test_bad_scans_and_tables_are_refused_and_nothing_stored_is_lost(strict_api, tmp_path):
    svc = strict_api
    # Something stored before: a demo body and its mesh.
    queued = svc.ok("POST", "/bodies/demo", 202, body={"seed": 3})
    assert svc.wait_job(queued["job"]["id"], timeout=180)["state"] == "SUCCESS"
    body_id = queued["body"]["id"]
    before = hashlib.sha256(svc.ok("GET", f"/bodies/{body_id}/mesh.ply")).hexdigest()

    ds = svc.ok("POST", "/datasets", 201, body={"name": "bad scans", "kind": "scans"})
    corpus = scan_corpus()
    status, up = svc.upload(f"/datasets/{ds['id']}/scans", list(corpus.items()))
    assert status == 202, up
    outcome = {}
    for f in up["files"]:
        name = f["filename"]
        if not f["accepted"]:
            assert f["error"] and "Traceback" not in f["error"], f
            outcome[name] = "refused: " + f["error"]
            continue
        job = svc.wait_job(f["job_id"], timeout=300)
        outcome[name] = f"{job['state']}: {job['error'] or ''}"
        assert job["state"] == "FAILURE", f"{name} was accepted as a body: {job}"
        assert job["error"] and "Traceback" not in job["error"], job
    # one result per file, by its exact name (a zip's members as ZIP:MEMBER, a zip refused whole by its own name)
    members = {"zip_bomb.zip": ["bomb.ply"], "traversal.zip": ["../../escape.ply", "/abs/escape2.ply"],
               "landmarks_bomb.zip": ["x.landmarks.json"]}
    expected = {f"{n}:{m}" for n, ms in members.items() for m in ms} | (set(corpus) - set(members))
    assert set(outcome) == expected, (sorted(set(outcome) - expected), sorted(expected - set(outcome)))
    assert len(up["files"]) == len(expected)  # no file answered twice
    assert "over the 20 MB limit" in outcome["zip_bomb.zip:bomb.ply"], outcome
    assert "over the 1 MB limit for text meshes" in outcome["ascii_over_text_limit.ply"], outcome
    assert "at most 100" in outcome["many_members.zip"], outcome
    assert "over 1000 kB" in outcome["landmarks_bomb.zip:x.landmarks.json"], outcome
    print("\n".join(f"{k}: {v[:110]}" for k, v in sorted(outcome.items())))

    # Tables: a 4xx with a message, or per-row reasons inside an accepted upload.
    rows = svc.ok("POST", "/datasets", 201, body={"name": "bad rows", "kind": "measurements"})
    for name, (data, expected) in CSV_CORPUS.items():
        status, out = svc.call("POST", f"/datasets/{rows['id']}/measurements", data=data, ctype="text/csv")
        assert status < 500, (name, status, out)
        if status >= 400:
            assert out["detail"], (name, out)
        else:
            refused = [r for r in out["rows"] if not r["accepted"]]
            assert refused and all(r["reason"] for r in refused), (name, out)
        assert expected in str(out), (name, expected, out)
        print(name, status, (out.get("detail") if status >= 400 else [r["reason"] for r in out["rows"]
                                                                          if not r["accepted"]]))

    # The worker is alive and still does good work; what was stored is unchanged.
    again = svc.ok("POST", "/bodies/demo", 202, body={"seed": 4})
    assert svc.wait_job(again["job"]["id"], timeout=180)["state"] == "SUCCESS"
    assert all(w.poll() is None for w in svc.workers), "a worker died"
    assert hashlib.sha256(svc.ok("GET", f"/bodies/{body_id}/mesh.ply")).hexdigest() == before
    blob_root = svc.log_dir / "blobs"
    assert not (tmp_path.parent / "escape.ply").exists()
    assert all(blob_root in p.resolve().parents for p in blob_root.rglob("*")), "a blob escaped the blob folder"
