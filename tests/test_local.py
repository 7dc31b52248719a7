"""Locally linear models: receptive fields, the shared mixture, the direct baseline."""

import numpy as np
import pytest

from sklearn_nullspace import ConstraintConsistentPolicy, LocalLinearRegressor
from sklearn_nullspace._local import (
    LocalLinearMixture,
    place_centers,
    receptive_weights,
)


def test_every_training_state_is_covered_by_a_centre():
    X = np.random.default_rng(0).uniform(-2, 2, size=(500, 3))
    centers = place_centers(X, sigma2=0.25)
    assert receptive_weights(X, centers, 0.25).max(axis=1).min() >= 0.7 - 1e-12


def test_direct_baseline_fits_linear_data_exactly():
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, size=(300, 3))
    U = X @ rng.normal(size=(3, 2)) + 0.5
    direct = LocalLinearRegressor().fit(X, U)
    np.testing.assert_allclose(direct.predict(X), U, atol=1e-8)


def test_direct_baseline_is_the_weighted_least_squares_of_each_local_model():
    # Against an independent solve: each local model minimises
    # sum_n w_nm ||B (x_n - c_m, 1) - u_n||^2 (lstsq on sqrt-weighted rows).
    rng = np.random.default_rng(1)
    X = rng.uniform(-1, 1, size=(200, 2))
    U = np.column_stack([np.sin(2 * X[:, 0]), X[:, 0] * X[:, 1]])
    est = LocalLinearRegressor(sigma2=0.2).fit(X, U)
    W = receptive_weights(X, est.centers_, 0.2)
    for m, c in enumerate(est.centers_):
        design = np.column_stack([X - c, np.ones(len(X))]) * np.sqrt(W[:, m : m + 1])
        B, *_ = np.linalg.lstsq(design, U * np.sqrt(W[:, m : m + 1]), rcond=None)
        np.testing.assert_allclose(est.coefs_[m], B.T, rtol=1e-6, atol=1e-9)


def test_sample_weight_acts_like_repeated_rows():
    rng = np.random.default_rng(2)
    X = rng.uniform(-1, 1, size=(120, 2))
    U = np.column_stack([np.cos(X[:, 0]), X[:, 1] ** 2])
    repeats = rng.integers(1, 3, size=len(X))
    weighted = LocalLinearRegressor(0.3).fit(X, U, sample_weight=repeats)
    repeated = LocalLinearRegressor(0.3).fit(
        np.repeat(X, repeats, 0), np.repeat(U, repeats, 0)
    )
    Xt = rng.uniform(-1, 1, size=(50, 2))
    np.testing.assert_allclose(weighted.predict(Xt), repeated.predict(Xt), rtol=1e-8)


def test_one_dimensional_targets_give_one_dimensional_predictions():
    X = np.linspace(-1, 1, 60)[:, None]
    est = LocalLinearRegressor(0.1).fit(X, np.sin(X[:, 0]))
    assert est.predict(X).shape == (60,)
    with pytest.raises(ValueError, match="[Ss]ample.weight"):
        LocalLinearRegressor().fit(X, X[:, 0], sample_weight=np.zeros(60))


def test_step2_local_models_predict_through_the_shared_mixture():
    rng = np.random.default_rng(3)
    X = rng.uniform(-1, 1, size=(300, 2))
    V = -X * (rng.random((300, 1)) < 0.5)
    policy = ConstraintConsistentPolicy(model="local_linear", sigma2=0.3).fit(X, V)
    mixture = LocalLinearMixture(policy.centers_, 0.3, policy.local_coefs_)
    np.testing.assert_array_equal(policy.predict(X), mixture.predict(X))
