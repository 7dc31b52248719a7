"""scikit-learn's common estimator checks over every public estimator.

Constructor settings are small, fast and seeded. Every check that cannot
apply is listed in ``EXPECTED_FAILED_CHECKS`` with the reason.
"""

import numpy as np
import pytest
from numpy.testing import assert_allclose
from sklearn.base import clone
from sklearn.utils.estimator_checks import (
    check_sample_weight_equivalence_on_dense_data,
    parametrize_with_checks,
)

import sklearn_nullspace
from sklearn_nullspace import (
    ConstraintConsistentPolicy,
    ConstraintConsistentPolicyCV,
    LinearFeatures,
    LocalLinearRegressor,
    NullspaceComponentRegressor,
    RBFFeatures,
    TaskConstraintEstimator,
    TwoStepNullspaceLearner,
)


def _rbf():
    return RBFFeatures(n_centers=5, random_state=0)


def _nullspace():
    return NullspaceComponentRegressor(
        _rbf(), n_restarts=1, max_iter=50, random_state=0
    )


ESTIMATORS = [
    _rbf(),
    LinearFeatures(),
    _nullspace(),
    ConstraintConsistentPolicy(_rbf()),
    ConstraintConsistentPolicyCV(_rbf()),
    LocalLinearRegressor(),
    TwoStepNullspaceLearner(_nullspace(), ConstraintConsistentPolicy(_rbf())),
    TaskConstraintEstimator(random_state=0),
]

_STEP1_WEIGHTS = (
    "the k-means RBF basis and the local-differences starts use the states "
    "unweighted, so repeating a row moves the centres and the starting fits; "
    "the weighted E1 itself passes with LinearFeatures: "
    "test_step1_weights_act_like_repeated_rows."
)

_RBF_WEIGHTS = (
    "the RBF basis (k-means centres, mean-distance width) is fitted on "
    "the states without weights, so repeating a row moves the centres; "
    "KMeans itself fails this check. The weighted CCL solve passes it "
    "with LinearFeatures: test_ccl_sample_weight_equivalence_check."
)

EXPECTED_FAILED_CHECKS = {
    NullspaceComponentRegressor: {
        "check_sample_weight_equivalence_on_dense_data": _STEP1_WEIGHTS
    },
    TwoStepNullspaceLearner: {
        "check_sample_weight_equivalence_on_dense_data": _STEP1_WEIGHTS
    },
    ConstraintConsistentPolicy: {
        "check_sample_weight_equivalence_on_dense_data": _RBF_WEIGHTS
    },
    ConstraintConsistentPolicyCV: {
        "check_sample_weight_equivalence_on_dense_data": _RBF_WEIGHTS
    },
}


def _expected_failed_checks(estimator):
    return EXPECTED_FAILED_CHECKS.get(type(estimator), {})


def test_every_public_estimator_is_checked():
    # A new public estimator must be added to ESTIMATORS.
    public = {
        getattr(sklearn_nullspace, name)
        for name in sklearn_nullspace.__all__
        if isinstance(getattr(sklearn_nullspace, name), type)
    }
    assert public == {type(est) for est in ESTIMATORS}


@parametrize_with_checks(ESTIMATORS, expected_failed_checks=_expected_failed_checks)
def test_sklearn_compatible(estimator, check):
    check(estimator)


@pytest.mark.parametrize("model", ["parametric", "local_linear"])
def test_ccl_sample_weight_equivalence(model):
    # With a basis that does not depend on where the states lie, integer
    # sample weights are the same as repeating rows (and 0 as removing them).
    rng = np.random.RandomState(0)
    X = rng.uniform(-1, 1, size=(60, 3))
    V = rng.normal(size=(60, 3))
    sw = rng.randint(0, 4, size=60)
    est = ConstraintConsistentPolicy(LinearFeatures(), model=model, sigma2=0.5)
    weighted = clone(est).fit(X, V, sample_weight=sw)
    repeated = clone(est).fit(X.repeat(sw, axis=0), V.repeat(sw, axis=0))
    assert_allclose(weighted.predict(X), repeated.predict(X), rtol=1e-7, atol=1e-9)
    # and the weights do matter
    unweighted = clone(est).fit(X, V)
    assert not np.allclose(weighted.predict(X), unweighted.predict(X))


@pytest.mark.parametrize("model", ["parametric", "local_linear"])
def test_ccl_sample_weight_equivalence_check(model):
    # sklearn's own check (15 samples, 30 features: under-determined, so the
    # minimum-norm answer must not depend on the weights either).
    est = ConstraintConsistentPolicy(LinearFeatures(), model=model, sigma2=100.0)
    check_sample_weight_equivalence_on_dense_data(type(est).__name__, est)
