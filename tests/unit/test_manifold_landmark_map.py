"""The landmark map: a method on a few landmarks, the other rows placed out-of-sample."""

import numpy as np
import pytest
from sklearn.manifold import trustworthiness

from bodyatlas.manifold import registry
from bodyatlas.manifold.landmark_map import LandmarkMap
from bodyatlas.manifold.sammon import SammonMapping


@pytest.fixture(scope="module")
def clusters():
    # four groups on a 3-D latent space, embedded linearly in 30 dimensions with noise
    rng = np.random.default_rng(0)
    g = rng.integers(0, 4, 2400)
    z = rng.normal(0, 1, (2400, 3)) + rng.normal(0, 4, (4, 3))[g]
    return z @ rng.normal(0, 1, (3, 30)) + rng.normal(0, 0.2, (2400, 30))


def test_landmarks_keep_the_methods_map_and_the_rest_is_trustworthy(clusters):
    X = clusters
    lm = LandmarkMap(SammonMapping(n_jobs=1), n_landmarks=300, random_state=0)
    Y = lm.fit_transform(X)
    assert Y.shape == (len(X), 2) and np.isfinite(Y).all()
    direct = SammonMapping(n_jobs=1).fit_transform(X[lm.landmarks_])
    np.testing.assert_allclose(Y[lm.landmarks_], direct, rtol=1e-6, atol=1e-6)
    sub = np.random.default_rng(5).choice(len(X), 600, replace=False)
    outside = np.setdiff1d(sub, lm.landmarks_)
    # the out-of-sample rows are as trustworthy as the landmarks' own map, within a little
    t_out = trustworthiness(X[outside], Y[outside], n_neighbors=10)
    t_lm = trustworthiness(X[lm.landmarks_], Y[lm.landmarks_], n_neighbors=10)
    assert t_out > 0.9 and t_out > t_lm - 0.03
    assert 0.0 <= lm.discarded_variance_ < 0.05


def test_a_row_is_placed_between_its_nearest_landmarks(clusters):
    X = clusters
    lm = LandmarkMap(SammonMapping(n_jobs=1), n_landmarks=200, n_neighbors=1, random_state=1)
    Y = lm.fit_transform(X)
    # one neighbour: every row takes exactly its nearest landmark's coordinates (checked by brute force)
    L = X[lm.landmarks_]
    nearest = np.argmin(((X[:50, None, :] - L[None]) ** 2).sum(-1), axis=1)
    np.testing.assert_allclose(Y[:50], Y[lm.landmarks_][nearest], atol=1e-9)


def test_embed_takes_the_landmark_route_for_large_populations(clusters, monkeypatch):
    monkeypatch.setattr(registry, "LANDMARK_MAP_ABOVE", 1000)
    monkeypatch.setattr(registry, "LANDMARKS", 300)
    Y = registry.embed("sammon", clusters, 2)
    assert Y.shape == (len(clusters), 2)
    lm_rows = np.sort(np.random.default_rng(0).choice(len(clusters), 300, replace=False))
    np.testing.assert_allclose(Y[lm_rows], registry.embed("sammon", clusters[lm_rows], 2), rtol=1e-6, atol=1e-6)
    # linear methods scale already: PCA stays direct (not interpolated)
    from sklearn.decomposition import PCA
    np.testing.assert_allclose(np.abs(registry.embed("pca", clusters, 2)),
                               np.abs(PCA(2, random_state=0).fit_transform(clusters)), rtol=1e-6, atol=1e-6)


def test_bad_input_is_a_clear_error():
    with pytest.raises(ValueError, match="finite 2-D"):
        LandmarkMap(SammonMapping()).fit_transform(np.array([[0.0, np.nan], [1, 2], [3, 4]]))
    with pytest.raises(ValueError, match="at least 3 landmarks"):
        LandmarkMap(SammonMapping(), n_landmarks=2).fit_transform(np.eye(5))
