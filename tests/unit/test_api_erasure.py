"""A delete erases: DELETE /datasets/{id} removes the dataset's scans, meshes and spectra from the
blob store, except blobs another row still uses (the store is content-addressed)."""

import asyncio

import httpx
import pytest


@pytest.fixture()
def app(tmp_path, monkeypatch):
    from bodyatlas import settings as settings_mod
    from bodyatlas.api.app import create_app
    from bodyatlas.api.services import uploads

    monkeypatch.setenv("BODYATLAS_DATA_DIR", str(tmp_path))
    monkeypatch.setenv("BODYATLAS_DEMO_ON_START", "false")
    monkeypatch.setattr(uploads, "queue", lambda *a, **kw: None)  # no broker here: the rows are what matters
    settings_mod.get_settings.cache_clear()
    yield create_app()
    settings_mod.get_settings.cache_clear()


def _blob_files(root):
    return sorted(p.name for p in root.rglob("*") if p.is_file()) if root.exists() else []


def test_deleting_a_dataset_erases_its_blobs_but_not_shared_ones(app, tmp_path):
    from bodyatlas.store.blobs import FolderBlobStore
    from bodyatlas.store.derived import DerivedBlobs, derived_key
    from bodyatlas.store.models import Body
    from bodyatlas.worker.context import store

    blobs = FolderBlobStore(tmp_path / "blobs")
    shared_scan, own_scan = b"ply shared scan bytes", b"ply a scan only dataset A has"

    async def go():
        async with httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://127.0.0.1") as c:
            a = (await c.post("/api/v1/datasets", json={"name": "a", "kind": "scans"})).json()["id"]
            b = (await c.post("/api/v1/datasets", json={"name": "b", "kind": "scans"})).json()["id"]
            up_a = (await c.post(f"/api/v1/datasets/{a}/scans", files=[("files", ("x.ply", shared_scan)),
                                                                        ("files", ("y.ply", own_scan))])).json()
            up_b = (await c.post(f"/api/v1/datasets/{b}/scans", files=[("files", ("x.ply", shared_scan))])).json()
            assert up_a["accepted"] == 2 and up_b["accepted"] == 1
            # what the worker would have stored: a mesh and a spectrum per body of A
            with store() as s:
                for f in up_a["files"]:
                    body = s.get(Body, f["body_id"])
                    body.mesh_key = blobs.put(b"mesh of " + f["filename"].encode())
                    body.spectrum_key = blobs.put(b"spectrum of " + f["filename"].encode())
                s.commit()
                keys_a = {k for f in up_a["files"] for k in (s.get(Body, f["body_id"]).input_key,
                                                            s.get(Body, f["body_id"]).mesh_key,
                                                            s.get(Body, f["body_id"]).spectrum_key)}
            shared_key = blobs.put(shared_scan)
            assert all(blobs.exists(k) for k in keys_a) and len(keys_a) == 6
            derived = DerivedBlobs(blobs)  # what the API derived from a mesh (its inertia): erased with it
            mesh_a = blobs.put(b"mesh of y.ply")
            derived.put(mesh_a, derived_key("inertia", mesh_a), b'{"mass_kg": 70}')

            assert (await c.delete(f"/api/v1/datasets/{a}")).status_code == 204
            assert blobs.exists(shared_key), "a scan dataset B still uses was erased"
            assert [k for k in keys_a if blobs.exists(k)] == [shared_key]
            assert derived.get(mesh_a, derived_key("inertia", mesh_a)) is None
            r = await c.get(f"/api/v1/bodies/{up_b['files'][0]['body_id']}")
            assert r.status_code == 200
            assert (await c.delete(f"/api/v1/datasets/{b}")).status_code == 204
            assert not blobs.exists(shared_key)

    asyncio.run(go())
    assert _blob_files(tmp_path / "blobs") == []  # nothing of either dataset is left on disk (derived/ included)
