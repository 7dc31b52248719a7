"""Bit-identical results on every joblib backend, ``n_jobs`` and BLAS thread count."""

import warnings

import joblib
import numpy as np
import pytest
from sklearn.exceptions import ConvergenceWarning
from threadpoolctl import threadpool_info, threadpool_limits

from sklearn_nullspace import (
    ConstraintConsistentPolicy,
    NullspaceComponentRegressor,
    RBFFeatures,
    TwoStepNullspaceLearner,
)
from sklearn_nullspace.datasets import make_planar_arm


@pytest.fixture(scope="module")
def arm():
    return make_planar_arm(n_trajectories=8, n_steps=20, random_state=0)


def _fit(arm, n_jobs):
    learner = TwoStepNullspaceLearner(
        NullspaceComponentRegressor(
            RBFFeatures(12), n_restarts=2, max_iter=60, n_jobs=n_jobs, random_state=0
        ),
        ConstraintConsistentPolicy(RBFFeatures(20, random_state=0)),
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        learner.fit(arm.X, arm.U, arm.groups)
    return learner.predict_nullspace(arm.X, arm.groups), learner.predict(arm.X)


def _blas_threads():
    info = threadpool_info()
    return [lib["num_threads"] for lib in info if lib["user_api"] == "blas"]


@pytest.fixture(scope="module")
def reference(arm):
    with joblib.parallel_config(backend="sequential"), threadpool_limits(1):
        return _fit(arm, 1)


@pytest.mark.parametrize("backend", ["loky", "threading"])
@pytest.mark.parametrize("n_jobs", [1, 2])
@pytest.mark.parametrize("blas_threads", [None, 1, 2])
def test_same_bits_for_any_backend_jobs_and_blas_threads(
    arm, reference, backend, n_jobs, blas_threads
):
    before = _blas_threads()
    with joblib.parallel_config(backend=backend), threadpool_limits(blas_threads):
        inside = _blas_threads()
        ns, pi = _fit(arm, n_jobs)
        assert _blas_threads() == inside  # the caller's limit is back after fit
    assert _blas_threads() == before
    np.testing.assert_array_equal(ns, reference[0])
    np.testing.assert_array_equal(pi, reference[1])


def test_concurrent_fits_in_threads_agree_and_restore_the_limit(arm, reference):
    # Fits in threads enter and leave the one-thread limit concurrently: each
    # gives the reference's bits, and the process keeps its thread count.
    before = _blas_threads()
    results = joblib.Parallel(n_jobs=3, backend="threading")(
        joblib.delayed(_fit)(arm, 2) for _ in range(3)
    )
    assert _blas_threads() == before
    for ns, pi in results:
        np.testing.assert_array_equal(ns, reference[0])
        np.testing.assert_array_equal(pi, reference[1])
