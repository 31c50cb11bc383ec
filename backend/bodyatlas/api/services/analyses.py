"""Analyses: queue a map + clusters + representatives of a dataset; show the result."""

from __future__ import annotations

from sqlalchemy.orm import Session

from bodyatlas.api.schemas import AnalysisCreate, AnalysisOut
from bodyatlas.api.services import Conflict, found
from bodyatlas.api.services.datasets import queue
from bodyatlas.api.services.uploads import queue_analysis_rows
from bodyatlas.manifold import registry
from bodyatlas.store.models import Analysis, Dataset, Job
from bodyatlas.store.repositories import AnalysisRepository, DatasetRepository, Tenant
from bodyatlas.errors import InputError


# The map parameters a request may set, with their bounds: what keeps one analysis within
# the task time limit on one process. Anything else (n_jobs, verbose, callbacks, metrics...)
# is refused. (kind, low, high) for numbers, a tuple of choices for words.
PARAM_BOUNDS: dict[str, tuple] = {
    "n_neighbors": (int, 2, 200),
    "perplexity": (float, 2.0, 100.0),
    "min_dist": (float, 0.0, 1.0),
    "early_exaggeration": (float, 1.0, 100.0),
    "learning_rate": (float, 1.0, 10_000.0),
    "max_iter": (int, 10, 2000),
    "n_init": (int, 1, 8),
    "n_cycles": (int, 1, 500),
    "steps_per_cycle": (int, 1, 100_000),
    "tol": (float, 1e-12, 1.0),
    "gamma": (float, 1e-12, 1e12),
    "epsilon": (float, 1e-12, 1e12),
    "alpha": (float, 0.0, 1.0),
    "t": (int, 1, 100),
    "degree": (int, 1, 5),
    "landmark_fraction": (float, 0.01, 1.0),
    "random_state": (int, 0, 2**31 - 1),
    "kernel": ("linear", "poly", "rbf", "sigmoid", "cosine"),
    "init": ("pca", "random", "classical_mds"),
}


def check_map_params(method: str, params: dict, accepted: set[str]) -> None:
    """ValueError unless every parameter is whitelisted, accepted by the method and within its bounds."""
    for name, value in params.items():
        bounds = PARAM_BOUNDS.get(name)
        if bounds is None or name not in accepted:
            allowed = sorted(n for n in PARAM_BOUNDS if n in accepted)
            raise InputError(f"{method} does not take the parameter {name!r} through the API: "
                             f"use {', '.join(allowed) or 'no parameters'}")
        if isinstance(bounds[0], str):
            if value not in bounds:
                raise InputError(f"{name} must be one of {', '.join(bounds)}, got {value!r}")
            continue
        kind, lo, hi = bounds
        if isinstance(value, bool) or not isinstance(value, (int, float)) or (kind is int and value != int(value)):
            raise InputError(f"{name} must be {'an integer' if kind is int else 'a number'}, got {value!r}")
        if not lo <= value <= hi:  # NaN fails this too
            raise InputError(f"{name} must be between {lo:g} and {hi:g}, got {value!r}")


def check_params(req: AnalysisCreate) -> None:
    if req.method not in registry.EMBEDDINGS:
        raise InputError(f"unknown map method {req.method!r}: use one of {', '.join(sorted(registry.EMBEDDINGS))}")
    accepted = set(registry.make_embedding(req.method, req.n_components).get_params())
    check_map_params(req.method, req.params, accepted)
    registry.make_embedding(req.method, req.n_components, **req.params)  # bad parameters: ValueError -> 422
    if req.cluster_method not in ("ward", "kmeans", "gmm"):
        raise InputError(f"unknown cluster method {req.cluster_method!r}: use ward, kmeans or gmm")


def create_analysis(s: Session, ds: Dataset, req: AnalysisCreate) -> Analysis:
    check_params(req)
    if DatasetRepository(s).body_counts(ds.id).get("SUCCESS", 0) == 0 and not any(
            k in DatasetRepository(s).body_counts(ds.id) for k in ("PENDING", "RUNNING")):
        raise Conflict(f"dataset {ds.id} has no bodies to analyse: upload scans or rows first")
    analysis_id, job_id = queue_analysis_rows(s, ds, req.model_dump())
    s.commit()
    queue([], (analysis_id, job_id))
    return analysis_out(s, AnalysisRepository(s).get(analysis_id))


def analysis_out(s: Session, a: Analysis) -> AnalysisOut:
    return AnalysisOut.of(a, s.get(Job, a.job_id) if a.job_id else None)


def get_analysis(s: Session, analysis_id: str, tenant: Tenant) -> Analysis:
    return found(AnalysisRepository(s).get_visible(analysis_id, tenant), "analysis", analysis_id)
