"""Memory-bounded code paths give the results of the plain ones."""

import math
import tracemalloc
import warnings

import numpy as np
import pytest

from sklearn_nullspace import RBFFeatures, _basis, _penalties
from sklearn_nullspace._lm import Orthonormal, khatri_rao_gram
from sklearn_nullspace._policy import consistent_least_squares
from sklearn_nullspace._starts import local_nullspace_targets


def test_orthonormal_in_place_matches_copy():
    rng = np.random.default_rng(0)
    F = rng.normal(size=(1000, 6))
    F[:, 5] = F[:, 0] + F[:, 1]  # rank 5: Q has fewer columns than F
    w = rng.uniform(0.5, 2.0, size=1000)
    plain = Orthonormal(F.copy(), w, chunk_size=128)
    buffer = F.copy()
    in_place = Orthonormal(buffer, w, chunk_size=128, overwrite_features=True)
    assert in_place.rank == plain.rank == 5
    assert np.shares_memory(in_place.Q, buffer)
    np.testing.assert_allclose(in_place.Q, plain.Q, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(
        in_place.Q.T @ (w[:, None] * in_place.Q), np.eye(5), atol=1e-10
    )


def test_gram_upper_only_is_the_upper_triangle():
    rng = np.random.default_rng(1)
    G, F = rng.normal(size=(300, 3)), rng.normal(size=(300, 4))
    full = khatri_rao_gram(G, F, chunk_size=64)
    upper = khatri_rao_gram(G, F, chunk_size=64, upper_only=True)
    np.testing.assert_array_equal(upper, np.triu(full))
    np.testing.assert_array_equal(full, full.T)


def test_rbf_transform_blocks_are_exact(monkeypatch):
    X = np.random.default_rng(2).uniform(-1, 1, size=(500, 3))
    rbf = RBFFeatures(10, random_state=0).fit(X)
    whole = rbf.transform(X)
    monkeypatch.setattr(_basis, "_TRANSFORM_BLOCK", 7)
    np.testing.assert_array_equal(rbf.transform(X), whole)


def test_local_targets_all_ranks_at_once():
    rng = np.random.default_rng(3)
    X, U = rng.normal(size=(400, 3)), rng.normal(size=(400, 3))
    both = local_nullspace_targets(X, U, [1, 2])
    for rank, estimate in zip([1, 2], both, strict=True):
        np.testing.assert_array_equal(estimate, local_nullspace_targets(X, U, rank))


def test_ccl_features_by_blocks():
    rng = np.random.default_rng(4)
    F, V = rng.normal(size=(600, 5)), rng.normal(size=(600, 2))
    coef, alpha = consistent_least_squares(F, V, alpha=1e-6, chunk_size=100)
    coef_b, alpha_b = consistent_least_squares(
        lambda start, stop: F[start:stop], V, alpha=1e-6, chunk_size=100
    )
    np.testing.assert_array_equal(coef_b, coef)
    assert alpha_b == alpha


@pytest.mark.parametrize("alpha", [1e-6, "gcv"])
def test_ccl_normal_equations_match_the_tsqr_factor(alpha):
    # The local models' path (normal equations, all models in one pass) must
    # give the TSQR solution of a well-conditioned weighted design, GCV's
    # choice included: one model centred at the origin has f = (x, 1).
    from sklearn_nullspace._policy import (
        _ConsistentFactor,
        _DirectionRows,
        _local_factors,
    )

    rng = np.random.default_rng(5)
    X = rng.uniform(-1, 1, size=(700, 3))
    F = np.column_stack([X, np.ones(len(X))])
    V = rng.normal(size=(700, 3)) + X @ rng.normal(size=(3, 3))
    w = np.exp(-np.sum(X**2, axis=1))
    qr_coef, qr_alpha = _ConsistentFactor(F, V, w, chunk_size=128).solve(alpha)
    (factor,) = _local_factors(X, np.zeros((1, 3)), w[:, None], _DirectionRows(V))
    gram_coef, gram_alpha = factor.solve(alpha)
    np.testing.assert_allclose(gram_alpha, qr_alpha, rtol=1e-8)
    np.testing.assert_allclose(gram_coef, qr_coef, rtol=1e-9, atol=1e-12)


def test_curvature_gram_in_row_blocks_equals_one_block(monkeypatch):
    # The sum over samples is accumulated block by block (bounded memory);
    # blocks of 7 rows must give the one-block result, up to the round-off
    # that the second differences amplify (~1e-7 here; a lost or doubled
    # block would be O(1)).
    X = np.random.default_rng(1).uniform(-1, 1, size=(50, 3))
    rbf = RBFFeatures(10, random_state=0).fit(X)
    ortho = Orthonormal(rbf.transform(X))
    whole = _penalties.curvature_gram(rbf.transform, X, ortho)
    monkeypatch.setattr(_penalties, "CHUNK_SIZE", 7)
    blocks = _penalties.curvature_gram(rbf.transform, X, ortho)
    assert np.abs(whole).max() > 0
    np.testing.assert_allclose(
        blocks, whole, rtol=1e-5, atol=1e-6 * np.abs(whole).max()
    )


@pytest.mark.bench  # a scale check: 40k samples x 100 features
def test_whole_fit_memory_stays_near_one_feature_matrix():
    # The whole default fit (k-means, in-place orthonormal features, both
    # starts, curvature penalty, LM) must not hold several n x M arrays at
    # once: 1.85x the feature matrix measured here; holding the curvature
    # penalty's shifted features for all rows at once made it 5.2x.
    from sklearn_nullspace import NullspaceComponentRegressor
    from sklearn_nullspace.datasets import make_planar_arm

    n, m = 40_000, 100
    data = make_planar_arm(
        n_trajectories=math.ceil(n / 40), task_spaces=("xy",), random_state=0
    )
    est = NullspaceComponentRegressor(
        RBFFeatures(m, random_state=0), max_iter=3, random_state=0
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tracemalloc.start()
        try:
            est.fit(data.X[:n], data.U[:n])
            _, peak = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
    assert peak < 2.5 * n * m * 8


def test_predictions_in_row_blocks_are_exact(monkeypatch):
    X = np.random.default_rng(3).uniform(-1, 1, size=(500, 3))
    rbf = RBFFeatures(10, random_state=0).fit(X)
    coef = np.random.default_rng(4).normal(size=(3, 10))
    whole = rbf.transform(X) @ coef.T
    monkeypatch.setattr(_basis, "_TRANSFORM_BLOCK", 7)
    np.testing.assert_allclose(
        _basis.linear_in_features(rbf, X, coef), whole, rtol=1e-12
    )
