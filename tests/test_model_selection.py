"""Model selection with the default, ground-truth-free score (docs/model-selection.md).

On the toy linear attractor under three 1-D constraints, where the true
policy is known, ``GridSearchCV`` with ``TwoStepNullspaceLearner.score`` must
pick RBF settings whose true unconstrained policy error (nUPE, on held-out
trajectories) is within 2x of the best in the grid. The grid holds clearly
bad settings (far too narrow kernels), so a score that does not track the
truth fails. Both cross-validation designs of the guide are tested:

(a) folds over task spaces (``GroupKFold`` on the task-space label): each
    held-out task space has no step-1 model, and ``score`` fits one on it;
(b) folds over trajectories (``GroupKFold`` on trajectory ids) with the
    task-space labels routed to the estimator under the alias ``task_space``.
"""

import itertools

import numpy as np
import pytest
import sklearn
from sklearn.base import clone
from sklearn.exceptions import ConvergenceWarning
from sklearn.model_selection import GridSearchCV, GroupKFold, cross_validate

from sklearn_nullspace import (
    ConstraintConsistentPolicy,
    NullspaceComponentRegressor,
    RBFFeatures,
    TwoStepNullspaceLearner,
)
from sklearn_nullspace.datasets import make_toy
from sklearn_nullspace.metrics import (
    neg_log_inconsistency_scorer,
    unconstrained_policy_error,
)

pytestmark = pytest.mark.filterwarnings("ignore", category=ConvergenceWarning)

N_CENTERS = [4, 16]
# 0.05 is far narrower than the grid spacing (piecewise-constant features);
# 30 is far wider than the data (nearly affine features, right for a linear
# attractor).
WIDTHS = [0.05, 1.0, 30.0]
SETTINGS = list(itertools.product(N_CENTERS, WIDTHS))
# Step 1 and step 2 use the same RBF settings: one grid point each.
PARAM_GRID = [
    {
        "nullspace__basis__n_centers": [n],
        "nullspace__basis__width": [w],
        "policy__basis__n_centers": [n],
        "policy__basis__width": [w],
    }
    for n, w in SETTINGS
]


def _learner():
    return TwoStepNullspaceLearner(
        NullspaceComponentRegressor(
            RBFFeatures(centers="grid"), n_restarts=0, max_iter=60, random_state=0
        ),
        ConstraintConsistentPolicy(RBFFeatures(centers="grid")),
    )


def _with_setting(est, n_centers, width):
    return est.set_params(
        nullspace__basis__n_centers=n_centers,
        nullspace__basis__width=width,
        policy__basis__n_centers=n_centers,
        policy__basis__width=width,
    )


@pytest.fixture(scope="module")
def problem():
    """Training data, and the true nUPE of every setting on held-out data."""
    train = make_toy(10, 15, policy="linear", n_constraints=3, random_state=0)
    # New trajectories under the same constraints and policy.
    test = make_toy(
        10,
        15,
        policy="linear",
        n_constraints=3,
        constraints=train.constraints,
        random_state=100,
    )
    true_error = []
    for n_centers, width in SETTINGS:
        est = _with_setting(_learner(), n_centers, width)
        est.fit(train.X, train.U, train.groups)
        true_error.append(unconstrained_policy_error(test.pi, est.predict(test.X)))
    true_error = np.asarray(true_error)
    # The grid must be able to fail the test: most settings are far off.
    assert true_error.max() > 10 * true_error.min()
    assert (true_error <= 2 * true_error.min()).sum() <= len(SETTINGS) // 2
    return train, true_error


def _check_choice(gs, true_error):
    chosen = SETTINGS.index(
        (
            gs.best_params_["nullspace__basis__n_centers"],
            gs.best_params_["nullspace__basis__width"],
        )
    )
    scores = gs.cv_results_["mean_test_score"]
    assert np.isfinite(scores).all()
    # Within 2x of the best, or exact to rounding like it (two settings here
    # recover the policy to nUPE 1e-11).
    assert true_error[chosen] <= max(2 * true_error.min(), 1e-9), (
        f"chose {SETTINGS[chosen]} with nUPE {true_error[chosen]:.3g}; best in the "
        f"grid is {SETTINGS[int(np.argmin(true_error))]} with {true_error.min():.3g}; "
        f"scores {np.round(scores, 3).tolist()}, nUPE "
        f"{np.round(true_error, 3).tolist()}"
    )
    # The truly worst setting is not ranked in the top half.
    worst = int(np.argmax(true_error))
    assert gs.cv_results_["rank_test_score"][worst] > len(SETTINGS) // 2


def test_grid_search_over_task_space_folds(problem):
    train, true_error = problem
    cv = GroupKFold(n_splits=3)
    with sklearn.config_context(enable_metadata_routing=True):
        gs = GridSearchCV(_learner(), PARAM_GRID, cv=cv, error_score="raise", n_jobs=1)
        gs.fit(train.X, train.U, groups=train.groups)
    _check_choice(gs, true_error)
    assert gs.best_estimator_.groups_.tolist() == [0, 1, 2]
    # Each fold trains on two task spaces and scores the third, unseen one.
    train_idx, test_idx = next(cv.split(train.X, train.U, train.groups))
    held_out = np.unique(train.groups[test_idx])
    assert not np.isin(held_out, train.groups[train_idx]).any()
    est = clone(_learner()).set_params(**gs.cv_results_["params"][gs.best_index_])
    est.fit(train.X[train_idx], train.U[train_idx], train.groups[train_idx])
    expected = est.score(train.X[test_idx], train.U[test_idx], train.groups[test_idx])
    assert gs.cv_results_["split0_test_score"][gs.best_index_] == pytest.approx(
        expected
    )


def test_grid_search_over_trajectory_folds(problem):
    train, true_error = problem
    with sklearn.config_context(enable_metadata_routing=True):
        est = _learner()
        est.set_fit_request(groups="task_space").set_score_request(groups="task_space")
        gs = GridSearchCV(
            est, PARAM_GRID, cv=GroupKFold(n_splits=3), error_score="raise", n_jobs=1
        )
        gs.fit(train.X, train.U, groups=train.trajectory, task_space=train.groups)
    _check_choice(gs, true_error)
    assert gs.best_estimator_.groups_.tolist() == [0, 1, 2]


def test_log_scorer_ranks_by_the_folds_geometric_mean():
    # Each fold's value is -log(1 - score) with the fold's groups routed to
    # score, so a search's mean over folds is minus the log of the plain
    # score's geometric mean error.
    data = make_toy(policy="linear", n_constraints=4, n_trajectories=5, random_state=0)
    learner = _learner().set_params(nullspace__smoothing=1e-4)
    cv = GroupKFold(2)
    with sklearn.config_context(enable_metadata_routing=True):
        result = cross_validate(
            learner,
            data.X,
            data.U,
            cv=cv,
            scoring=neg_log_inconsistency_scorer,
            params={"groups": data.groups},
            return_estimator=True,
            error_score="raise",
        )
    folds = cv.split(data.X, data.U, data.groups)
    for value, est, (_, test) in zip(
        result["test_score"], result["estimator"], folds, strict=True
    ):
        plain = est.score(data.X[test], data.U[test], groups=data.groups[test])
        assert value == pytest.approx(-np.log(1.0 - plain), rel=1e-12)
        # two task spaces per held-out fold: without its groups, score would
        # take them for one
        assert len(np.unique(data.groups[test])) == 2
        mixed = est.score(data.X[test], data.U[test])
        assert value != pytest.approx(-np.log(1.0 - mixed), rel=1e-3)


def test_log_scorer_passes_groups_and_weights_and_rejects_nan():
    class Recorder:
        def __init__(self, value):
            self.value = value

        def score(self, X, y, groups=None, sample_weight=None):
            self.seen = (groups, sample_weight)
            return self.value

    est = Recorder(1.0 - 1e-3)
    X = np.zeros((2, 1))
    assert neg_log_inconsistency_scorer(est, X, X, groups=[0, 1]) == pytest.approx(
        -np.log(1e-3)
    )
    assert est.seen == ([0, 1], None)
    neg_log_inconsistency_scorer(est, X, X, sample_weight=[1.0, 2.0])
    assert est.seen == (None, [1.0, 2.0])
    # a perfect fold ties with every fold better than round-off
    assert neg_log_inconsistency_scorer(Recorder(1.0), X, X) == pytest.approx(
        -np.log(np.finfo(float).eps)
    )
    with pytest.raises(ValueError, match="not finite"):
        neg_log_inconsistency_scorer(Recorder(np.nan), X, X)
    request = neg_log_inconsistency_scorer.get_metadata_routing()
    assert set(request.score.requests) >= {"groups", "sample_weight"}
