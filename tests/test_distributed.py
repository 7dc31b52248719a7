"""Groups, restarts and experiment trials move to a Dask cluster through joblib."""

import joblib
import numpy as np
import pytest

from paper._common import run_parallel
from sklearn_nullspace import NullspaceComponentRegressor, RBFFeatures
from sklearn_nullspace.datasets import make_planar_arm

distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    )
    with distributed.Client(cluster) as c:
        yield c
    cluster.close()


def _square(x):
    return x * x


@pytest.mark.filterwarnings("ignore::sklearn.exceptions.ConvergenceWarning")
def test_fit_on_dask_equals_sequential(client):
    data = make_planar_arm(n_trajectories=8, n_steps=20, random_state=0)

    def fit():
        est = NullspaceComponentRegressor(
            RBFFeatures(9), max_iter=40, n_jobs=2, random_state=0
        )
        return est.fit(data.X, data.U, groups=data.groups)

    with joblib.parallel_config(backend="sequential"):
        reference = fit()
    with (
        distributed.get_task_stream(client) as stream,
        joblib.parallel_config(backend="dask"),
    ):
        on_dask = fit()
    assert len(stream.data) > 0  # the LM runs did go through the cluster
    # every LM run uses one BLAS thread, so the results are the same bit for bit
    np.testing.assert_array_equal(
        on_dask.predict(data.X, data.groups), reference.predict(data.X, data.groups)
    )
    np.testing.assert_array_equal(on_dask.n_iter_, reference.n_iter_)


def test_experiment_trials_on_dask(client):
    with joblib.parallel_config(backend="dask"):
        out = run_parallel(
            _square, [{"x": i} for i in range(5)], n_jobs=2, desc="t", progress=False
        )
    assert out == [0, 1, 4, 9, 16]
