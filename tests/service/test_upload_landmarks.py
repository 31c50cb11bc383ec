"""A scan uploaded with its NAME.landmarks.json is fitted with those landmarks; a wrong landmarks file for a
scan of the upload refuses the upload with a sentence (the scan is not silently fitted without them)."""

import numpy as np
import pytest

pytestmark = pytest.mark.service


def test_a_scan_with_its_landmarks_file_is_fitted_with_them(services):
    """NAME.ply + NAME.landmarks.json: the fit uses the landmarks (its report says which and how far off);
    a wrong landmarks file for a scan of the upload refuses the upload (422, a sentence), nothing queued."""
    import json
    import sys

    from .conftest import REPO

    sys.path.insert(0, str(REPO / "benchmarks"))
    from make_scans import make_scan  # noqa: PLC0415

    scan, _, meta = make_scan(21, n_vertices=20_000)
    ply = scan.export(file_type="ply")
    ds = services.ok("POST", "/datasets", 201, body={"name": "with landmarks", "kind": "scans"})
    status, up = services.upload(f"/datasets/{ds['id']}/scans", [
        ("person.ply", ply), ("person.landmarks.json", json.dumps(meta["landmarks"]).encode())])
    assert status == 202 and up["accepted"] == 1, up
    f = up["files"][0]
    job = services.wait_job(f["job_id"], timeout=400)
    assert job["state"] == "SUCCESS", (job["error"], job)
    report = services.ok("GET", f"/bodies/{f['body_id']}/report")
    assert report["orientation"]["chosen_by"] == "landmarks", report["orientation"]
    used = report["landmarks"]["per_landmark_mm"]
    assert set(used) == set(meta["landmarks"]) and len(used) >= 3
    # the given landmarks carry 3 mm noise: the fitted body passes near them
    assert np.median(list(used.values())) < 15, used

    for wrong, says in ((b'{"nose_tip": [0, 0, 0]}', "unknown landmark names"),
                        (b'{"top_of_head": [0, 0, "high"]}', "three finite numbers"),
                        (b"{not json", "not valid JSON")):
        status, out = services.upload(f"/datasets/{ds['id']}/scans",
                                      [("person.ply", ply), ("person.landmarks.json", wrong)])
        assert status == 422 and says in out["detail"] and "person" in out["detail"], (status, out)
    assert services.ok("GET", f"/datasets/{ds['id']}")["n_bodies"] == 1  # the refused uploads left nothing
