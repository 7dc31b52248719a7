"""Generators: ground-truth invariants, protocol, reproducibility, options."""

import pickle

import numpy as np
import pytest

from sklearn_nullspace.datasets import (
    KukaLWR,
    PlanarArm,
    make_kuka_lwr,
    make_planar_arm,
    make_toy,
)

# Small versions of every generator (the invariants do not depend on size).
SMALL = {
    "toy_linear": lambda **kw: make_toy(8, 15, policy="linear", **kw),
    "toy_sinusoidal": lambda **kw: make_toy(8, 15, policy="sinusoidal", **kw),
    "toy_limit_cycle": lambda **kw: make_toy(
        8, 15, policy="limit_cycle", n_constraints=3, **kw
    ),
    "planar": lambda **kw: make_planar_arm(8, 15, **kw),
    "planar_mixed_k": lambda **kw: make_planar_arm(
        6, 10, task_spaces=["theta", "xy", "x"], **kw
    ),
    "lwr_p2": lambda **kw: make_kuka_lwr(6, 15, p=2.0, **kw),
    "lwr_p15": lambda **kw: make_kuka_lwr(6, 15, p=1.5, **kw),
}


@pytest.fixture(scope="module", params=sorted(SMALL))
def small(request):
    return request.param, SMALL[request.param](random_state=0)


def test_shapes_and_labels(small):
    name, data = small
    n, d = data.X.shape
    k = data.A.shape[1]
    n_groups = len(data.task_spaces)
    n_traj, n_steps = data.params["n_trajectories"], data.params["n_steps"]
    assert n == n_groups * n_traj * n_steps
    for field in ("U", "ts", "ns", "pi"):
        assert data[field].shape == (n, d) and data[field].dtype == np.float64
    assert data.N.shape == (n, d, d)
    assert data.A.shape == (n, k, d)
    for field in ("b", "r", "target"):
        assert data[field].shape == (n, k)
    assert data.groups.shape == data.trajectory.shape == data.step.shape == (n,)
    np.testing.assert_array_equal(
        np.unique(data.trajectory), np.arange(n_groups * n_traj)
    )
    np.testing.assert_array_equal(
        data.step, np.tile(np.arange(n_steps), n_groups * n_traj)
    )
    # each trajectory lies in one group, groups in order
    for g, space in enumerate(data.task_spaces):
        rows = slice(g * n_traj * n_steps, (g + 1) * n_traj * n_steps)
        assert np.all(data.groups[rows] == space)
    assert len(data.feature_names) == len(data.target_names) == d
    assert data.frame is None and isinstance(data.DESCR, str)


def test_ground_truth_invariants(small):
    name, data = small
    U, ts, ns, pi, N, A, b = (data[f] for f in ("U", "ts", "ns", "pi", "N", "A", "b"))
    scale = np.abs(U).max()
    np.testing.assert_allclose(U, ts + ns, atol=1e-12 * scale)
    np.testing.assert_allclose(ns, np.einsum("nij,nj->ni", N, pi), atol=1e-12)
    np.testing.assert_allclose(np.einsum("ni,ni->n", ts, ns), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("nkd,nd->nk", A, ns), 0.0, atol=1e-12)
    # the task constraint A u = b holds (the task Jacobians are full rank)
    np.testing.assert_allclose(np.einsum("nkd,nd->nk", A, U), b, atol=1e-10)
    np.testing.assert_allclose(N, np.swapaxes(N, 1, 2), atol=1e-12)
    np.testing.assert_allclose(N @ N, N, atol=1e-12)
    rank = np.linalg.matrix_rank(A)
    np.testing.assert_allclose(
        np.trace(N, axis1=1, axis2=2), A.shape[2] - rank, atol=1e-9
    )


def test_protocol(small):
    """x_{t+1} = x_t + u_t dt inside trajectories; b = gain (r* - r(x))."""
    name, data = small
    dt = data.params["dt"]
    same = data.trajectory[1:] == data.trajectory[:-1]
    np.testing.assert_allclose(
        data.X[1:][same], (data.X + dt * data.U)[:-1][same], atol=1e-12
    )
    gain = data.get("gain", data.params.get("task_gain"))
    np.testing.assert_allclose(
        data.b, np.asarray(gain).reshape(-1, 1) * (data.target - data.r), atol=1e-12
    )
    for space in data.task_spaces:
        rows = data.groups == space
        k = len(data.plant.task_rows(space))
        r = data.plant.task_position(data.X[rows], space)
        # coordinates read from the posture, or (LWR orientations) read at
        # the start and then integrated from the constraint rows
        read = ~np.isin(data.plant.task_rows(space), data.plant.rate_rows)
        np.testing.assert_allclose(data.r[rows][:, :k][:, read], r[:, read], atol=1e-12)
        start = data.step[rows] == 0
        np.testing.assert_allclose(data.r[rows][start, :k], r[start], atol=1e-12)
        rate = np.einsum("nkd,nd->nk", data.A[rows], data.U[rows])
        inside = data.trajectory[rows][1:] == data.trajectory[rows][:-1]
        integrated = (data.r[rows][:-1] + dt * rate[:-1])[inside][:, :k][:, ~read]
        np.testing.assert_allclose(
            data.r[rows][1:][inside][:, :k][:, ~read], integrated, atol=1e-12
        )
        np.testing.assert_array_equal(
            data.A[rows][:, :k], data.plant.task_jacobian(data.X[rows], space)
        )
        # padded rows are zero
        assert not np.any(data.A[rows][:, k:]) and not np.any(data.b[rows][:, k:])
    np.testing.assert_allclose(data.pi, data.policy(data.X), atol=1e-15)


@pytest.mark.parametrize("name", sorted(SMALL))
def test_reproducible_from_random_state(name):
    a = SMALL[name](random_state=3)
    b = SMALL[name](random_state=np.random.RandomState(3))
    c = SMALL[name](random_state=4)
    for field in ("X", "U", "ns", "A", "target"):
        np.testing.assert_array_equal(a[field], b[field])
    assert not np.array_equal(a.X, c.X)


@pytest.mark.parametrize("name", ["toy_limit_cycle", "planar", "lwr_p2"])
def test_noise_only_on_observations(name):
    clean = SMALL[name](random_state=5)
    noisy = SMALL[name](random_state=5, noise=0.1)
    for field in ("ts", "ns", "pi", "N", "A", "b", "r", "target", "trajectory"):
        np.testing.assert_array_equal(clean[field], noisy[field])
    for field in ("X", "U"):
        residual = noisy[field] - clean[field]
        ratio = residual.std(axis=0) / clean[field].std(axis=0)
        np.testing.assert_allclose(ratio, 0.1, rtol=0.25)
        assert abs(residual.mean()) < 0.05 * clean[field].std()


def test_return_X_y_and_as_frame():
    pd = pytest.importorskip("pandas")
    X, U, groups = make_planar_arm(3, 5, random_state=0, return_X_y=True)
    assert X.shape == U.shape == (45, 3) and groups.shape == (45,)
    data = make_kuka_lwr(2, 4, random_state=0, as_frame=True)
    assert isinstance(data.X, pd.DataFrame) and isinstance(data.U, pd.DataFrame)
    assert list(data.X.columns) == [f"q{i}" for i in range(1, 8)]
    assert list(data.U.columns) == [f"dq{i}" for i in range(1, 8)]
    assert list(data.frame.columns) == (
        [f"q{i}" for i in range(1, 8)]
        + [f"dq{i}" for i in range(1, 8)]
        + ["group", "trajectory", "step"]
    )
    assert data.frame["group"].tolist()[:4] == ["xyz"] * 4
    assert isinstance(data.ns, np.ndarray)
    X, U, groups = make_toy(2, 3, random_state=0, return_X_y=True, as_frame=True)
    assert list(X.columns) == ["x1", "x2"] and list(U.columns) == ["u1", "u2"]
    assert groups.name == "group" and groups.tolist() == [0] * 6 + [1] * 6


def test_bunch_is_picklable():
    data = make_toy(2, 3, policy="limit_cycle", random_state=0)
    again = pickle.loads(pickle.dumps(data))
    np.testing.assert_array_equal(again.policy(data.X), data.pi)


# ----------------------------------------------------------- default datasets
def test_toy_default_protocol():
    data = make_toy(random_state=0)
    assert data.X.shape == (3200, 2) and data.A.shape == (3200, 1, 2)
    assert data.groups.dtype.kind == "i" and set(data.groups) == {0, 1}
    # one unit constraint per group, in the positive quadrant
    np.testing.assert_allclose(np.linalg.norm(data.constraints, axis=1), 1.0)
    assert np.all(data.constraints >= 0)
    for g in range(2):
        np.testing.assert_allclose(
            data.A[data.groups == g, 0], np.broadcast_to(data.constraints[g], (1600, 2))
        )
    # starts and targets from U[-2, 2], one target per trajectory
    starts = data.X[data.step == 0]
    assert np.all(np.abs(starts) <= 2) and np.all(np.abs(data.target) <= 2)
    per_trajectory = data.target.reshape(80, 40)
    np.testing.assert_array_equal(
        per_trajectory, per_trajectory[:, :1].repeat(40, axis=1)
    )
    np.testing.assert_allclose(data.pi, -0.1 * data.X)


def test_toy_matches_reference_statistics():
    """The shared reference data (same protocol, another seed) has mean task
    and nullspace speeds 0.0355 and 0.0227 (linear); ours must be alike."""
    speeds = []
    for seed in range(5):
        data = make_toy(random_state=seed)
        speeds.append(
            [
                np.linalg.norm(data.ts, axis=1).mean(),
                np.linalg.norm(data.ns, axis=1).mean(),
            ]
        )
    ts, ns = np.mean(speeds, axis=0)
    assert 0.025 < ts < 0.045 and 0.015 < ns < 0.032


@pytest.mark.parametrize("policy", ["linear", "sinusoidal", "limit_cycle"])
def test_toy_policies_stay_in_range(policy):
    data = make_toy(random_state=1, policy=policy)
    assert np.abs(data.X).max() < 5.0
    if policy == "limit_cycle":
        # on the cycle (radius sqrt 2) the motion is tangential at beta |omega| r
        on_cycle = data.policy([[np.sqrt(2), 0.0]])
        np.testing.assert_allclose(on_cycle, [[0.0, -0.1 * 2 * np.sqrt(2)]], atol=1e-15)
        assert np.linalg.norm(data.X, axis=1).max() < 3.0


def test_planar_default_protocol():
    data = make_planar_arm(random_state=0)
    assert data.X.shape == (4800, 3) and data.A.shape == (4800, 2, 3)
    assert data.task_spaces == ["xy", "x_theta", "y_theta"]
    starts = np.rad2deg(data.X[data.step == 0])
    assert np.all(starts >= [0, 90, 0]) and np.all(starts <= [10, 100, 10])
    arm = PlanarArm()
    for space in data.task_spaces:
        rows = data.groups == space
        targets = data.target[rows]
        assert np.all(arm.is_reachable(targets, space))
        for j, coordinate in enumerate(arm.task_coordinates(space)):
            low, high = {"x": (-1, 1), "y": (0, 2), "theta": (0, np.pi)}[coordinate]
            assert np.all((targets[:, j] >= low) & (targets[:, j] <= high))
    np.testing.assert_allclose(data.pi, np.deg2rad([10, -10, 10]) - data.X)


def test_planar_rejects_unreachable_targets():
    # 0.5 m links reach 1.5 m: x* in [-1, 1] with theta* in [0, 180] is often
    # out of reach in the x-theta space, so draws are redrawn.
    data = make_planar_arm(
        30, 2, task_spaces="x_theta", link_lengths=(0.5, 0.5, 0.5), random_state=0
    )
    arm = PlanarArm((0.5, 0.5, 0.5))
    assert np.all(arm.is_reachable(data.target, "x_theta"))
    with pytest.raises(ValueError, match="Could not draw reachable targets"):
        make_planar_arm(2, 2, task_spaces="xy", x_range=(5, 6), random_state=0)


def test_lwr_default_protocol():
    data = make_kuka_lwr(50, 40, random_state=0)
    assert data.X.shape == (8000, 7) and data.A.shape == (8000, 3, 7)
    assert data.task_spaces == ["xyz", "xy_thetax", "xz_thetax", "yz_thetax"]
    starts = data.X[data.step == 0]
    q0 = np.asarray(data.params["posture"])
    assert np.all(np.abs(starts - q0) <= 0.4)
    assert np.all((data.gain >= 0) & (data.gain <= 0.04))
    lwr = KukaLWR()
    bounds = {
        "x": (0.25, 0.75),
        "y": (-0.5, 0.0),
        "z": (0.0, 0.5),
        "theta_x": (0.0, np.pi / 3),
    }
    for space in data.task_spaces:
        targets = data.target[data.groups == space]
        for j, coordinate in enumerate(lwr.task_coordinates(space)):
            low, high = bounds[coordinate]
            assert np.all((targets[:, j] >= low) & (targets[:, j] <= high))
    np.testing.assert_allclose(data.pi, -0.005 * 2 * data.X)


# Smallest singular value of the task Jacobian over the default data sets
# (measured: toy 1.0, planar 0.41, LWR 0.13 at seed 0).
SINGULAR_BOUNDS = [
    (lambda s: make_toy(random_state=s), 0.99),
    (lambda s: make_planar_arm(random_state=s), 0.3),
    (lambda s: make_kuka_lwr(100, random_state=s), 0.1),
]


@pytest.mark.parametrize("make, bound", SINGULAR_BOUNDS)
@pytest.mark.parametrize("seed", [0, 1])
def test_trajectories_avoid_singularities(make, bound, seed):
    data = make(seed)
    smallest = np.linalg.svd(data.A, compute_uv=False)[:, -1]
    assert smallest.min() > bound


@pytest.mark.parametrize(
    "make",
    [
        lambda: make_toy(random_state=0),
        lambda: make_toy(random_state=0, policy="sinusoidal"),
        lambda: make_toy(random_state=0, policy="limit_cycle"),
        lambda: make_planar_arm(random_state=0),
        lambda: make_kuka_lwr(60, random_state=0),
        lambda: make_kuka_lwr(60, p=1.5, random_state=0),
    ],
)
def test_task_and_nullspace_motion_both_present(make):
    data = make()
    ratio = (
        np.linalg.norm(data.ts, axis=1).mean() / np.linalg.norm(data.ns, axis=1).mean()
    )
    assert 0.5 < ratio < 2.0


# ------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: make_toy(0), "n_trajectories must be a positive int"),
        (lambda: make_toy(2.5), "n_trajectories must be a positive int"),
        (lambda: make_toy(n_steps=-1), "n_steps must be a positive int"),
        (
            lambda: make_toy(policy="circle"),
            "valid policies are 'linear', 'sinusoidal'",
        ),
        (lambda: make_toy(noise=-0.1), "noise must be >= 0"),
        (lambda: make_toy(dt=0), "dt must be > 0"),
        (lambda: make_toy(target_range=(2, -2)), "low <= high"),
        (
            lambda: make_toy(constraints=[[1.0, 0.0]]),
            r"constraints must be of shape .*\(2, 2\)",
        ),
        (lambda: make_toy(return_X_y="yes"), "return_X_y must be a bool"),
        (
            lambda: make_planar_arm(task_spaces=["xy", "z"]),
            "Unknown task space 'z'.*'x_theta'",
        ),
        (lambda: make_planar_arm(task_spaces=[]), "at least one task space"),
        (lambda: make_planar_arm(task_spaces=["xy", "xy"]), "duplicates"),
        (
            lambda: make_planar_arm(attractor_deg=(10, 10)),
            r"attractor_deg must be of shape \(3,\)",
        ),
        (lambda: make_planar_arm(start_low_deg=(20, 90, 0)), "must not exceed"),
        (
            lambda: make_kuka_lwr(task_spaces="xyz_theta"),
            "valid task spaces are: .*'xy_thetax'",
        ),
        (lambda: make_kuka_lwr(p=1.0), "p must be > 1"),
        (
            lambda: make_kuka_lwr(posture=np.zeros(3)),
            r"posture must be of shape \(7,\)",
        ),
        (lambda: make_kuka_lwr(gain_range=(0.1, 0.0)), "gain_range must be"),
        (lambda: make_kuka_lwr(x_range=(0.0, np.nan)), "x_range must be finite"),
    ],
)
def test_invalid_arguments(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_custom_toy_policy_and_constraints():
    data = make_toy(
        3,
        4,
        policy=lambda x: np.ones_like(x),
        constraints=[[1.0, 0.0], [0.0, 1.0]],
        random_state=0,
    )
    np.testing.assert_allclose(data.pi, 1.0)
    # constraint along x1: the nullspace motion is along x2 only
    first = data.groups == 0
    np.testing.assert_allclose(
        data.ns[first], np.column_stack([np.zeros(12), np.ones(12)]), atol=1e-14
    )
