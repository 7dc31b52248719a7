"""ConstraintConsistentPolicyCV: step 2's ridge chosen by held-out task spaces."""

import numpy as np
import pytest
from conftest import make_attractor_demos
from numpy.testing import assert_allclose
from sklearn.base import clone
from sklearn.model_selection import GroupKFold, GroupShuffleSplit, LeaveOneGroupOut

from sklearn_nullspace import (
    ConstraintConsistentPolicy,
    ConstraintConsistentPolicyCV,
    LinearFeatures,
    NullspaceComponentRegressor,
    RBFFeatures,
    TaskConstraintEstimator,
    TwoStepNullspaceLearner,
    select_policy_alpha,
)
from sklearn_nullspace._policy import _two_spaces_held_out, direction_spread
from sklearn_nullspace.datasets import make_planar_arm
from sklearn_nullspace.metrics import unconstrained_policy_error

ALPHAS = (1e-10, 1e-6, 1e-3, 1e-1, 10.0)


def _basis():
    return RBFFeatures(16, centers="grid")


@pytest.fixture(scope="module")
def three_spaces():
    d = make_attractor_demos(angles=(0.3, 1.4, 2.4))
    return d["X"], d["ns"], d["groups"], d["pi"]


def _mean_eigenvalue(policy, X, V):
    """trace of the CCL normal matrix / (d m), made by hand."""
    phi = policy.basis_.transform(X)
    sq = np.sum(V**2, axis=1)
    w = sq / sq.mean()  # weighting="norm"
    return float(np.sum(w[:, None] * phi**2)) / (V.shape[1] * phi.shape[1])


@pytest.mark.parametrize("model", ["parametric", "local_linear"])
def test_scores_are_the_held_out_task_spaces_by_hand(three_spaces, model):
    # Each fold: a ConstraintConsistentPolicy with the absolute penalty
    # rel * (the fold's mean eigenvalue) on the basis placed on all states,
    # scored by its own score on the held-out task space, whose samples are
    # weighted by ||v||^2 as the fit weights its own (weighting="norm").
    X, V, g, _ = three_spaces
    cv = ConstraintConsistentPolicyCV(
        _basis(), model=model, sigma2=0.5, alphas=ALPHAS
    ).fit(X, V, g)
    assert cv.n_splits_ == 3
    for i, (train, test) in enumerate(LeaveOneGroupOut().split(X, V, g)):
        for j, rel in enumerate(ALPHAS):
            path = ConstraintConsistentPolicy(
                _basis(), model=model, sigma2=0.5
            )._fit_path(
                X[train], V[train], None, [rel], relative=True, layout=cv._layout(X)
            )
            weight = np.sum(V[test] ** 2, axis=1)
            expected = path[0].score(X[test], V[test], sample_weight=weight)
            assert_allclose(cv.cv_results_[f"split{i}_test_score"][j], expected)
    scores = np.array([cv.cv_results_[f"split{i}_test_score"] for i in range(3)])
    # one minus the geometric mean of the folds' relative errors
    combined = np.prod(1 - scores, axis=0) ** (1 / 3)
    assert_allclose(cv.cv_results_["mean_test_score"], 1 - combined)
    # the strongest ridge within tolerance of the best combined error ("auto"
    # for components: 0 where the best is at most 0.1, as on these exact ones)
    assert combined.min() <= 0.1
    best = max(j for j in range(len(ALPHAS)) if combined[j] == combined.min())
    assert cv.alpha_ == ALPHAS[best]
    assert cv.best_score_ == pytest.approx(1 - combined[best])


def test_tolerance_trades_the_best_held_out_error_for_a_stronger_ridge(three_spaces):
    X, V, g, _ = three_spaces
    strict = ConstraintConsistentPolicyCV(_basis(), alphas=ALPHAS, tolerance=0).fit(
        X, V, g
    )
    loose = clone(strict).set_params(tolerance=1e6).fit(X, V, g)
    errors = 1 - strict.cv_results_["mean_test_score"]
    assert strict.alpha_ == ALPHAS[int(np.argmin(errors))]
    # a margin of a million admits every candidate whose error is at most
    # 1e6 times the best: the strongest of those
    bound = (1 + 1e6) * errors.min()
    admitted = [a for a, e in zip(ALPHAS, errors, strict=True) if e <= bound]
    assert loose.alpha_ == max(admitted) > strict.alpha_
    assert_allclose(
        loose.cv_results_["mean_test_score"], strict.cv_results_["mean_test_score"]
    )


@pytest.mark.parametrize("noise", [0.1, 1.0])
def test_auto_tolerance_follows_the_folds_error_level(three_spaces, noise):
    # "auto": margin 0.25 where the best combined held-out error is above 0.1
    # (step 1's errors put a floor under the folds'), 0 below; noise of the
    # components' own size raises the floor above 0.1
    X, V, g, _ = three_spaces
    V = V + noise * V.std() * np.random.default_rng(0).standard_normal(V.shape)
    alphas = 10.0 ** np.arange(-10, 2, 0.5)
    auto = ConstraintConsistentPolicyCV(_basis(), alphas=alphas).fit(X, V, g)
    errors = 1 - auto.cv_results_["mean_test_score"]
    above = noise == 1.0
    assert (errors.min() > 0.1) == above
    margin, other = (0.25, 0.0) if above else (0.0, 0.25)
    admitted = alphas[errors <= (1 + margin) * errors.min()]
    assert auto.alpha_ == admitted.max()
    # the other margin would pick another ridge here
    assert clone(auto).set_params(tolerance=other).fit(X, V, g).alpha_ != auto.alpha_


def test_relative_penalty_is_the_mean_eigenvalue(three_spaces):
    X, V, g, _ = three_spaces
    cv = ConstraintConsistentPolicyCV(_basis(), alphas=[1e-3]).fit(X, V, g)
    assert cv.penalty_ == pytest.approx(1e-3 * _mean_eigenvalue(cv, X, V), rel=1e-8)
    # and the final fit is the plain policy with that absolute penalty
    plain = ConstraintConsistentPolicy(_basis(), alpha=cv.penalty_).fit(X, V)
    assert_allclose(cv.predict(X), plain.predict(X), rtol=1e-9, atol=1e-12)


def test_choice_does_not_depend_on_the_scale_or_the_sample_count(three_spaces):
    X, V, g, _ = three_spaces
    cv = ConstraintConsistentPolicyCV(_basis(), alphas=ALPHAS).fit(X, V, g)
    scaled = clone(cv).fit(X, 1e3 * V, g)
    assert scaled.alpha_ == cv.alpha_
    assert_allclose(scaled.predict(X), 1e3 * cv.predict(X), rtol=1e-6)
    assert_allclose(
        scaled.cv_results_["mean_test_score"], cv.cv_results_["mean_test_score"]
    )
    # every sample twice: the same relative ridge, the same policy
    doubled = clone(cv).fit(np.vstack([X, X]), np.vstack([V, V]), np.tile(g, 2))
    assert doubled.alpha_ == cv.alpha_
    assert_allclose(doubled.predict(X), cv.predict(X), rtol=1e-6, atol=1e-9)


def test_a_crushing_ridge_loses(three_spaces):
    # Any two of the three task spaces identify the attractor, so the
    # held-out one is predicted well unless the ridge crushes the policy.
    X, V, g, pi = three_spaces
    cv = ConstraintConsistentPolicyCV(_basis(), alphas=[1e-8, 1e2]).fit(X, V, g)
    assert cv.alpha_ == 1e-8
    assert cv.cv_results_["mean_test_score"][1] < 0.5
    assert unconstrained_policy_error(pi, cv.predict(X)) < 1e-3


def test_one_task_space_uses_gcv(three_spaces):
    # Nothing to hold out: minus the GCV value n RSS / (n - dof)^2 of each
    # ridge, computed here from the explicit design and hat matrix.
    X, V, g, _ = three_spaces
    X, V = X[g == 0], V[g == 0]
    cv = ConstraintConsistentPolicyCV(_basis(), alphas=ALPHAS).fit(X, V)
    assert cv.n_splits_ == 0 and set(cv.cv_results_) == {"alphas", "mean_test_score"}
    phi = cv.basis_.transform(X)
    norms = np.linalg.norm(V, axis=1)
    w = norms**2 / np.mean(norms**2)  # weighting="norm"
    design = np.sqrt(w)[:, None, None] * np.einsum(
        "ni,nj->nij", V / norms[:, None], phi
    )
    design = design.reshape(len(X), -1)
    target = np.sqrt(w) * norms
    gram = design.T @ design
    n = len(X)
    expected = []
    for rel in ALPHAS:
        penalty = rel * np.trace(gram) / gram.shape[0]
        hat = design @ np.linalg.solve(gram + penalty * np.eye(len(gram)), design.T)
        rss = np.sum((target - hat @ target) ** 2)
        expected.append(n * rss / (n - np.trace(hat)) ** 2)
    # At the smallest ridge (1e-10 of the mean eigenvalue) the explicit hat
    # matrix keeps about 6 digits of the tiny RSS (3e-6 apart seen with
    # NumPy 2.4); a wrong GCV differs by orders of magnitude.
    assert_allclose(-cv.cv_results_["mean_test_score"], expected, rtol=1e-4)
    assert cv.alpha_ == ALPHAS[int(np.argmin(expected))]


def test_cv_int_and_splitter(three_spaces):
    X, V, g, _ = three_spaces
    by_int = ConstraintConsistentPolicyCV(_basis(), alphas=ALPHAS, cv=3).fit(X, V, g)
    by_splitter = ConstraintConsistentPolicyCV(
        _basis(), alphas=ALPHAS, cv=GroupKFold(3)
    ).fit(X, V, g)
    default = ConstraintConsistentPolicyCV(_basis(), alphas=ALPHAS).fit(X, V, g)
    # three groups in three group folds is leave one group out
    for est in (by_int, by_splitter):
        assert est.n_splits_ == 3
        assert_allclose(
            np.sort(est.cv_results_["mean_test_score"]),
            np.sort(default.cv_results_["mean_test_score"]),
        )
    folds = list(LeaveOneGroupOut().split(X, V, g))[:2]
    listed = ConstraintConsistentPolicyCV(_basis(), alphas=ALPHAS, cv=folds).fit(
        X, V, g
    )
    assert listed.n_splits_ == 2


def test_projections_are_scored_on_every_nullspace_direction():
    # Planar 3-link arm, raw actions and the true projections: the choice
    # must be about as good as the best candidate judged on the truth.
    data = make_planar_arm(
        8, 20, task_spaces=["xy", "x_theta", "y_theta"], random_state=0
    )
    basis = RBFFeatures(30, random_state=0)
    projected = ConstraintConsistentPolicyCV(basis, alphas=ALPHAS).fit(
        data.X, data.U, data.groups, projections=data.N
    )
    assert projected.n_splits_ == 3
    errors = [
        unconstrained_policy_error(data.pi, est.predict(data.X))
        for est in ConstraintConsistentPolicy(basis)._fit_path(
            data.X, data.U, None, list(ALPHAS), data.N, relative=True
        )
    ]
    chosen = unconstrained_policy_error(data.pi, projected.predict(data.X))
    assert chosen <= 2 * min(errors) and chosen < 1e-2 < max(errors)
    # With projections "auto" means no margin: here 1e-6 is within 1 % of
    # the best held-out error and 20 times worse on the truth.
    combined = 1 - projected.cv_results_["mean_test_score"]
    assert projected.alpha_ == ALPHAS[int(np.argmin(combined))]
    assert combined[1] < 1.25 * combined.min() and errors[1] > 10 * min(errors)


def test_bad_alphas_and_groups(three_spaces):
    X, V, g, _ = three_spaces
    for bad in ([], [-1.0], [np.nan]):
        with pytest.raises(ValueError, match="alphas"):
            ConstraintConsistentPolicyCV(alphas=bad).fit(X, V, g)
    with pytest.raises(ValueError, match="groups"):
        ConstraintConsistentPolicyCV().fit(X, V, g[:-1])


def test_learner_default_is_cv_seeded_and_repeatable():
    d = make_attractor_demos(angles=(0.3, 1.4, 2.4))
    learner = TwoStepNullspaceLearner(
        NullspaceComponentRegressor(_basis(), random_state=0)
    )
    first = clone(learner).fit(d["X"], d["U"], d["groups"])
    assert isinstance(first.policy_, ConstraintConsistentPolicyCV)
    assert first.policy_.random_state == 0 and first.policy_.n_splits_ == 3
    again = clone(learner).fit(d["X"], d["U"], d["groups"])
    assert_allclose(again.predict(d["X"]), first.predict(d["X"]), rtol=0, atol=0)


def test_learner_passes_groups_with_learnt_constraints():
    data = make_planar_arm(
        8, 20, task_spaces=["xy", "x_theta", "y_theta"], random_state=0
    )
    learner = TwoStepNullspaceLearner(
        NullspaceComponentRegressor(random_state=0),
        ConstraintConsistentPolicyCV(RBFFeatures(30, random_state=0)),
        constraint=TaskConstraintEstimator(data.plant.jacobian, random_state=0),
    ).fit(data.X, data.U, data.groups)
    assert learner.policy_.n_splits_ == 3
    assert not learner.constraint_fallback_.any()


def test_policy_alphas_and_select_policy_alpha_are_deprecated(three_spaces):
    X, V, g, _ = three_spaces
    d = make_attractor_demos(angles=(0.3, 1.4, 2.4))
    with pytest.warns(FutureWarning, match="policy_alphas is deprecated"):
        est = TwoStepNullspaceLearner(
            NullspaceComponentRegressor(_basis(), random_state=0),
            policy_alphas=[1e-8, 1e-4],
        ).fit(*(d[k] for k in ("X", "U", "groups")))
    # the old path, with the old default policy
    assert type(est.policy_) is ConstraintConsistentPolicy
    with pytest.warns(FutureWarning, match="select_policy_alpha is deprecated"):
        select_policy_alpha(
            ConstraintConsistentPolicy(LinearFeatures()), X, V, V, g, [1e-6]
        )


def test_direction_spread_closed_form():
    # Unit directions at +-delta (any norms): the mean outer product is
    # diag(cos^2, sin^2), so the spread is sin^2(delta); zero rows are left out.
    delta = 0.2
    angles = np.tile([delta, -delta], 50)
    norms = np.linspace(0.5, 3.0, len(angles))
    V = norms[:, None] * np.column_stack([np.cos(angles), np.sin(angles)])
    V = np.vstack([V, np.zeros((7, 2))])
    assert_allclose(direction_spread(V), np.sin(delta) ** 2, rtol=1e-12)
    assert direction_spread(V[:, ::-1] * [1.0, 0.0]) == 0.0  # one direction
    circle = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    full = np.column_stack([np.cos(circle), np.sin(circle), np.zeros_like(circle)])
    assert_allclose(direction_spread(full), 0.5, rtol=1e-12)
    assert direction_spread(np.zeros((3, 2))) == 0.0


def test_two_task_spaces_hold_out_where_the_constraints_turn(three_spaces):
    # Without projections a fold fits one task space's directions alone
    # (docstring of cv): constant constraints give GCV ...
    X, V, g, _ = three_spaces
    two = g < 2
    X, V, g = X[two], V[two], g[two]
    plain = ConstraintConsistentPolicyCV(_basis(), alphas=ALPHAS).fit(X, V, g)
    assert plain.n_splits_ == 0
    # ... an arm's, which turn with the posture, hold one task space out
    arm = make_planar_arm(8, 20, task_spaces=["x", "y"], link_lengths=(1.0, 0.8))
    spreads = [direction_spread(arm.ns[arm.groups == k]) for k in ("x", "y")]
    assert min(spreads) > 1e-3
    turning = ConstraintConsistentPolicyCV(RBFFeatures(30, random_state=0)).fit(
        arm.X, arm.ns, arm.groups
    )
    assert turning.n_splits_ == 2
    # the orientation task of a 2-link arm is a constant constraint, exact
    # to round-off: only it is held out, from a fit on the turning one
    arm = make_planar_arm(8, 20, task_spaces=["theta", "y"], link_lengths=(1.0, 0.8))
    assert direction_spread(arm.ns[arm.groups == "theta"]) < 1e-8
    one = ConstraintConsistentPolicyCV(RBFFeatures(30, random_state=0)).fit(
        arm.X, arm.ns, arm.groups
    )
    assert one.n_splits_ == 1
    d = make_attractor_demos(angles=(0.3, 1.4))
    projected = ConstraintConsistentPolicyCV(_basis(), alphas=ALPHAS).fit(
        d["X"], d["U"], d["groups"], projections=d["N"]
    )
    assert projected.n_splits_ == 2
    # an explicit splitter is used as given
    forced = ConstraintConsistentPolicyCV(
        _basis(), alphas=ALPHAS, cv=LeaveOneGroupOut()
    ).fit(X, V, g)
    assert forced.n_splits_ == 2


def test_which_of_two_task_spaces_is_held_out():
    # spreads: above 1e-3 turning, below 1e-8 constant to round-off
    assert _two_spaces_held_out([1e-2, 5e-3]) == [0, 1]
    assert _two_spaces_held_out([1e-13, 5e-3]) == [0]
    assert _two_spaces_held_out([5e-3, 0.0]) == [1]
    # a constant constraint with step 1's errors may look like a turning one
    assert _two_spaces_held_out([5e-4, 5e-3]) == []
    assert _two_spaces_held_out([1e-12, 1e-10]) == []


def test_a_joint_task_beside_a_cartesian_one_gets_a_held_out_ridge():
    # A 2-link arm under its orientation (a constant constraint) and y:
    # GCV on step 1's components picks no ridge; holding the orientation
    # task out, from a fit on y, picks one (docs/settings.md, two task
    # spaces), judged on held-out trajectories
    arm = make_planar_arm(
        20, 40, task_spaces=["theta", "y"], link_lengths=(1.0, 0.8), random_state=0
    )
    train, test = next(
        GroupShuffleSplit(1, test_size=0.2, random_state=0).split(
            arm.X, groups=arm.trajectory
        )
    )
    X, g = arm.X[train], arm.groups[train]
    V = NullspaceComponentRegressor(random_state=0).fit(X, arm.U[train], groups=g)
    V = V.predict(X, groups=g)
    held = ConstraintConsistentPolicyCV(random_state=0).fit(X, V, g)
    gcv = ConstraintConsistentPolicyCV(random_state=0).fit(X, V, np.zeros(len(X)))
    assert held.n_splits_ == 1 and gcv.n_splits_ == 0
    errors = [
        unconstrained_policy_error(arm.pi[test], p.predict(arm.X[test]))
        for p in (held, gcv)
    ]
    assert errors[0] < errors[1] / 5


def test_a_pipeline_ending_in_the_cv_policy_gets_the_groups():
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import FunctionTransformer

    d = make_attractor_demos(angles=(0.3, 1.4, 2.4))
    learner = TwoStepNullspaceLearner(
        NullspaceComponentRegressor(_basis(), random_state=0),
        make_pipeline(FunctionTransformer(), ConstraintConsistentPolicyCV(_basis())),
    ).fit(d["X"], d["U"], d["groups"])
    assert learner.policy_[-1].n_splits_ == 3
