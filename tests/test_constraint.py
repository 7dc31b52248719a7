"""Learning the task constraint: TaskConstraintEstimator and the two-step learner.

``TaskConstraintEstimator`` learns ``A(x) = Lambda(x) Phi(x)`` per group from
nullspace motions ``y`` (optionally jointly with the raw actions); the
two-step learner with ``constraint=`` fits step 2 with the learnt
projections and falls back to step 1's components where the learnt
constraint does not explain a group's actions. Small data throughout.
"""

import pickle

import numpy as np
import pytest
import sklearn
from conftest import make_attractor_demos
from numpy.testing import assert_allclose, assert_array_equal
from sklearn.neighbors import KNeighborsRegressor
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler

from sklearn_nullspace import (
    ConstraintConsistentPolicy,
    LinearFeatures,
    NullspaceComponentRegressor,
    RBFFeatures,
    TaskConstraintEstimator,
    TwoStepNullspaceLearner,
)
from sklearn_nullspace.datasets import (
    KukaLWR,
    make_kuka_lwr,
    make_surface_drawing,
    random_task_frames,
)
from sklearn_nullspace.metrics import constrained_policy_error, subspace_error


def _apply(N, Y):
    return np.einsum("nij,nj->ni", N, Y)


def _orthonormal_rows(rng, c, d):
    return np.linalg.qr(rng.normal(size=(d, c)))[0].T


def _exact_motion(rng, A, n):
    """States and motions ``y`` lying exactly in the nullspace of constant ``A``."""
    N = np.eye(A.shape[1]) - A.T @ A
    X = rng.normal(size=(n, 2))
    return X, rng.normal(size=(n, A.shape[1])) @ N, N


def _normal_angles_deg(est, data):
    a = est.predict_constraint(data.X, data.groups)[:, 0]
    cos = np.abs(np.sum(a * data.normal, axis=1))
    return np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))


class _ScaledRows:
    """Candidate rows ``D Phi(x)`` for a positive diagonal ``D`` (picklable)."""

    def __init__(self, rows, scale):
        self.rows, self.scale = rows, np.asarray(scale, dtype=float)

    def __call__(self, X):
        return self.scale[None, :, None] * self.rows(X)


class _SomeRows:
    """Only the rows ``index`` of ``rows(X)`` as candidates (picklable)."""

    def __init__(self, rows, index):
        self.rows, self.index = rows, list(index)

    def __call__(self, X):
        return self.rows(X)[:, self.index]


# --------------------------------------------------- (1) constant constraints
@pytest.mark.parametrize("d, c", [(3, 1), (3, 2), (5, 1), (5, 2), (5, 3)])
def test_constant_constraint_recovered_exactly_with_its_size(d, c):
    rng = np.random.default_rng(10 * d + c)
    A = _orthonormal_rows(rng, c, d)
    X, Y, N = _exact_motion(rng, A, 60)
    est = TaskConstraintEstimator(random_state=0).fit(X, Y)
    assert_array_equal(est.n_constraints_, [c])
    # the jump that chose the size is the one after the c-th row, and clear
    ratios = est.constraint_ratios_[0]
    assert len(ratios) == d - 1 and int(np.argmax(ratios)) == c - 1
    assert ratios[c - 1] > 1e6 * np.delete(ratios, c - 1).max()
    N_hat = est.predict_projection(X)
    assert subspace_error(np.broadcast_to(N, N_hat.shape), N_hat) < 1e-10
    assert_allclose(N_hat, N_hat.transpose(0, 2, 1), atol=1e-12)
    assert_allclose(N_hat @ N_hat, N_hat, atol=1e-12)
    assert_allclose(np.trace(N_hat, axis1=1, axis2=2), d - c, atol=1e-10)
    rows = est.predict_constraint(X)
    assert rows.shape == (60, c, d)
    gram = rows @ rows.transpose(0, 2, 1)
    assert_allclose(gram, np.broadcast_to(np.eye(c), gram.shape), atol=1e-12)
    assert est.score(X, Y) == pytest.approx(1.0, abs=1e-12)
    # motion along the learnt rows is what the score counts against it
    leak = 0.1 * rng.normal(size=(60, c)) @ A
    assert est.score(X, Y + leak) < 0.999


def test_two_groups_of_different_sizes_are_zero_padded():
    rng = np.random.default_rng(1)
    d = 5
    A1, A2 = _orthonormal_rows(rng, 1, d), _orthonormal_rows(rng, 2, d)
    X1, Y1, N1 = _exact_motion(rng, A1, 80)
    X2, Y2, N2 = _exact_motion(rng, A2, 60)
    X, Y = np.vstack([X1, X2]), np.vstack([Y1, Y2])
    groups = np.array(["one"] * 80 + ["two"] * 60)
    est = TaskConstraintEstimator(random_state=0).fit(X, Y, groups=groups)
    assert_array_equal(est.groups_, ["one", "two"])
    assert_array_equal(est.n_constraints_, [1, 2])
    rows = est.predict_constraint(X, groups)
    assert rows.shape == (140, 2, d)
    # group "one": one orthonormal row spanning A1, then an exact zero row
    assert_array_equal(rows[:80, 1], 0.0)
    assert_allclose(np.linalg.norm(rows[:80, 0], axis=1), 1.0, atol=1e-12)
    assert_allclose(np.abs(rows[:80, 0] @ A1[0]), 1.0, atol=1e-10)
    # group "two": two orthonormal rows spanning A2
    gram = rows[80:] @ rows[80:].transpose(0, 2, 1)
    assert_allclose(gram, np.broadcast_to(np.eye(2), gram.shape), atol=1e-12)
    P2 = rows[80:].transpose(0, 2, 1) @ rows[80:]
    assert_allclose(P2, np.broadcast_to(A2.T @ A2, P2.shape), atol=1e-10)
    N_hat = est.predict_projection(X, groups)
    assert_allclose(np.trace(N_hat[:80], axis1=1, axis2=2), d - 1, atol=1e-10)
    assert_allclose(np.trace(N_hat[80:], axis1=1, axis2=2), d - 2, atol=1e-10)
    assert (
        subspace_error(
            np.concatenate(
                [np.broadcast_to(N1, (80, d, d)), np.broadcast_to(N2, (60, d, d))]
            ),
            N_hat,
        )
        < 1e-10
    )
    # the same states predicted under the other group's constraint
    swapped = est.predict_projection(X1, np.full(80, "two"))
    assert_allclose(
        swapped, np.broadcast_to(np.eye(d) - A2.T @ A2, swapped.shape), atol=1e-10
    )
    assert est.score(X, Y, groups) == pytest.approx(1.0, abs=1e-12)


# ------------------------------------------- (2) candidate rows, tilted frames
@pytest.fixture(scope="module")
def tilted():
    """Two KUKA task spaces, "xy_thetax" in a tilted frame (A = Lambda J, Lambda
    not a selection of the Jacobian's rows); "xyz" (a full position task, the
    same nullspace in any frame)."""
    spaces = ["xyz", "xy_thetax"]
    return make_kuka_lwr(
        n_trajectories=15,
        n_steps=20,
        task_spaces=spaces,
        task_frames=random_task_frames(spaces, np.pi / 3, random_state=0),
        random_state=0,
    )


def test_tilted_frame_is_not_a_selection_of_jacobian_rows(tilted):
    m = tilted.groups == "xy_thetax"
    A = KukaLWR().task_jacobian(tilted.X[m], "xy_thetax")  # base-frame rows
    N_base = np.eye(7) - np.linalg.pinv(A) @ A
    assert subspace_error(tilted.N[m], N_base) > 0.1


@pytest.mark.parametrize("n_constraints", ["auto", 3])
def test_jacobian_rows_recover_exact_nullspace(tilted, n_constraints):
    est = TaskConstraintEstimator(
        tilted.plant.jacobian, n_constraints=n_constraints, random_state=0
    ).fit(tilted.X, tilted.ns, groups=tilted.groups)
    # "auto" on exact data: a bigger size fitted to rounding noise once
    # looked as good as the true one (rows of Theta drifting to 1e16).
    assert_array_equal(est.n_constraints_, [3, 3])
    N_hat = est.predict_projection(tilted.X, tilted.groups)
    assert subspace_error(tilted.N, N_hat) < 1e-6
    assert est.score(tilted.X, tilted.ns, tilted.groups) == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("with_actions", [False, True])
def test_selection_finds_base_frame_rows_but_not_a_tilted_frame(tilted, with_actions):
    base = make_kuka_lwr(n_trajectories=10, n_steps=20, random_state=1)
    for data, exact in ((base, True), (tilted, False)):
        y = data.ns + 0.05 * data.ts  # tilted into the task space
        actions = {"actions": data.U} if with_actions else {}
        # with actions: the size given and a linear policy model (speed)
        kwargs = dict(n_constraints=3, basis=LinearFeatures()) if with_actions else {}
        est = TaskConstraintEstimator(
            data.plant.jacobian, model="selection", random_state=0, **kwargs
        ).fit(data.X, y, groups=data.groups, **actions)
        assert np.all(est.n_iter_ == 0)  # subsets are tried, not iterated
        N_hat = est.predict_projection(data.X, data.groups)
        if exact:
            assert_array_equal(est.n_constraints_, 3)
            assert subspace_error(data.N, N_hat) < 1e-20
        else:  # no subset of the base-frame rows spans the tilted rows
            m = data.groups == "xy_thetax"
            assert subspace_error(data.N[m], N_hat[m]) > 0.05


def test_joint_fit_with_actions_survives_tilted_motions(tilted):
    # step 1's typical error: part of the task motion leaks into y
    y = tilted.ns + 0.05 * tilted.ts
    kwargs = dict(n_constraints=3, random_state=0)
    y_only = TaskConstraintEstimator(tilted.plant.jacobian, **kwargs).fit(
        tilted.X, y, groups=tilted.groups
    )
    # the policy -alpha grad sum q^2 is linear: LinearFeatures model it exactly
    joint = TaskConstraintEstimator(
        tilted.plant.jacobian, basis=LinearFeatures(), **kwargs
    ).fit(tilted.X, y, groups=tilted.groups, actions=tilted.U)
    assert not y_only.uses_actions_ and joint.uses_actions_
    e_y = subspace_error(tilted.N, y_only.predict_projection(tilted.X, tilted.groups))
    e_joint = subspace_error(
        tilted.N, joint.predict_projection(tilted.X, tilted.groups)
    )
    assert e_joint < 1e-4
    assert e_y > 10 * e_joint
    # the joint objective is relative to the unconstrained fit's residual
    assert np.all(joint.objective_ < 1e-3)
    # the last robust round resumes from the previous one's answer and
    # damping: a few iterations (9-12 when its damping started afresh)
    assert joint.n_iter_.max() <= 5


def test_auto_stops_the_scan_once_no_larger_size_can_win(tilted):
    # With actions, the jumps of the sizes after c multiply to R(c) / R(c_max):
    # once that bound is below the best jump, the scan must stop, with the
    # choice and the jumps of a scan over every size.
    y = tilted.ns + 0.05 * tilted.ts
    data = (tilted.X, y)
    fit = dict(groups=tilted.groups, actions=tilted.U)
    kwargs = dict(loss="squared", random_state=0)  # the scan's own loss
    rows = tilted.plant.jacobian
    auto = TaskConstraintEstimator(rows, **kwargs).fit(*data, **fit)
    R = np.column_stack(
        [
            TaskConstraintEstimator(rows, n_constraints=c, **kwargs)
            .fit(*data, **fit)
            .objective_
            for c in range(1, 7)
        ]
    )
    jumps = np.column_stack([np.ones(len(R)), R[:, :-1]]) / R
    assert_array_equal(auto.n_constraints_, [3, 3])
    for g, ratios in enumerate(auto.constraint_ratios_):
        k = len(ratios)
        assert k < 6  # the sizes with poorly determined rows were skipped
        assert_allclose(ratios, jumps[g, :k], rtol=1e-12)
        assert np.argmax(jumps[g]) == 2
        assert jumps[g, k:].max() <= R[g, k - 1] / R[g, -1] <= ratios.max()


def test_auto_refits_the_chosen_size_with_the_loss():
    # The scan of the joint fits is least squares; the chosen size must be
    # refitted with the robust loss, also when the group is small enough for
    # the scan to use all of its samples.
    d = make_attractor_demos(n_traj=10, n_steps=20)
    U = d["U"] + 0.01 * np.random.default_rng(0).standard_normal(d["U"].shape)
    kwargs = dict(basis=LinearFeatures(), random_state=0)
    fits = {
        (n_constraints, loss): TaskConstraintEstimator(
            n_constraints=n_constraints, loss=loss, **kwargs
        ).fit(d["X"], U, d["groups"], actions=U)
        for n_constraints in ("auto", 1)
        for loss in ("robust", "squared")
    }
    N = {key: est.predict_projection(d["X"], d["groups"]) for key, est in fits.items()}
    for loss in ("robust", "squared"):
        assert_array_equal(fits["auto", loss].n_constraints_, [1, 1])
        assert_allclose(N["auto", loss], N[1, loss], atol=1e-12)
    assert np.abs(N[1, "robust"] - N[1, "squared"]).max() > 1e-4
    assert subspace_error(d["N"], N["auto", "robust"]) < 1e-3


def test_auto_scans_with_the_default_basis_and_fits_with_the_given_one(tilted):
    # The scan needs only the jumps: a given (richer or exact) basis must not
    # change them, only the final fit of the chosen size.
    y = tilted.ns + 0.05 * tilted.ts
    fits = [
        TaskConstraintEstimator(tilted.plant.jacobian, basis=basis, random_state=0).fit(
            tilted.X, y, groups=tilted.groups, actions=tilted.U
        )
        for basis in (None, RBFFeatures(30, random_state=0), LinearFeatures())
    ]
    for est in fits[1:]:
        ratios = zip(est.constraint_ratios_, fits[0].constraint_ratios_, strict=True)
        for r, r0 in ratios:
            assert_array_equal(r, r0)
        assert_array_equal(est.n_constraints_, [3, 3])
    # the linear policy is modelled exactly by LinearFeatures alone
    errors = [
        subspace_error(tilted.N, est.predict_projection(tilted.X, tilted.groups))
        for est in fits
    ]
    assert errors[2] < 1e-4 < errors[0]


# ---------------------------------------------------------- (3) invariances
def test_scaling_candidate_rows_does_not_change_projections(tilted):
    scale = [1e-3, 1.0, 30.0, 0.1, 5.0, 100.0]
    kwargs = dict(n_constraints=3, random_state=0)
    for y in (tilted.ns, tilted.ns + 0.05 * tilted.ts):  # exact, then not
        plain = TaskConstraintEstimator(tilted.plant.jacobian, **kwargs).fit(
            tilted.X, y, groups=tilted.groups
        )
        scaled = TaskConstraintEstimator(
            _ScaledRows(tilted.plant.jacobian, scale), **kwargs
        ).fit(tilted.X, y, groups=tilted.groups)
        assert_allclose(
            scaled.predict_projection(tilted.X, tilted.groups),
            plain.predict_projection(tilted.X, tilted.groups),
            atol=1e-8,
        )
        assert_allclose(scaled.row_scales_[0], np.array(scale) * plain.row_scales_[0])


def test_scaling_y_does_not_change_the_result(tilted):
    y = tilted.ns + 0.05 * tilted.ts  # not exact: the fit has work to do
    kwargs = dict(n_constraints=3, random_state=0)
    est = TaskConstraintEstimator(tilted.plant.jacobian, **kwargs)
    small = est.fit(tilted.X, y, groups=tilted.groups)
    N_small = small.predict_projection(tilted.X, tilted.groups)
    objective = small.objective_.copy()
    big = TaskConstraintEstimator(tilted.plant.jacobian, **kwargs).fit(
        tilted.X, 1000.0 * y, groups=tilted.groups
    )
    assert_allclose(
        big.predict_projection(tilted.X, tilted.groups), N_small, rtol=1e-6, atol=1e-9
    )
    assert_allclose(big.objective_, objective, rtol=1e-6)
    assert big.score(tilted.X, 1000.0 * y, tilted.groups) == pytest.approx(
        small.score(tilted.X, y, tilted.groups), rel=1e-9
    )


# ------------------------------------------------------ (4) surface drawing
def test_state_dependent_normal_of_a_curved_surface():
    data = make_surface_drawing(
        10, 100, surface="curve", noise=0.0, glitch_rate=0.0, random_state=0
    )
    est = TaskConstraintEstimator(
        model="state_dependent", n_constraints=1, random_state=0
    ).fit(data.X, data.U, groups=data.groups)
    assert len(est.state_bases_[0].get_feature_names_out()) == 5
    assert est.thetas_[0].shape[:2] == (5, 1)
    assert _normal_angles_deg(est, data).mean() < 2.0
    # one constant normal cannot follow the sphere
    const = TaskConstraintEstimator(n_constraints=1, random_state=0).fit(
        data.X, data.U, groups=data.groups
    )
    assert _normal_angles_deg(const, data).mean() > 10.0


def test_robust_loss_ignores_tracking_glitches_on_a_plane():
    data = make_surface_drawing(10, 100, random_state=0)  # noise and glitches
    assert np.any(np.linalg.norm(data.U - data.ns, axis=1) > 1.0)  # glitches
    robust = TaskConstraintEstimator(random_state=0).fit(
        data.X, data.U, groups=data.groups
    )
    assert_array_equal(robust.n_constraints_, [1])  # auto on noisy data
    assert _normal_angles_deg(robust, data).mean() < 1.0
    # least squares follows the glitches (about 78 degrees off here)
    squared = TaskConstraintEstimator(
        model="constant", n_constraints=1, loss="squared", random_state=0
    ).fit(data.X, data.U, groups=data.groups)
    assert _normal_angles_deg(squared, data).mean() > 10.0


# ---------------------------------------------------------------- (5) errors
@pytest.mark.parametrize(
    "rows, match",
    [
        (lambda X: np.ones((len(X), 3)), "candidate_rows must return"),
        (lambda X: np.ones((len(X), 2, 4)), "candidate_rows must return"),
        (lambda X: np.ones((len(X) - 1, 2, 3)), "candidate_rows must return"),
        (lambda X: np.full((len(X), 2, 3), np.nan), "non-finite"),
        (lambda X: np.zeros((len(X), 2, 3)), "zero at every state"),
    ],
)
def test_bad_candidate_rows_raise(rows, match):
    rng = np.random.default_rng(0)
    X, Y = rng.normal(size=(30, 2)), rng.normal(size=(30, 3))
    with pytest.raises(ValueError, match=match):
        TaskConstraintEstimator(rows, n_constraints=1).fit(X, Y)


def test_candidate_rows_checked_at_predict_too():
    rng = np.random.default_rng(0)
    X, Y = rng.normal(size=(30, 2)), rng.normal(size=(30, 3))
    est = TaskConstraintEstimator(
        lambda X: np.where(X[:, :1, None] > 5, np.nan, 1.0) * np.eye(3)[None],
        n_constraints=1,
    ).fit(X, Y)
    with pytest.raises(ValueError, match="non-finite"):
        est.predict_projection(np.full((2, 2), 10.0))


def test_unseen_group_and_zero_motion_raise():
    rng = np.random.default_rng(0)
    X, Y = rng.normal(size=(40, 2)), rng.normal(size=(40, 3))
    groups = np.repeat(["a", "b"], 20)
    est = TaskConstraintEstimator(n_constraints=1, random_state=0).fit(
        X, Y, groups=groups
    )
    for method in (est.predict_constraint, est.predict_projection):
        with pytest.raises(ValueError, match="'c'"):
            method(X[:3], ["a", "c", "b"])
    with pytest.raises(ValueError, match="'c'"):
        est.score(X[:3], Y[:3], ["a", "c", "b"])
    with pytest.raises(ValueError, match="groups is required"):  # say which
        est.predict_projection(X[:3])
    with pytest.raises(ValueError, match="n_constraints=3 is more than the 2"):
        TaskConstraintEstimator(n_constraints=3).fit(X, Y)
    Y0 = Y.copy()
    Y0[groups == "b"] = 0.0
    with pytest.raises(ValueError, match="zero"):
        TaskConstraintEstimator(n_constraints=1).fit(X, Y0, groups=groups)
    with pytest.raises(ValueError, match="positive weight"):
        TaskConstraintEstimator(n_constraints=1).fit(
            X, Y, groups=groups, sample_weight=(groups == "a").astype(float)
        )
    with pytest.raises(ValueError, match="actions"):
        TaskConstraintEstimator().fit(X, Y, actions=Y[:, :2])


def test_one_coordinate_means_no_constraint():
    # a row in d = 1 would remove all of the motion
    rng = np.random.default_rng(0)
    X, y = rng.normal(size=(20, 2)), rng.normal(size=20)
    for n_constraints in ("auto", 1):
        est = TaskConstraintEstimator(n_constraints=n_constraints).fit(X, y)
        assert_array_equal(est.n_constraints_, [0])
        assert_allclose(est.predict_projection(X), np.ones((20, 1, 1)))
        assert est.predict_constraint(X).shape == (20, 0, 1)


def test_pickle_with_a_plants_jacobian(tilted):
    est = TaskConstraintEstimator(
        tilted.plant.jacobian, n_constraints=3, random_state=0
    )
    est.fit(tilted.X, tilted.ns, groups=tilted.groups)
    clone_ = pickle.loads(pickle.dumps(est))
    assert clone_.candidate_rows.__self__ is not tilted.plant  # a real copy
    assert_array_equal(
        clone_.predict_projection(tilted.X, tilted.groups),
        est.predict_projection(tilted.X, tilted.groups),
    )


# ------------------------------------------------------------- (6) two-step
def _two_step(constraint=None, policy=None):
    return TwoStepNullspaceLearner(
        NullspaceComponentRegressor(RBFFeatures(20), anchor=1e-3, random_state=0),
        policy
        if policy is not None
        else ConstraintConsistentPolicy(model="local_linear", sigma2=0.25),
        constraint=constraint,
    )


@pytest.fixture(scope="module")
def kuka():
    train = make_kuka_lwr(n_trajectories=20, n_steps=20, random_state=0)
    test = make_kuka_lwr(n_trajectories=5, n_steps=20, random_state=1)
    constraint = TaskConstraintEstimator(
        train.plant.jacobian, n_constraints=3, random_state=0
    )
    learnt = _two_step(constraint).fit(train.X, train.U, train.groups)
    plain = _two_step().fit(train.X, train.U, train.groups)
    return train, test, learnt, plain


def test_two_step_learns_the_projections_and_a_better_policy(kuka):
    train, test, learnt, plain = kuka
    assert not learnt.constraint_fallback_.any()
    assert_array_equal(learnt.constraint_.groups_, learnt.groups_)
    assert learnt.constraint_removed_.shape == (4,)
    # a fitted clone: the learner's own estimator is untouched
    assert not hasattr(learnt.constraint, "groups_")
    N_hat = learnt.predict_projection(test.X, test.groups)  # held-out movements
    assert subspace_error(test.N, N_hat) < 1e-3
    cpe = constrained_policy_error(test.pi, learnt.predict(test.X), test.N)
    cpe_plain = constrained_policy_error(test.pi, plain.predict(test.X), test.N)
    assert cpe < 1e-2 and cpe_plain > 5 * cpe


@pytest.mark.slow  # 20 s: a 100-RBF constraint fit on the 7-DOF arm
def test_a_rich_policy_model_needs_many_samples(kuka):
    # 400 samples per task space: 100 RBFs per group follow the task motion
    # and tilt the rows (docs/constraints.md); the default 30 do not.
    train, test, learnt, _ = kuka
    rich = TaskConstraintEstimator(
        train.plant.jacobian, n_constraints=3, basis=RBFFeatures(100), random_state=0
    ).fit(
        train.X,
        learnt.nullspace_.predict(train.X, train.groups),
        groups=train.groups,
        actions=train.U,
    )
    e_default = subspace_error(test.N, learnt.predict_projection(test.X, test.groups))
    e_rich = subspace_error(test.N, rich.predict_projection(test.X, test.groups))
    assert e_default < 1e-3 and e_rich > 10 * e_default


def test_two_step_decompose_and_nullspace_use_the_learnt_projections(kuka):
    _, test, learnt, _ = kuka
    N_hat = learnt.predict_projection(test.X, test.groups)
    ts, ns = learnt.decompose(test.X, test.U, test.groups)
    assert_allclose(ns, _apply(N_hat, test.U), atol=1e-14)
    assert_allclose(ts + ns, test.U, atol=1e-14)
    ns_pred = learnt.predict_nullspace(test.X, test.groups)
    assert_allclose(ns_pred, _apply(N_hat, learnt.predict(test.X)), atol=1e-14)
    # not step 1's model
    step1 = learnt.nullspace_.predict(test.X, groups=test.groups)
    assert np.abs(ns_pred - step1).max() > 1e-6


def test_two_step_score_seen_and_unseen_groups(kuka):
    train, test, learnt, plain = kuka
    seen = learnt.score(test.X, test.U, test.groups)
    assert seen > 0.99 and seen > plain.score(test.X, test.U, test.groups)
    # an unseen task space: step 1 and its constraint are fitted on its rows
    # (15 movements: with 5 the joint fit of 100 samples overfits)
    m = np.flatnonzero(train.groups == "xz_thetax")[:300]
    unseen = learnt.score(train.X[m], train.U[m], np.full(len(m), "new"))
    assert unseen > 0.99
    with pytest.raises(ValueError, match="'new'"):
        learnt.predict_projection(train.X[m][:3], np.full(3, "new"))


def test_two_step_without_constraint_has_no_projection(kuka):
    _, test, _, plain = kuka
    with pytest.raises(ValueError, match="constraint"):
        plain.predict_projection(test.X, test.groups)


def test_two_step_falls_back_where_the_rows_cannot_express_the_constraint():
    data = make_kuka_lwr(
        n_trajectories=10, n_steps=20, task_spaces=["xyz", "thetaxyz"], random_state=0
    )
    # the position rows only: "xyz" exactly, an orientation task not at all
    rows = _SomeRows(data.plant.jacobian, [0, 1, 2])
    learner = _two_step(TaskConstraintEstimator(rows, n_constraints=3, random_state=0))
    with pytest.warns(UserWarning, match=r"\['thetaxyz'\]"):
        learner.fit(data.X, data.U, data.groups)
    assert_array_equal(learner.constraint_.groups_, ["thetaxyz", "xyz"])
    assert_array_equal(learner.constraint_fallback_, [True, False])
    assert learner.constraint_.objective_[0] > 0.1 > learner.constraint_.objective_[1]
    xyz, rot = data.groups == "xyz", data.groups == "thetaxyz"
    assert (
        subspace_error(
            data.N[xyz], learner.predict_projection(data.X[xyz], data.groups[xyz])
        )
        < 1e-3
    )
    with pytest.raises(ValueError, match="thetaxyz"):
        learner.predict_projection(data.X, data.groups)
    # the fallback group keeps step 1's components
    step1 = learner.nullspace_.predict(data.X[rot], groups=data.groups[rot])
    assert_allclose(learner.predict_nullspace(data.X[rot], data.groups[rot]), step1)
    ts, ns = learner.decompose(data.X[rot], data.U[rot], data.groups[rot])
    assert_allclose(ns, step1)
    assert_allclose(ts, data.U[rot] - step1)


def test_two_step_constraint_argument_errors():
    d = make_attractor_demos(n_traj=4, n_steps=8)
    step1 = NullspaceComponentRegressor(LinearFeatures(), random_state=0)
    constraint = TaskConstraintEstimator(n_constraints=1, basis=LinearFeatures())
    with pytest.raises(ValueError, match="policy_alphas"):
        TwoStepNullspaceLearner(
            step1,
            ConstraintConsistentPolicy(LinearFeatures()),
            policy_alphas=[1e-3, 1.0],
            constraint=constraint,
        ).fit(d["X"], d["U"], d["groups"])
    with pytest.raises(ValueError, match="projections"):
        TwoStepNullspaceLearner(
            step1, KNeighborsRegressor(2), constraint=constraint
        ).fit(d["X"], d["U"], d["groups"])
    # the 2-D attractors: one learnt row per group, the policy exactly linear
    learner = TwoStepNullspaceLearner(
        step1,
        ConstraintConsistentPolicy(LinearFeatures(), alpha=0.0),
        constraint=constraint,
    ).fit(d["X"], d["U"], d["groups"])
    N_hat = learner.predict_projection(d["X"], d["groups"])
    assert subspace_error(d["N"], N_hat) < 1e-8  # the policy model's ridge
    assert constrained_policy_error(d["pi"], learner.predict(d["X"]), d["N"]) < 1e-8


@pytest.mark.parametrize("routing", [False, True])
def test_two_step_constraint_takes_a_pipeline_policy(routing):
    d = make_attractor_demos(n_traj=4, n_steps=8)
    step1 = NullspaceComponentRegressor(LinearFeatures(), random_state=0)
    constraint = TaskConstraintEstimator(n_constraints=1, basis=LinearFeatures())
    plain = TwoStepNullspaceLearner(
        step1,
        ConstraintConsistentPolicy(LinearFeatures(), alpha=0.0),
        constraint=constraint,
    ).fit(d["X"], d["U"], d["groups"])
    pipe = make_pipeline(
        StandardScaler(), ConstraintConsistentPolicy(LinearFeatures(), alpha=0.0)
    )
    with sklearn.config_context(enable_metadata_routing=routing):
        piped = TwoStepNullspaceLearner(step1, pipe, constraint=constraint).fit(
            d["X"], d["U"], d["groups"]
        )
    # a linear policy is the same function of scaled states
    assert_allclose(piped.predict(d["X"]), plain.predict(d["X"]), atol=1e-8)


def test_refit_without_constraint_forgets_the_learnt_one():
    d = make_attractor_demos(n_traj=4, n_steps=8)
    learner = TwoStepNullspaceLearner(
        NullspaceComponentRegressor(LinearFeatures(), random_state=0),
        ConstraintConsistentPolicy(LinearFeatures()),
        constraint=TaskConstraintEstimator(n_constraints=1, basis=LinearFeatures()),
    ).fit(d["X"], d["U"], d["groups"])
    assert hasattr(learner, "constraint_")
    learner.set_params(constraint=None).fit(d["X"], d["U"], d["groups"])
    assert not hasattr(learner, "constraint_")
    assert_allclose(
        learner.predict_nullspace(d["X"], d["groups"]),
        learner.nullspace_.predict(d["X"], groups=d["groups"]),
    )
    with pytest.raises(ValueError, match="fitted with constraint"):
        learner.predict_projection(d["X"], d["groups"])
