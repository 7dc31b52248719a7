"""Normalised errors against hand-computed values."""

import numpy as np
import pytest

from sklearn_nullspace.metrics import (
    constrained_policy_error,
    inconsistency_error,
    nullspace_error,
    projection_error,
    total_variance,
    unconstrained_policy_error,
)


def test_total_variance_is_sum_of_column_variances():
    Y = np.array([[0.0, 1.0], [2.0, 3.0], [4.0, 8.0]])
    assert total_variance(Y) == pytest.approx(Y.var(0).sum())


def test_predicting_the_mean_scores_one():
    rng = np.random.default_rng(0)
    Y = rng.normal(size=(50, 3))
    mean = np.broadcast_to(Y.mean(0), Y.shape)
    for metric in (nullspace_error, unconstrained_policy_error):
        assert metric(Y, mean) == pytest.approx(1.0)


def test_projection_error_zero_at_true_nullspace_component():
    rng = np.random.default_rng(1)
    ns = rng.normal(size=(30, 2))
    ts = np.column_stack([-ns[:, 1], ns[:, 0]]) * rng.normal(size=(30, 1))
    assert projection_error(ts + ns, ns) < 1e-28
    # Hand value: u = (1, 1), v = (2, 0): P~u = (1, 0), error ||(-1, 0)||^2 = 1.
    u = np.array([[1.0, 1.0], [0.0, 0.0]])
    v = np.array([[2.0, 0.0], [0.0, 0.0]])
    assert projection_error(u, v) == pytest.approx(0.5 / total_variance(u))


def test_constrained_error_ignores_hidden_directions():
    pi = np.array([[1.0, 2.0], [3.0, -1.0], [0.0, 1.0]])
    N = np.broadcast_to(np.diag([0.0, 1.0]), (3, 2, 2))
    wrong_in_hidden = pi + [[5.0, 0.0]]
    assert constrained_policy_error(pi, wrong_in_hidden, N) == 0.0
    assert unconstrained_policy_error(pi, wrong_in_hidden) == pytest.approx(
        25.0 / pi.var(0).sum()
    )
    # Normalised by the variance of pi, not of N pi (the toolbox convention).
    shifted = pi + [[0.0, 1.0]]
    assert constrained_policy_error(pi, shifted, N) == pytest.approx(
        1.0 / pi.var(0).sum()
    )


def test_inconsistency_zero_for_consistent_policy():
    pi = np.array([[1.0, 2.0], [3.0, -1.0], [0.5, 1.0]])
    N = np.array([np.diag([1.0, 0.0]), np.diag([0.0, 1.0]), np.eye(2)])
    seen = np.einsum("nij,nj->ni", N, pi)
    assert inconsistency_error(seen, pi) < 1e-30


def test_shape_mismatch_is_named():
    with pytest.raises(ValueError, match="same shape"):
        nullspace_error(np.zeros((3, 2)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="N must have shape"):
        constrained_policy_error(
            np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((3, 3, 3))
        )
    with pytest.raises(ValueError, match="zero variance"):
        nullspace_error(np.ones((3, 2)), np.zeros((3, 2)))
