"""Fuzz of the public API and the command line: a clear error or finite output.

Each entry point gets arbitrary (small) inputs from hypothesis: states and
actions with extreme, tiny, zero, repeated or non-finite values, odd shapes,
group labels of every kind. The contract: the call either succeeds and
everything it returns is finite, or it raises a ``ValueError`` or
``TypeError`` (scikit-learn's own types derive from them) whose message is
not empty. Nothing else -- no ZeroDivisionError, OverflowError, IndexError,
no NaN or inf -- may leave the package. ``derandomize=True`` makes the runs
repeatable; the example counts keep the module under about 45 s.
"""

import io
import warnings
from contextlib import redirect_stderr, redirect_stdout

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from sklearn_nullspace import (
    ConstraintConsistentPolicy,
    LinearFeatures,
    LocalLinearRegressor,
    NullspaceComponentRegressor,
    RBFFeatures,
    TaskConstraintEstimator,
    TwoStepNullspaceLearner,
    metrics,
)
from sklearn_nullspace import __main__ as cli

FUZZ = settings(
    derandomize=True,
    deadline=None,
    max_examples=60,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

# Values that broke the package once: huge, tiny, zero, and non-finite.
SPECIAL = st.sampled_from([0.0, 1e-300, -1e-300, 1e-100, 1e100, 1e155, 1e300, -1.0])
VALUES = st.one_of(
    st.floats(-3, 3, allow_nan=False, width=64),
    SPECIAL,
    st.sampled_from([np.nan, np.inf, -np.inf]),
)
LABELS = st.one_of(
    st.sampled_from([0, 1, 2]),
    st.sampled_from(["a", "b"]),
    st.sampled_from([None, np.nan, 1.5]),
)


def _mostly_finite(draw, shape, adversarial):
    """Well-scaled values; adversarial ones get a few special values too."""
    base = draw(
        arrays(np.float64, shape, elements=st.floats(-2, 2, allow_nan=False, width=64))
    )
    if adversarial and draw(st.booleans()):
        flat = base.reshape(-1)
        for _ in range(draw(st.integers(1, 3))):
            if flat.size:
                flat[draw(st.integers(0, flat.size - 1))] = draw(VALUES)
    return base


@st.composite
def demonstrations(draw, max_samples=40):
    """States, actions and groups: mostly well-formed, sometimes adversarial.

    Seven draws in ten are clean demonstrations (enough samples, matching
    shapes, two groups), so that fits succeed and their outputs are checked;
    the others vary the size, the shapes, the values and the labels.
    """
    clean = draw(st.integers(0, 9)) < 7
    low = min(12, max_samples)
    n = draw(st.integers(low, max_samples) if clean else st.integers(0, max_samples))
    d = draw(st.integers(1, 3))
    X = _mostly_finite(draw, (n, d), adversarial=not clean)
    if clean:
        # Smooth actions of the states, so that they vary (hypothesis favours
        # zeros, and constant actions are rightly refused).
        seed = draw(st.integers(0, 2**16))
        rng = np.random.default_rng(seed)
        X = X + rng.uniform(-1, 1, size=X.shape)
        U = np.sin(X @ rng.normal(size=(d, d))) + 0.1 * rng.normal(size=(n, d))
    else:
        width = draw(st.sampled_from([d, 1, d + 1]))
        U = _mostly_finite(draw, (n, width), adversarial=True)
    kind = "two" if clean else draw(st.sampled_from(["none", "two", "labels"]))
    if kind == "none":
        groups = None
    elif kind == "two":
        groups = np.arange(n) % 2
    else:
        groups = np.array([draw(LABELS) for _ in range(n)], dtype=object)
    return X, U, groups


def _finite(result):
    parts = result if isinstance(result, tuple) else (result,)
    for part in parts:
        assert np.all(np.isfinite(np.asarray(part, dtype=float))), part


def _contract(call):
    """Run ``call``; a clear ValueError/TypeError or a finite result."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # convergence and k-means warnings
        try:
            result = call()
        except (ValueError, TypeError) as exc:
            assert str(exc).strip(), f"{type(exc).__name__} without a message"
            return None
    if result is not None and not hasattr(result, "fit"):
        _finite(result)
    return result


def _step1(model="parametric"):
    if model == "local_linear":
        return NullspaceComponentRegressor(
            model="local_linear", sigma2=1.0, max_iter=15, random_state=0
        )
    return NullspaceComponentRegressor(
        RBFFeatures(4, random_state=0), n_restarts=1, max_iter=15, random_state=0
    )


ESTIMATORS = {
    "step1": lambda: _step1(),
    "step1_local": lambda: _step1("local_linear"),
    "policy": lambda: ConstraintConsistentPolicy(RBFFeatures(4, random_state=0)),
    "policy_local": lambda: ConstraintConsistentPolicy(
        model="local_linear", sigma2=1.0
    ),
    "direct": lambda: LocalLinearRegressor(sigma2=1.0),
    "two_step": lambda: TwoStepNullspaceLearner(
        _step1(), ConstraintConsistentPolicy(RBFFeatures(4, random_state=0))
    ),
    "two_step_constraint": lambda: TwoStepNullspaceLearner(
        _step1(),
        ConstraintConsistentPolicy(RBFFeatures(4, random_state=0)),
        constraint=_constraint().set_params(loss="squared"),  # one round: time
    ),
}
GROUPED = {"step1", "step1_local", "two_step", "two_step_constraint"}


def _constraint():
    return TaskConstraintEstimator(
        basis=RBFFeatures(3, random_state=0), max_iter=10, random_state=0
    )


# The two-step learner with a constraint fits two models more per example;
# fewer examples keep the module's time.
_EXAMPLES = {"two_step_constraint": 35}


@pytest.mark.parametrize("name", list(ESTIMATORS))
def test_estimators_fail_clearly_or_give_finite_output(name):
    run = settings(FUZZ, max_examples=_EXAMPLES.get(name, 100))(
        given(data=demonstrations(), extra=st.data())(_fuzz_estimator)
    )
    run(name=name)


def _fuzz_estimator(name, data, extra):
    X, U, groups = data
    est = ESTIMATORS[name]()
    grouped = name in GROUPED
    kw = {"groups": groups} if grouped else {}
    if _contract(lambda: est.fit(X, U, **kw)) is None:
        return
    # Queries near the training states (other rows, sometimes special values),
    # with the fitted width and the fitted groups.
    n = extra.draw(st.integers(1, 10))
    rng = np.random.default_rng(extra.draw(st.integers(0, 2**16)))
    rows = rng.integers(0, len(X), size=n)
    Xq = X[rows] + rng.normal(scale=0.3, size=(n, X.shape[1]))
    Uq = U[rows] + rng.normal(scale=0.1, size=(n, U.shape[1]))
    if extra.draw(st.booleans()):
        Xq[extra.draw(st.integers(0, n - 1)), 0] = extra.draw(VALUES)
    seen = getattr(est, "groups_", None)
    gq = None if seen is None else np.resize(seen, n)
    qkw = {"groups": gq} if grouped else {}
    predict_kw = {"groups": gq} if name.startswith("step1") else {}
    _contract(lambda: est.predict(Xq, **predict_kw))
    _contract(lambda: est.score(Xq, Uq, **qkw))
    if name.startswith("two_step"):
        _contract(lambda: est.predict_nullspace(Xq, groups=gq))
        _contract(lambda: est.decompose(Xq, Uq, groups=gq))
    if name == "two_step_constraint":
        _contract(lambda: est.predict_projection(Xq, groups=gq))


@settings(FUZZ, max_examples=80)
@given(data=demonstrations(), extra=st.data())
def test_constraint_estimator_fails_clearly_or_gives_finite_output(data, extra):
    X, U, groups = data
    est = _constraint()
    actions = {"actions": U * 2.0} if extra.draw(st.booleans()) else {}
    if _contract(lambda: est.fit(X, U, groups=groups, **actions)) is None:
        return
    n = extra.draw(st.integers(1, 10))
    rng = np.random.default_rng(extra.draw(st.integers(0, 2**16)))
    rows = rng.integers(0, len(X), size=n)
    Xq = X[rows] + rng.normal(scale=0.3, size=(n, X.shape[1]))
    if extra.draw(st.booleans()):
        Xq[extra.draw(st.integers(0, n - 1)), 0] = extra.draw(VALUES)
    gq = np.resize(est.groups_, n)
    _contract(lambda: est.predict_constraint(Xq, groups=gq))
    _contract(lambda: est.predict_projection(Xq, groups=gq))
    _contract(lambda: est.score(Xq, U[rows], groups=gq))


@pytest.mark.parametrize("features", [RBFFeatures, LinearFeatures])
@FUZZ
@given(data=demonstrations(), width=st.one_of(st.just("mean_distance"), SPECIAL))
def test_feature_maps_fail_clearly_or_give_finite_output(features, data, width):
    X = data[0]
    est = features(3, width=width) if features is RBFFeatures else features()
    if _contract(lambda: est.fit(X)) is not None:
        _contract(lambda: est.transform(X))


@FUZZ
@given(
    a=demonstrations(),
    b=demonstrations(),
    weights=st.none() | st.sampled_from(["zeros", "mixed"]),
)
def test_metrics_fail_clearly_or_give_finite_output(a, b, weights):
    y_true, y_pred = a[1], b[1][: len(a[1])]
    w = None
    if weights == "zeros":
        w = np.zeros(len(y_true))
    elif weights == "mixed":
        w = np.arange(len(y_true)) % 2
    for f in (
        metrics.nullspace_error,
        metrics.projection_error,
        metrics.unconstrained_policy_error,
    ):
        _contract(lambda f=f: f(y_true, y_pred, sample_weight=w))


@settings(FUZZ, max_examples=25)
@given(
    data=demonstrations(max_samples=30),
    state=st.sampled_from(["x0", "x0,x1", "", " , ", "nope"]),
    model_bytes=st.sampled_from([b"", b"junk", cli.MODEL_HEADER + b"\x80junk"]),
)
def test_cli_never_shows_a_traceback(tmp_path_factory, data, state, model_bytes):
    X, U, groups = data
    folder = tmp_path_factory.mktemp("cli")
    frame = pd.DataFrame(X, columns=[f"x{i}" for i in range(X.shape[1])])
    for i in range(U.shape[1]):
        frame[f"u{i}"] = U[:, i]
    frame["g"] = np.zeros(len(X), int) if groups is None else groups
    csv = folder / "demos.csv"
    frame.to_csv(csv, index=False)
    bad_model = folder / "bad.joblib"
    bad_model.write_bytes(model_bytes)
    action = ",".join(f"u{i}" for i in range(U.shape[1]))
    runs = [
        [
            "fit",
            str(csv),
            "--state",
            state,
            "--action",
            action,
            "--group",
            "g",
            "--rbf",
            "3",
            "--policy-rbf",
            "3",
            "-o",
            str(folder / "m.joblib"),
        ],
        ["predict", str(bad_model), str(csv), "-o", str(folder / "p.csv")],
    ]
    for argv in runs:
        out, err = io.StringIO(), io.StringIO()
        with redirect_stdout(out), redirect_stderr(err), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            status = cli.main(argv)
        assert status in (0, 2)
        if status == 2:
            lines = err.getvalue().strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith("error: "), lines
        else:
            assert "Traceback" not in err.getvalue()
