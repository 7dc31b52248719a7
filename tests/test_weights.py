"""Step 2's weights from step 1's held-out components (``_weights``)."""

import numpy as np
import pytest

from sklearn_nullspace import (
    ConstraintConsistentPolicyCV,
    NullspaceComponentRegressor,
    TwoStepNullspaceLearner,
)
from sklearn_nullspace._weights import e1_residual, held_out_weights, visible_share
from sklearn_nullspace.datasets import make_planar_arm
from sklearn_nullspace.metrics import unconstrained_policy_error


def _samples(n=200, d=3, seed=0):
    """Components ``v`` and actions ``u = t + v`` with the task part ``t`` off
    ``v``, as step 1 sees them at its optimum (E1 residual zero)."""
    rng = np.random.default_rng(seed)
    V = rng.normal(size=(n, d))
    T = rng.normal(size=(n, d))
    T -= np.sum(T * V, axis=1)[:, None] * V / np.sum(V**2, axis=1)[:, None]
    return V, T + V, T


def test_e1_residual_is_the_projection_error_and_zero_at_the_component():
    V, U, _ = _samples()
    np.testing.assert_allclose(e1_residual(V, U), 0.0, atol=1e-24)
    W = V + np.random.default_rng(1).normal(size=V.shape)
    P = np.einsum("ni,nj->nij", W, W) / np.sum(W**2, axis=1)[:, None, None]
    direct = np.sum((np.einsum("nij,nj->ni", P, U) - W) ** 2, axis=1)
    np.testing.assert_allclose(e1_residual(W, U), direct, rtol=1e-12)
    # no direction to project on: no residual (and no NaN)
    W[0] = 0.0
    assert e1_residual(W, U)[0] == 0.0


def test_visible_share_tells_moves_e1_sees_from_free_ones():
    V, U, T = _samples()
    groups = np.repeat([0, 1], 100)
    norms = np.linalg.norm(V, axis=1, keepdims=True)
    # To first order E1 sees only the move along a = t/|v| - v/|v|: there the
    # residual rises by |a|^2 = 1 + |t|^2/|v|^2 times the squared move.
    a = T / norms - V / norms
    seen_dir = a / np.linalg.norm(a, axis=1, keepdims=True)
    eps = 1e-5 * norms
    share = visible_share(U, V, V + eps * seen_dir, groups)
    ratio = 1.0 + np.sum(T**2, axis=1) / norms[:, 0] ** 2
    moved = (eps * norms)[:, 0] ** 2
    expected = []
    for label in (0, 1):
        c, r = moved[groups == label], ratio[groups == label]
        expected.append(np.median(r[c >= np.quantile(c, 0.9)]))
    assert share == pytest.approx(np.median(expected), rel=1e-3)
    assert share > 1.0
    # A move orthogonal to a (and to nothing else in particular) is free.
    rng = np.random.default_rng(2)
    free = rng.normal(size=V.shape)
    free -= np.sum(free * seen_dir, axis=1, keepdims=True) * seen_dir
    free /= np.linalg.norm(free, axis=1, keepdims=True)
    assert visible_share(U, V, V + eps * free, groups) < 1e-3
    # Nothing moved: nothing to weigh.
    assert visible_share(U, V, V, groups) == 1.0


def test_weights_follow_the_free_moves_only():
    V, U, T = _samples()
    groups = np.repeat([0, 1], 100)
    norms = np.linalg.norm(V, axis=1, keepdims=True)
    a = T / norms - V / norms
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    free = np.cross(a, V / norms)  # orthogonal to both: E1 does not see it
    free /= np.linalg.norm(free, axis=1, keepdims=True)
    size = 1e-6 * np.exp(np.random.default_rng(3).normal(size=(len(V), 1)))
    moved = size[:, 0] ** 2
    w = held_out_weights(U, V, V + size * free, groups)
    np.testing.assert_allclose(w, 1.0 / (1.0 + moved / np.median(moved)), rtol=1e-6)
    assert w.max() < 1.0 and w.min() > 0.0
    # Moves E1 sees (the held-out fit contradicts the actions): the full fit
    # is pinned there, so all weigh alike.
    np.testing.assert_array_equal(held_out_weights(U, V, V + size * a, groups), 1.0)
    np.testing.assert_array_equal(held_out_weights(U, V, V, groups), 1.0)


@pytest.fixture(scope="module")
def planar_split():
    data = make_planar_arm(n_trajectories=20, random_state=0)
    held = np.isin(data.trajectory, np.unique(data.trajectory)[::5])
    return data, ~held, held


def test_weighted_step_2_beats_uniform_on_held_out_trajectories(planar_split):
    # The paper's arm: step 1's components that a single trajectory decides
    # are the ones that mislead step 2; weighted, the policy on trajectories
    # it has not seen is better (the truth judges, not the folds).
    data, train, held = planar_split
    errors = {}
    for weights in ("held-out", "uniform"):
        learner = TwoStepNullspaceLearner(
            NullspaceComponentRegressor(random_state=0), component_weights=weights
        ).fit(data.X[train], data.U[train], data.groups[train])
        errors[weights] = unconstrained_policy_error(
            data.pi[held], learner.predict(data.X[held])
        )
        if weights == "held-out":
            w = learner.component_weights_
            assert w.shape == (train.sum(),) and w.min() < 0.1 and w.max() <= 1.0
        else:
            assert not hasattr(learner, "component_weights_")
    assert errors["held-out"] < 0.7 * errors["uniform"]


def test_weights_need_step_1_held_out_components(planar_split):
    # A fixed smoothing weight makes no held-out components: all weigh alike,
    # and the fit is the uniform one.
    data, train, _ = planar_split
    X, U, g = data.X[train], data.U[train], data.groups[train]
    learner = TwoStepNullspaceLearner(
        NullspaceComponentRegressor(smoothing=1e-4, random_state=0)
    ).fit(X, U, g)
    assert not hasattr(learner.nullspace_, "held_out_components_")
    np.testing.assert_array_equal(learner.component_weights_, 1.0)
    policy = ConstraintConsistentPolicyCV(random_state=0).fit(
        X, learner.nullspace_.predict(X, g), groups=g
    )
    np.testing.assert_allclose(learner.predict(X), policy.predict(X), rtol=1e-10)
