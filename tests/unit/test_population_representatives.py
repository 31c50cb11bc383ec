"""Representative bodies: the vertex average and the medoid, on real Anny bodies."""

from __future__ import annotations

import numpy as np
import pytest

from bodyatlas.body.measurements import measure
from bodyatlas.population.representatives import cluster_representatives, medoid_index, vertex_average


@pytest.fixture(scope="module")
def bodies():
    import torch

    from bodyatlas.body.template import anny_model

    phen = {"gender": torch.tensor([1.0, 1.0, 1.0, 0.0, 0.0, 0.0]),
            "height": torch.tensor([0.3, 0.5, 0.8, 0.2, 0.5, 0.7]),
            "weight": torch.tensor([0.4, 0.6, 0.5, 0.5, 0.3, 0.7])}
    with torch.no_grad():
        out = anny_model("default")(phenotype_kwargs=phen)
    return out["rest_vertices"].cpu().numpy().astype(np.float64) * 1000.0


def test_average_and_medoid_per_cluster(bodies):
    labels = np.array(["M1", "M1", "M1", "F1", "F1", "F1"])
    feats = np.array([[0.0], [1.0], [5.0], [2.0], [2.5], [9.0]])
    told = []
    reps = cluster_representatives(labels, feats, lambda i: bodies[i], lambda f, m: told.append((f, m)))
    assert set(reps) == {"M1", "F1"}
    assert [f for f, _ in told] == [pytest.approx(i / 6) for i in range(1, 7)] and told[-1][1] == "6 of 6 bodies"
    assert np.allclose(reps["M1"]["average"], bodies[:3].mean(0))
    assert reps["M1"]["medoid"] == 1 and reps["F1"]["medoid"] == 4
    assert reps["F1"]["members"].tolist() == [3, 4, 5]


def test_average_body_measures_between_its_members(bodies):
    avg = vertex_average(bodies[:3])
    m = measure(avg)
    members = [measure(v) for v in bodies[:3]]
    for name in ("stature", "chest_girth", "waist_girth", "hip_girth"):
        values = [r[name] for r in members]
        assert min(values) - 5 <= m[name] <= max(values) + 5


def test_medoid_is_the_brute_force_minimum():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(40, 7))
    cost = [sum(np.linalg.norm(X[i] - X[j]) for j in range(40)) for i in range(40)]
    assert medoid_index(X) == int(np.argmin(cost))
    with pytest.raises(ValueError):
        medoid_index(np.zeros((0, 3)))
