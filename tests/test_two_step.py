"""The two-step method recovers the nullspace component and the policy."""

import numpy as np
import pytest
from conftest import make_attractor_demos
from sklearn.linear_model import Ridge
from sklearn.neighbors import KNeighborsRegressor
from sklearn.pipeline import make_pipeline

from sklearn_nullspace import (
    ConstraintConsistentPolicy,
    LinearFeatures,
    NullspaceComponentRegressor,
    RBFFeatures,
    TwoStepNullspaceLearner,
)
from sklearn_nullspace._weights import held_out_weights
from sklearn_nullspace.metrics import (
    constrained_policy_error,
    nullspace_error,
    unconstrained_policy_error,
)


def _learner(**kwargs):
    return TwoStepNullspaceLearner(
        NullspaceComponentRegressor(
            RBFFeatures(16, centers="grid"), random_state=0, **kwargs
        ),
        ConstraintConsistentPolicy(RBFFeatures(16, centers="grid")),
    )


def test_two_step_beats_direct_by_ten(attractor_demos):
    d = attractor_demos
    est = _learner().fit(d["X"], d["U"], d["groups"])
    ns = est.predict_nullspace(d["X"], d["groups"])
    e_ns = nullspace_error(d["ns"], ns)
    upe = unconstrained_policy_error(d["pi"], est.predict(d["X"]))
    direct = make_pipeline(RBFFeatures(16, centers="grid"), Ridge(alpha=1e-8)).fit(
        d["X"], d["U"]
    )
    direct_ns = nullspace_error(d["ns"], direct.predict(d["X"]))
    direct_upe = unconstrained_policy_error(d["pi"], direct.predict(d["X"]))
    assert e_ns < 1e-3
    assert upe < 1e-2
    assert direct_ns > 10 * e_ns and direct_upe > 10 * upe


def test_decompose_splits_into_orthogonal_parts(attractor_demos):
    d = attractor_demos
    est = _learner().fit(d["X"], d["U"], d["groups"])
    ts, ns = est.decompose(d["X"], d["U"], d["groups"])
    np.testing.assert_allclose(ts + ns, d["U"])
    assert np.abs((ts * ns).sum(1)).max() < 1e-4 * (d["U"] ** 2).sum(1).max()


def test_linear_features_recover_linear_policy_exactly(attractor_demos):
    d = attractor_demos
    est = TwoStepNullspaceLearner(
        NullspaceComponentRegressor(LinearFeatures(), random_state=0),
        ConstraintConsistentPolicy(LinearFeatures(), alpha=0.0),
    ).fit(d["X"], d["U"], d["groups"])
    np.testing.assert_allclose(est.predict(d["X"]), d["pi"], atol=1e-8)
    assert constrained_policy_error(d["pi"], est.predict(d["X"]), d["N"]) < 1e-14


def test_score_is_one_for_the_truth_and_ranks_worse_policies_lower(attractor_demos):
    d = attractor_demos
    est = _learner().fit(d["X"], d["U"], d["groups"])
    good = est.score(d["X"], d["U"], d["groups"])
    assert good > 0.999
    # Corrupt the policy: the ground-truth-free score must drop.
    est.policy_.coef_ = est.policy_.coef_ * 0.5
    assert est.score(d["X"], d["U"], d["groups"]) < good - 1e-3


def test_score_on_unseen_task_space_refits_step_one(attractor_demos):
    d = attractor_demos
    train = d["groups"] == 0
    est = _learner().fit(d["X"][train], d["U"][train], d["groups"][train])
    unseen = np.full((~train).sum(), 7)
    score = est.score(d["X"][~train], d["U"][~train], unseen)
    assert np.isfinite(score) and score <= 1.0


def test_resting_rows_give_no_nan(attractor_demos):
    d = attractor_demos
    U = d["U"].copy()
    U[::25] = 0.0  # a resting robot
    est = _learner(n_restarts=2).fit(d["X"], U, d["groups"])
    for out in (est.predict(d["X"]), est.predict_nullspace(d["X"], d["groups"])):
        assert np.isfinite(out).all()
    assert np.isfinite(est.score(d["X"], U, d["groups"]))


def test_local_linear_models(attractor_demos):
    d = attractor_demos
    est = TwoStepNullspaceLearner(
        NullspaceComponentRegressor(
            model="local_linear", sigma2=1.0, n_restarts=0, random_state=0
        ),
        ConstraintConsistentPolicy(model="local_linear", sigma2=1.0),
    ).fit(d["X"], d["U"], d["groups"])
    nsr = est.nullspace_
    assert (nsr.n_local_models_ > 1).all()
    # A linear policy under constant constraints: local linear models are exact.
    assert nullspace_error(d["ns"], est.predict_nullspace(d["X"], d["groups"])) < 1e-3
    assert unconstrained_policy_error(d["pi"], est.predict(d["X"])) < 1e-2


def test_same_seed_same_result_any_n_jobs(attractor_demos):
    d = attractor_demos
    a = _learner(n_jobs=1).fit(d["X"], d["U"], d["groups"]).predict(d["X"])
    b = _learner(n_jobs=2).fit(d["X"], d["U"], d["groups"]).predict(d["X"])
    np.testing.assert_array_equal(a, b)


def test_a_frozen_step_one_seeds_the_default_step_two(attractor_demos):
    # The default step 2's RBF centres come from k-means: unseeded, two fits
    # of the same data differ. A FrozenEstimator's params hide the seed.
    from sklearn.frozen import FrozenEstimator

    d = attractor_demos
    step1 = NullspaceComponentRegressor(
        RBFFeatures(16), n_restarts=0, random_state=0
    ).fit(d["X"], d["U"], d["groups"])
    learners = [
        TwoStepNullspaceLearner(FrozenEstimator(step1)).fit(d["X"], d["U"], d["groups"])
        for _ in range(2)
    ]
    assert [lr.policy_.random_state for lr in learners] == [0, 0]
    assert np.array_equal(learners[0].predict(d["X"]), learners[1].predict(d["X"]))


def test_convergence_warning_on_iteration_limit(attractor_demos):
    from sklearn.exceptions import ConvergenceWarning

    d = attractor_demos
    with pytest.warns(ConvergenceWarning, match="iteration limit"):
        NullspaceComponentRegressor(
            RBFFeatures(16, centers="grid"),
            max_iter=2,
            tol=0.0,
            n_restarts=0,
            random_state=0,
        ).fit(d["X"], d["U"], d["groups"])


def test_policy_alphas_selected_by_held_out_task_spaces():
    # Three task spaces: any two of them identify the linear policy, so the
    # held-out one is predicted well unless the ridge crushes the policy.
    d = make_attractor_demos(angles=(0.3, 1.4, 2.4))
    alphas = [1e-10, 1e-4, 1e3]
    est = TwoStepNullspaceLearner(
        NullspaceComponentRegressor(RBFFeatures(16, centers="grid"), random_state=0),
        ConstraintConsistentPolicy(RBFFeatures(16, centers="grid")),
        policy_alphas=alphas,
    ).fit(d["X"], d["U"], d["groups"])
    errors = est.policy_alpha_errors_
    assert errors.shape == (3,) and errors[2] > 1e3 * errors.min()
    assert est.policy_.alpha == alphas[int(np.argmin(errors))] == 1e-10


def test_policy_alphas_need_two_task_spaces(attractor_demos):
    d = attractor_demos
    one = d["groups"] == 0
    est = TwoStepNullspaceLearner(
        NullspaceComponentRegressor(RBFFeatures(16, centers="grid"), random_state=0),
        policy_alphas=[1e-6],
    )
    with pytest.raises(ValueError, match="two or more task spaces"):
        est.fit(d["X"][one], d["U"][one], d["groups"][one])


@pytest.mark.parametrize("model", ["parametric", "local_linear"])
def test_alpha_path_equals_separate_fits(attractor_demos, model):
    # select_policy_alpha solves every candidate from one factorisation; each
    # must be the fit with that alpha alone.
    d = attractor_demos
    policy = ConstraintConsistentPolicy(
        RBFFeatures(16, centers="grid"), model=model, sigma2=0.5
    )
    alphas = [1e-8, 1e-2, 10.0]
    path = policy._fit_path(d["X"], d["ns"], None, alphas)
    for alpha, fitted in zip(alphas, path, strict=True):
        alone = ConstraintConsistentPolicy(
            RBFFeatures(16, centers="grid"), model=model, sigma2=0.5, alpha=alpha
        ).fit(d["X"], d["ns"])
        np.testing.assert_allclose(
            fitted.predict(d["X"]), alone.predict(d["X"]), rtol=1e-9, atol=1e-12
        )
    # different penalties give different policies (the copies do not share coef_)
    assert not np.allclose(path[0].predict(d["X"]), path[2].predict(d["X"]))


def _noisy_components(seed, n=2000, noise=0.02):
    """Nullspace components of an affine policy under two 1-D constraints, plus
    isotropic errors of a fixed size, as step 1 leaves them."""
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, size=(n, 2))
    pi = np.c_[0.3 - X[:, 0], -0.2 - X[:, 1]]
    directions = np.array([[1.0, 0.0], [np.cos(1.0), np.sin(1.0)]])[
        rng.integers(0, 2, n)
    ]
    ns = directions * np.einsum("ij,ij->i", directions, pi)[:, None]
    return X, pi, ns, ns + noise * rng.standard_normal(ns.shape)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_norm_weighting_discounts_directions_lost_in_the_error(seed):
    # Where ||ns|| is small the noisy v points anywhere; weighted by ||v||^2
    # those samples stop pulling the policy (measured 100-1500x lower nUPE).
    X, pi, ns, V = _noisy_components(seed)
    errors = {
        w: unconstrained_policy_error(
            pi,
            ConstraintConsistentPolicy(LinearFeatures(), weighting=w)
            .fit(X, V)
            .predict(X),
        )
        for w in ("uniform", "norm")
    }
    assert errors["norm"] < 0.02 * errors["uniform"]


def test_norm_weighting_keeps_exact_data_exact():
    X, pi, ns, _ = _noisy_components(0)
    for w in ("uniform", "norm"):
        est = ConstraintConsistentPolicy(LinearFeatures(), weighting=w, alpha=0.0).fit(
            X, ns
        )
        np.testing.assert_allclose(est.predict(X), pi, atol=1e-10)


def test_step2_is_exact_on_shrunk_components_but_not_on_tilted_ones():
    # 4-D actions, three task spaces with 2-D nullspaces. A shrunk component
    # v = P_l ns (l any unit vector of the nullspace, different per sample)
    # is still consistent with the policy (v_hat . pi = ||v||), so step 2
    # recovers it exactly; tilting v by 3 degrees into the task space, as
    # step 1's anchor does on the KUKA arm (kuka_protocol.md), is not.
    rng = np.random.default_rng(0)
    n, d = 600, 4
    X = rng.uniform(-1, 1, (n, d))
    pi = X @ rng.standard_normal((d, d)).T + rng.standard_normal(d)
    A = rng.standard_normal((3, 2, d))[rng.integers(0, 3, n)]  # (n, 2, d)
    task = np.linalg.qr(A.transpose(0, 2, 1))[0]  # orthonormal row-space bases
    N = np.eye(d) - task @ task.transpose(0, 2, 1)
    line = np.einsum("nij,nj->ni", N, rng.standard_normal((n, d)))
    line /= np.linalg.norm(line, axis=1)[:, None]
    shrunk = line * np.einsum("ni,ni->n", line, pi)[:, None]
    tilt = (
        task[:, :, 0] * np.linalg.norm(shrunk, axis=1)[:, None] * np.tan(np.radians(3))
    )
    policy = ConstraintConsistentPolicy(LinearFeatures(), alpha=0.0)
    exact = unconstrained_policy_error(pi, policy.fit(X, shrunk).predict(X))
    tilted = unconstrained_policy_error(pi, policy.fit(X, shrunk + tilt).predict(X))
    assert exact < 1e-16
    assert tilted > 1e-4


def test_several_nullspace_fits_feed_step2_together(attractor_demos):
    X, U, groups = (attractor_demos[k] for k in ("X", "U", "groups"))
    # A short search (no restarts, 60 iterations): the plumbing is tested here.
    make = lambda k, seed=0: TwoStepNullspaceLearner(  # noqa: E731
        NullspaceComponentRegressor(
            RBFFeatures(16), n_restarts=0, max_iter=60, random_state=seed
        ),
        ConstraintConsistentPolicy(RBFFeatures(16, centers="grid")),
        n_nullspace_fits=k,
    ).fit(X, U, groups)
    one, three = make(1), make(3)
    assert one.nullspace_fits_ == [one.nullspace_]
    assert three.nullspace_fits_[0] is three.nullspace_
    # The first fit is the one-fit learner's; the others have their own seeds
    # and so their own k-means centres.
    np.testing.assert_array_equal(
        three.nullspace_.predict(X, groups), one.nullspace_.predict(X, groups)
    )
    seeds = [f.random_state for f in three.nullspace_fits_]
    assert seeds[0] == 0 and len(set(seeds)) == 3
    centres = [f.models_[groups[0]].basis.centers_ for f in three.nullspace_fits_]
    assert not np.allclose(centres[0], centres[1])
    # Step 2 is the policy fitted on all fits' components stacked, each
    # weighted by its own fit's held-out components.
    V = np.concatenate([f.predict(X, groups) for f in three.nullspace_fits_])
    weights = np.concatenate(
        [
            held_out_weights(U, f.predict(X, groups), f.held_out_components_, groups)
            for f in three.nullspace_fits_
        ]
    )
    np.testing.assert_array_equal(three.component_weights_, weights)
    manual = ConstraintConsistentPolicy(RBFFeatures(16, centers="grid"))
    manual.fit(np.concatenate([X] * 3), V, sample_weight=weights)
    np.testing.assert_allclose(
        three.predict(X), manual.predict(X), rtol=1e-10, atol=1e-12
    )
    # Same random_state, same result.
    np.testing.assert_array_equal(make(3).predict(X), three.predict(X))


def test_several_nullspace_fits_need_a_random_state(attractor_demos):
    X, U, groups = (attractor_demos[k] for k in ("X", "U", "groups"))
    est = TwoStepNullspaceLearner(KNeighborsRegressor(), n_nullspace_fits=2)
    with pytest.raises(ValueError, match="random_state"):
        est.fit(X, U, groups)


def test_weights_reach_both_steps(attractor_demos):
    X, U, groups = (attractor_demos[k] for k in ("X", "U", "groups"))
    w = np.random.default_rng(0).uniform(0.5, 2.0, size=len(X))
    learner = TwoStepNullspaceLearner(
        NullspaceComponentRegressor(LinearFeatures(), random_state=0),
        ConstraintConsistentPolicy(LinearFeatures(), alpha=1e-8),
        policy_alphas=[1e-8, 1e-4],
    ).fit(X, U, groups, sample_weight=w)
    step1 = NullspaceComponentRegressor(LinearFeatures(), random_state=0)
    step1.fit(X, U, groups, sample_weight=w)
    np.testing.assert_array_equal(
        learner.predict_nullspace(X, groups), step1.predict(X, groups)
    )
    V = step1.predict(X, groups)
    policy = ConstraintConsistentPolicy(LinearFeatures(), alpha=learner.policy_.alpha_)
    # Step 2's weights: the caller's times the components' own.
    weights = held_out_weights(U, V, step1.held_out_components_, groups)
    np.testing.assert_array_equal(learner.component_weights_, weights)
    policy.fit(X, V, sample_weight=w * weights)
    np.testing.assert_allclose(learner.predict(X), policy.predict(X), rtol=1e-12)
    assert learner.policy_alpha_errors_.shape == (2,)
