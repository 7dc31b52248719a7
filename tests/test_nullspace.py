"""Step 1 internals: the local-differences start and the start schedule."""

import numpy as np
import pytest

import sklearn_nullspace._e1 as e1
import sklearn_nullspace._search as search
import sklearn_nullspace._starts as starts
from sklearn_nullspace import LinearFeatures, NullspaceComponentRegressor
from sklearn_nullspace._lm import Orthonormal
from sklearn_nullspace._penalties import curvature_gram
from sklearn_nullspace.metrics import nullspace_error


def test_local_differences_recover_ns_under_constant_constraint(attractor_demos):
    # Constant A and many crossing trajectories: the residuals of the local
    # affine fits span exactly the task direction, so N u = ns is recovered.
    d = attractor_demos
    mask = d["groups"] == 0
    estimate = starts.local_nullspace_targets(d["X"][mask], d["U"][mask], rank=1)
    direct = nullspace_error(d["ns"][mask], d["U"][mask])
    assert nullspace_error(d["ns"][mask], estimate) < 1e-3 * direct


def test_local_differences_blocks_do_not_change_the_result(
    attractor_demos, monkeypatch
):
    d = attractor_demos
    whole = starts.local_nullspace_targets(d["X"], d["U"], rank=1)
    monkeypatch.setattr(
        starts, "_NEIGHBOUR_BLOCK", 37 * 30
    )  # 37 samples of 30 neighbours
    np.testing.assert_array_equal(
        starts.local_nullspace_targets(d["X"], d["U"], rank=1), whole
    )


def test_exact_start_skips_restarts(attractor_demos, monkeypatch):
    # When a deterministic start fits exactly, the perturbed starts never run.
    d = attractor_demos
    calls = []
    original = e1.E1Problem.run

    def counting_run(self, *args, **kwargs):
        calls.append(1)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(e1.E1Problem, "run", counting_run)
    mask = d["groups"] == 0
    # A linear policy under a constant constraint: ns is exactly linear in x.
    est = NullspaceComponentRegressor(LinearFeatures(), n_restarts=8, random_state=0)
    est.fit(d["X"][mask], d["U"][mask])
    assert est.training_error_[0] < 1e-20
    # direct + one local-differences start (d = 2)
    assert len(calls) <= 2


def _two_dimensional_nullspace_demos(seed, n_traj=40, n_steps=20):
    """x in R^3, one fixed 1-D constraint: the nullspace has 2 dimensions."""
    rng = np.random.default_rng(seed)
    a = np.array([1.0, 0.5, -0.3]) / np.linalg.norm([1.0, 0.5, -0.3])
    N = np.eye(3) - np.outer(a, a)
    X, U, NS = [], [], []
    for _ in range(n_traj):
        x, target = rng.uniform(-1, 1, 3), rng.uniform(-1, 1)
        for _ in range(n_steps):
            ns = N @ (-0.1 * x + 0.05)
            u = a * 0.2 * (target - a @ x) + ns
            X.append(x.copy())
            U.append(u)
            NS.append(ns)
            x = x + u
    return np.array(X), np.array(U), np.array(NS)


def test_anchor_recovers_multidimensional_nullspace():
    # Every P_S ns (S a subspace of the 2-D nullspace) is an exact zero of E1;
    # from the direct start E1 alone ends off ns, the anchored path on it.
    from sklearn_nullspace import LinearFeatures

    X, U, ns = _two_dimensional_nullspace_demos(2)
    plain = NullspaceComponentRegressor(
        LinearFeatures(), init="direct", n_restarts=0
    ).fit(X, U)
    anchored = NullspaceComponentRegressor(LinearFeatures(), anchor=1e-3).fit(X, U)
    assert nullspace_error(ns, plain.predict(X)) > 1e-3
    assert nullspace_error(ns, anchored.predict(X)) < 1e-6
    # The bias towards the direct fit grows with the anchor weight (~ mu^2).
    strong = NullspaceComponentRegressor(LinearFeatures(), anchor=0.1).fit(X, U)
    assert nullspace_error(ns, strong.predict(X)) > 100 * nullspace_error(
        ns, anchored.predict(X)
    )


def test_curvature_gram_is_the_summed_squared_hessian():
    # Quadratic features in 2-D: v(x) = C q(x) has a constant Hessian per
    # output, so sum_i C_i P C_i^T = n * sum_i ||Hess v_i||_F^2 exactly.
    from sklearn.preprocessing import PolynomialFeatures

    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, size=(50, 2))
    poly = PolynomialFeatures(2).fit(X)
    ortho = Orthonormal(poly.transform(X))
    P = curvature_gram(poly.transform, X, ortho)
    W = rng.normal(size=(3, 6))  # weights on (1, x1, x2, x1^2, x1 x2, x2^2)
    C = ortho.from_weights(W)
    hess_sq = ((2 * W[:, 3]) ** 2 + 2 * W[:, 4] ** 2 + (2 * W[:, 5]) ** 2).sum()
    np.testing.assert_allclose(
        np.einsum("ij,jk,ik->", C, P, C), len(X) * hess_sq, rtol=1e-5
    )


def test_smoothing_beats_none_on_planar_task_space():
    # One planar task space (xy, seed 3001 of the robustness benchmark): E1
    # leaves v nearly free where a single trajectory passes, and the
    # unpenalised fit spends that freedom on the basis' misfit (E_ns 8.8e-4);
    # the curvature refinement brings it to 7.0e-4 at the default weight and
    # to 1.3e-4 at 1e-3 (this protocol's best; the default is chosen on the
    # randomised bench, docs/settings.md).
    from sklearn_nullspace import RBFFeatures
    from sklearn_nullspace.datasets import make_planar_arm

    data = make_planar_arm(task_spaces=("xy",), random_state=3001)
    errors = {}
    for name, params in (
        ("none", {"smoothing": 0.0}),
        ("default", {"smoothing": 1e-4}),
        ("strong", {"smoothing": 1e-3}),
    ):
        est = NullspaceComponentRegressor(
            RBFFeatures(36, random_state=3001), random_state=3001, **params
        ).fit(data.X, data.U)
        errors[name] = nullspace_error(data.ns, est.predict(data.X))
    assert errors["default"] < 0.9 * errors["none"]
    assert errors["strong"] < 0.2 * errors["none"]


def _planar_xy_problem(smoothing):
    """The E1 problem of one planar task space and its refined fit."""
    from sklearn_nullspace import RBFFeatures
    from sklearn_nullspace._nullspace import _parametric_problem
    from sklearn_nullspace.datasets import make_planar_arm

    data = make_planar_arm(task_spaces=("xy",), random_state=3001)
    _, problem = _parametric_problem(
        RBFFeatures(36), 0, data.X, data.U, None, 3001, 0.0, smoothing
    )
    fit = problem.run(problem.least_squares(data.U), 300, 1e-12)
    return data, problem, problem.run(fit.coef, 300, 1e-12, refine=True)


@pytest.mark.parametrize("smoothing", [0.0, 1e-3])
def test_held_out_outputs_follow_the_refit_without_the_rows(smoothing):
    # One Gauss-Newton step from the whole fit must land near the converged
    # LM refit on the kept rows (same features, same penalty): on average
    # over the quarters under half as far from it as the whole fit is. A
    # wrong sign gives about 1.8, the refinement's penalty left out 2.2.
    from sklearn_nullspace._lm import levenberg_marquardt_e1
    from sklearn_nullspace._nullspace import contiguous_folds

    data, problem, fit = _planar_xy_problem(smoothing)
    refined = smoothing > 0
    penalty = problem.refine_penalty if refined else problem.penalty
    Q = problem.basis.Q
    folds = contiguous_folds(np.zeros(len(Q)), 4)
    approx = problem.held_out_outputs(fit.coef, folds, refined)
    ratios = []
    for held, out in zip(folds, approx, strict=True):
        kept = np.setdiff1d(np.arange(len(Q)), held)
        refit = levenberg_marquardt_e1(
            Q[kept],
            data.U[kept],
            fit.coef,
            penalty=penalty,
            eps2=problem.eps2,
            max_iter=500,
            tol=1e-14,
        )
        exact = Q[held] @ refit.coef.T
        moved = np.linalg.norm(exact - Q[held] @ fit.coef.T)
        ratios.append(np.linalg.norm(out - exact) / moved)
    assert np.mean(ratios) < 0.5


def test_a_list_of_smoothing_weights_picks_by_held_out_e1():
    # The task space above: held-out E1 on contiguous thirds prefers 1e-3,
    # the weight that the truth prefers too (E_ns 5x lower than without),
    # and the final fit is the plain fit at that weight.
    from sklearn_nullspace import RBFFeatures
    from sklearn_nullspace.datasets import make_planar_arm
    from sklearn_nullspace.metrics import projection_error

    data = make_planar_arm(task_spaces=("xy",), random_state=3001)
    est = NullspaceComponentRegressor(
        RBFFeatures(36, random_state=3001),
        smoothing=[0.0, 1e-3],
        smoothing_cv=3,
        random_state=3001,
    ).fit(data.X, data.U)
    assert est.smoothing_ == 1e-3 and est.smoothing_scores_.shape == (2, 3)
    chosen = est.predict(data.X)
    # every score is 1 - E1 of the held-out third, well below the fit's own
    # (training) E1 on it: the parts are held out
    assert (est.smoothing_scores_ < 1).all()
    train = 1 - projection_error(data.U[:533], chosen[:533])
    assert est.smoothing_scores_[1, 0] < train
    est.set_params(smoothing=1e-3).fit(data.X, data.U)  # the plain fit
    assert np.array_equal(est.predict(data.X), chosen)
    assert not hasattr(est, "smoothing_scores_")


def _four_trajectory_toy():
    """Too few trajectories for held-out parts to be predicted by the rest."""
    from sklearn_nullspace.datasets import make_toy

    return make_toy(
        policy="sinusoidal",
        n_constraints=1,
        n_trajectories=4,
        n_steps=20,
        random_state=0,
    )


def test_a_smoothing_list_warns_where_no_weight_predicts_the_held_out_parts():
    # Two trajectories per held-out half: each half lies where the other
    # does not reach, and every weight scores below the mean's 0.
    from sklearn_nullspace import RBFFeatures

    toy = _four_trajectory_toy()
    est = NullspaceComponentRegressor(
        RBFFeatures(16, random_state=0),
        smoothing=[0.0, 1e-2],
        smoothing_cv=2,
        random_state=0,
    )
    with pytest.warns(UserWarning, match="no smoothing weight predicts"):
        est.fit(toy.X, toy.U)
    assert (est.smoothing_scores_.mean(axis=1) < 0).all()


def test_auto_smoothing_is_its_list_and_falls_back_quietly():
    import warnings

    from sklearn_nullspace import RBFFeatures
    from sklearn_nullspace._nullspace import AUTO_SMOOTHING
    from sklearn_nullspace.datasets import make_planar_arm

    data = make_planar_arm(task_spaces=("xy",), n_trajectories=12, random_state=3)
    fits = [
        NullspaceComponentRegressor(
            RBFFeatures(16), smoothing=smoothing, random_state=3
        ).fit(data.X, data.U)
        for smoothing in ("auto", list(AUTO_SMOOTHING))
    ]
    assert fits[0].smoothing_ == fits[1].smoothing_
    assert np.array_equal(fits[0].smoothing_scores_, fits[1].smoothing_scores_)
    # where the held-out parts cannot choose, 1e-4 and no warning: too few
    # samples to hold out, or none that the others predict (the toy above)
    toy = _four_trajectory_toy()
    cases = [(toy.X[:9], toy.U[:9], 10), (toy.X, toy.U, 2)]
    for X, U, folds in cases:
        est = NullspaceComponentRegressor(
            RBFFeatures(4), smoothing_cv=folds, random_state=0
        )
        with warnings.catch_warnings():
            warnings.filterwarnings("error", "no smoothing weight")
            est.fit(X, U)
        plain = NullspaceComponentRegressor(
            RBFFeatures(4), smoothing=1e-4, random_state=0
        ).fit(X, U)
        assert est.smoothing_ == 1e-4
        assert np.array_equal(est.predict(X), plain.predict(X))
    assert (est.smoothing_scores_.mean(axis=1) < 0).all()  # the second case
    # unused by the local models: no choice, no error
    local = NullspaceComponentRegressor(model="local_linear", sigma2=0.5)
    assert local.fit(toy.X, toy.U).smoothing_ == 1e-4


def test_pick_smoothing_keeps_the_smallest_near_best_weight():
    from sklearn_nullspace._nullspace import pick_smoothing

    weights = [1e-2, 1e-5, 1e-3]
    # held-out errors 1.0e-6, 2e-6, 1.02e-6: 1e-3 is within 3 % of the best
    assert pick_smoothing(weights, 1 - np.array([1.0e-6, 2e-6, 1.02e-6])) == 2
    # 5 % apart: the better one
    assert pick_smoothing(weights, 1 - np.array([1.0e-6, 2e-6, 1.05e-6])) == 0
    # exact ties (noise-free fits): the smallest weight
    assert pick_smoothing(weights, [1.0, 1.0, 1.0]) == 1


def test_contiguous_folds_and_bad_smoothing_lists():
    from sklearn_nullspace._nullspace import contiguous_folds

    groups = np.repeat(["a", "b"], [7, 6])
    folds = contiguous_folds(groups, 3)
    assert sorted(np.concatenate(folds).tolist()) == list(range(13))
    for fold in folds:  # every fold: a run of consecutive rows of each group
        for label in "ab":
            rows = fold[groups[fold] == label]
            assert len(rows) >= 2 and np.all(np.diff(rows) == 1)
    with pytest.raises(ValueError, match="group 'b' has 6 samples"):
        contiguous_folds(groups, 4)
    rng = np.random.default_rng(0)
    X, U = rng.normal(size=(40, 2)), rng.normal(size=(40, 2))
    for bad, match in (
        ([], "non-empty list"),
        ([1e-4, -1.0], ">= 0"),
        ([[1e-4]], "non-empty list"),
    ):
        with pytest.raises(ValueError, match=match):
            NullspaceComponentRegressor(smoothing=bad).fit(X, U)
    for params in ({"anchor": 1e-3}, {"model": "local_linear"}):
        with pytest.raises(ValueError, match="model='parametric' and anchor=0"):
            NullspaceComponentRegressor(smoothing=[0.0, 1e-3], **params).fit(X, U)


@pytest.mark.parametrize("seed, group", [(2010, 0), (2018, 1)])
def test_escape_leaves_a_wrong_way_local_minimum(seed, group, monkeypatch):
    # Toy sinusoidal groups where the start search alone stalls 30-150x above
    # the E1 reached from the truth, pointing against ns on some samples; the
    # escape restarts (projections, wider local differences) leave it.
    from sklearn_nullspace import RBFFeatures
    from sklearn_nullspace.datasets import make_toy

    d = make_toy(policy="sinusoidal", random_state=seed)
    mask = d.groups == np.unique(d.groups)[group]
    X, U, ns = d.X[mask], d.U[mask], d.ns[mask]

    def fit():
        est = NullspaceComponentRegressor(
            RBFFeatures(36, centers="grid"), random_state=seed
        )
        return est.fit(X, U)

    with_escape = fit()
    monkeypatch.setattr(
        search, "escape", lambda problems, escapes, results, *a, **k: results
    )
    without = fit()
    assert with_escape.training_error_[0] < 0.05 * without.training_error_[0]
    assert nullspace_error(ns, with_escape.predict(X)) < 1e-3
    assert nullspace_error(ns, without.predict(X)) > 5e-3


def test_step1_weights_act_like_repeated_rows(attractor_demos):
    # A linear policy under a constant constraint: ns is exactly linear in x,
    # so both fits reach E1 = 0 and must agree whatever their starts.
    d = attractor_demos
    X, U, g = d["X"], d["U"], d["groups"]
    repeats = np.random.default_rng(0).integers(1, 4, size=len(X))
    est = NullspaceComponentRegressor(LinearFeatures(), random_state=0)
    weighted = est.fit(X, U, g, sample_weight=repeats)
    repeated = NullspaceComponentRegressor(LinearFeatures(), random_state=0).fit(
        np.repeat(X, repeats, 0), np.repeat(U, repeats, 0), np.repeat(g, repeats)
    )
    np.testing.assert_allclose(
        weighted.predict(X, g), repeated.predict(X, g), rtol=1e-8, atol=1e-12
    )


def test_step1_weights_leave_out_corrupted_samples(attractor_demos):
    # A quarter of one group's actions replaced by noise: weighted out, the
    # fit recovers ns on the clean samples; left in, it does not.
    d = attractor_demos
    mask = d["groups"] == 0
    X, U, ns = d["X"][mask], d["U"][mask].copy(), d["ns"][mask]
    bad = np.arange(len(X)) % 4 == 0
    U[bad] = np.random.default_rng(1).normal(scale=0.5, size=U[bad].shape)
    est = NullspaceComponentRegressor(LinearFeatures(), random_state=0)
    clean = est.fit(X, U, sample_weight=(~bad).astype(float)).predict(X)
    dirty = NullspaceComponentRegressor(LinearFeatures(), random_state=0).fit(X, U)
    assert nullspace_error(ns[~bad], clean[~bad]) < 1e-10
    assert nullspace_error(ns[~bad], dirty.predict(X)[~bad]) > 1e-3
    g = d["groups"]
    with pytest.raises(ValueError, match="zero for every sample of group 0"):
        est.fit(d["X"], d["U"], g, sample_weight=(g != 0).astype(float))


def test_relative_error_is_the_e1_share_of_the_component():
    from sklearn_nullspace._nullspace import _relative_error

    rng = np.random.default_rng(0)
    V = rng.normal(size=(20, 3))
    T = rng.normal(size=(20, 3))
    T -= np.einsum("ij,ij->i", T, V)[:, None] * V / (V**2).sum(1, keepdims=True)
    assert _relative_error(V + T, V) == pytest.approx(0.0, abs=1e-14)  # u = v + t
    # u = 2 v: the projection of u onto v is 2 v, the residual v, its share 1.
    assert _relative_error(2 * V, V) == pytest.approx(1.0)
    assert _relative_error(V, np.zeros_like(V)) == np.inf


def test_warns_about_a_group_under_a_new_constraint_at_every_sample():
    rng = np.random.default_rng(1)
    n = 400
    X = rng.uniform(-2, 2, size=(n, 2))
    pi = -0.5 * X  # an attractor at the origin
    # One task space per group: a fixed row; the mixed group: a row per sample.
    rows = {"fixed": np.tile([0.6, 0.8], (n, 1)), "mixed": rng.normal(size=(n, 2))}
    U, groups = [], []
    for label, a in rows.items():
        a = a / np.linalg.norm(a, axis=1, keepdims=True)
        N = np.eye(2) - a[:, :, None] * a[:, None, :]
        U.append(a * rng.uniform(-1, 1, (n, 1)) + np.einsum("nij,nj->ni", N, pi))
        groups += [label] * n
    X, U, groups = np.vstack([X, X]), np.vstack(U), np.array(groups)
    est = NullspaceComponentRegressor(random_state=0)
    with pytest.warns(UserWarning, match=r"\['mixed'\] are not explained"):
        est.fit(X, U, groups)
    fixed, mixed = est.relative_error_
    assert fixed < 1e-6 < 0.25 < mixed


def test_refinement_that_shrinks_a_multidimensional_component_is_undone(monkeypatch):
    # A 2-D nullspace (one constant row in 3-D): E1 lets v shrink inside it
    # at no cost, and a strong curvature penalty does so (11 % of the energy
    # lost here without the guard); the refinement is then undone, leaving
    # the unpenalised fit.
    from sklearn_nullspace import RBFFeatures, _search

    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, size=(600, 3))
    a = np.array([1.0, 0.0, 0.0])
    pi = -np.column_stack([np.sin(2 * X[:, 0]), X[:, 1] ** 2, np.cos(X[:, 2])])
    ns = pi @ (np.eye(3) - np.outer(a, a))
    U = ns + np.outer(rng.uniform(-1, 1, 600), a)

    def energy(smoothing):
        est = NullspaceComponentRegressor(
            RBFFeatures(9, random_state=0), smoothing=smoothing, random_state=0
        ).fit(X, U)
        return float(np.sum(est.predict(X) ** 2))

    unpenalised = energy(0.0)
    assert energy(100.0) == unpenalised
    monkeypatch.setattr(_search, "_REFINE_MAX_SHRINK", 1.0)  # never undone
    assert energy(100.0) < 0.9 * unpenalised
