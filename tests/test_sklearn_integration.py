"""scikit-learn integration beyond the common checks.

clone / pickle round trips, Pipeline, GridSearchCV with GroupKFold and
``groups`` passed by metadata routing, pandas input, float32 input and
reproducibility across ``n_jobs``.
"""

import pickle
import warnings

import joblib
import numpy as np
import pytest
import sklearn
from numpy.testing import assert_allclose, assert_array_equal
from sklearn.base import clone
from sklearn.exceptions import ConvergenceWarning
from sklearn.model_selection import GridSearchCV, GroupKFold, cross_validate
from sklearn.pipeline import Pipeline, make_pipeline
from sklearn.preprocessing import StandardScaler

from sklearn_nullspace import (
    ConstraintConsistentPolicy,
    LinearFeatures,
    NullspaceComponentRegressor,
    RBFFeatures,
    TwoStepNullspaceLearner,
)
from sklearn_nullspace.datasets import make_toy

pytestmark = pytest.mark.filterwarnings("ignore", category=ConvergenceWarning)


def _nullspace(**kw):
    params = dict(n_restarts=1, max_iter=60, random_state=0)
    params.update(kw)
    return NullspaceComponentRegressor(RBFFeatures(9, centers="grid"), **params)


def _two_step(**kw):
    return TwoStepNullspaceLearner(
        _nullspace(**kw), ConstraintConsistentPolicy(RBFFeatures(9, centers="grid"))
    )


@pytest.fixture(scope="module")
def toy():
    data = make_toy(8, 15, policy="linear", random_state=0)
    return data.X, data.U, data.groups, data.trajectory


@pytest.fixture(scope="module")
def two_step(toy):
    X, U, g, _ = toy
    return _two_step().fit(X, U, g)


def _predictions(est, X, g):
    """Every prediction an estimator offers, as a tuple of arrays."""
    if isinstance(est, TwoStepNullspaceLearner):
        return est.predict(X), est.predict_nullspace(X, g)
    if isinstance(est, NullspaceComponentRegressor):
        return (est.predict(X, g),)
    if isinstance(est, ConstraintConsistentPolicy):
        return (est.predict(X),)
    return (est.transform(X),)


def _fit(est, X, U, g):
    if isinstance(est, (TwoStepNullspaceLearner, NullspaceComponentRegressor)):
        return est.fit(X, U, g)
    if isinstance(est, ConstraintConsistentPolicy):
        return est.fit(X, U)
    return est.fit(X)


ESTIMATORS = {
    "rbf": lambda: RBFFeatures(9, random_state=0),
    "linear": LinearFeatures,
    "nullspace": _nullspace,
    "nullspace_local": lambda: _nullspace(model="local_linear", sigma2=1.0),
    "policy": lambda: ConstraintConsistentPolicy(RBFFeatures(9, random_state=0)),
    "policy_local": lambda: ConstraintConsistentPolicy(
        model="local_linear", sigma2=1.0
    ),
    "two_step": _two_step,
}


# -- clone, pickle ----------------------------------------------------------


@pytest.mark.parametrize("name", sorted(ESTIMATORS))
def test_clone_refits_identically(name, toy):
    X, U, g, _ = toy
    est = _fit(ESTIMATORS[name](), X, U, g)
    again = _fit(clone(est), X, U, g)
    for a, b in zip(_predictions(est, X, g), _predictions(again, X, g), strict=True):
        assert_array_equal(a, b)


@pytest.mark.parametrize("name", sorted(ESTIMATORS))
def test_pickle_round_trip_predicts_identically(name, toy, tmp_path):
    X, U, g, _ = toy
    est = _fit(ESTIMATORS[name](), X, U, g)
    expected = _predictions(est, X, g)
    loaded = pickle.loads(pickle.dumps(est))
    path = tmp_path / "model.joblib"
    joblib.dump(est, path)
    for other in (loaded, joblib.load(path)):
        for a, b in zip(expected, _predictions(other, X, g), strict=True):
            assert_array_equal(a, b)


def test_pickle_round_trip_keeps_score(toy, two_step):
    X, U, g, _ = toy
    loaded = pickle.loads(pickle.dumps(two_step))
    assert loaded.score(X, U, g) == two_step.score(X, U, g)
    assert_array_equal(loaded.decompose(X, U, g)[1], two_step.decompose(X, U, g)[1])


def test_nested_params_round_trip():
    est = _two_step()
    est.set_params(nullspace__basis__n_centers=16, policy__alpha=0.5)
    params = est.get_params()
    assert params["nullspace__basis__n_centers"] == 16
    assert params["policy__alpha"] == 0.5
    assert clone(est).get_params()["nullspace__basis__n_centers"] == 16


# -- Pipeline ---------------------------------------------------------------


def test_pipeline_fits_and_predicts_like_the_steps(toy):
    X, U, g, _ = toy
    pipe = make_pipeline(StandardScaler(), _two_step())
    pipe.fit(X, U, twostepnullspacelearner__groups=g)
    Xs = StandardScaler().fit_transform(X)
    manual = _two_step().fit(Xs, U, g)
    assert pipe[-1].groups_.tolist() == [0, 1]
    assert_array_equal(pipe.predict(X), manual.predict(Xs))
    # Without routing, Pipeline.score passes no groups on (sklearn drops
    # them): the rows are then scored as one new task space.
    assert pipe.score(X, U, groups=g) == manual.score(Xs, U)
    assert manual.score(Xs, U) == manual.score(Xs, U, np.full(len(X), 99))
    assert manual.score(Xs, U) != manual.score(Xs, U, g)


def test_pipeline_with_metadata_routing(toy):
    X, U, g, _ = toy
    Xs = StandardScaler().fit_transform(X)
    manual = _two_step().fit(Xs, U, g)
    with sklearn.config_context(enable_metadata_routing=True):
        # TwoStepNullspaceLearner requests ``groups`` for fit and score by default.
        pipe = Pipeline([("scale", StandardScaler()), ("learn", _two_step())])
        pipe.fit(X, U, groups=g)
        assert pipe[-1].groups_.tolist() == [0, 1]
        assert_array_equal(pipe.predict(X), manual.predict(Xs))
        assert pipe.score(X, U, groups=g) == manual.score(Xs, U, g)


def test_nullspace_pipeline_routes_groups_to_predict(toy):
    X, U, g, _ = toy
    with sklearn.config_context(enable_metadata_routing=True):
        pipe = make_pipeline(StandardScaler(), _nullspace()).fit(X, U, groups=g)
        expected = pipe[-1].predict(pipe[0].transform(X), g)
        assert_array_equal(pipe.predict(X, groups=g), expected)


# -- GridSearchCV with GroupKFold and routing -------------------------------


def test_grid_search_routes_groups(toy):
    X, U, g, traj = toy
    est = _two_step()
    grid = {
        "nullspace__basis__n_centers": [4, 9],
        "nullspace__basis__width": [0.5, 2.0],
    }
    cv = GroupKFold(n_splits=4)
    with sklearn.config_context(enable_metadata_routing=True):
        # The estimator's groups are the task spaces; the folds are over
        # trajectories, so the task-space labels go by an alias.
        est.set_fit_request(groups="task_space").set_score_request(groups="task_space")
        gs = GridSearchCV(est, grid, cv=cv, error_score="raise", n_jobs=1)
        gs.fit(X, U, groups=traj, task_space=g)
    scores = gs.cv_results_["mean_test_score"]
    assert np.isfinite(scores).all() and len(scores) == 4
    assert gs.best_estimator_.groups_.tolist() == [0, 1]
    # Each fold's score is the estimator's own score on that fold, with the
    # task-space labels of the fold passed to fit and to score.
    params = gs.cv_results_["params"][0]
    for k, (train, test) in enumerate(cv.split(X, U, traj)):
        est_k = (
            clone(_two_step()).set_params(**params).fit(X[train], U[train], g[train])
        )
        expected = est_k.score(X[test], U[test], g[test])
        assert gs.cv_results_[f"split{k}_test_score"][0] == pytest.approx(
            expected, rel=1e-12
        )


def test_grid_search_over_task_spaces(toy):
    # GroupKFold over the task spaces themselves: the held-out task space has
    # no step-1 model, and score() refits one on it.
    X, U, g, _ = toy
    grid = {
        "nullspace__basis__n_centers": [4, 9],
        "nullspace__basis__width": [0.5, 2.0],
    }
    with sklearn.config_context(enable_metadata_routing=True):
        gs = GridSearchCV(
            _two_step(), grid, cv=GroupKFold(n_splits=2), error_score="raise"
        )
        gs.fit(X, U, groups=g)
        assert np.isfinite(gs.cv_results_["mean_test_score"]).all()
        assert gs.best_estimator_.groups_.tolist() == [0, 1]
        assert np.isfinite(gs.score(X, U, groups=g))


def test_cross_validate_with_params(toy):
    X, U, g, _ = toy
    pipe = make_pipeline(StandardScaler(), _two_step())
    with sklearn.config_context(enable_metadata_routing=True):
        res = cross_validate(
            pipe, X, U, cv=GroupKFold(2), params={"groups": g}, error_score="raise"
        )
    assert np.isfinite(res["test_score"]).all()


# -- pandas -----------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(ESTIMATORS))
def test_dataframe_input_sets_feature_names(name):
    data = make_toy(8, 15, random_state=0, as_frame=True)
    X, U, g = data.X, data.U, data.groups
    est = _fit(ESTIMATORS[name](), X, U, g)
    assert est.feature_names_in_.tolist() == ["x1", "x2"]
    assert est.n_features_in_ == 2
    as_array = _fit(ESTIMATORS[name](), X.to_numpy(), U.to_numpy(), g.to_numpy())
    with warnings.catch_warnings():
        warnings.simplefilter(
            "error", UserWarning
        )  # "X does not have valid feature names"
        for a, b in zip(
            _predictions(est, X, g),
            _predictions(as_array, X.to_numpy(), g.to_numpy()),
            strict=True,
        ):
            assert_array_equal(np.asarray(a), b)
    with pytest.raises(ValueError, match="feature names"):
        _predictions(est, X[["x2", "x1"]], g)


def test_dataframe_score_and_decompose():
    data = make_toy(8, 15, random_state=0, as_frame=True)
    X, U, g = data.X, data.U, data.groups
    est = _two_step().fit(X, U, g)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        score = est.score(X, U, g)
        task, ns = est.decompose(X, U, g)
    assert np.isfinite(score)
    assert_allclose(task + ns, U.to_numpy())


# -- float32 ----------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(ESTIMATORS))
def test_float32_input(name, toy):
    X, U, g, _ = toy
    X32, U32 = X.astype(np.float32), U.astype(np.float32)
    est = _fit(ESTIMATORS[name](), X32, U32, g)
    # float32 data are used at full precision: same as the upcast data.
    ref = _fit(ESTIMATORS[name](), X32.astype(np.float64), U32.astype(np.float64), g)
    # (RBFFeatures alone runs k-means in float32, as KMeans does.)
    rtol = 1e-5 if name == "rbf" else 1e-10
    for a, b in zip(
        _predictions(est, X32, g),
        _predictions(ref, X32.astype(np.float64), g),
        strict=True,
    ):
        assert np.isfinite(a).all()
        assert_allclose(a, b, rtol=rtol, atol=1e-12)


def test_float32_scores(toy):
    X, U, g, _ = toy
    est = _two_step().fit(X.astype(np.float32), U.astype(np.float32), g)
    assert est.score(X.astype(np.float32), U.astype(np.float32), g) > 0.5


# -- reproducibility --------------------------------------------------------


def test_same_random_state_same_result_for_any_n_jobs(toy):
    X, U, g, _ = toy

    # Default (k-means) basis seeded from the estimator and several restarts.
    def make(n_jobs, seed=3):
        return NullspaceComponentRegressor(
            RBFFeatures(9), n_restarts=3, max_iter=40, n_jobs=n_jobs, random_state=seed
        )

    one = make(1).fit(X, U, g)
    again = make(1).fit(X, U, g)
    two = make(2).fit(X, U, g)
    for other in (again, two):
        assert_array_equal(one.predict(X, g), other.predict(X, g))
        assert_array_equal(one.training_error_, other.training_error_)
        assert_array_equal(one.n_iter_, other.n_iter_)
    # The seed matters: another one places other centres.
    other_seed = make(1, seed=4).fit(X, U, g)
    assert not np.array_equal(
        one.models_[0].basis.centers_, other_seed.models_[0].basis.centers_
    )


def test_two_step_same_random_state_for_any_n_jobs(toy):
    X, U, g, _ = toy

    def make(n_jobs):
        return TwoStepNullspaceLearner(
            NullspaceComponentRegressor(
                RBFFeatures(9), n_restarts=2, max_iter=40, n_jobs=n_jobs, random_state=0
            ),
            ConstraintConsistentPolicy(RBFFeatures(9), random_state=0),
        )

    a = make(1).fit(X, U, g)
    b = make(2).fit(X, U, g)
    assert_array_equal(a.predict(X), b.predict(X))
    assert a.score(X, U, g + 5) == b.score(X, U, g + 5)
