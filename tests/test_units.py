"""The fits do not depend on the units of the states or the actions.

Recording velocities in mm/s instead of m/s, or joint angles in another
unit, must change nothing but the scale of the answer: every penalty and
tolerance of the default learner is relative to the data. Scaling by a power
of two is exact in floating point, so there the results must agree bit for
bit; by 1000 (not a power of two) the round-off differs, within rtol 1e-6.
"""

import warnings

import numpy as np
import pytest

from sklearn_nullspace import NullspaceComponentRegressor, TwoStepNullspaceLearner
from sklearn_nullspace.datasets import make_planar_arm


@pytest.fixture(scope="module")
def arm():
    # Enough trajectories for LM to converge in every group: a run stopped on
    # its iteration limit amplifies round-off (a scaling by 1000 then moves
    # the fit by ~1e-5), though a power of two still agrees bit for bit.
    return make_planar_arm(n_trajectories=20, n_steps=20, random_state=0)


def _fit(estimator, X, U, groups, **fit_params):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return estimator.fit(X, U, groups, **fit_params)


@pytest.fixture(scope="module")
def step1(arm):
    est = _fit(NullspaceComponentRegressor(random_state=0), arm.X, arm.U, arm.groups)
    assert est.converged_.all() and est.n_iter_.min() > 10  # a real search
    return est.predict(arm.X, groups=arm.groups)


@pytest.fixture(scope="module")
def learner(arm):
    est = TwoStepNullspaceLearner(NullspaceComponentRegressor(random_state=0))
    _fit(est, arm.X, arm.U, arm.groups)
    return est.predict(arm.X), est.policy_.alpha_


def _compare(reference, scaled, exact):
    if exact:
        np.testing.assert_array_equal(scaled, reference)
    else:
        np.testing.assert_allclose(
            scaled, reference, rtol=1e-6, atol=1e-6 * np.abs(reference).max()
        )


@pytest.mark.parametrize(
    "scaled, factor",
    [("actions", 2.0**10), ("states", 2.0**-10), ("actions", 1e3), ("states", 1e3)],
)
def test_step1_is_unit_free(arm, step1, scaled, factor):
    X, U, g = arm.X, arm.U, arm.groups
    est = NullspaceComponentRegressor(random_state=0)
    if scaled == "actions":
        result = _fit(est, X, factor * U, g).predict(X, groups=g) / factor
    else:
        result = _fit(est, factor * X, U, g).predict(factor * X, groups=g)
    _compare(step1, result, exact=factor != 1e3)


@pytest.mark.parametrize("scaled, factor", [("states", 2.0**10), ("actions", 1e3)])
def test_two_step_learner_is_unit_free(arm, learner, scaled, factor):
    X, U, g = arm.X, arm.U, arm.groups
    reference, alpha = learner
    est = TwoStepNullspaceLearner(NullspaceComponentRegressor(random_state=0))
    if scaled == "actions":
        result = _fit(est, X, factor * U, g).predict(X) / factor
    else:
        result = _fit(est, factor * X, U, g).predict(factor * X)
    # the chosen relative ridge is the same, not only close
    assert est.policy_.alpha_ == alpha
    _compare(reference, result, exact=factor != 1e3)


def test_step1_does_not_depend_on_the_scale_of_the_weights(arm, step1):
    # The smoothing penalty is relative to the component's own energy, so
    # multiplying every weight by 4 leaves the fit unchanged, as duplicating
    # every sample would (the old penalty, proportional to the weights'
    # total, moved it by 1e-3).
    X, U, g = arm.X, arm.U, arm.groups
    est = NullspaceComponentRegressor(random_state=0)
    _fit(est, X, U, g, sample_weight=np.full(len(X), 4.0))
    np.testing.assert_allclose(est.predict(X, groups=g), step1, rtol=1e-7, atol=1e-9)
