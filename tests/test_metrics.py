"""Normalised errors against hand-computed values."""

import numpy as np
import pytest
from scipy.linalg import subspace_angles

from sklearn_nullspace.metrics import (
    constrained_policy_error,
    inconsistency_error,
    nullspace_error,
    projected_observation_error,
    projected_policy_error,
    projection_error,
    subspace_error,
    total_variance,
    unconstrained_policy_error,
)


def _nullspace_projections(rng, n, d, c):
    """Random ``I - A^+ A`` for ``n`` random (c x d) constraints ``A``."""
    A = rng.normal(size=(n, c, d))
    return np.eye(d) - np.linalg.pinv(A) @ A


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


def test_projected_observation_error_matches_hand_loop():
    rng = np.random.default_rng(2)
    n, d = 20, 4
    y = rng.normal(size=(n, d))
    N_pred = _nullspace_projections(rng, n, d, 2)
    hand = sum(np.sum((y[i] - N_pred[i] @ y[i]) ** 2) for i in range(n)) / n
    hand /= sum(np.var(y[:, j]) for j in range(d))
    assert projected_observation_error(y, N_pred) == pytest.approx(hand)


def test_projected_observation_error_zero_cases():
    rng = np.random.default_rng(3)
    n, d = 25, 4
    pi = rng.normal(size=(n, d))
    N = _nullspace_projections(rng, n, d, 2)
    y = np.einsum("nij,nj->ni", N, pi)
    identity = np.broadcast_to(np.eye(d), (n, d, d))
    assert projected_observation_error(pi, identity) == 0.0
    assert projected_observation_error(y, N) < 1e-25


def test_projected_observation_error_grows_with_every_row():
    # Fixed orthonormal rows, added one at a time: the error never falls, so
    # it cannot choose the number of constraints.
    rng = np.random.default_rng(4)
    n, d = 30, 5
    y = rng.normal(size=(n, d))
    Q, _ = np.linalg.qr(rng.normal(size=(d, d)))
    errors = []
    for c in range(d + 1):
        A = Q[:c]
        N = np.broadcast_to(np.eye(d) - A.T @ A, (n, d, d))
        errors.append(projected_observation_error(y, N))
    assert errors[0] == pytest.approx(0.0, abs=1e-25)
    assert np.all(np.diff(errors) > 0)


def test_projected_policy_error_matches_hand_loop_and_ncpe_convention():
    rng = np.random.default_rng(5)
    n, d = 20, 3
    pi = rng.normal(size=(n, d))
    N = _nullspace_projections(rng, n, d, 1)
    N_pred = _nullspace_projections(rng, n, d, 1)
    hand = sum(np.sum((N[i] @ pi[i] - N_pred[i] @ pi[i]) ** 2) for i in range(n))
    hand /= n * pi.var(0).sum()  # variance of pi, not of N pi, as nCPE
    assert projected_policy_error(pi, N, N_pred) == pytest.approx(hand)
    assert projected_policy_error(pi, N, N) == 0.0
    # With the true constraint on both sides nCPE and nPPE use one scale.
    assert projected_policy_error(pi, N, np.zeros_like(N)) == pytest.approx(
        constrained_policy_error(pi, np.zeros_like(pi), N)
    )


def _random_projector(rng, d, rank):
    Q, _ = np.linalg.qr(rng.normal(size=(d, rank)))
    return Q, Q @ Q.T


@pytest.mark.parametrize("d, p, q", [(3, 1, 1), (5, 2, 2), (7, 4, 4), (6, 2, 4)])
def test_subspace_error_principal_angles(d, p, q):
    rng = np.random.default_rng(d + p + q)
    bases_p, bases_q, P, Q = [], [], [], []
    for _ in range(6):
        U, Pn = _random_projector(rng, d, p)
        V, Qn = _random_projector(rng, d, q)
        bases_p.append(U), bases_q.append(V), P.append(Pn), Q.append(Qn)
    # ||P - Q||_F^2 = |p - q| + 2 sum sin^2 theta (= 2 sum sin^2 for p = q).
    expected = [
        abs(p - q) + 2 * np.sum(np.sin(subspace_angles(U, V)) ** 2)
        for U, V in zip(bases_p, bases_q, strict=True)
    ]
    assert subspace_error(np.array(P), np.array(Q)) == pytest.approx(np.mean(expected))
    for Pn, Qn, e in zip(P, Q, expected, strict=True):
        assert subspace_error(Pn[None], Qn[None]) == pytest.approx(e)


def test_subspace_error_zero_iff_equal():
    rng = np.random.default_rng(6)
    N = _nullspace_projections(rng, 10, 4, 2)
    assert subspace_error(N, N) == 0.0
    # The same subspace from other rows of A is the same projection.
    A = rng.normal(size=(2, 4))
    mixed = rng.normal(size=(2, 2)) @ A
    N1 = np.eye(4) - np.linalg.pinv(A) @ A
    N2 = np.eye(4) - np.linalg.pinv(mixed) @ mixed
    assert subspace_error(N1[None], N2[None]) < 1e-25
    other = N.copy()
    other[3] = _nullspace_projections(rng, 1, 4, 2)[0]
    assert subspace_error(N, other) > 1e-3


def test_learnt_constraint_metrics_weights_repeat_rows():
    rng = np.random.default_rng(7)
    n, d = 8, 3
    pi = rng.normal(size=(n, d))
    N = _nullspace_projections(rng, n, d, 1)
    N_pred = _nullspace_projections(rng, n, d, 1)
    w = rng.integers(0, 4, size=n)
    w[0] = 1
    rep = np.repeat(np.arange(n), w)
    pairs = [
        (projected_observation_error, (pi, N_pred), (pi[rep], N_pred[rep])),
        (projected_policy_error, (pi, N, N_pred), (pi[rep], N[rep], N_pred[rep])),
        (subspace_error, (N, N_pred), (N[rep], N_pred[rep])),
    ]
    for metric, args, repeated in pairs:
        assert metric(*args, sample_weight=w) == pytest.approx(metric(*repeated))


def test_learnt_constraint_metrics_bad_shapes_are_named():
    y = np.ones((4, 3)) * np.arange(4)[:, None]
    N = np.broadcast_to(np.eye(3), (4, 3, 3))
    with pytest.raises(ValueError, match=r"N_pred must have shape .*\(4, 3, 3\)"):
        projected_observation_error(y, np.zeros((4, 2, 2)))
    with pytest.raises(ValueError, match="N_pred must have shape"):
        projected_observation_error(y, np.zeros((3, 3, 3)))
    with pytest.raises(ValueError, match="N_true must have shape"):
        projected_policy_error(y, np.zeros((4, 3)), N)
    with pytest.raises(ValueError, match="N_pred must have shape"):
        projected_policy_error(y, N, np.zeros((4, 3, 2)))
    with pytest.raises(ValueError, match="N_true must have shape"):
        subspace_error(np.zeros((4, 3, 2)), np.zeros((4, 3, 2)))
    with pytest.raises(ValueError, match="N_true must have shape"):
        subspace_error(np.zeros((4, 3)), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="N_pred must have shape"):
        subspace_error(N, np.zeros((5, 3, 3)))
    bad = np.array(N)
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="N_pred"):
        projected_observation_error(y, bad)
    with pytest.raises(ValueError, match="N_true"):
        subspace_error(bad, N)
    with pytest.raises(ValueError, match="N_pred"):
        subspace_error(N, N * 1e70)
    with pytest.raises(ValueError, match="zero variance"):
        projected_observation_error(np.ones((4, 3)), N)
    with pytest.raises(ValueError, match="sample_weight"):
        subspace_error(N, N, sample_weight=np.ones(3))
