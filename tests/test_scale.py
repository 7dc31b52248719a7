"""Memory-bounded code paths give the results of the plain ones."""

import numpy as np

from sklearn_nullspace import RBFFeatures, _basis
from sklearn_nullspace._lm import Orthonormal, khatri_rao_gram
from sklearn_nullspace._nullspace import local_nullspace_targets
from sklearn_nullspace._policy import consistent_least_squares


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
    np.testing.assert_allclose(in_place.Q.T @ (w[:, None] * in_place.Q), np.eye(5), atol=1e-10)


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
    for rank, estimate in zip([1, 2], both):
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
