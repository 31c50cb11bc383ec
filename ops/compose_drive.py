"""Drives the compose stack through its API (ops/compose_test.sh runs it; stdlib HTTP only).

    python ops/compose_drive.py pipeline --url URL --key TOKEN --state FILE   # upload, fit, analyse, chart
    python ops/compose_drive.py slow-job --url URL --key TOKEN --state FILE   # queue a fit to kill mid-way
    python ops/compose_drive.py wait-running|wait-dataset --url URL --key TOKEN --dataset ID
    python ops/compose_drive.py still-there --url URL --key TOKEN --state FILE  # after down + up

The measurement CSV is a few rows of ../shared/data/ansur2 written to a temporary file at run time
(the data never enters the repository). Exit 1 with a sentence when a step does not come out right.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
import tempfile
import time
import urllib.error
import urllib.request
import uuid
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
ANSUR = REPO.parent / "shared" / "data" / "ansur2"
DONE = ("SUCCESS", "FAILURE", "REVOKED", "CANCELLED")


class Api:
    def __init__(self, url: str, key: str):
        self.url, self.key = url.rstrip("/") + "/api/v1", key

    def call(self, method: str, path: str, body=None, data: bytes | None = None, ctype: str | None = None,
             want: int | tuple = (200, 201, 202), timeout: float = 120):
        headers = {"X-API-Key": self.key}
        if body is not None:
            data, ctype = json.dumps(body).encode(), "application/json"
        if ctype:
            headers["Content-Type"] = ctype
        req = urllib.request.Request(self.url + path, data=data, method=method, headers=headers)
        try:
            with urllib.request.urlopen(req, timeout=timeout) as r:
                status, raw = r.status, r.read()
        except urllib.error.HTTPError as e:
            status, raw = e.code, e.read()
        want = (want,) if isinstance(want, int) else want
        if status not in want:
            sys.exit(f"compose-test: {method} {path} answered {status}: {raw[:400]!r}")
        return json.loads(raw) if raw and raw[:1] in b"[{" else raw

    def upload(self, path: str, files: list[tuple[str, bytes]]):
        boundary = uuid.uuid4().hex
        parts = [f'--{boundary}\r\nContent-Disposition: form-data; name="files"; filename="{n}"\r\n'
                 f"Content-Type: application/octet-stream\r\n\r\n".encode() + c + b"\r\n" for n, c in files]
        return self.call("POST", path, data=b"".join(parts) + f"--{boundary}--\r\n".encode(),
                         ctype=f"multipart/form-data; boundary={boundary}")

    def wait_job(self, job_id: str, timeout: float) -> dict:
        deadline, job = time.time() + timeout, {}
        while time.time() < deadline:
            job = self.call("GET", f"/jobs/{job_id}")
            if job["state"] in DONE:
                return job
            time.sleep(2)
        sys.exit(f"compose-test: job {job_id} not finished in {timeout:.0f} s: {job.get('state')} {job.get('stage')}")

    def wait_dataset(self, dataset_id: str, timeout: float) -> dict:
        deadline, ds = time.time() + timeout, {}
        while time.time() < deadline:
            ds = self.call("GET", f"/datasets/{dataset_id}")
            if ds["n_bodies"] and ds["progress"] >= 1.0:
                return ds
            time.sleep(3)
        sys.exit(f"compose-test: dataset {dataset_id} not finished in {timeout:.0f} s: {ds.get('bodies')}")


def ansur_rows_csv(n_per_sex: int, skip: int) -> Path:
    """A temporary ANSUR II CSV: n_per_sex rows of each sex, from row `skip` on (the header kept)."""
    fd, name = tempfile.mkstemp(prefix="compose-test-", suffix=".csv")
    with os.fdopen(fd, "w", newline="") as out:
        writer = None
        for sex in ("MALE", "FEMALE"):
            with open(ANSUR / f"ANSUR_II_{sex}_train.csv", newline="") as f:
                reader = csv.reader(f)
                header = next(reader)
                if writer is None:
                    writer = csv.writer(out)
                    writer.writerow(header)
                for i, row in enumerate(reader):
                    if i >= skip + n_per_sex:
                        break
                    if i >= skip:
                        writer.writerow(row)
    return Path(name)


def pipeline(api: Api, args) -> dict:
    t0 = time.time()
    ds = api.call("POST", "/datasets", {"name": "compose-test rows", "kind": "measurements", "spectrum_k": 20}, want=201)
    path = ansur_rows_csv(args.rows, skip=0)
    try:
        up = api.call("POST", f"/datasets/{ds['id']}/measurements", data=path.read_bytes(), ctype="text/csv")
    finally:
        path.unlink()
    accepted = [r for r in up["rows"] if r["accepted"]] if "rows" in up else up
    print(f"compose-test: {len(accepted)} ANSUR rows accepted", flush=True)
    done = api.wait_dataset(ds["id"], args.timeout)
    if done["bodies"].get("SUCCESS", 0) != done["n_bodies"]:
        sys.exit(f"compose-test: not every body SUCCESS: {done['bodies']}")
    t_rows = time.time() - t0
    state = {"datasets": [ds["id"]], "bodies": [], "blobs": []}
    bodies = api.call("GET", f"/datasets/{ds['id']}/bodies?limit=100")["items"]
    state["bodies"] += [b["id"] for b in bodies]
    if args.scan:
        t1 = time.time()
        sys.path.insert(0, str(REPO / "benchmarks"))
        from make_scans import make_scan  # noqa: PLC0415  (numpy, trimesh, anny: the host's venv)

        scan, _, meta = make_scan(26, n_vertices=20_000)
        sds = api.call("POST", "/datasets", {"name": "compose-test scan", "kind": "scans", "spectrum_k": 20}, want=201)
        up = api.upload(f"/datasets/{sds['id']}/scans", [
            ("person.ply", scan.export(file_type="ply")), ("person.landmarks.json", json.dumps(meta["landmarks"]).encode())])
        f = up["files"][0]
        job = api.wait_job(f["job_id"], args.timeout)
        if job["state"] != "SUCCESS":
            sys.exit(f"compose-test: the scan's job ended {job['state']}: {job.get('error')}")
        report = api.call("GET", f"/bodies/{f['body_id']}/report")
        chosen = report.get("orientation", {}).get("chosen_by")
        if chosen != "landmarks":
            sys.exit(f"compose-test: the scan was not oriented by its landmarks: {chosen}")
        state["datasets"].append(sds["id"])
        state["bodies"].append(f["body_id"])
        print(f"compose-test: scan with landmarks fitted in {time.time() - t1:.0f} s (oriented by {chosen})", flush=True)
    # blobs: each body's mesh (PLY bytes) and spectrum, compared byte for byte after down + up
    for b in state["bodies"]:
        mesh = api.call("GET", f"/bodies/{b}/mesh.ply")
        spectrum = api.call("GET", f"/bodies/{b}/spectrum")
        state["blobs"].append([len(mesh), hash_of(mesh), hash_of(json.dumps(spectrum, sort_keys=True).encode())])
    an = api.call("POST", f"/datasets/{ds['id']}/analyses",
                  {"method": "pca", "clusters": 2, "by_gender": False, "features": "measurements"}, want=202)
    deadline = time.time() + args.timeout
    while an["state"] not in DONE and time.time() < deadline:
        time.sleep(2)
        an = api.call("GET", f"/analyses/{an['id']}")
    if an["state"] != "SUCCESS" or len(an.get("points") or []) != len(bodies):
        sys.exit(f"compose-test: analysis {an['state']}, {len(an.get('points') or [])} points for {len(bodies)} bodies")
    chart = api.call("POST", "/size-charts/brand-b/evaluate", {"dataset_id": ds["id"]})
    print(f"compose-test: analysis {an['id']} SUCCESS ({len(an['points'])} points, {len(an['clusters'])} clusters); "
          f"brand-b evaluated: {json.dumps(chart)[:160]}", flush=True)
    state["analysis"] = an["id"]
    print(f"compose-test: rows pipeline {t_rows:.0f} s, whole pipeline {time.time() - t0:.0f} s", flush=True)
    return state


def hash_of(data: bytes) -> str:
    import hashlib  # noqa: PLC0415

    return hashlib.sha256(data).hexdigest()


def slow_job(api: Api, args) -> dict:
    """A batch of rows for the heavy worker: long enough to be killed mid-fit."""
    ds = api.call("POST", "/datasets", {"name": "compose-test kill", "kind": "measurements", "spectrum_k": 20}, want=201)
    path = ansur_rows_csv(args.rows, skip=100)
    try:
        api.call("POST", f"/datasets/{ds['id']}/measurements", data=path.read_bytes(), ctype="text/csv")
    finally:
        path.unlink()
    return {"dataset": ds["id"]}


def still_there(api: Api, state: dict) -> None:
    for d in state["datasets"]:
        ds = api.call("GET", f"/datasets/{d}")
        if ds["bodies"].get("SUCCESS", 0) != ds["n_bodies"]:
            sys.exit(f"compose-test: after down + up dataset {d} has {ds['bodies']}")
    for b, (n, mesh_hash, spectrum_hash) in zip(state["bodies"], state["blobs"]):
        mesh = api.call("GET", f"/bodies/{b}/mesh.ply")
        spectrum = json.dumps(api.call("GET", f"/bodies/{b}/spectrum"), sort_keys=True).encode()
        if hash_of(mesh) != mesh_hash or hash_of(spectrum) != spectrum_hash:
            sys.exit(f"compose-test: body {b}'s mesh or spectrum changed after down + up")
    an = api.call("GET", f"/analyses/{state['analysis']}")
    if an["state"] != "SUCCESS":
        sys.exit(f"compose-test: analysis {state['analysis']} is {an['state']} after down + up")
    print(f"compose-test: after down + up: {len(state['datasets'])} datasets, {len(state['bodies'])} bodies, "
          f"their meshes and spectra byte for byte, the analysis: all there", flush=True)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("step", choices=["pipeline", "slow-job", "wait-running", "wait-dataset", "still-there"])
    p.add_argument("--url", required=True)
    p.add_argument("--key", required=True)
    p.add_argument("--state", type=Path)
    p.add_argument("--dataset")
    p.add_argument("--rows", type=int, default=3, help="ANSUR rows per sex")
    p.add_argument("--scan", action="store_true", help="also a scan with its landmarks (make_scans.py)")
    p.add_argument("--timeout", type=float, default=1200)
    args = p.parse_args(argv)
    api = Api(args.url, args.key)
    if args.step == "pipeline":
        args.state.write_text(json.dumps(pipeline(api, args)))
    elif args.step == "slow-job":
        args.state.write_text(json.dumps(slow_job(api, args)))
    elif args.step == "wait-running":  # a job of the dataset has started (STARTED): the worker is mid-task
        deadline = time.time() + args.timeout
        while time.time() < deadline:
            jobs = api.call("GET", f"/jobs?dataset_id={args.dataset}&state=STARTED")["items"]
            if jobs:
                print(f"compose-test: job {jobs[0]['id']} STARTED ({jobs[0].get('stage')})", flush=True)
                return 0
            time.sleep(1)
        sys.exit(f"compose-test: no job of dataset {args.dataset} started in {args.timeout:.0f} s")
    elif args.step == "wait-dataset":
        ds = api.wait_dataset(args.dataset, args.timeout)
        if ds["bodies"].get("SUCCESS", 0) != ds["n_bodies"]:
            sys.exit(f"compose-test: dataset {args.dataset} ended {ds['bodies']}")
        jobs = api.call("GET", f"/datasets/{args.dataset}/jobs?limit=100")["items"]
        attempts = max(j.get("attempts") or 0 for j in jobs)
        # attempts count Celery retries (rows waiting for their batch retry), not redeliveries: the script reads
        # the worker's log for those
        print(f"compose-test: dataset {args.dataset}: {ds['bodies']}, most attempts of a job {attempts}", flush=True)
    else:
        still_there(api, json.loads(args.state.read_text()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
