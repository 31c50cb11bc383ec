"""The manifold registry: every method maps 2D and 3D; the maps are faithful where they should be."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import procrustes
from sklearn.datasets import make_s_curve

from bodyatlas.manifold.quality import map_quality
from bodyatlas.manifold.registry import DESCRIPTIONS, EMBEDDINGS, SUPERVISED, embed, make_embedding

TABLE_2 = {"pca", "ppca", "factor_analysis", "cmds", "sammon", "isomap", "landmark_isomap", "lle", "hessian_lle",
           "ltsa", "laplacian_eigenmaps", "kernel_pca", "diffusion_maps", "tsne", "umap", "nca", "spe"}
# UMAP's first call compiles numba kernels (~30 s): it has a test of its own below
FAST = sorted(set(EMBEDDINGS) - {"umap"})


@pytest.fixture(scope="module")
def curve():
    X, t = make_s_curve(240, noise=0.02, random_state=0)
    rng = np.random.default_rng(0)
    q, _ = np.linalg.qr(rng.normal(size=(12, 12)))
    Xh = np.hstack([X, 0.01 * rng.normal(size=(len(X), 9))]) @ q  # the S in 12 dimensions, rotated
    return Xh, (t > np.median(t)).astype(int)


def test_registry_covers_table_2():
    assert TABLE_2 <= set(EMBEDDINGS)
    assert len(TABLE_2 & set(EMBEDDINGS)) >= 16
    assert set(DESCRIPTIONS) == set(EMBEDDINGS)
    for name in EMBEDDINGS:
        est = make_embedding(name, 3)
        assert est.n_components == 3
        assert hasattr(est, "fit_transform") or name in SUPERVISED


@pytest.mark.parametrize("name", FAST)
@pytest.mark.parametrize("dims", [2, 3])
def test_every_method_maps(curve, name, dims):
    X, labels = curve
    Y = embed(name, X, dims, labels=labels)
    assert Y.shape == (len(X), dims)
    assert np.isfinite(Y).all()
    assert Y.std(0).min() > 0  # not collapsed onto a point or a line


def test_unfolding_methods_beat_pca_on_the_s_curve(curve):
    X, _ = curve
    t_pca = map_quality(X, embed("pca", X, 2))["trustworthiness"]
    for name in ("isomap", "ltsa"):
        assert map_quality(X, embed(name, X, 2))["trustworthiness"] > t_pca


def test_landmark_isomap_with_all_landmarks_is_isomap(curve):
    X, _ = curve
    full = embed("isomap", X, 2, n_neighbors=12)
    land = embed("landmark_isomap", X, 2, n_neighbors=12, landmark_fraction=1.0)
    _, _, disparity = procrustes(full, land)
    assert disparity < 1e-6


def test_landmark_isomap_with_few_landmarks_stays_close(curve):
    X, _ = curve
    full = embed("isomap", X, 2, n_neighbors=12)
    land = embed("landmark_isomap", X, 2, n_neighbors=12, landmark_fraction=0.1)
    assert procrustes(full, land)[2] < 0.05


def test_ppca_noise_and_map():
    from sklearn.decomposition import PCA

    rng = np.random.default_rng(3)
    X = rng.normal(size=(300, 2)) @ rng.normal(size=(2, 8)) + 0.3 * rng.normal(size=(300, 8))
    ppca = make_embedding("ppca", 2).fit(X)
    pca = PCA(2).fit(X)
    assert ppca.noise_variance_ == pytest.approx(pca.noise_variance_, rel=1e-9)
    z, s = ppca.transform(X), pca.transform(X)
    for c in range(2):  # the posterior mean shrinks each PCA score by one factor per axis
        assert abs(np.corrcoef(z[:, c], s[:, c])[0, 1]) > 1 - 1e-9
    assert np.all(np.abs(z).std(0) < np.abs(s).std(0))


def test_diffusion_map_separates_two_groups():
    rng = np.random.default_rng(4)
    X = np.vstack([rng.normal(0, 1, (80, 6)), rng.normal(8, 1, (80, 6))])
    Y = embed("diffusion_maps", X, 2)
    first = Y[:, 0]
    assert (first[:80].max() < first[80:].min()) or (first[80:].max() < first[:80].min())


def test_nca_needs_labels(curve):
    with pytest.raises(ValueError, match="supervised"):
        embed("nca", curve[0], 2)


def test_bad_requests_are_clear():
    with pytest.raises(ValueError, match="unknown embedding"):
        make_embedding("no-such-map")
    with pytest.raises(ValueError, match="n_components"):
        make_embedding("sammon", 7)
    with pytest.raises(ValueError, match="finite"):
        embed("pca", np.array([[0.0, np.nan], [1.0, 2.0], [3, 4]]), 2)


def test_umap_maps_and_unfolds_the_s_curve(curve):
    """UMAP (numba compiles its kernels on the first call: ~30 s once) maps faithfully, reproducibly."""
    X, _ = curve
    Y = embed("umap", X, 2)
    assert Y.shape == (len(X), 2) and np.isfinite(Y).all()
    t_umap = map_quality(X, Y)["trustworthiness"]
    assert t_umap > map_quality(X, embed("pca", X, 2))["trustworthiness"]
    assert t_umap > 0.9
    np.testing.assert_allclose(embed("umap", X, 2), Y, atol=1e-6)  # seeded: the same map twice
