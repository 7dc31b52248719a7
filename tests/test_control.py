"""Redundancy resolution and rollouts."""

from pathlib import Path

import numpy as np
import pytest
from sklearn.linear_model import LinearRegression

from sklearn_nullspace.control import resolve, rollout
from sklearn_nullspace.datasets import (
    KukaLWR,
    LinearAttractorPolicy,
    PlanarArm,
    SinusoidalPolicy,
    ToySystem,
    make_kuka_lwr,
    make_planar_arm,
    make_toy,
)

REFERENCE = Path("/work/shared/reference/toolbox-toy")


# ------------------------------------------------------------------- resolve
def test_resolve_matches_formula():
    rng = np.random.RandomState(0)
    A = rng.normal(size=(10, 2, 4))
    b = rng.normal(size=(10, 2))
    x = rng.normal(size=(10, 4))

    def policy(x):
        return np.sin(x)

    u, ts, ns = resolve(policy, A, b, x, return_components=True)
    for i in range(10):
        A_pinv = np.linalg.pinv(A[i])
        expected = A_pinv @ b[i] + (np.eye(4) - A_pinv @ A[i]) @ np.sin(x[i])
        np.testing.assert_allclose(u[i], expected, atol=1e-12)
    np.testing.assert_allclose(np.einsum("nkd,nd->nk", A, u), b, atol=1e-12)
    np.testing.assert_allclose(u, ts + ns)
    np.testing.assert_allclose(np.einsum("nkd,nd->nk", A, ns), 0.0, atol=1e-12)


def test_resolve_broadcasts_and_accepts_estimators():
    A = np.array([[1.0, 0.0, 0.0]])
    x = np.array([[1.0, 2.0, 3.0], [0.0, -1.0, 0.5]])
    u = resolve(lambda x: -x, A, [2.0], x)
    np.testing.assert_allclose(u, [[2.0, -2.0, -3.0], [2.0, 1.0, -0.5]])
    np.testing.assert_allclose(resolve(None, A, [2.0], x), [[2.0, 0, 0]] * 2)
    # a single state gives a single action
    np.testing.assert_allclose(resolve(lambda x: -x, A, [2.0], x[0]), u[0])
    # any object with predict, e.g. a fitted scikit-learn regressor
    estimator = LinearRegression().fit(x, -x)
    np.testing.assert_allclose(resolve(estimator, A, [2.0], x), u, atol=1e-12)


@pytest.mark.parametrize(
    "args, error, match",
    [
        (
            (lambda x: x, np.ones((3, 1, 2)), np.ones((3, 1)), np.ones((2, 2))),
            ValueError,
            r"A must be of shape \(2, k, d\)",
        ),
        (
            (lambda x: x, np.ones((1, 2)), np.ones((2, 2)), np.ones((2, 2))),
            ValueError,
            r"b must be of shape \(2, 1\)",
        ),
        (
            (lambda x: x, np.ones((1, 2)), [np.nan], np.ones((2, 2))),
            ValueError,
            "b contains NaN",
        ),
        (
            (lambda x: x[:, :1], np.ones((1, 2)), [1.0], np.ones((2, 2))),
            ValueError,
            r"policy returned shape \(2, 1\)",
        ),
        (
            (lambda x: x * np.inf, np.ones((1, 2)), [1.0], np.ones((2, 2))),
            ValueError,
            "NaN or infinite",
        ),
        (
            ("not a policy", np.ones((1, 2)), [1.0], np.ones((2, 2))),
            TypeError,
            "policy must be a callable",
        ),
        (
            (None, np.ones((1, 2)), [1.0], np.ones((2, 2, 2))),
            ValueError,
            "x must be of shape",
        ),
    ],
)
def test_resolve_errors(args, error, match):
    with pytest.raises(error, match=match):
        resolve(*args)


# ------------------------------------------------------------------- rollout
@pytest.mark.parametrize(
    "name, policy",
    [
        ("linear", LinearAttractorPolicy([0.0, 0.0], 0.1)),
        ("sinusoid", SinusoidalPolicy(0.1)),
    ],
)
def test_rollout_reproduces_the_shared_reference_toy_data(name, policy):
    """The authors' protocol, as stored in the shared reference data set."""
    pd = pytest.importorskip("pandas")
    if not REFERENCE.exists():
        pytest.skip("shared reference data not available")
    ref = pd.read_csv(REFERENCE / f"data_{name}.csv")
    toy = ToySystem(pd.read_csv(REFERENCE / f"constraints_{name}.csv").to_numpy())
    for g in (0, 1):
        group = ref[ref.group == g + 1].sort_values(["traj", "step"])
        first = group[group.step == 1]
        x0 = first[["x1", "x2"]].to_numpy()
        # each trajectory's target, from b = ts . alpha_hat = 0.1 (r* - alpha_hat . x)
        target = (
            first[["ts1", "ts2"]].to_numpy() @ toy.constraints[g]
        ) / 0.1 + x0 @ toy.constraints[g]
        run = rollout(policy, toy, g, target[:, None], x0, n_steps=40, gain=0.1)
        np.testing.assert_allclose(
            run.X[:, :-1].reshape(-1, 2), group[["x1", "x2"]], atol=1e-12
        )
        np.testing.assert_allclose(
            run.U.reshape(-1, 2), group[["u1", "u2"]], atol=1e-12
        )
        np.testing.assert_allclose(
            run.ns.reshape(-1, 2), group[["ns1", "ns2"]], atol=1e-12
        )


@pytest.mark.parametrize(
    "make",
    [
        lambda: make_toy(3, 10, policy="limit_cycle", random_state=0),
        lambda: make_planar_arm(3, 10, random_state=0),
        lambda: make_kuka_lwr(3, 10, random_state=0),
    ],
)
def test_rollout_reproduces_generated_trajectories(make):
    data = make()
    n_traj, n_steps = data.params["n_trajectories"], data.params["n_steps"]
    gain = data.get("gain", np.full(len(data.X), data.params.get("task_gain")))
    for space in data.task_spaces:
        rows = data.groups == space
        k = len(data.plant.task_rows(space))
        starts = data.step[rows] == 0
        run = rollout(
            data.policy,
            data.plant,
            space,
            data.target[rows][starts, :k],
            data.X[rows][starts],
            n_steps,
            dt=data.params["dt"],
            gain=gain[rows][starts],
        )
        assert run.X.shape == (n_traj, n_steps + 1, data.X.shape[1])
        np.testing.assert_allclose(
            run.X[:, :-1].reshape(-1, data.X.shape[1]), data.X[rows], atol=1e-12
        )
        np.testing.assert_allclose(
            run.ns.reshape(data.ns[rows].shape), data.ns[rows], atol=1e-12
        )


def test_planar_rollout_converges_seen_and_unseen_task_spaces():
    """Paper Fig. 5: (1.5, 1) in "xy" and 45 deg in the unseen "theta"."""
    data = make_planar_arm(2, 2, random_state=0)
    q0 = np.deg2rad([90.0, 45.0, -20.0])
    run = rollout(data.policy, data.plant, "xy", [1.5, 1.0], q0, 200)
    assert (
        run.X.shape == (201, 3) and run.R.shape == (201, 2) and run.U.shape == (200, 3)
    )
    np.testing.assert_allclose(run.time[-1], 4.0)
    error = np.linalg.norm(run.R - [1.5, 1.0], axis=1)
    # b = r* - r at 50 Hz: the error shrinks by (1 - 0.02) per step, up to
    # the Euler error of the curved forward kinematics
    np.testing.assert_allclose(error[-1], error[0] * 0.98**200, rtol=5e-3)
    assert np.all(np.diff(error) < 0)
    run = rollout(data.policy, data.plant, "theta", np.deg2rad(45), q0, 400)
    assert abs(np.rad2deg(run.R[-1, 0]) - 45) < 0.05
    # the nullspace policy keeps acting: the posture tends to q0's nullspace-optimal one
    np.testing.assert_allclose(np.einsum("tkd,td->tk", run.A, run.ns), 0.0, atol=1e-12)
    assert np.linalg.norm(run.X[-1] - np.deg2rad([10, -10, 10])) < np.linalg.norm(
        q0 - np.deg2rad([10, -10, 10])
    )


@pytest.mark.parametrize("task_space", ["xyz", "xy_thetax", "yz_thetax", "thetaz"])
def test_lwr_rollout_converges(task_space):
    data = make_kuka_lwr(2, 2, random_state=0)
    q0 = np.asarray(data.params["posture"])
    k = len(data.plant.task_rows(task_space))
    target = data.plant.task_position(q0, task_space) + 0.1
    run = rollout(data.policy, data.plant, task_space, target, q0, 150, gain=0.1)
    assert run.R.shape == (151, k)
    error = np.abs(run.R - target)
    # orientations integrate the angular velocity: exactly (1 - gain)^t
    orientation = np.isin(data.plant.task_rows(task_space), data.plant.rate_rows)
    expected = 0.1 * 0.9 ** np.arange(151)
    np.testing.assert_allclose(
        error[:, orientation], expected[:, None] * np.ones(orientation.sum()), rtol=1e-9
    )
    # positions up to the Euler error of the forward kinematics, which the
    # continuing nullspace motion keeps at about 1e-5
    position = error[:, ~orientation]
    if position.size:
        assert position[-1].max() < 5e-5
        np.testing.assert_allclose(
            position[:20], np.outer(expected[:20], np.ones(position.shape[1])), rtol=0.1
        )


def test_toy_rollout_converges_and_batches():
    toy = ToySystem([[1.0, 1.0]])
    policy = LinearAttractorPolicy([0.0, 0.0], 0.1)
    x0 = np.array([[1.0, -2.0], [0.5, 0.5], [-1.0, 2.0]])
    run = rollout(policy, toy, 0, [[1.0], [0.0], [-1.0]], x0, 150, gain=[0.1, 0.2, 0.3])
    assert run.X.shape == (3, 151, 2) and run.R.shape == (3, 151, 1)
    np.testing.assert_allclose(run.R[:, -1, 0], [1.0, 0.0, -1.0], atol=1e-5)
    # the nullspace attractor brings x to the point of the task line nearest 0
    np.testing.assert_allclose(
        run.X[:, -1], np.array([[1.0], [0.0], [-1.0]]) / np.sqrt(2) * [1, 1], atol=1e-5
    )
    for i in range(3):
        single = rollout(
            policy,
            toy,
            0,
            [[1.0], [0.0], [-1.0]][i],
            x0[i],
            150,
            gain=[0.1, 0.2, 0.3][i],
        )
        np.testing.assert_allclose(single.X, run.X[i], atol=1e-14)


def test_rollout_with_plant_names_and_fitted_estimator():
    data = make_planar_arm(5, 20, random_state=0)
    estimator = LinearRegression().fit(data.X, data.pi)
    q0 = np.deg2rad([90.0, 45.0, -20.0])
    fitted = rollout(estimator, "planar_arm", "xy", [1.5, 1.0], q0, 50)
    true = rollout(data.policy, PlanarArm(), "xy", [1.5, 1.0], q0, 50)
    # the true policy is linear, so a linear fit on pi reproduces it
    np.testing.assert_allclose(fitted.X, true.X, atol=1e-9)
    lwr = rollout(
        None, "kuka_lwr", "xyz", [0.5, -0.2, 0.3], KukaLWR().reference_posture, 3
    )
    assert lwr.X.shape == (4, 7)


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        (
            dict(plant="scara"),
            ValueError,
            "Unknown plant 'scara'; valid names are 'planar_arm'",
        ),
        (dict(plant=object()), TypeError, "plant must be a plant object"),
        (dict(task_space="xyz"), ValueError, "valid task spaces are"),
        (dict(target=[1.0, 2.0, 3.0]), ValueError, r"target must be of shape \(2,\)"),
        (dict(x0=np.zeros(4)), ValueError, r"x0 must be of shape \(3,\)"),
        (dict(n_steps=0), ValueError, "n_steps must be a positive int"),
        (dict(dt=-0.1), ValueError, "dt must be > 0"),
        (dict(gain=[1.0, 2.0]), ValueError, "gain must be a float"),
        (dict(policy=lambda q: np.full_like(q, np.nan)), ValueError, "NaN or infinite"),
    ],
)
def test_rollout_errors(kwargs, error, match):
    args = dict(
        policy=None,
        plant="planar_arm",
        task_space="xy",
        target=[1.0, 1.0],
        x0=np.ones(3),
        n_steps=5,
    )
    args.update(kwargs)
    with pytest.raises(error, match=match):
        rollout(**args)
