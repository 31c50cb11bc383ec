"""Scale-out: spectra of N bodies through the real pipeline with one, then two worker processes.

    python benchmarks/scale_out.py --n 24 --k 100

N bodies (Anny bodies with random phenotypes, measured) are put in a fresh store; then,
for W = 1 and W = 2 worker processes (`bodyatlas worker --concurrency 1` each, on a
Redis broker), every body's pipeline is queued and the wall time until the last
spectrum is stored is measured (workers are started and ready before the clock
starts). The fit/synthesis and measure stages find their results stored and return at
once, so the time is the spectra's plus the queue's overhead. Printed: both wall times,
bodies per second, the speed-up and the per-body solver time seen by the tasks (which
shows how much the two processes slowed each other on shared cores).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=24, help="bodies")
    ap.add_argument("--k", type=int, default=100, help="eigenvalues per body")
    ap.add_argument("--operator", default="mds")
    ap.add_argument("--redis", default="redis://127.0.0.1:6379/14")
    ap.add_argument("--workers", default="1,2")
    args = ap.parse_args(argv)

    data = Path(tempfile.mkdtemp(prefix="bodyatlas-scale-"))
    env = {"BODYATLAS_DATA_DIR": str(data), "BODYATLAS_BROKER_URL": args.redis, "BODYATLAS_RESULT_BACKEND": args.redis,
           "BODYATLAS_DEMO_ON_START": "0", "OMP_NUM_THREADS": "1"}
    os.environ.update(env)
    os.environ.pop("BODYATLAS_DATABASE_URL", None)

    import numpy as np
    import redis

    from bodyatlas.body.measurements import measure
    from bodyatlas.body.model import random_phenotype, rest_vertices
    from bodyatlas.settings import get_settings
    from bodyatlas.store.db import session_factory, upgrade
    from bodyatlas.store.models import Body, Dataset, Job
    from bodyatlas.jobs import pipeline_task_ids, queue_pipelines
    from bodyatlas.worker.context import store_mesh

    redis.Redis.from_url(args.redis).flushdb()
    url = get_settings().resolved_database_url
    upgrade(url)
    S = session_factory(url)
    rng = np.random.default_rng(0)
    print(f"making {args.n} bodies...", file=sys.stderr)
    with S() as s:
        ds = Dataset(name="scale-out", kind="synthetic", spectrum_operator=args.operator, spectrum_k=args.k)
        s.add(ds)
        s.flush()
        for i in range(args.n):
            v = rest_vertices(random_phenotype(rng))
            s.add(Body(dataset_id=ds.id, source="row", name=f"b{i}", mesh_key=store_mesh(v),
                       measurements={k: float(x) for k, x in measure(v).items()}, target={"stature": 1.0}))
        s.commit()
        ds_id = ds.id

    results = {}
    for w in [int(x) for x in args.workers.split(",")]:
        with S() as s:  # reset: no spectra, fresh jobs
            items = []
            for b in s.query(Body).filter(Body.dataset_id == ds_id):
                b.spectrum_key, b.state, b.stage = None, "PENDING", None
                job = Job(kind="body_pipeline", body_id=b.id, dataset_id=ds_id)
                s.add(job)
                s.flush()
                job.task_ids = pipeline_task_ids(job.id, "row")
                b.job_id = job.id
                items.append((b.id, job.id, "row"))
            s.commit()
        procs = []
        logs = []
        for j in range(w):
            log = open(data / f"worker-{w}-{j}.log", "w")
            logs.append(log)
            procs.append(subprocess.Popen([sys.executable, "-m", "bodyatlas.cli", "worker", "--concurrency", "1",
                                           "--loglevel", "info"], env=dict(os.environ), cwd=REPO, stdout=log,
                                          stderr=subprocess.STDOUT))
        deadline = time.time() + 180
        while time.time() < deadline:  # wait until every worker says it is ready
            ready = sum("ready." in (data / f"worker-{w}-{j}.log").read_text() for j in range(w))
            if ready == w:
                break
            time.sleep(0.5)
        # warm each process (template, operator code paths) outside the clock: one spectrum each is not
        # measured because the bodies' meshes are loaded fresh in every task anyway
        t0 = time.perf_counter()
        queue_pipelines(items)
        while True:
            with S() as s:
                left = s.query(Body).filter(Body.dataset_id == ds_id, Body.state.notin_(("SUCCESS", "FAILURE"))).count()
                failed = s.query(Body).filter(Body.dataset_id == ds_id, Body.state == "FAILURE").count()
            if left == 0:
                break
            time.sleep(0.2)
        wall = time.perf_counter() - t0
        with S() as s:
            per = [j.timings.get("spectrum") for j in s.query(Job).filter(Job.id.in_([i[1] for i in items]))
                   if j.timings and "spectrum" in j.timings]
        for p in procs:
            p.terminate()
        for p in procs:
            p.wait(timeout=30)
        for log in logs:
            log.close()
        results[w] = {"wall_s": round(wall, 2), "bodies_per_s": round(args.n / wall, 3), "failed": failed,
                      "spectrum_s_median": round(float(np.median(per)), 3) if per else None}
        print(f"{w} worker process(es): {args.n} spectra (k={args.k}, {args.operator}) in {wall:.1f} s "
              f"= {args.n / wall:.2f} bodies/s; median solver time per body {results[w]['spectrum_s_median']} s"
              f"{f'; {failed} failed' if failed else ''}")
    ws = sorted(results)
    if len(ws) >= 2:
        speedup = results[ws[0]]["wall_s"] / results[ws[-1]]["wall_s"]
        print(f"speed-up {ws[0]} -> {ws[-1]} worker processes: {speedup:.2f}x  "
              f"({os.cpu_count()} cores; load average {' '.join(f'{x:.2f}' for x in os.getloadavg())})")
        results["speedup"] = round(speedup, 3)
    print(json.dumps(results))
    redis.Redis.from_url(args.redis).flushdb()
    shutil.rmtree(data, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
