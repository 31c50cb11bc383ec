"""The size-chart tasks over a dataset's measurements: optimise a chart, the coverage-sizes curve, the fit
model of each size (its people's vertex-mean body, stored and measured, and their medoid)."""

from __future__ import annotations

import time

import numpy as np

from bodyatlas.body.measurements import measure
from bodyatlas.jobs import curve_population, measured_population, meshed_population
from bodyatlas.sizing.grading import inside_ranges, size_fit_models
from bodyatlas.sizing.io import chart_from_dict
from bodyatlas.sizing.curve import coverage_curve
from bodyatlas.sizing.optimize import optimize_chart as optimise
from bodyatlas.store.models import Body, SizeChartRow
from bodyatlas.store.repositories import BodyRepository, JobRepository
from bodyatlas.units import MM_PER_UNIT
from bodyatlas.worker.app import celery_app
from bodyatlas.worker.context import body_vertices, jsonable, store, store_mesh
from bodyatlas.worker.tasks.base import BodyAtlasTask, run_dataset_job

CURVE_HOLDOUT = 0.3


@celery_app.task(name="bodyatlas.light.optimize_chart", base=BodyAtlasTask, bind=True, stage="optimize")
def optimize_chart(self, job_id: str, request: dict) -> dict:
    """Optimise a size chart on a dataset's measurements and store it (idempotent: one chart per job)."""
    return run_dataset_job(self, job_id, "optimize", _optimize, request)


@celery_app.task(name="bodyatlas.light.size_curve", base=BodyAtlasTask, bind=True, stage="curve")
def size_curve(self, job_id: str, request: dict) -> dict:
    """The coverage-sizes curve K = 1 .. max_sizes on a dataset; its rows go in the job's result."""
    return run_dataset_job(self, job_id, "curve", _size_curve, request)


def _size_curve(task, job, job_id: str, request: dict) -> dict:
    with store() as s:
        ids, X, weights = curve_population(s, request)  # weights: the target market's, or None
    f = MM_PER_UNIT[request["unit"]]
    k_max = int(request["max_sizes"])
    job.progress(0.1, f"1 to {k_max} sizes over {len(ids)} people")
    t0 = time.perf_counter()
    # the certified bound takes a minute or more per K (its LP and integer programme): it belongs in reports (`bodyatlas chart curve --bound-up-to`)
    rows = coverage_curve(X, [w * f for w in request["width"]], sizes=range(1, k_max + 1),
                          holdout=CURVE_HOLDOUT, bound_up_to=0, weights=weights,
                          progress=lambda frac, msg: job.progress(0.1 + 0.85 * frac, msg))
    seconds = time.perf_counter() - t0
    result = {"dims": request["dims"], "width": request["width"], "unit": request["unit"],
              "gender": request.get("gender"), "n": len(ids), "holdout": CURVE_HOLDOUT, "rows": rows,
              "market": request.get("market")}
    with store() as s:
        JobRepository(s).add_timing(job_id, "curve", seconds)
        JobRepository(s).update(job_id, state="SUCCESS", progress=1.0, stage="done", message="done",
                                result=jsonable(result))
    return {"job_id": job_id, "ok": True}


def _optimize(task, job, job_id: str, request: dict) -> dict:
    with store() as s:
        ids, X, _genders = measured_population(s, request["dataset_id"], request["dims"], request.get("gender"))
    job.progress(0.2, f"placing {request['sizes']} sizes over {len(ids)} people")
    t0 = time.perf_counter()
    chart = optimise(X, request["dims"], request["width"], unit=request["unit"], n_sizes=request["sizes"],
                     ids=ids, name=request.get("name") or "optimised",
                     progress=lambda frac, msg: job.progress(0.2 + 0.75 * frac, msg))
    seconds = time.perf_counter() - t0
    spec = chart.to_dict()
    with store() as s:
        row = SizeChartRow(id=job_id, name=spec["name"], spec=spec, dataset_id=request["dataset_id"])
        if s.get(SizeChartRow, job_id) is None:
            s.add(row)
            s.commit()
        JobRepository(s).add_timing(job_id, "optimize", seconds)
        JobRepository(s).update(job_id, state="SUCCESS", progress=1.0, stage="done", message="done",
                                chart_id=job_id, result={"chart_id": job_id, "n": len(ids)})
    return {"chart_id": job_id}


@celery_app.task(name="bodyatlas.heavy.fit_models", base=BodyAtlasTask, bind=True, stage="fit_models")
def fit_models(self, job_id: str, request: dict) -> dict:
    """The fit model of each size of a chart on a dataset: stored as representative bodies; rows in the job's result."""
    return run_dataset_job(self, job_id, "fit_models", _fit_models, request)


def _fit_models(task, job, job_id: str, request: dict) -> dict:
    chart = chart_from_dict(request["chart"])
    strict = bool(request.get("strict"))
    with store() as s:
        bodies, X = meshed_population(s, request["dataset_id"], chart.dims, request.get("gender"))
    n, told = len(bodies), [0.0]

    def averaging(fraction: float, message: str) -> None:
        if fraction - told[0] >= 0.02 or fraction == 1.0:  # a store write every 2 %, not every body
            told[0] = fraction
            job.progress(0.1 + 0.7 * fraction, f"averaging the bodies of each size: {message}")

    job.progress(0.1, f"{chart.name}: {n} bodies with a mesh")
    t0 = time.perf_counter()
    reps = size_fit_models(chart, X, lambda i: body_vertices(bodies[i]), ids=[b.id for b in bodies],
                           progress=averaging, strict=strict)
    job.progress(0.85, "measuring the fit models")
    sizes, new_bodies = [], []
    for k, size in enumerate(chart.sizes):
        rep = reps.get(size.label)
        row = {"label": size.label, "ranges": {d: list(size.ranges[d]) for d in chart.dims},
               "n": 0 if rep is None else len(rep["members"])}
        if rep is not None:
            measured = {m: round(float(v), 2) for m, v in measure(rep["average"]).items()}
            members = [bodies[i] for i in rep["members"]]
            medoid = bodies[rep["medoid"]]
            body = Body(dataset_id=request["dataset_id"], source="representative", parent_id=job_id,
                        name=f"{chart.name} size {size.label}", state="SUCCESS", stage="done",
                        gender=request.get("gender"), mesh_key=store_mesh(rep["average"]), measurements=measured)
            new_bodies.append(body)
            common = [m for m in measured if all(m in (b.measurements or {}) for b in members)]
            row.update(body=body, medoid_body_id=medoid.id, measurements=measured,
                       medoid_measurements={m: round(float(v), 2) for m, v in (medoid.measurements or {}).items()},
                       members_mean={m: round(float(np.mean([b.measurements[m] for b in members])), 2) for m in common},
                       inside=inside_ranges(chart, size.label, measured, strict),
                       body_ids=[b.id for b in members])
        sizes.append(row)
    seconds = time.perf_counter() - t0
    with store() as s:  # one short write: idempotent on a rerun of the job
        BodyRepository(s).delete_representatives(request["dataset_id"], job_id)
        s.add_all(new_bodies)
        s.commit()
    for row in sizes:
        if "body" in row:
            row["representative_body_id"] = row.pop("body").id
    result = {"chart_id": request["chart_id"], "chart": chart.name, "dataset_id": request["dataset_id"],
              "unit": chart.unit, "dims": chart.dims, "rule": "strict" if strict else "allowance",
              "gender": request.get("gender"), "n_bodies": n,
              "n_fitted": int(sum(r["n"] for r in sizes)), "sizes": sizes}
    with store() as s:
        JobRepository(s).add_timing(job_id, "fit_models", seconds)
        JobRepository(s).update(job_id, state="SUCCESS", progress=1.0, stage="done", message="done",
                                result=jsonable(result))
    return {"job_id": job_id, "ok": True}
