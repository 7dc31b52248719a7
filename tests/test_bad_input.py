"""Bad input: every entry point fails with a clear, named error.

One test per case; each asserts the exception type and that the message
names the problem. Rows with ``||u|| = 0`` (a resting robot) are legal and
must not produce NaN anywhere.
"""

import re

import numpy as np
import pytest
from sklearn.exceptions import ConvergenceWarning, NotFittedError
from sklearn.utils._param_validation import InvalidParameterError

from sklearn_nullspace import (
    ConstraintConsistentPolicy,
    LinearFeatures,
    NullspaceComponentRegressor,
    RBFFeatures,
    TwoStepNullspaceLearner,
    metrics,
)
from sklearn_nullspace.datasets import make_toy

# The error tests fit tiny models with few iterations; convergence is not
# what they are about.
pytestmark = pytest.mark.filterwarnings("ignore", category=ConvergenceWarning)


def _nullspace(**kw):
    params = dict(n_restarts=0, max_iter=30, random_state=0)
    params.update(kw)
    return NullspaceComponentRegressor(RBFFeatures(9, centers="grid"), **params)


def _policy(**kw):
    return ConstraintConsistentPolicy(RBFFeatures(9, centers="grid"), **kw)


def _two_step(**kw):
    return TwoStepNullspaceLearner(_nullspace(**kw), _policy())


@pytest.fixture(scope="module")
def toy():
    """Two 1-D constraints in the plane, 180 samples."""
    data = make_toy(6, 15, random_state=0)
    return data.X, data.U, data.groups


@pytest.fixture(scope="module")
def fitted(toy):
    X, U, g = toy
    return {
        "nullspace": _nullspace().fit(X, U, g),
        "policy": _policy().fit(X, U),
        "two_step": _two_step().fit(X, U, g),
    }


# Estimators that take actions ``y`` (and, for the first and last, groups).
SUPERVISED = {"nullspace": _nullspace, "policy": _policy, "two_step": _two_step}
GROUPED = ("nullspace", "two_step")
ALL = {**SUPERVISED, "rbf": lambda: RBFFeatures(9), "linear": LinearFeatures}


def _fit(name, X, U, g=None):
    est = ALL[name]()
    if name in GROUPED:
        return est.fit(X, U, g)
    if name in SUPERVISED:
        return est.fit(X, U)
    return est.fit(X)


def _with(a, value, row=3, col=0):
    a = np.array(a, dtype=float)
    a[row, col] = value
    return a


# -- non-finite values ------------------------------------------------------


@pytest.mark.parametrize("name", sorted(ALL))
def test_nan_in_X_at_fit(name, toy):
    X, U, g = toy
    with pytest.raises(ValueError, match="Input X contains NaN"):
        _fit(name, _with(X, np.nan), U, g)


@pytest.mark.parametrize("name", sorted(ALL))
def test_inf_in_X_at_fit(name, toy):
    X, U, g = toy
    with pytest.raises(ValueError, match="Input X contains infinity"):
        _fit(name, _with(X, np.inf), U, g)


@pytest.mark.parametrize("name", sorted(SUPERVISED))
def test_nan_in_Y_at_fit(name, toy):
    X, U, g = toy
    with pytest.raises(ValueError, match="Input y contains NaN"):
        _fit(name, X, _with(U, np.nan), g)


@pytest.mark.parametrize("name", sorted(SUPERVISED))
def test_inf_in_Y_at_fit(name, toy):
    X, U, g = toy
    with pytest.raises(ValueError, match="Input y contains infinity"):
        _fit(name, X, _with(U, -np.inf), g)


@pytest.mark.parametrize("name", sorted(SUPERVISED))
def test_nan_in_X_at_predict(name, toy, fitted):
    X, _, g = toy
    with pytest.raises(ValueError, match="Input X contains NaN"):
        fitted[name].predict(_with(X, np.nan))


@pytest.mark.parametrize("name", sorted(SUPERVISED))
def test_nan_in_Y_at_score(name, toy, fitted):
    X, U, g = toy
    args = (g,) if name in GROUPED else ()
    with pytest.raises(ValueError, match="Input y contains NaN"):
        fitted[name].score(X, _with(U, np.nan), *args)


def test_nan_in_Y_at_decompose(toy, fitted):
    X, U, g = toy
    with pytest.raises(ValueError, match="Input Y contains NaN"):
        fitted["two_step"].decompose(X, _with(U, np.nan), g)


def test_nan_in_groups(toy):
    X, U, g = toy
    with pytest.raises(ValueError, match="groups contains NaN"):
        _nullspace().fit(X, U, _with(g[:, None], np.nan)[:, 0])


# -- shapes -----------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(SUPERVISED))
def test_Y_rows_differ_from_X_rows_at_fit(name, toy):
    X, U, g = toy
    with pytest.raises(
        ValueError, match=r"inconsistent numbers of samples: \[180, 179\]"
    ):
        _fit(name, X, U[:-1], g)


@pytest.mark.parametrize("name", sorted(SUPERVISED))
def test_Y_rows_differ_from_X_rows_at_score(name, toy, fitted):
    X, U, g = toy
    args = (g,) if name in GROUPED else ()
    with pytest.raises(ValueError, match="y has 179 rows but X has 180 samples"):
        fitted[name].score(X, U[:-1], *args)


@pytest.mark.parametrize("name", sorted(SUPERVISED))
def test_Y_outputs_differ_from_fit_at_score(name, toy, fitted):
    X, U, g = toy
    args = (g,) if name in GROUPED else ()
    with pytest.raises(
        ValueError, match=r"y has 3 output\(s\) but the model was fitted on 2"
    ):
        fitted[name].score(X, np.column_stack([U, U[:, 0]]), *args)


def test_Y_rows_differ_from_X_rows_at_decompose(toy, fitted):
    X, U, g = toy
    with pytest.raises(ValueError, match="Y has 179 rows but X has 180 samples"):
        fitted["two_step"].decompose(X, U[:-1], g)


@pytest.mark.parametrize("name", sorted(ALL))
def test_3d_X(name, toy):
    X, U, g = toy
    with pytest.raises(ValueError, match="Found array with dim 3"):
        _fit(name, X[:, :, None], U, g)


@pytest.mark.parametrize("name", sorted(SUPERVISED))
def test_3d_Y(name, toy):
    X, U, g = toy
    with pytest.raises(ValueError, match="dim 3"):
        _fit(name, X, U[:, :, None], g)


@pytest.mark.parametrize("name", sorted(ALL))
def test_wrong_number_of_features_at_predict(name, toy):
    X, U, g = toy
    est = _fit(name, X, U, g)
    method = est.transform if name in ("rbf", "linear") else est.predict
    with pytest.raises(ValueError, match="X has 3 features, but .* is expecting 2"):
        method(np.ones((4, 3)))


# -- groups -----------------------------------------------------------------


@pytest.mark.parametrize("name", GROUPED)
def test_groups_of_wrong_length_at_fit(name, toy):
    X, U, g = toy
    with pytest.raises(
        ValueError, match="groups has 179 entries but X has 180 samples"
    ):
        _fit(name, X, U, g[:-1])


def test_groups_of_wrong_length_at_predict(toy, fitted):
    X, _, g = toy
    with pytest.raises(ValueError, match="groups has 4 entries but X has 5 samples"):
        fitted["nullspace"].predict(X[:5], g[:4])
    with pytest.raises(ValueError, match="groups has 4 entries but X has 5 samples"):
        fitted["two_step"].predict_nullspace(X[:5], g[:4])


@pytest.mark.parametrize("name", GROUPED)
def test_groups_of_wrong_length_at_score(name, toy, fitted):
    X, U, g = toy
    with pytest.raises(ValueError, match="groups has 4 entries but X has 5 samples"):
        fitted[name].score(X[:5], U[:5], g[:4])


@pytest.mark.parametrize("name", GROUPED)
def test_groups_not_1d(name, toy):
    X, U, g = toy
    with pytest.raises(
        ValueError,
        match=re.escape("groups must be 1-D, got an array of shape (180, 1)"),
    ):
        _fit(name, X, U, g[:, None])


@pytest.mark.parametrize("name", GROUPED)
def test_group_with_one_sample(name, toy):
    X, U, g = toy
    g = g.copy()
    g[0] = 7
    with pytest.raises(
        ValueError,
        match=r"group 7 has 1 sample\(s\); the parametric model needs at least 2",
    ):
        _fit(name, X, U, g)


@pytest.mark.parametrize("name", GROUPED)
def test_group_smaller_than_its_basis(name, toy):
    X, U, g = toy
    g = g.copy()
    g[:5] = 7
    with pytest.raises(
        ValueError, match=r"group 7 has 5 sample\(s\), fewer than the 9 basis functions"
    ):
        _fit(name, X, U, g)


def test_group_too_small_for_local_linear(toy):
    X, U, g = toy
    g = g.copy()
    g[:3] = 7  # a local linear model in 2-D needs n_features + 2 = 4
    with pytest.raises(
        ValueError,
        match=r"group 7 has 3 sample\(s\); the local_linear model needs at least 4",
    ):
        _nullspace(model="local_linear").fit(X, U, g)


def test_string_group_label_named_plainly(toy):
    X, U, g = toy
    labels = np.where(g == 0, "xy", "theta")
    labels[0] = "x"
    with pytest.raises(ValueError, match=r"group 'x' has 1 sample"):
        _nullspace().fit(X, U, labels)


def test_unseen_task_space_too_small_at_score(toy, fitted):
    # score() refits step 1 on an unseen task space: the error names it.
    X, U, _ = toy
    with pytest.raises(
        ValueError, match=r"group 5 has 3 sample\(s\), fewer than the 9 basis"
    ):
        fitted["two_step"].score(X[:3], U[:3], np.full(3, 5))


def test_unknown_group_at_predict(toy, fitted):
    X, U, _ = toy
    unknown = np.full(5, 9)
    msg = re.escape("unknown group label(s) [9]; the model was fitted on groups [0, 1]")
    with pytest.raises(ValueError, match=msg):
        fitted["nullspace"].predict(X[:5], unknown)
    with pytest.raises(ValueError, match=msg):
        fitted["nullspace"].score(X[:5], U[:5], unknown)
    with pytest.raises(ValueError, match=msg):
        fitted["two_step"].predict_nullspace(X[:5], unknown)
    with pytest.raises(ValueError, match=msg):
        fitted["two_step"].decompose(X[:5], U[:5], unknown)


def test_groups_omitted_at_predict_after_several_groups(toy, fitted):
    X, U, _ = toy
    msg = re.escape("groups is required: the model was fitted on 2 groups [0, 1]")
    with pytest.raises(ValueError, match=msg):
        fitted["nullspace"].predict(X[:5])
    with pytest.raises(ValueError, match=msg):
        fitted["nullspace"].score(X[:5], U[:5])
    with pytest.raises(ValueError, match=msg):
        fitted["two_step"].predict_nullspace(X[:5])


# -- all-zero actions and sample weights ------------------------------------


@pytest.mark.parametrize("name", GROUPED)
def test_all_actions_zero(name, toy):
    X, U, g = toy
    with pytest.raises(ValueError, match="all actions of group 0 are zero"):
        _fit(name, X, np.zeros_like(U), g)


@pytest.mark.parametrize("name", GROUPED)
def test_all_actions_of_one_group_zero(name, toy):
    X, U, g = toy
    U = np.where((g == 1)[:, None], 0.0, U)
    with pytest.raises(ValueError, match="all actions of group 1 are zero"):
        _fit(name, X, U, g)


def test_all_policy_targets_zero(toy):
    X, U, _ = toy
    with pytest.raises(ValueError, match="all targets Y are zero"):
        _policy().fit(X, np.zeros_like(U))


def test_all_sample_weights_zero(toy):
    X, U, _ = toy
    with pytest.raises(ValueError, match="sample_weight|[Ss]ample weights"):
        _policy().fit(X, U, sample_weight=np.zeros(len(X)))


def test_negative_sample_weights(toy):
    X, U, _ = toy
    with pytest.raises(
        ValueError, match="Negative values in data passed to `sample_weight`"
    ):
        _policy().fit(X, U, sample_weight=-np.ones(len(X)))


# -- use before fit ---------------------------------------------------------


@pytest.mark.parametrize("name", sorted(ALL))
def test_not_fitted(name, toy):
    X, U, g = toy
    est = ALL[name]()
    method = est.transform if name in ("rbf", "linear") else est.predict
    with pytest.raises(NotFittedError, match="is not fitted yet"):
        method(X)


@pytest.mark.parametrize("name", sorted(SUPERVISED))
def test_not_fitted_score(name, toy):
    X, U, _ = toy
    with pytest.raises(NotFittedError, match="is not fitted yet"):
        SUPERVISED[name]().score(X, U)


def test_not_fitted_two_step_methods(toy):
    X, U, g = toy
    with pytest.raises(NotFittedError, match="is not fitted yet"):
        _two_step().predict_nullspace(X, g)
    with pytest.raises(NotFittedError, match="is not fitted yet"):
        _two_step().decompose(X, U, g)


# -- invalid parameters -----------------------------------------------------

INVALID = [
    (NullspaceComponentRegressor, {"model": "foo"}, "model"),
    (NullspaceComponentRegressor, {"n_restarts": -1}, "n_restarts"),
    (NullspaceComponentRegressor, {"init": "random"}, "init"),
    (NullspaceComponentRegressor, {"sigma2": 0.0}, "sigma2"),
    (NullspaceComponentRegressor, {"alpha": -1.0}, "alpha"),
    (NullspaceComponentRegressor, {"smoothing": -1.0}, "smoothing"),
    (NullspaceComponentRegressor, {"max_iter": 0}, "max_iter"),
    (NullspaceComponentRegressor, {"tol": -1.0}, "tol"),
    (NullspaceComponentRegressor, {"basis": "rbf"}, "basis"),
    (ConstraintConsistentPolicy, {"model": "foo"}, "model"),
    (ConstraintConsistentPolicy, {"alpha": -1.0}, "alpha"),
    (ConstraintConsistentPolicy, {"sigma2": -1.0}, "sigma2"),
    (TwoStepNullspaceLearner, {"nullspace": "foo"}, "nullspace"),
    (TwoStepNullspaceLearner, {"policy": 3}, "policy"),
    (RBFFeatures, {"n_centers": 0}, "n_centers"),
    (RBFFeatures, {"width": -1.0}, "width"),
    (RBFFeatures, {"width": "median"}, "width"),
    (RBFFeatures, {"centers": "random"}, "centers"),
]


@pytest.mark.parametrize(
    "cls, params, param", INVALID, ids=[f"{c.__name__}-{p}" for c, _, p in INVALID]
)
def test_invalid_parameter(cls, params, param, toy):
    X, U, g = toy
    est = cls(**params)
    with pytest.raises(
        InvalidParameterError, match=f"The '{param}' parameter of {cls.__name__}"
    ):
        if cls in (RBFFeatures,):
            est.fit(X)
        elif cls is ConstraintConsistentPolicy:
            est.fit(X, U)
        else:
            est.fit(X, U, g)


def test_rbf_grid_needs_a_perfect_power(toy):
    X, _, _ = toy
    with pytest.raises(
        ValueError, match=r"needs n_centers to be k \*\* n_features; n_centers=10"
    ):
        RBFFeatures(10, centers="grid").fit(X)


def test_rbf_kmeans_needs_enough_samples(toy):
    X, _, _ = toy
    with pytest.raises(
        ValueError, match=r"n_centers=36 needs at least as many samples, got 10"
    ):
        RBFFeatures(36).fit(X[:10])


# -- resting robot: rows with ||u|| = 0 are legal ---------------------------


@pytest.mark.filterwarnings("error::RuntimeWarning")
@pytest.mark.parametrize("model", ["parametric", "local_linear"])
def test_rows_at_rest_give_no_nan(model):
    data = make_toy(6, 15, random_state=1)
    X, U, g = data.X, data.U.copy(), data.groups
    rest = np.zeros(len(X), dtype=bool)
    rest[::7] = True
    U[rest] = 0.0
    est = TwoStepNullspaceLearner(
        _nullspace(model=model, sigma2=1.0, max_iter=100),
        _policy(model=model, sigma2=1.0),
    ).fit(X, U, g)
    V = est.predict_nullspace(X, g)
    P = est.predict(X)
    task, ns = est.decompose(X, U, g)
    assert np.isfinite(est.nullspace_.training_error_).all()
    for a in (V, P, task, ns):
        assert np.isfinite(a).all()
    scores = [
        est.score(X, U, g),
        est.score(X, U, g + 10),  # unseen task spaces: step 1 refitted
        est.nullspace_.score(X, U, g),
        est.policy_.score(X, V),
    ]
    assert np.isfinite(scores).all()
    errors = [
        metrics.projection_error(U, V),
        metrics.inconsistency_error(U, P),
        metrics.nullspace_error(data.ns, V),
        metrics.unconstrained_policy_error(data.pi, P),
        metrics.constrained_policy_error(data.pi, P, data.N),
    ]
    assert np.isfinite(errors).all()
    # At rest the whole action is the task part: nothing is left unexplained.
    assert np.allclose(task[rest] + ns[rest], 0.0)


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_policy_drops_rows_at_rest():
    # CCL on raw actions: a zero action carries no direction and is dropped.
    rng = np.random.RandomState(0)
    X = rng.uniform(-1, 1, size=(80, 2))
    pi = -X
    masks = np.where(rng.rand(80, 1) < 0.5, [1.0, 0.0], [0.0, 1.0])
    V = masks * pi
    V[:10] = 0.0
    est = ConstraintConsistentPolicy(LinearFeatures()).fit(X, V)
    assert est.n_dropped_ == 10
    assert np.allclose(est.predict(X), pi)
    assert np.isfinite(est.score(X, V))


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_metrics_with_zero_rows():
    rng = np.random.RandomState(0)
    u = rng.normal(size=(20, 3))
    v = rng.normal(size=(20, 3))
    u[:4] = 0.0
    v[2:6] = 0.0
    for value in (
        metrics.projection_error(u, v),
        metrics.inconsistency_error(u, v),
        metrics.nullspace_error(u, v),
        metrics.unconstrained_policy_error(u, v),
    ):
        assert np.isfinite(value)
    # A zero action projects to zero (E1 counts ||v||^2); a zero prediction
    # defines a zero projection (the row counts nothing).
    vv = (v * v).sum(1)
    proj = ((u * v).sum(1) / np.where(vv > 0, vv, 1.0))[:, None] * v
    expected = ((proj - v) ** 2).sum(1).mean() / u.var(axis=0).sum()
    assert np.isclose(metrics.projection_error(u, v), expected)


@pytest.mark.parametrize("name", list(SUPERVISED))
@pytest.mark.parametrize(
    "weights, message",
    [(np.zeros, "zero for every sample"), (lambda n: -np.ones(n), "non-negative")],
    ids=["zeros", "negative"],
)
def test_score_rejects_weights_that_weigh_nothing(fitted, toy, name, weights, message):
    # Used to raise ZeroDivisionError (numpy's weighted average of nothing).
    X, U, g = toy
    args = (X, U, g) if name in GROUPED else (X, U)
    with pytest.raises(ValueError, match=message):
        fitted[name].score(*args, sample_weight=weights(len(X)))


@pytest.mark.parametrize("name", list(ALL))
@pytest.mark.parametrize("scale, word", [(1e155, "large"), (1e-300, "larger than")])
def test_states_beyond_the_computable_range_are_named(toy, name, scale, word):
    # Squared distances of such states overflow (or underflow): predictions
    # used to come back NaN, fits to fail with "SVD did not converge".
    X, U, g = toy
    with pytest.raises(ValueError, match=f"X has .*{word}"):
        _fit(name, X * scale, U, g)


@pytest.mark.parametrize("name", list(ALL))
def test_predicting_at_huge_states_is_refused_not_nan(fitted, toy, name):
    X, U, g = toy
    est = fitted.get(name) or _fit(name, X, U, g)
    method = est.transform if name in ("rbf", "linear") else est.predict
    args = (g,) if name == "nullspace" else ()
    with pytest.raises(ValueError, match="X has entries as large as 1e"):
        method(_with(X, 1e155), *args)


@pytest.mark.parametrize("name", list(SUPERVISED))
@pytest.mark.parametrize("value, word", [(1e155, "large"), (1e-300, "larger than")])
def test_actions_beyond_the_computable_range_are_named(fitted, toy, name, value, word):
    # Fits: "Found array with 0 sample(s)" or "all targets Y are zero" before;
    # scores: NaN or -inf.
    X, U, g = toy
    args = (g,) if name in GROUPED else ()
    bad = U * value if value < 1 else _with(U, value)
    with pytest.raises(ValueError, match=f"y has .*{word}"):
        _fit(name, X, bad, g)
    with pytest.raises(ValueError, match=f"y has .*{word}"):
        fitted[name].score(X, bad, *args)


@pytest.mark.parametrize("width", [1e160, 1e-160])
def test_rbf_widths_beyond_the_computable_range_are_refused(toy, width):
    with pytest.raises(ValueError, match="width"):
        RBFFeatures(9, width=width).fit(toy[0])


@pytest.mark.parametrize("name", list(SUPERVISED))
def test_sparse_actions_are_refused_by_name(toy, name):
    from scipy.sparse import csr_matrix

    X, U, g = toy
    with pytest.raises(TypeError, match="sparse"):
        _fit(name, X, csr_matrix(U), g)


def test_metrics_refuse_values_whose_squares_overflow():
    a = np.ones((5, 2))
    with pytest.raises(ValueError, match="ns_pred has entries as large"):
        metrics.nullspace_error(a * [[1, 2]], a * 1e155)


@pytest.mark.parametrize(
    "other, error, message",
    [
        (np.nan, ValueError, "missing label"),
        (None, ValueError, "missing label"),
        (1, TypeError, "mixes labels"),
    ],
    ids=["nan", "none", "mixed"],
)
@pytest.mark.parametrize("name", GROUPED)
def test_object_labels_must_be_present_and_of_one_kind(
    toy, name, other, error, message
):
    # Used to fail with "'<' not supported between instances of ..." or
    # "group nan has 0 sample(s)".
    X, U, _ = toy
    g = np.array(["a"] * (len(X) // 2) + [other] * (len(X) - len(X) // 2), dtype=object)
    with pytest.raises(error, match=message):
        _fit(name, X, U, g)


def test_constant_actions_of_a_group_are_named(toy):
    # Used to fail with "the reference has zero variance", naming neither.
    X, U, g = toy
    U = np.where(g[:, None] == g[0], [0.5, -0.2], U)
    with pytest.raises(ValueError, match=f"actions y of group {g[0]} are all equal"):
        _nullspace().fit(X, U, g)


def test_one_huge_state_cell_is_named_for_local_linear_step1(toy):
    # Used to surface as "Input ns_pred contains NaN", an internal name.
    X, U, g = toy
    est = NullspaceComponentRegressor(model="local_linear", sigma2=1.0, max_iter=10)
    with pytest.raises(ValueError, match="X has entries as large as 1e"):
        est.fit(_with(X, 1e300), U, g)
