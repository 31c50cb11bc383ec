"""Shape enrichment on bodies of an Anny population: the waist grows by 50 mm, the stature stays."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

import independent_tape as tape  # noqa: E402  (no bodyatlas code: plane sections, convex hulls)

from bodyatlas.body.measurements import measure
from bodyatlas.body.model import PHENOTYPES, random_phenotype
from bodyatlas.population.enrichment import KEY_MEASUREMENTS, ShapeEnricher, enrich, local_directions


@pytest.fixture(scope="module")
def population():
    """48 plausible adult Anny bodies (random phenotypes) in template topology, and their tape measurements."""
    import torch

    from bodyatlas.body.template import anny_model

    rng = np.random.default_rng(11)
    phen = [random_phenotype(rng) for _ in range(48)]
    with torch.no_grad():
        out = anny_model("default")(phenotype_kwargs={k: torch.tensor([p[k] for p in phen]) for k in PHENOTYPES})
    vertices = out["rest_vertices"].cpu().numpy().astype(np.float64) * 1000.0
    rows = [measure(v, names=KEY_MEASUREMENTS) for v in vertices]
    return vertices, {m: np.array([r[m] for r in rows]) for m in KEY_MEASUREMENTS}


@pytest.fixture(scope="module")
def enricher(population):
    vertices, meas = population
    return ShapeEnricher(n_neighbors=30).fit(vertices, meas)


# the tape goes round the trunk at the height of these landmark vertices (the same vertex before and after)
TAPE_AT = {"waist_girth": "omphalion", "chest_girth": "left_bust_point", "hip_girth": "buttock_point"}


def independent_tape(vertices) -> dict[str, float]:
    """Stature (top minus bottom vertex) and the trunk girths by benchmarks/independent_tape.py, which shares
    no code with bodyatlas.body.measurements (the enricher's correction loop iterates on `measure`), taken at
    the landmark vertices' heights. (The tape's own navel finder lands 5-27 mm from the omphalion vertex on
    these bodies, and there a waist +50 mm reads +28..+54 mm: the change is concentrated at the navel.)"""
    from bodyatlas.body.landmarks import LANDMARKS
    from bodyatlas.body.template import load_template

    faces = load_template().faces
    mesh = tape._mesh(vertices, faces)
    floor = vertices[:, 2].min()
    out = {g: tape.trunk_girth(vertices, faces, vertices[LANDMARKS[lm], 2] - floor, mesh=mesh)
           for g, lm in TAPE_AT.items()}
    return out | {"stature": float(np.ptp(vertices[:, 2]))}


@pytest.mark.parametrize("body", [0, 7, 19, 33])
def test_waist_plus_50_keeps_stature(population, enricher, body):
    """Measured on 8 bodies of this population at 6b79234 (load 10.8): waist +46.0..+49.7 mm, chest and hip
    within 2.5 mm, stature within 3.8 mm by the independent tape."""
    vertices, _ = population
    out = enricher.enrich(vertices[body], {"waist_girth": +50})
    assert out.vertices.shape == vertices[body].shape
    before, again = independent_tape(vertices[body]), independent_tape(out.vertices)
    assert abs(again["waist_girth"] - before["waist_girth"] - 50) <= 6
    assert abs(again["stature"] - before["stature"]) < 5
    assert abs(again["chest_girth"] - before["chest_girth"]) < 5  # held fixed too
    assert abs(again["hip_girth"] - before["hip_girth"]) < 5
    # the change the enricher reports is its own tape's; it agrees with the independent one
    assert out.change["waist_girth"] == pytest.approx(again["waist_girth"] - before["waist_girth"], abs=3)


def test_other_changes_and_a_body_outside_the_population(population):
    vertices, meas = population
    held_out = 5
    keep = np.arange(len(vertices)) != held_out
    est = ShapeEnricher(n_neighbors=30).fit(vertices[keep], {m: a[keep] for m, a in meas.items()})
    out = est.enrich(vertices[held_out], {"waist_girth": -40, "chest_girth": +30})
    before, again = independent_tape(vertices[held_out]), independent_tape(out.vertices)
    assert abs(again["waist_girth"] - before["waist_girth"] + 40) <= 6
    assert abs(again["chest_girth"] - before["chest_girth"] - 30) <= 6
    assert abs(again["hip_girth"] - before["hip_girth"]) < 5
    assert abs(again["stature"] - before["stature"]) < 5
    assert held_out not in set(out.neighbours)


def test_directions_are_local(population, enricher):
    vertices, _ = population
    d_a, idx_a = enricher.directions(vertices[0])
    d_b, idx_b = enricher.directions(vertices[33])
    assert set(idx_a) != set(idx_b)
    assert d_a.shape == (len(KEY_MEASUREMENTS), vertices.shape[1], 3)


def test_one_call_form_measures_the_population(population):
    vertices, _ = population
    out = enrich(vertices[2], {"waist_girth": 50}, population=vertices[:30], n_neighbors=25)
    assert abs(out.change["waist_girth"] - 50) <= 10
    assert abs(out.change["stature"]) < 10


def test_local_directions_recover_a_linear_law():
    rng = np.random.default_rng(0)
    true = rng.normal(size=(3, 12))
    m = rng.normal(size=(60, 3)) * [10.0, 20.0, 5.0]
    y = m @ true
    assert np.allclose(local_directions(y, m, ridge=1e-9), true, atol=1e-6)


def test_bad_requests_are_clear(population, enricher):
    vertices, _ = population
    with pytest.raises(ValueError, match="cannot change"):
        enricher.enrich(vertices[0], {"belly_size": 3})
    with pytest.raises(ValueError, match="vertices"):
        enricher.enrich(vertices[0][:100], {"waist_girth": 3})
    with pytest.raises(ValueError, match="population"):
        enrich(vertices[0], {"waist_girth": 3})
