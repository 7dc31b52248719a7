"""KUKA LWR task spaces in task frames rotated against the base frame."""

import numpy as np
import pytest
from scipy.linalg import block_diag
from scipy.spatial.transform import Rotation

from sklearn_nullspace.control import rollout
from sklearn_nullspace.datasets import LWR_DEFAULT_POSTURE, KukaLWR, make_kuka_lwr
from sklearn_nullspace.datasets._kuka_lwr import random_task_frames

SPACES = ("xyz", "xy_thetax", "xz_thetax", "yz_thetax", "xyz_thetaxyz", "thetayz")
SEEDS = [0, 1, 2]
SMALL = dict(n_trajectories=3, n_steps=10, gain_range=(0.1, 0.2))


def _rodrigues(rotvec):
    """Rotation matrix of a rotation vector, written out (an independent oracle)."""
    angle = np.linalg.norm(rotvec)
    if angle == 0:
        return np.eye(3)
    x, y, z = rotvec / angle
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def _frames(seed, max_angle=np.pi / 3):
    return random_task_frames(SPACES, max_angle, seed)


def _selection(plant, space):
    return np.eye(6)[plant.task_rows(space)]


@pytest.fixture(scope="module", params=SEEDS)
def tilted(request):
    frames = _frames(request.param)
    data = make_kuka_lwr(
        **SMALL, task_spaces=SPACES, task_frames=frames, random_state=request.param
    )
    return frames, data


# ------------------------------------------------------------------ plant
def test_random_task_frames_draws():
    frames = random_task_frames(SPACES, np.pi / 3, 0)
    assert list(frames) == list(SPACES)
    angles = np.linalg.norm(list(frames.values()), axis=1)
    assert np.all((angles >= 0) & (angles <= np.pi / 3))
    again = random_task_frames(SPACES, np.pi / 3, np.random.RandomState(0))
    for space in SPACES:
        np.testing.assert_array_equal(frames[space], again[space])
    assert not np.array_equal(frames["xyz"], random_task_frames("xyz", 1.0, 1)["xyz"])
    # the axes are uniform on the sphere: their mean is near 0
    many = random_task_frames(KukaLWR().task_spaces, np.pi, 0)
    axes = np.array([v / np.linalg.norm(v) for v in many.values()])
    assert np.linalg.norm(axes.mean(axis=0)) < 0.4


@pytest.mark.parametrize("seed", SEEDS)
def test_task_jacobian_is_rotated_jacobian(seed):
    frames = _frames(seed)
    lwr = KukaLWR(task_frames=frames)
    q = LWR_DEFAULT_POSTURE + np.random.RandomState(seed).uniform(-0.5, 0.5, (4, 7))
    J = lwr.jacobian(q)
    for space in SPACES:
        R = _rodrigues(frames[space])
        np.testing.assert_allclose(lwr.task_frame(space), R, atol=1e-14)
        Lambda = _selection(lwr, space) @ block_diag(R.T, R.T)
        np.testing.assert_allclose(lwr.task_jacobian(q, space), Lambda @ J, atol=1e-14)
        # what a learner knowing only J must find: A = Lambda J, and Lambda
        # mixes J's rows instead of selecting them
        recovered = lwr.task_jacobian(q, space) @ np.linalg.pinv(J)
        np.testing.assert_allclose(
            recovered, np.broadcast_to(Lambda, recovered.shape), atol=1e-10
        )
        assert np.sum(np.abs(Lambda) > 1e-6) > len(lwr.task_rows(space))


@pytest.mark.parametrize("seed", SEEDS)
def test_task_position_is_rotated_pose(seed):
    frames = _frames(seed)
    lwr, base = KukaLWR(task_frames=frames), KukaLWR()
    q = LWR_DEFAULT_POSTURE + np.random.RandomState(seed).uniform(-0.5, 0.5, (4, 7))
    pose = lwr.end_effector_pose(q)
    R_ref = lwr.end_effector_pose(LWR_DEFAULT_POSTURE)[:3, :3]
    # the base-frame quantities do not change with the frames
    np.testing.assert_array_equal(lwr.forward_kinematics(q), base.forward_kinematics(q))
    np.testing.assert_array_equal(lwr.jacobian(q), base.jacobian(q))
    for space in SPACES:
        R = _rodrigues(frames[space])
        position = pose[:, :3, 3] @ R
        # log((R^T R_flange) (R^T R_ref)^T): the relative rotation seen from
        # the task frame
        relative = R.T @ pose[:, :3, :3] @ R_ref.T @ R
        theta = Rotation.from_matrix(relative).as_rotvec()
        full = np.concatenate([position, theta], axis=1)
        np.testing.assert_allclose(
            lwr.task_position(q, space), full[:, lwr.task_rows(space)], atol=1e-12
        )


def _central_difference(f, q, h=1e-6):
    columns = []
    for j in range(q.shape[-1]):
        step = np.zeros(q.shape[-1])
        step[j] = h
        columns.append((f(q + step) - f(q - step)) / (2 * h))
    return np.stack(columns, axis=-1)


@pytest.mark.parametrize("seed", SEEDS)
def test_task_jacobian_matches_finite_differences(seed):
    lwr = KukaLWR(task_frames=_frames(seed))
    q = LWR_DEFAULT_POSTURE + np.random.RandomState(seed).uniform(-0.3, 0.3, (6, 7))
    q_ref = LWR_DEFAULT_POSTURE[None]
    full = "xyz_thetaxyz"
    A = lwr.task_jacobian(q, full)
    rate = _central_difference(lambda x: lwr.task_position(x, full), q)
    # positions: exact derivatives
    np.testing.assert_allclose(rate[:, :3], A[:, :3], atol=1e-8)
    # orientations: exact at theta = 0, to first order in |theta| elsewhere
    at_ref = _central_difference(lambda x: lwr.task_position(x, full), q_ref)
    np.testing.assert_allclose(at_ref[0], lwr.task_jacobian(q_ref, full)[0], atol=1e-8)
    theta = np.linalg.norm(lwr.task_position(q, "thetaxyz"), axis=1)
    error = np.abs(rate[:, 3:] - A[:, 3:]).max(axis=(1, 2))
    assert np.all(error <= 0.6 * theta + 1e-8)


def test_one_rotation_for_all_task_spaces_and_matrix_input():
    rotvec = np.array([0.3, -0.5, 0.2])
    R = Rotation.from_rotvec(rotvec).as_matrix()
    by_vector, by_matrix = KukaLWR(task_frames=rotvec), KukaLWR(task_frames=R)
    for space in ("xyz", "thetax", "yz_thetaxz"):
        np.testing.assert_array_equal(by_vector.task_frame(space), R)
        np.testing.assert_array_equal(by_matrix.task_frame(space), R)
    partial = KukaLWR(task_frames={"xyz": rotvec})
    np.testing.assert_array_equal(partial.task_frame("xyz"), R)
    np.testing.assert_array_equal(partial.task_frame("xy_thetax"), np.eye(3))
    assert KukaLWR().task_frames is None
    np.testing.assert_array_equal(KukaLWR().task_frame("xyz"), np.eye(3))


def test_repr_round_trips():
    lwr = KukaLWR(task_frames=_frames(0))
    again = eval(repr(lwr), {"KukaLWR": KukaLWR})
    for space in SPACES:
        np.testing.assert_array_equal(again.task_frame(space), lwr.task_frame(space))
    assert repr(KukaLWR()) == (
        f"KukaLWR(reference_posture={LWR_DEFAULT_POSTURE.tolist()!r})"
    )
    assert "task_frames=[[" in repr(KukaLWR(task_frames=[0.0, 0.0, 0.1]))


# ---------------------------------------------------------------- the data
def test_ground_truth_invariants(tilted):
    frames, data = tilted
    U, ts, ns, pi, N, A, b = (data[f] for f in ("U", "ts", "ns", "pi", "N", "A", "b"))
    np.testing.assert_allclose(U, ts + ns, atol=1e-12)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", N, pi), ns, atol=1e-12)
    np.testing.assert_allclose(np.einsum("nkd,nd->nk", A, ts), b, atol=1e-10)
    np.testing.assert_allclose(np.einsum("nkd,nd->nk", A, ns), 0.0, atol=1e-12)
    np.testing.assert_allclose(data.pi, data.policy(data.X), atol=1e-15)


def test_data_constraints_are_rotated_jacobian_rows(tilted):
    frames, data = tilted
    J = KukaLWR().jacobian(data.X)
    for space in SPACES:
        rows = data.groups == space
        k = len(data.plant.task_rows(space))
        R = _rodrigues(frames[space])
        Lambda = _selection(data.plant, space) @ block_diag(R.T, R.T)
        np.testing.assert_allclose(data.A[rows][:, :k], Lambda @ J[rows], atol=1e-13)
        assert not np.any(data.A[rows][:, k:])


def test_task_coordinates_read_and_integrated(tilted):
    """Positions are read from the posture in the task frame; orientations
    start at R^T theta(q_0) and integrate the rows R^T omega."""
    frames, data = tilted
    dt = data.params["dt"]
    for space in SPACES:
        rows = data.groups == space
        k = len(data.plant.task_rows(space))
        r = data.r[rows][:, :k]
        read = data.plant.task_position(data.X[rows], space)
        position = np.array(data.plant.task_rows(space)) < 3
        np.testing.assert_allclose(r[:, position], read[:, position], atol=1e-12)
        start = data.step[rows] == 0
        np.testing.assert_allclose(r[start], read[start], atol=1e-12)
        rate = np.einsum("nkd,nd->nk", data.A[rows][:, :k], data.U[rows])
        inside = data.trajectory[rows][1:] == data.trajectory[rows][:-1]
        np.testing.assert_allclose(
            r[1:][inside][:, ~position],
            (r[:-1] + dt * rate[:-1])[inside][:, ~position],
            atol=1e-12,
        )


def test_task_coordinates_converge_to_targets(tilted):
    frames, data = tilted
    n_traj, n_steps = data.params["n_trajectories"], data.params["n_steps"]
    for space in SPACES:
        rows = data.groups == space
        k = len(data.plant.task_rows(space))
        position = np.array(data.plant.task_rows(space)) < 3
        error = (data.target - data.r)[rows][:, :k].reshape(n_traj, n_steps, k)
        gain = data.gain[rows].reshape(n_traj, n_steps)[:, 0]
        ideal = (1 - gain)[:, None] ** np.arange(n_steps)  # (n_traj, n_steps)
        # orientations: exactly (1 - gain)^t, as in the base frame
        np.testing.assert_allclose(
            error[..., ~position],
            ideal[..., None] * error[:, :1, ~position],
            atol=1e-12,
        )
        # positions: up to the Euler error of the forward kinematics
        if position.any():
            norm = np.linalg.norm(error[..., position], axis=-1)
            assert np.all(norm <= 1.15 * ideal * norm[:, :1] + 2e-3)
            assert np.all(norm[:, -1] < norm[:, 0])


def test_position_targets_are_base_points_in_the_task_frame():
    """Draw order of a tilted task space with positions: starts, x*, y*, z*
    (a base-frame point), its orientation targets, then the gains."""
    rotvec = np.array([0.4, 0.9, -0.3])
    R = _rodrigues(rotvec)
    n = 5
    for space in ("xz_thetax", "xyz"):
        data = make_kuka_lwr(
            n, 2, task_spaces=space, task_frames=rotvec, random_state=7
        )
        rng = np.random.RandomState(7)
        rng.uniform(size=(n, 7))
        point = np.column_stack(
            [rng.uniform(*r, size=n) for r in [(0.25, 0.75), (-0.5, 0.0), (0.0, 0.5)]]
        )
        expected = (point @ R)[:, [i for i in data.plant.task_rows(space) if i < 3]]
        if space == "xz_thetax":
            expected = np.column_stack([expected, rng.uniform(0.0, np.pi / 3, size=n)])
        np.testing.assert_allclose(data.target[data.step == 0], expected, atol=1e-15)
        np.testing.assert_array_equal(
            data.gain[data.step == 0], rng.uniform(0.0, 0.04, size=n)
        )
    # the whole point in "xyz": back in the base frame it lies in the box
    base = data.target @ R.T
    assert np.all((base >= [0.25, -0.5, 0.0]) & (base <= [0.75, 0.0, 0.5]))


@pytest.mark.parametrize(
    "identity",
    [
        np.zeros(3),
        np.eye(3),
        {"xyz": np.zeros(3), "yz_thetax": np.eye(3)},
        {},
    ],
)
def test_identity_frames_give_the_base_frame_data(identity):
    base = make_kuka_lwr(3, 10, random_state=0)
    same = make_kuka_lwr(3, 10, task_frames=identity, random_state=0)
    for field in ("X", "U", "ts", "ns", "N", "A", "b", "r", "target", "gain"):
        np.testing.assert_array_equal(same[field], base[field])


def test_matrix_and_rotation_vector_give_the_same_data():
    frames = _frames(1)
    matrices = {
        space: Rotation.from_rotvec(v).as_matrix() for space, v in frames.items()
    }
    kw = dict(**SMALL, task_spaces=SPACES, random_state=1)
    by_vector = make_kuka_lwr(**kw, task_frames=frames)
    by_matrix = make_kuka_lwr(**kw, task_frames=matrices)
    for field in ("X", "U", "ns", "A", "b", "r", "target"):
        np.testing.assert_array_equal(by_matrix[field], by_vector[field])
    # the recorded frames reproduce the data and print as plain lists
    again = make_kuka_lwr(**kw, task_frames=by_vector.params["task_frames"])
    np.testing.assert_array_equal(again.A, by_vector.A)
    assert isinstance(by_vector.params["task_frames"]["xyz"], list)
    assert "array" not in repr(by_vector.params)
    assert "Task frames R" in by_vector.DESCR and "deg" in by_vector.DESCR
    assert make_kuka_lwr(2, 2, random_state=0).params["task_frames"] is None


# ---------------------------------------------------------------- rollouts
@pytest.mark.parametrize("space", ["xyz", "xy_thetax"])
def test_rollout_reaches_tilted_target(space):
    rotvec = np.array([0.5, -0.6, 0.4])  # 50 degrees
    data = make_kuka_lwr(2, 2, task_spaces=space, task_frames=rotvec, random_state=0)
    q0 = np.asarray(data.params["posture"])
    target = data.plant.task_position(q0, space) + 0.1
    run = rollout(data.policy, data.plant, space, target, q0, 150, gain=0.1)
    position = np.array(data.plant.task_rows(space)) < 3
    error = np.abs(run.R - target)
    expected = 0.1 * 0.9 ** np.arange(151)
    np.testing.assert_allclose(
        error[:, ~position],
        expected[:, None] * np.ones((~position).sum()),
        rtol=1e-9,
        atol=1e-15,
    )
    assert error[-1, position].max() < 5e-5
    read = data.plant.task_position(run.X[-1], space)
    np.testing.assert_allclose(read[position], target[position], atol=5e-5)
    if space == "xyz":
        # the flange reaches the target point, seen from the base frame
        R = _rodrigues(rotvec)
        flange = data.plant.forward_kinematics(run.X[-1])[:3]
        np.testing.assert_allclose(flange, R @ target, atol=1e-4)


# ------------------------------------------------------------------ errors
@pytest.mark.parametrize(
    "task_frames, match",
    [
        (2 * np.eye(3), "task_frames is not a rotation matrix: its columns"),
        (np.diag([1.0, 1.0, -1.0]), "determinant is -1"),
        (
            {"xyz": [[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]},
            "xyz'.*not a rot",
        ),
        (np.zeros(4), r"shape \(3,\) or a rotation matrix of shape \(3, 3\)"),
        (np.eye(4), r"got shape \(4, 4\)"),
        ({"xyz": np.zeros(2)}, r"task_frames\['xyz'\] must be a rotation vector"),
        ({"xy_theta": np.zeros(3)}, "'xy_theta', which is not a task space"),
        ({0: np.zeros(3)}, "key 0, which is not a task space"),
        ([0.0, np.nan, 0.0], "task_frames must be finite"),
        ({"xyz": np.full((3, 3), np.nan)}, r"task_frames\['xyz'\] must be finite"),
        ("xyz", "task_frames must be a rotation vector"),
    ],
)
def test_bad_task_frames(task_frames, match):
    with pytest.raises(ValueError, match=match):
        KukaLWR(task_frames=task_frames)
    with pytest.raises(ValueError, match=match):
        make_kuka_lwr(2, 2, task_frames=task_frames)


@pytest.mark.parametrize(
    "args, match",
    [
        (("xyz", -0.1), "max_angle must be >= 0"),
        (("xyz", 4.0), "max_angle must be <= pi"),
        (("xyz", np.nan), "max_angle must be finite"),
        (("xy_theta", 0.5), "valid task spaces are"),
    ],
)
def test_bad_random_task_frames(args, match):
    with pytest.raises(ValueError, match=match):
        random_task_frames(*args)
