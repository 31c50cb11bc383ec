"""Uploads are bounded before anything is decompressed or parsed: zip members, unpacked bytes,
landmark files, and text meshes (checked before a mesh reader sees them)."""

import asyncio
import io
import zipfile

import httpx
import numpy as np
import pytest
import trimesh

from bodyatlas.worker.meshcheck import check_scan_file, is_text_mesh


def _zip(entries: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in entries.items():
            z.writestr(name, data)
    return buf.getvalue()


def test_zips_are_refused_from_their_directory_before_any_member_is_read(app_with, monkeypatch, tmp_path):
    app = app_with(max_upload_files=20, max_upload_total_mb=5, max_upload_mb=4)
    opened = []
    real_open = zipfile.ZipFile.open

    def spy(self, name, *a, **kw):
        opened.append(getattr(name, "filename", name))
        return real_open(self, name, *a, **kw)

    many = _zip({f"s{i}.ply": b"ply\n" for i in range(50)})  # 50 members in a few kB
    huge = _zip({"a.ply": b"\0" * 3_000_000, "b.ply": b"\0" * 3_000_000})  # 6 MB unpacked, each under 4 MB
    lm_bomb = _zip({"scan.landmarks.json": b" " * 3_000_000})  # 3 MB of blanks in ~3 kB
    monkeypatch.setattr(zipfile.ZipFile, "open", spy)

    async def go():
        async with httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://127.0.0.1") as c:
            ds = (await c.post("/api/v1/datasets", json={"name": "z", "kind": "scans"})).json()["id"]
            r = await c.post(f"/api/v1/datasets/{ds}/scans",
                             files=[("files", ("many.zip", many)), ("files", ("huge.zip", huge)),
                                    ("files", ("lm.zip", lm_bomb))])
            assert r.status_code == 202, r.text
            errors = {f["filename"]: f["error"] for f in r.json()["files"]}
            assert "at most 20" in errors["many.zip"], errors
            assert "unpacks to 6 MB" in errors["huge.zip"], errors
            assert "over 1000 kB" in errors["lm.zip:scan.landmarks.json"], errors
            assert r.json()["accepted"] == 0
            too_many = [("files", (f"s{i}.ply", b"ply\n")) for i in range(21)]
            r = await c.post(f"/api/v1/datasets/{ds}/scans", files=too_many)
            assert r.status_code == 422 and "at most 20" in r.json()["detail"]
            assert (await c.get(f"/api/v1/datasets/{ds}")).json()["n_bodies"] == 0

    asyncio.run(go())
    assert opened == [], f"members were decompressed before the refusal: {opened}"
    blobs = tmp_path / "blobs"
    assert not blobs.exists() or not any(p.is_file() for p in blobs.rglob("*"))


def _write(tmp_path, name, data: bytes):
    p = tmp_path / name
    p.write_bytes(data.encode() if isinstance(data, str) else data)
    return p


def test_text_meshes_are_sized_and_counted_before_parsing(tmp_path):
    rng = np.random.default_rng(0)
    mesh = trimesh.Trimesh(rng.normal(size=(30_000, 3)) * 300, rng.integers(0, 30_000, size=(60_000, 3)),
                           process=False)
    ascii_ply = _write(tmp_path, "a.ply", mesh.export(file_type="ply", encoding="ascii"))
    binary_ply = _write(tmp_path, "b.ply", mesh.export(file_type="ply"))
    obj = _write(tmp_path, "c.obj", mesh.export(file_type="obj"))
    stl_bin = _write(tmp_path, "d.stl", mesh.export(file_type="stl"))
    stl_txt = _write(tmp_path, "e.stl", mesh.export(file_type="stl_ascii"))
    assert is_text_mesh(ascii_ply, "ply") and not is_text_mesh(binary_ply, "ply")
    assert is_text_mesh(obj, "obj") and is_text_mesh(stl_txt, "stl") and not is_text_mesh(stl_bin, "stl")
    size_mb = ascii_ply.stat().st_size / 1e6
    with pytest.raises(ValueError, match="text \\(PLY\\) mesh .* over the 0.5 MB limit"):
        check_scan_file(ascii_ply, "ply", max_vertices=10**6, max_text_mb=0.5)
    check_scan_file(ascii_ply, "ply", max_vertices=10**6, max_text_mb=size_mb + 1)  # under both limits
    check_scan_file(binary_ply, "ply", max_vertices=10**6, max_text_mb=0.5)  # binary: the text limit does not apply
    for path, fmt in ((ascii_ply, "ply"), (binary_ply, "ply"), (obj, "obj")):
        with pytest.raises(ValueError, match="30000 vertices, over the limit of 20000"):
            check_scan_file(path, fmt, max_vertices=20_000, max_text_mb=100)
    with pytest.raises(ValueError, match="text \\(STL\\)"):
        check_scan_file(stl_txt, "stl", max_vertices=10**6, max_text_mb=0.5)
    # a header that announces a billion vertices is refused from the header alone
    liar = _write(tmp_path, "liar.ply", b"ply\nformat ascii 1.0\nelement vertex 999999999\nproperty float x\n"
                                        b"property float y\nproperty float z\nend_header\n1 2 3\n")
    with pytest.raises(ValueError, match="999999999 vertices"):
        check_scan_file(liar, "ply", max_vertices=10**6, max_text_mb=16)
