"""Kinematics of the plants: hand-checked poses, finite differences, names."""

import numpy as np
import pytest

from sklearn_nullspace.datasets import (
    LWR_DEFAULT_POSTURE,
    KukaLWR,
    PlanarArm,
    ToySystem,
)


def _rot_y(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_z(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _central_difference(f, q, h=1e-6):
    """d f / d q_j for a batch q of shape (n, d): returns (n, m, d)."""
    columns = []
    for j in range(q.shape[-1]):
        step = np.zeros(q.shape[-1])
        step[j] = h
        columns.append((f(q + step) - f(q - step)) / (2 * h))
    return np.stack(columns, axis=-1)


def _vee(S):
    return np.stack([S[..., 2, 1], S[..., 0, 2], S[..., 1, 0]], axis=-1)


# ------------------------------------------------------------------ planar arm
@pytest.mark.parametrize(
    "q_deg, expected",
    [
        # straight along the base x axis
        ((0, 0, 0), (3.0, 0.0, 0.0)),
        # straight up
        ((90, 0, 0), (0.0, 3.0, 90.0)),
        # link 1 up to (0, 1), links 2 and 3 along x: tip (2, 1), theta 0
        ((90, -90, 0), (2.0, 1.0, 0.0)),
        # link 1 to (1, 0), link 2 up to (1, 1), link 3 back to (0, 1)
        ((0, 90, 90), (0.0, 1.0, 180.0)),
    ],
)
def test_planar_forward_kinematics_hand_poses(q_deg, expected):
    r = PlanarArm().forward_kinematics(np.deg2rad(q_deg))
    np.testing.assert_allclose(r[:2], expected[:2], atol=1e-12)
    np.testing.assert_allclose(np.rad2deg(r[2]), expected[2], atol=1e-10)


def test_planar_link_lengths_and_joint_positions():
    arm = PlanarArm(link_lengths=(1.0, 2.0, 0.5))
    np.testing.assert_allclose(arm.forward_kinematics(np.zeros(3)), [3.5, 0, 0])
    q = np.random.RandomState(0).uniform(-np.pi, np.pi, size=(4, 5, 3))
    points = arm.joint_positions(q)
    assert points.shape == (4, 5, 4, 2)
    np.testing.assert_allclose(points[..., 0, :], 0.0)
    np.testing.assert_allclose(points[..., -1, :], arm.forward_kinematics(q)[..., :2])
    lengths = np.linalg.norm(np.diff(points, axis=-2), axis=-1)
    np.testing.assert_allclose(lengths, np.broadcast_to([1.0, 2.0, 0.5], lengths.shape))


@pytest.mark.parametrize("link_lengths", [(1.0, 1.0, 1.0), (0.7, 1.3, 0.4)])
def test_planar_jacobian_matches_finite_differences(link_lengths):
    arm = PlanarArm(link_lengths)
    q = np.random.RandomState(1).uniform(-np.pi, np.pi, size=(20, 3))
    expected = _central_difference(arm.forward_kinematics, q)
    np.testing.assert_allclose(arm.jacobian(q), expected, atol=1e-8)


def test_planar_task_spaces_select_rows():
    arm = PlanarArm()
    q = np.random.RandomState(2).uniform(-1, 1, size=(6, 3))
    full, J = arm.forward_kinematics(q), arm.jacobian(q)
    for name, rows in [("xy", [0, 1]), ("x_theta", [0, 2]), ("y_theta", [1, 2])]:
        np.testing.assert_array_equal(arm.task_position(q, name), full[:, rows])
        np.testing.assert_array_equal(arm.task_jacobian(q, name), J[:, rows])
    assert arm.task_coordinates("y_theta") == ["y", "theta"]
    assert set(arm.task_spaces) == {
        "x",
        "y",
        "theta",
        "xy",
        "x_theta",
        "y_theta",
        "xy_theta",
    }


def test_planar_reachability():
    arm = PlanarArm()
    assert arm.is_reachable([3.0, 0.0], "xy")
    assert not arm.is_reachable([3.01, 0.0], "xy")
    assert not arm.is_reachable([2.0, 0.0], "xy", margin=1.5)
    # theta = pi puts the wrist at x + 1: out of the 2 m reach of links 1-2
    assert not arm.is_reachable([2.5, np.pi], "x_theta")
    assert arm.is_reachable([2.5, 0.0], "x_theta")
    assert not arm.is_reachable([-2.5, np.pi / 2], "y_theta")
    assert arm.is_reachable([0.3], "theta")
    # every pose the arm attains must be reported reachable
    q = np.random.RandomState(3).uniform(-np.pi, np.pi, size=(500, 3))
    for space in arm.task_spaces:
        assert np.all(arm.is_reachable(arm.task_position(q, space), space)), space
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 2\)"):
        arm.is_reachable([1.0], "xy")


# ---------------------------------------------------------------- KUKA LWR-III
def test_lwr_straight_up_pose():
    # q = 0: every joint offset is along the vertical, 0.31 + 0.40 + 0.39 +
    # 0.078 = 1.178 m, and the twists cancel (sum of alpha_i = 0), so R = I.
    pose = KukaLWR().end_effector_pose(np.zeros(7))
    np.testing.assert_allclose(pose[:3, 3], [0.0, 0.0, 1.178], atol=1e-12)
    np.testing.assert_allclose(pose[:3, :3], np.eye(3), atol=1e-12)


@pytest.mark.parametrize(
    "q, position, rotation",
    [
        # q2 = pi/2: joint 2 sits at the shoulder (0, 0, 0.31) and turns about
        # z_1 = Rx(pi/2) e_z = -y. The rest of the arm (0.40 + 0.39 + 0.078 =
        # 0.868 m, rigid since q3..q7 = 0) pointed up and is turned by +90 deg
        # about -y, i.e. onto -x: tip (-0.868, 0, 0.31), R = Ry(-pi/2).
        ((0, np.pi / 2, 0, 0, 0, 0, 0), (-0.868, 0.0, 0.31), _rot_y(-np.pi / 2)),
        # q1 = q2 = pi/2: the same folded arm turned by 90 deg about the base
        # z axis takes -x onto -y: tip (0, -0.868, 0.31), R = Rz(pi/2) Ry(-pi/2).
        (
            (np.pi / 2, np.pi / 2, 0, 0, 0, 0, 0),
            (0.0, -0.868, 0.31),
            _rot_z(np.pi / 2) @ _rot_y(-np.pi / 2),
        ),
        # q4 = pi/2: the elbow sits at (0, 0, 0.71) and turns about
        # z_3 = Rx(pi/2 - pi/2 - pi/2) e_z = +y; the forearm (0.39 + 0.078 =
        # 0.468 m) goes from up to +x: tip (0.468, 0, 0.71), R = Ry(pi/2).
        ((0, 0, 0, np.pi / 2, 0, 0, 0), (0.468, 0.0, 0.71), _rot_y(np.pi / 2)),
        # q6 = pi/2: the wrist sits at (0, 0, 1.10) and turns about
        # z_5 = Rx(pi/2) e_z = -y; the 0.078 m flange offset goes from up to
        # -x: tip (-0.078, 0, 1.10), R = Ry(-pi/2).
        ((0, 0, 0, 0, 0, np.pi / 2, 0), (-0.078, 0.0, 1.10), _rot_y(-np.pi / 2)),
        # q7 = pi/2 only spins the flange about its own (vertical) axis.
        ((0, 0, 0, 0, 0, 0, np.pi / 2), (0.0, 0.0, 1.178), _rot_z(np.pi / 2)),
    ],
)
def test_lwr_hand_checked_poses(q, position, rotation):
    pose = KukaLWR().end_effector_pose(np.array(q, dtype=float))
    np.testing.assert_allclose(pose[:3, 3], position, atol=1e-12)
    np.testing.assert_allclose(pose[:3, :3], rotation, atol=1e-12)


def test_lwr_frames_are_rigid_transforms():
    lwr = KukaLWR()
    q = np.random.RandomState(4).uniform(-np.pi, np.pi, size=(3, 2, 7))
    frames = lwr.link_frames(q)
    assert frames.shape == (3, 2, 8, 4, 4)
    R = frames[..., :3, :3]
    np.testing.assert_allclose(
        R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_array_equal(
        lwr.joint_positions(q)[..., -1, :], frames[..., -1, :3, 3]
    )


def test_lwr_jacobian_matches_finite_differences():
    lwr = KukaLWR()
    q = np.random.RandomState(5).uniform(-2, 2, size=(10, 7))
    J = lwr.jacobian(q)
    assert J.shape == (10, 6, 7)

    def position(q):
        return lwr.end_effector_pose(q)[..., :3, 3]

    np.testing.assert_allclose(J[:, :3], _central_difference(position, q), atol=1e-8)
    # angular velocity: omega = vee(dR/dt R^T)
    h = 1e-6
    R = lwr.end_effector_pose(q)[..., :3, :3]
    for j in range(7):
        step = np.zeros(7)
        step[j] = h
        dR = (
            lwr.end_effector_pose(q + step)[..., :3, :3]
            - lwr.end_effector_pose(q - step)[..., :3, :3]
        ) / (2 * h)
        np.testing.assert_allclose(
            J[:, 3:, j], _vee(dR @ np.swapaxes(R, -1, -2)), atol=1e-8
        )


def test_lwr_batch_equals_single():
    lwr = KukaLWR()
    q = np.random.RandomState(6).uniform(-2, 2, size=(4, 7))
    J, r = lwr.jacobian(q), lwr.forward_kinematics(q)
    for i in range(4):
        np.testing.assert_allclose(lwr.jacobian(q[i]), J[i], atol=1e-14)
        np.testing.assert_allclose(lwr.forward_kinematics(q[i]), r[i], atol=1e-14)


def test_lwr_orientation_coordinate_rate():
    """theta = log(R R_ref^T): zero at the reference, rate = omega there, and
    rate = omega - theta x omega / 2 to second order elsewhere."""
    lwr = KukaLWR()
    q_ref = LWR_DEFAULT_POSTURE
    np.testing.assert_allclose(lwr.forward_kinematics(q_ref)[3:], 0.0, atol=1e-12)

    def theta(q):
        return lwr.forward_kinematics(q)[..., 3:]

    J = lwr.jacobian(q_ref)
    np.testing.assert_allclose(
        _central_difference(theta, q_ref[None])[0], J[3:], atol=1e-8
    )

    q = q_ref + np.random.RandomState(7).uniform(-0.3, 0.3, size=(20, 7))
    th, J = theta(q), lwr.jacobian(q)
    rate = _central_difference(theta, q)
    omega = J[:, 3:]
    second_order = omega - 0.5 * np.cross(th[:, :, None], omega, axis=1)
    first_error = np.abs(rate - omega).max(axis=(1, 2))
    second_error = np.abs(rate - second_order).max(axis=(1, 2))
    size = np.linalg.norm(th, axis=1)
    assert np.all(first_error <= 0.6 * size + 1e-9)
    assert np.all(second_error <= 0.2 * size**2 + 1e-9)


def test_lwr_task_space_rows_and_names():
    lwr = KukaLWR()
    expected = {
        "xyz": [0, 1, 2],
        "xy_thetax": [0, 1, 3],
        "xz_thetax": [0, 2, 3],
        "yz_thetax": [1, 2, 3],
        "thetax": [3],
        "xyz_thetaxyz": [0, 1, 2, 3, 4, 5],
    }
    q = np.random.RandomState(8).uniform(-1, 1, size=(3, 7))
    J, r = lwr.jacobian(q), lwr.forward_kinematics(q)
    for name, rows in expected.items():
        assert lwr.task_rows(name) == rows
        np.testing.assert_array_equal(lwr.task_jacobian(q, name), J[:, rows])
        np.testing.assert_array_equal(lwr.task_position(q, name), r[:, rows])
    assert len(lwr.task_spaces) == 63
    assert lwr.task_coordinates("xz_thetax") == ["x", "z", "theta_x"]


# ------------------------------------------------------------------------ toy
def test_toy_system_kinematics():
    toy = ToySystem([[3.0, 4.0], [0.0, 2.0]])
    np.testing.assert_allclose(toy.constraints, [[0.6, 0.8], [0.0, 1.0]])
    x = np.array([[1.0, 2.0], [-1.0, 0.5]])
    np.testing.assert_allclose(toy.task_position(x, 0), [[2.2], [-0.2]])
    np.testing.assert_allclose(toy.task_jacobian(x, 1), [[[0.0, 1.0]]] * 2)
    np.testing.assert_allclose(
        toy.jacobian(x), _central_difference(toy.forward_kinematics, x)
    )


# --------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    "plant, bad, valid",
    [
        (PlanarArm(), "xyz", "'xy', 'x_theta'"),
        (KukaLWR(), "xy_theta", "'xyz'"),
        (ToySystem([[1.0, 0.0]]), 1, "0"),
    ],
)
def test_unknown_task_space_lists_valid_names(plant, bad, valid):
    with pytest.raises(ValueError, match="valid task spaces are: .*" + valid):
        plant.task_jacobian(np.zeros(plant.n_joints), bad)


@pytest.mark.parametrize("plant", [PlanarArm(), KukaLWR(), ToySystem([[1.0, 0.0]])])
def test_wrong_configuration_shape(plant):
    with pytest.raises(ValueError, match=r"q must be of shape \(\.\.\., \d\)"):
        plant.forward_kinematics(np.zeros(plant.n_joints + 1))


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: PlanarArm(link_lengths=(1.0, -1.0, 1.0)), "positive"),
        (lambda: PlanarArm(link_lengths=(1.0,)), r"at least two links"),
        (lambda: KukaLWR(reference_posture=np.zeros(6)), r"shape \(7,\)"),
        (lambda: ToySystem([[0.0, 0.0]]), "non-zero rows"),
        (lambda: ToySystem([1.0, 0.0]), r"shape \(n_constraints, 2\)"),
    ],
)
def test_bad_plant_parameters(make, match):
    with pytest.raises(ValueError, match=match):
        make()
