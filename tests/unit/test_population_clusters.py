"""Clusters: Ward as scipy defines it, labels ordered and named per gender, the size table; on real ANSUR rows."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.cluster.hierarchy import fcluster, linkage
from sklearn.metrics import adjusted_rand_score

from bodyatlas.body.tables import read_population_table
from bodyatlas.population.clusters import (cluster_features, cluster_population, cluster_size_table, cluster_sizes,
                                           label_sort_key, order_labels)

DIMS = ["stature", "chest_girth", "waist_girth", "hip_girth", "neck_girth", "sleeve_length"]


@pytest.fixture(scope="module")
def ansur(ansur_dir):
    men = read_population_table(ansur_dir / "ANSUR_II_MALE_train.csv")
    women = read_population_table(ansur_dir / "ANSUR_II_FEMALE_train.csv")
    X = np.vstack([men.matrix(DIMS)[:400], women.matrix(DIMS)[:300]])
    genders = ["male"] * 400 + ["female"] * 300
    return X, genders


def test_ward_is_scipys_ward(ansur):
    X, _ = ansur
    ours = cluster_features(X, 6, "ward")
    ref = fcluster(linkage(X, "ward"), 6, "maxclust")
    assert adjusted_rand_score(ours, ref) == 1.0
    assert len(set(ours)) == 6


def test_by_gender_labels_sizes_and_order(ansur):
    X, genders = ansur
    chest = X[:, 1]
    labels = cluster_population(X, genders, 6, "ward", by_gender=True, order_by=chest)
    g = np.array(genders)
    assert set(labels[g == "male"]) == {f"M{i}" for i in range(1, 7)}
    assert set(labels[g == "female"]) == {f"F{i}" for i in range(1, 7)}
    for prefix in "MF":
        means = [chest[labels == f"{prefix}{i}"].mean() for i in range(1, 7)]
        assert means == sorted(means)  # cluster 1 has the smallest chest
    rows = cluster_sizes(labels, genders)
    assert [r["label"] for r in rows] == [f"M{i}" for i in range(1, 7)] + [f"F{i}" for i in range(1, 7)]
    assert sum(r["size"] for r in rows if r["gender"] == "male") == (g == "male").sum()
    assert {r["gender"] for r in rows} == {"male", "female"}
    table = cluster_size_table(labels, genders)
    assert "| total | 400 | 300 |" in table
    assert table.count("\n") == 2 + 6  # header, rule, six clusters, total


def test_labels_are_reproducible_across_runs(ansur):
    X, genders = ansur
    a = cluster_population(X, genders, 6, "ward", by_gender=True, order_by=X[:, 1])
    b = cluster_population(X[::-1], genders[::-1], 6, "ward", by_gender=True, order_by=X[::-1, 1])[::-1]
    assert adjusted_rand_score(a, b) > 0.9
    assert (a == b).mean() > 0.9  # same names for the same groups, not just the same partition


@pytest.mark.parametrize("method", ["ward", "kmeans", "gmm"])
def test_methods_recover_separated_groups(method):
    rng = np.random.default_rng(0)
    centres = rng.normal(0, 20, size=(4, 5))
    X = np.vstack([c + rng.normal(size=(50, 5)) for c in centres])
    truth = np.repeat(np.arange(4), 50)
    assert adjusted_rand_score(cluster_features(X, 4, method), truth) == 1.0


def test_order_labels_by_value_and_by_size():
    lab = np.array([5, 5, 7, 7, 7, 9])
    assert order_labels(lab, np.array([3.0, 3.0, 1.0, 1.0, 1.0, 2.0])).tolist() == [2, 2, 0, 0, 0, 1]
    assert order_labels(lab, None).tolist() == [1, 1, 0, 0, 0, 2]
    assert sorted(["M10", "F2", "M2", "M1"], key=label_sort_key) == ["M1", "M2", "M10", "F2"]


def test_bad_requests_are_clear():
    X = np.random.default_rng(1).normal(size=(5, 3))
    with pytest.raises(ValueError, match="cannot make 6 clusters of 5"):
        cluster_features(X, 6)
    with pytest.raises(ValueError, match="unknown clustering method"):
        cluster_features(X, 2, "dbscan")
    with pytest.raises(ValueError, match="'male' or 'female'"):
        cluster_population(X, ["male", "female", "x", "male", "female"], 2, by_gender=True)


def test_large_population_ward_recovers_planted_groups_and_agrees_with_exact_ward():
    from sklearn.metrics import adjusted_rand_score

    from bodyatlas.population.clusters import ward_via_subclusters

    rng = np.random.default_rng(4)
    centres = rng.normal(0, 4.0, (6, 30))
    truth = rng.integers(0, 6, 6000)
    X = centres[truth] + rng.normal(0, 1.0, (6000, 30)) * rng.uniform(0.5, 1.5, 30)
    approx = ward_via_subclusters(X, 6, n_sub=300)
    assert adjusted_rand_score(truth, approx) > 0.95
    exact = cluster_features(X, 6, "ward")  # 6,000 rows: the exact route
    assert adjusted_rand_score(exact, approx) > 0.9
