"""The population solver and the QDLDL factorisations against cold, independent solves.

The reference is scipy's own shift-invert Lanczos (SuperLU, one shift near 0, tol 1e-12),
a different factorisation and a different slicing than the solver under test.
"""

import numpy as np
import pytest
import scipy.sparse as sp
import trimesh

from bodyatlas.spectrum import PopulationSolver, batch_spectra, spectrum
from bodyatlas.spectrum import solver as solver_mod
from bodyatlas.spectrum.lbo import lbo_operator
from bodyatlas.spectrum.solver import factorize, reference_eigenvalues, zero_mode_count


def bodies(n: int, seed: int = 0):
    """Sphere meshes (642 vertices) stretched, bent and roughened differently: one topology."""
    base = trimesh.creation.icosphere(subdivisions=3)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        v = base.vertices * rng.uniform(0.6, 1.8, 3)
        v[:, 0] += 0.3 * rng.uniform(-1, 1) * v[:, 2] ** 2  # a bend no scaling gives
        v += 0.01 * rng.standard_normal(v.shape)
        out.append(v)
    return np.array(out), np.asarray(base.faces)


@pytest.mark.parametrize("mass", ["lumped", "consistent"])
def test_population_matches_cold_solves_to_1e8(mass):
    stack, faces = bodies(4)
    k = 70  # above 1.5 slices of 30: sliced, with shifts placed from the previous body
    ps = PopulationSolver(faces, "lbo", k, mass=mass, n_jobs=1)
    for v in stack:
        got = ps.solve(v)
        a, b = lbo_operator(v, faces, mass)
        n_zero = zero_mode_count(a)
        ref = reference_eigenvalues(a, b, k + n_zero)[n_zero:]
        assert got.n_components == n_zero == 1
        assert len(got.eigenvalues) == k
        rel = np.max(np.abs(got.eigenvalues - ref) / ref)
        assert rel < 1e-8, rel
    # every body after the first placed its slices from the previous spectrum
    assert ps.reference is not None and len(ps.reference) == k + 1


def test_symbolic_analysis_is_reused_across_shifts_and_bodies():
    pytest.importorskip("qdldl")
    stack, faces = bodies(2, seed=3)
    solver_mod._SYMBOLIC.clear()
    mats = []
    for v in stack:
        a, b = lbo_operator(v, faces, "consistent")
        mats += [a - s * b for s in (-0.01, 3.0, 11.0)]
    solvers = [factorize(m) for m in mats]
    assert len(solver_mod._SYMBOLIC) == 1  # one pattern: six matrices, one analysis
    assert all(s is solvers[0] for s in solvers)
    # the shared solver holds the last numeric factorisation, and solves it exactly
    rhs = np.linspace(-1, 1, mats[-1].shape[0])
    x = solvers[-1].solve(rhs)
    assert np.abs(mats[-1] @ x - rhs).max() < 1e-9 * np.abs(x).max()


def test_factorize_falls_back_when_ldlt_without_pivoting_breaks_down():
    # a zero first pivot: LDLᵀ without pivoting cannot factorise it, LU with pivoting can
    m = sp.csc_matrix(np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 2.0], [0.0, 2.0, 1.0]]))
    rhs = np.array([1.0, 2.0, 3.0])
    x = factorize(m).solve(rhs)
    np.testing.assert_allclose(m @ x, rhs, atol=1e-12)


@pytest.mark.parametrize("n_jobs", [1, 2])  # in the process, and through the forked pool
def test_batch_spectra_equals_body_by_body_spectrum_and_reports_its_progress(n_jobs):
    stack, faces = bodies(4, seed=5)
    told = []
    batch = batch_spectra(stack, faces, "lbo", k=50, n_jobs=n_jobs, progress=lambda f, m: told.append((f, m)))
    for v, row in zip(stack, batch):
        single = spectrum(v, faces, "lbo", k=50, n_jobs=1).eigenvalues
        np.testing.assert_allclose(row, single, rtol=1e-9)
    # one call per body, increasing to 1, each after its body is solved
    assert [f for f, _ in told] == [0.25, 0.5, 0.75, 1.0]
    assert told[-1][1] == "4 of 4 bodies"


def test_population_refuses_a_body_of_another_size():
    stack, faces = bodies(1)
    ps = PopulationSolver(faces, "lbo", 10)
    ps.solve(stack[0])
    with pytest.raises(ValueError, match="vertices"):
        ps.solve(stack[0][:-1])


def test_worker_spectrum_stage_streams_bodies_through_one_population_solver(template):
    from bodyatlas.worker import tasks

    tasks._SPECTRUM_SOLVERS.clear()
    rng = np.random.default_rng(2)
    bodies_ = [template.vertices * s + rng.normal(0, 0.3, template.vertices.shape) for s in (1.0, 1.08)]
    outs = [tasks.spectrum_of(v, "lbo", 60) for v in bodies_]
    assert list(tasks._SPECTRUM_SOLVERS) == [("lbo", 60)]
    assert tasks._SPECTRUM_SOLVERS[("lbo", 60)].reference is not None  # the second body used the first's
    for v, out in zip(bodies_, outs):
        cold = spectrum(v, template.faces, "lbo", k=60, n_jobs=1)
        assert out["n_components"] == cold.n_components == 4
        np.testing.assert_allclose(out["eigenvalues"], cold.eigenvalues, rtol=1e-8)
        assert out["seconds"] > 0


class _Task:  # what run_stage reads of a Celery task
    max_retries = 0

    class request:
        retries = 0
        id = "t"


def test_service_spectrum_stage_records_the_solvers_per_body_seconds_in_the_jobs_timings(
        tmp_path, monkeypatch, template):
    import json

    from bodyatlas import settings as settings_mod
    from bodyatlas.store.db import upgrade
    from bodyatlas.store.models import Body, Job
    from bodyatlas.worker import tasks
    from bodyatlas.worker.context import blobs, store

    monkeypatch.setenv("BODYATLAS_DATA_DIR", str(tmp_path))
    monkeypatch.setenv("BODYATLAS_DEMO_ON_START", "false")
    monkeypatch.setenv("BODYATLAS_SPECTRUM_OPERATOR", "lbo")
    monkeypatch.setenv("BODYATLAS_SPECTRUM_K", "60")
    settings_mod.get_settings.cache_clear()
    tasks._SPECTRUM_SOLVERS.clear()
    try:
        upgrade(settings_mod.get_settings().resolved_database_url)
        rng = np.random.default_rng(4)
        for scale in (1.0, 1.06):  # two bodies through one worker process
            v = template.vertices * scale + rng.normal(0, 0.3, template.vertices.shape)
            with store() as s:
                body = Body(source="scan", state="RUNNING", stage="spectrum", input_key="0" * 64,
                            input_format="ply", mesh_key=tasks.store_mesh(v))
                s.add(body)
                s.flush()
                job = Job(kind="body_pipeline", body_id=body.id, state="STARTED", stage="spectrum")
                s.add(job)
                s.flush()
                body.job_id = job.id
                s.commit()
                body_id, job_id = body.id, job.id
            assert tasks.run_stage(_Task(), "spectrum", body_id, job_id, tasks._spectrum)["ok"] is True
            with store() as s:
                timings, key = s.get(Job, job_id).timings, s.get(Body, body_id).spectrum_key
            spec = json.loads(blobs().get(key))
            assert len(spec["eigenvalues"]) == 60 and spec["n_components"] == 4
            # the stage's time is the solver's plus reading the mesh and storing the result
            assert spec["seconds"] <= timings["spectrum"] <= 1.5 * spec["seconds"] + 1.0, (timings, spec["seconds"])
        # the second body was solved by the first body's solver (its spectrum placed the slices)
        assert list(tasks._SPECTRUM_SOLVERS) == [("lbo", 60)]
        assert len(tasks._SPECTRUM_SOLVERS[("lbo", 60)].reference) == 64
    finally:
        tasks._SPECTRUM_SOLVERS.clear()
        settings_mod.get_settings.cache_clear()
