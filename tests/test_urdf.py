"""Arms from URDFs: FrameJacobian, URDFArm and make_urdf_arm, through pinocchio.

Oracles: the package's own LWR-III kinematics (DH table) on a URDF written
from the same table, pybullet's kinematics of the KUKA iiwa, central finite
differences of the forward kinematics, and the generators' ground-truth
invariants.
"""

import os
import pickle
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import block_diag
from sklearn.base import clone

pin = pytest.importorskip("pinocchio")

from sklearn_nullspace import TaskConstraintEstimator  # noqa: E402
from sklearn_nullspace.control import rollout  # noqa: E402
from sklearn_nullspace.datasets import (  # noqa: E402
    LWR_DEFAULT_POSTURE,
    JointLimitAvoidancePolicy,
    KukaLWR,
    URDFArm,
    make_kuka_lwr,
    make_urdf_arm,
    random_task_frames,
)
from sklearn_nullspace.datasets._kuka_lwr import LWR_ALPHA, LWR_D  # noqa: E402
from sklearn_nullspace.kinematics import FrameJacobian  # noqa: E402
from sklearn_nullspace.metrics import subspace_error  # noqa: E402

INSTALL = 'pip install "sklearn-nullspace[robots]"'
IIWA_FRAME = "lbr_iiwa_link_7"
# A bent posture of the iiwa inside its limits (the LWR's default posture).
IIWA_POSTURE = LWR_DEFAULT_POSTURE
SPACES = ("xyz", "xy_thetax", "xz_thetax", "yz_thetax")


# ------------------------------------------------------------------ URDFs
def _joint(
    name,
    kind,
    parent,
    child,
    xyz=(0, 0, 0),
    rpy=(0, 0, 0),
    axis="0 0 1",
    limits=(-3.0, 3.0),
    extra="",
):
    limit = ""
    if kind in ("revolute", "prismatic"):
        lower, upper = limits
        limit = f'<limit lower="{lower!r}" upper="{upper!r}" effort="1" velocity="1"/>'
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/>'
        f'<child link="{child}"/><origin xyz="{" ".join(map(repr, xyz))}" '
        f'rpy="{" ".join(map(repr, rpy))}"/><axis xyz="{axis}"/>{limit}{extra}'
        "</joint>"
    )


def _robot(joints, links):
    body = "".join(f'<link name="{link}"/>' for link in links)
    return f'<robot name="test">{body}{"".join(joints)}</robot>'


def dh_urdf(d=LWR_D, alpha=LWR_ALPHA, limits=(-np.pi, np.pi)):
    """A URDF of the standard-DH arm ``T_i = Rz(q_i) Tz(d_i) Tx(0) Rx(alpha_i)``.

    A URDF joint is its origin (fixed) followed by the rotation about its
    axis, so joint ``i`` turns about z after the constant part
    ``Tz(d_{i-1}) Rx(alpha_{i-1})`` of the previous DH row; a fixed joint adds
    the last row's constant part to reach the flange.
    """
    n = len(d)
    links = [f"link{i}" for i in range(n + 1)] + ["flange"]
    rows = [((0.0, 0.0, float(d[i])), (float(alpha[i]), 0.0, 0.0)) for i in range(n)]
    joints = [_joint("q1", "revolute", links[0], links[1], limits=limits)]
    for i in range(1, n):
        xyz, rpy = rows[i - 1]
        joints.append(
            _joint(
                f"q{i + 1}", "revolute", links[i], links[i + 1], xyz, rpy, limits=limits
            )
        )
    joints.append(_joint("tool", "fixed", links[n], "flange", *rows[-1]))
    return _robot(joints, links)


def mixed_urdf():
    """Revolute and prismatic joints about unaligned axes, fixed joints between."""
    links = ["base", "l1", "l1b", "l2", "l3", "tool"]
    joints = [
        _joint("j1", "revolute", "base", "l1", (0, 0, 0.2), (0.1, 0.2, 0.3)),
        _joint("fix", "fixed", "l1", "l1b", (0.05, 0, 0.1), (0, 0.4, 0)),
        _joint(
            "j2",
            "prismatic",
            "l1b",
            "l2",
            (0, 0.1, 0),
            (0.3, 0, 0),
            axis="0.6 0.8 0",
            limits=(-0.5, 0.5),
        ),
        _joint("j3", "revolute", "l2", "l3", (0.2, 0, 0), (0, 0, 0.5), axis="1 1 1"),
        _joint("tip", "fixed", "l3", "tool", (0.1, 0.05, 0), (0.2, 0.1, 0)),
    ]
    return _robot(joints, links)


@pytest.fixture(scope="module")
def iiwa():
    pybullet_data = pytest.importorskip("pybullet_data")
    return os.path.join(pybullet_data.getDataPath(), "kuka_iiwa", "model.urdf")


def _states(seed, n, centre, spread=0.5):
    rng = np.random.RandomState(seed)
    return centre + rng.uniform(-spread, spread, (n, len(centre)))


# ------------------------------------------- (a) the LWR's DH kinematics
def test_dh_urdf_matches_the_lwr_kinematics():
    q = np.vstack([np.zeros(7), LWR_DEFAULT_POSTURE, _states(0, 20, np.zeros(7), 2.5)])
    lwr = KukaLWR()
    jacobian = FrameJacobian(dh_urdf(), "flange")
    np.testing.assert_allclose(jacobian(q), lwr.jacobian(q), rtol=0, atol=1e-10)
    position, rotation = jacobian.frame_pose(q)
    pose = lwr.end_effector_pose(q)
    np.testing.assert_allclose(position, pose[:, :3, 3], rtol=0, atol=1e-10)
    np.testing.assert_allclose(rotation, pose[:, :3, :3], rtol=0, atol=1e-10)
    # URDF joint i's origin is DH frame i - 1's (the frame joint i turns in)
    arm = URDFArm(dh_urdf(), "flange", reference_posture=LWR_DEFAULT_POSTURE)
    np.testing.assert_allclose(
        arm.joint_positions(q)[:, 1:], lwr.joint_positions(q), rtol=0, atol=1e-10
    )
    np.testing.assert_allclose(arm.joint_positions(q)[:, 0], 0.0)


def test_dh_urdf_arm_has_the_lwr_task_spaces_in_task_frames():
    spaces = ("xyz", "xy_thetax", "thetayz", "xyz_thetaxyz")
    frames = random_task_frames(spaces, np.pi / 3, 0)
    lwr = KukaLWR(task_frames=frames)
    arm = URDFArm(
        dh_urdf(), "flange", reference_posture=LWR_DEFAULT_POSTURE, task_frames=frames
    )
    q = _states(1, 10, LWR_DEFAULT_POSTURE)
    assert arm.task_spaces == lwr.task_spaces
    np.testing.assert_allclose(
        arm.forward_kinematics(q), lwr.forward_kinematics(q), rtol=0, atol=1e-10
    )
    for space in spaces:
        np.testing.assert_allclose(
            arm.task_position(q, space), lwr.task_position(q, space), atol=1e-10
        )
        np.testing.assert_allclose(
            arm.task_jacobian(q, space), lwr.task_jacobian(q, space), atol=1e-10
        )


def test_dh_urdf_rollout_matches_the_lwr():
    lwr = KukaLWR()
    arm = URDFArm(dh_urdf(), "flange", reference_posture=LWR_DEFAULT_POSTURE)
    policy = JointLimitAvoidancePolicy(p=2.0, alpha=0.01)
    x0 = _states(2, 3, LWR_DEFAULT_POSTURE, 0.3)
    for space in ("xyz", "xz_thetay"):
        target = lwr.task_position(x0, space) + 0.05
        runs = [
            rollout(policy, plant, space, target, x0, 60, gain=0.05)
            for plant in (lwr, arm)
        ]
        np.testing.assert_allclose(runs[1].X, runs[0].X, rtol=0, atol=1e-9)
        np.testing.assert_allclose(runs[1].R, runs[0].R, rtol=0, atol=1e-9)


def test_make_urdf_arm_reproduces_make_kuka_lwr():
    """Same draws, same simulation: the data agree up to the kinematics' rounding."""
    centre = KukaLWR().end_effector_pose(LWR_DEFAULT_POSTURE)[:3, 3]
    offset = np.array([-0.2, 0.2])
    frames = random_task_frames(SPACES, np.pi / 4, 3)
    urdf = make_urdf_arm(
        dh_urdf(),
        "flange",
        n_trajectories=4,
        n_steps=12,
        reference_posture=LWR_DEFAULT_POSTURE,
        task_frames=frames,
        position_range=offset,
        random_state=0,
    )
    lwr = make_kuka_lwr(
        4,
        12,
        x_range=centre[0] + offset,
        y_range=centre[1] + offset,
        z_range=centre[2] + offset,
        task_frames=frames,
        random_state=0,
    )
    assert urdf.n_redrawn == 0  # limits of +-pi: nothing redrawn, same draws
    for field in ("X", "U", "ts", "ns", "pi", "N", "A", "b", "r", "target", "gain"):
        np.testing.assert_allclose(
            urdf[field], lwr[field], rtol=0, atol=1e-10, err_msg=field
        )
    for field in ("groups", "trajectory", "step"):
        np.testing.assert_array_equal(urdf[field], lwr[field])
    assert urdf.feature_names == lwr.feature_names
    assert urdf.target_names == lwr.target_names
    assert set(lwr) <= set(urdf)
    assert urdf.joint_names == [f"q{i}" for i in range(1, 8)]


# ------------------------------------------------ (b) the KUKA iiwa URDF
def test_iiwa_matches_pybullet(iiwa):
    p = pytest.importorskip("pybullet")
    client = p.connect(p.DIRECT)
    try:
        robot = p.loadURDF(iiwa, useFixedBase=True, physicsClientId=client)
        jacobian = FrameJacobian(iiwa, IIWA_FRAME)
        for q in _states(3, 5, IIWA_POSTURE):
            for j, angle in enumerate(q):
                p.resetJointState(robot, j, angle, physicsClientId=client)
            state = p.getLinkState(
                robot, 6, computeForwardKinematics=True, physicsClientId=client
            )
            linear, angular = p.calculateJacobian(
                robot,
                6,
                [0.0, 0.0, 0.0],
                q.tolist(),
                [0.0] * 7,
                [0.0] * 7,
                physicsClientId=client,
            )
            position, rotation = jacobian.frame_pose(q)
            # pybullet returns link poses in single precision
            np.testing.assert_allclose(position, state[4], atol=1e-6)
            quaternion = state[5]  # (x, y, z, w)
            pb_rotation = np.reshape(p.getMatrixFromQuaternion(quaternion), (3, 3))
            np.testing.assert_allclose(rotation, pb_rotation, atol=1e-6)
            np.testing.assert_allclose(
                jacobian(q), np.vstack([linear, angular]), rtol=0, atol=1e-10
            )
    finally:
        p.disconnect(client)


def _vee(M):
    return np.stack([M[..., 2, 1], M[..., 0, 2], M[..., 1, 0]], axis=-1)


def _finite_difference_jacobian(jacobian, q, reference, h=1e-6):
    """Geometric Jacobian from central differences of the frame's pose."""
    position, rotation = jacobian.frame_pose(q)
    columns = []
    for j in range(q.shape[-1]):
        step = np.zeros(q.shape[-1])
        step[j] = h
        p_plus, R_plus = jacobian.frame_pose(q + step)
        p_minus, R_minus = jacobian.frame_pose(q - step)
        dp = (p_plus - p_minus) / (2 * h)
        dR = (R_plus - R_minus) / (2 * h)
        if reference == "world":
            # dR R^T = [omega]x with omega along the world axes
            linear, angular = dp, _vee(dR @ np.swapaxes(rotation, -1, -2))
        else:
            # R^T dR = [omega]x with omega along the frame's own axes
            linear = np.einsum("nji,nj->ni", rotation, dp)
            angular = _vee(np.swapaxes(rotation, -1, -2) @ dR)
        columns.append(np.concatenate([linear, angular], axis=-1))
    return np.stack(columns, axis=-1)


@pytest.mark.parametrize("reference", ["world", "local"])
@pytest.mark.parametrize("robot", ["iiwa", "mixed"])
def test_frame_jacobian_matches_finite_differences(robot, reference, request):
    if robot == "iiwa":
        urdf, frame = request.getfixturevalue("iiwa"), IIWA_FRAME
        q = _states(4, 6, IIWA_POSTURE)
    else:
        urdf, frame = mixed_urdf(), "tool"
        q = _states(4, 6, np.zeros(3), 0.4)
    jacobian = FrameJacobian(urdf, frame, reference)
    J = jacobian(q)
    assert J.shape == (6, 6, q.shape[1])
    np.testing.assert_allclose(
        J, _finite_difference_jacobian(jacobian, q, reference), rtol=0, atol=1e-8
    )


def test_mixed_chain_prismatic_column_is_its_axis():
    """A prismatic joint moves the frame along its axis and does not turn it."""
    jacobian = FrameJacobian(mixed_urdf(), "tool")
    q = _states(5, 4, np.zeros(3), 0.4)
    J = jacobian(q)
    np.testing.assert_allclose(J[:, 3:, 1], 0.0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(J[:, :3, 1], axis=1), 1.0, atol=1e-12)
    # the state's columns follow the URDF's movable joints; fixed ones are skipped
    assert jacobian.joint_names == ["j1", "j2", "j3"]
    np.testing.assert_array_equal(jacobian.lower_limits, [-3.0, -0.5, -3.0])


def test_xml_string_path_and_shapes(iiwa):
    with open(iiwa, encoding="utf-8") as file:
        xml = file.read()
    q = _states(6, 8, IIWA_POSTURE)
    from_path, from_xml = (
        FrameJacobian(iiwa, IIWA_FRAME),
        FrameJacobian(xml, IIWA_FRAME),
    )
    from_pathlike = FrameJacobian(Path(iiwa), IIWA_FRAME)
    np.testing.assert_array_equal(from_path(q), from_xml(q))
    np.testing.assert_array_equal(from_path(q), from_pathlike(q))
    # broadcasting over leading axes, float32 input, a single state
    np.testing.assert_array_equal(
        from_path(q.reshape(2, 4, 7)), from_path(q).reshape(2, 4, 6, 7)
    )
    np.testing.assert_allclose(
        from_path(q.astype(np.float32)),
        from_path(q.astype(np.float32).astype(np.float64)),
    )
    assert from_path(q[0]).shape == (6, 7)
    assert from_path(np.empty((0, 7))).shape == (0, 6, 7)
    assert from_path.n_joints == 7 and IIWA_FRAME in from_path.frame_names
    assert repr(from_path) == f"FrameJacobian({iiwa!r}, {IIWA_FRAME!r})"
    assert repr(from_xml).startswith("FrameJacobian(<URDF XML, ")


def test_pickle_round_trip_without_the_file(iiwa, tmp_path):
    path = tmp_path / "arm.urdf"
    path.write_text(open(iiwa, encoding="utf-8").read())
    jacobian = FrameJacobian(str(path), IIWA_FRAME, reference="local")
    q = _states(7, 5, IIWA_POSTURE)
    expected = jacobian(q)
    blob = pickle.dumps(jacobian)
    path.unlink()  # the pickle holds the URDF's text, not its path alone
    again = pickle.loads(blob)
    assert again._cache is None  # the model is rebuilt lazily, at the first call
    np.testing.assert_array_equal(again(q), expected)
    assert again.reference == "local" and again.frame == IIWA_FRAME
    # sklearn's clone deep-copies the candidate rows
    est = TaskConstraintEstimator(again, random_state=0)
    np.testing.assert_array_equal(clone(est).candidate_rows(q), expected)


def test_candidate_rows_recover_a_base_frame_task(iiwa):
    """The selection of FrameJacobian rows least moved by N pi is the task's."""
    data = make_urdf_arm(
        iiwa,
        IIWA_FRAME,
        task_spaces=("xy_thetax", "yz_thetax"),
        n_trajectories=8,
        n_steps=15,
        reference_posture=IIWA_POSTURE,
        random_state=0,
    )
    est = TaskConstraintEstimator(
        FrameJacobian(iiwa, IIWA_FRAME), model="selection", n_constraints=3
    ).fit(data.X, data.ns, groups=data.groups)
    N_hat = est.predict_projection(data.X, data.groups)
    assert subspace_error(data.N, N_hat) < 1e-12


# -------------------------------------------------------------- errors
def _chain(kind, extra=""):
    joints = [
        _joint("j1", "revolute", "base", "l1", (0, 0, 0.1)),
        _joint("j2", kind, "l1", "l2", (0, 0, 0.1), axis="0 1 0", extra=extra),
    ]
    return _robot(joints, ["base", "l1", "l2"])


TREE = _robot(
    [
        _joint("j1", "revolute", "base", "l1", (0, 0, 0.1)),
        _joint("j2", "revolute", "l1", "l2", (0, 0, 0.1), axis="0 1 0"),
        _joint("j3", "revolute", "l1", "l3", (0, 0.1, 0), axis="0 1 0"),
    ],
    ["base", "l1", "l2", "l3"],
)
MIMIC = _chain("revolute", '<mimic joint="j1" multiplier="2"/>')
FIXED = _robot([_joint("j1", "fixed", "base", "l1", (0, 0, 0.1))], ["base", "l1"])


@pytest.mark.parametrize(
    "urdf, frame, reference, error, match",
    [
        ("DH", "hand", "world", ValueError, r"Unknown frame 'hand'.*'flange'"),
        ("DH", "flange", "base", ValueError, "reference must be 'world' or 'local'"),
        ("DH", 3, "world", ValueError, "frame must be a frame's name"),
        (
            _chain("continuous"),
            "l2",
            "world",
            ValueError,
            "Joint 'j2' .* type 'continuous'",
        ),
        (
            _chain("floating"),
            "l2",
            "world",
            ValueError,
            "Joint 'j2' .* type 'floating'",
        ),
        (_chain("planar"), "l2", "world", ValueError, "Joint 'j2' .* type 'planar'"),
        (
            TREE,
            "l3",
            "world",
            ValueError,
            "not a serial chain: joint 'j3' follows 'j1'",
        ),
        (MIMIC, "l2", "world", ValueError, "mimic joints"),
        (FIXED, "l1", "world", ValueError, "no movable joint"),
        ("<robot name='x'><link", "l1", "world", ValueError, "not valid XML"),
        ("<urdf/>", "l1", "world", ValueError, "root element must be <robot>"),
        ("/no/such/arm.urdf", "l1", "world", FileNotFoundError, "URDF file not found"),
        (b"<robot/>", "l1", "world", TypeError, "urdf must be the path"),
    ],
)
def test_construction_errors(urdf, frame, reference, error, match):
    urdf = dh_urdf() if urdf == "DH" else urdf
    with pytest.raises(error, match=match):
        FrameJacobian(urdf, frame, reference)


@pytest.mark.parametrize(
    "q, match",
    [
        (np.zeros((4, 6)), r"shape \(n_samples, 7\): the URDF has 7 joints \(q1, "),
        (np.zeros(()), r"shape \(n_samples, 7\)"),
        ([[np.nan] * 7], "NaN or infinity"),
        ([[np.inf] * 7], "NaN or infinity"),
        ([["a"] * 7], "must be numbers"),
    ],
)
def test_state_errors(q, match):
    jacobian = FrameJacobian(dh_urdf(), "flange")
    for method in (jacobian, jacobian.frame_pose, jacobian.joint_origins):
        with pytest.raises(ValueError, match=match):
            method(q)


def test_without_pinocchio_the_library_imports_and_says_what_to_install(monkeypatch):
    code = (
        "import sys\n"
        "sys.modules['pinocchio'] = None  # 'import pinocchio' fails\n"
        "import sklearn_nullspace, sklearn_nullspace.datasets\n"
        "from sklearn_nullspace.kinematics import FrameJacobian\n"
        "from sklearn_nullspace.control import rollout\n"
        "try:\n"
        f"    FrameJacobian({dh_urdf()!r}, 'flange')\n"
        "except ImportError as exc:\n"
        "    print(exc)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert INSTALL in out
    # in this process: a pickled FrameJacobian fails at its first call
    blob = pickle.dumps(FrameJacobian(dh_urdf(), "flange"))
    monkeypatch.setitem(sys.modules, "pinocchio", None)
    with pytest.raises(ImportError, match=r'pip install "sklearn-nullspace\[robots\]"'):
        FrameJacobian(dh_urdf(), "flange")
    with pytest.raises(ImportError, match="pinocchio"):
        pickle.loads(blob)(np.zeros((1, 7)))
    with pytest.raises(ImportError, match="pinocchio"):
        make_urdf_arm(dh_urdf(), "flange", n_trajectories=1, n_steps=1)


# ------------------------------------------------------ make_urdf_arm
@pytest.fixture(scope="module")
def iiwa_data(iiwa):
    frames = random_task_frames(SPACES, np.pi / 4, 0)
    return make_urdf_arm(
        iiwa,
        IIWA_FRAME,
        task_spaces=SPACES,
        task_frames=frames,
        n_trajectories=6,
        n_steps=15,
        reference_posture=IIWA_POSTURE,
        random_state=0,
    )


def test_iiwa_data_ground_truth_invariants(iiwa_data):
    data = iiwa_data
    U, ts, ns, pi, N, A, b = (data[f] for f in ("U", "ts", "ns", "pi", "N", "A", "b"))
    assert data.X.shape == (4 * 6 * 15, 7) and A.shape == (4 * 6 * 15, 3, 7)
    np.testing.assert_allclose(U, ts + ns, atol=1e-12 * np.abs(U).max())
    np.testing.assert_allclose(ns, np.einsum("nij,nj->ni", N, pi), atol=1e-12)
    np.testing.assert_allclose(np.einsum("nkd,nd->nk", A, ns), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("nkd,nd->nk", A, U), b, atol=1e-10)
    np.testing.assert_allclose(N @ N, N, atol=1e-12)
    np.testing.assert_allclose(N, np.swapaxes(N, 1, 2), atol=1e-12)
    np.testing.assert_allclose(np.trace(N, axis1=1, axis2=2), 4.0, atol=1e-9)
    np.testing.assert_allclose(data.pi, data.policy(data.X), atol=1e-15)
    # the task is tracked both in position and in the integrated orientation
    assert np.linalg.svd(A, compute_uv=False)[:, -1].min() > 0.05


def test_iiwa_data_protocol(iiwa_data):
    data, arm = iiwa_data, iiwa_data.plant
    same = data.trajectory[1:] == data.trajectory[:-1]
    np.testing.assert_allclose(
        data.X[1:][same], (data.X + data.U)[:-1][same], atol=1e-12
    )
    np.testing.assert_allclose(
        data.b, data.gain[:, None] * (data.target - data.r), atol=1e-12
    )
    for space in data.task_spaces:
        rows = data.groups == space
        R = arm.task_frame(space)
        S = np.eye(6)[arm.task_rows(space)]
        np.testing.assert_allclose(
            data.A[rows],
            S @ block_diag(R.T, R.T) @ arm.jacobian(data.X[rows]),
            atol=1e-14,
        )
        read = ~np.isin(arm.task_rows(space), arm.rate_rows)
        r = arm.task_position(data.X[rows], space)
        np.testing.assert_allclose(data.r[rows][:, read], r[:, read], atol=1e-12)
        start = data.step[rows] == 0
        np.testing.assert_allclose(data.r[rows][start], r[start], atol=1e-12)


def test_iiwa_data_respects_the_joint_limits(iiwa_data, iiwa):
    data = iiwa_data
    lower, upper = data.plant.lower_limits, data.plant.upper_limits
    np.testing.assert_allclose(upper[[1, 3, 5]], np.radians(120), atol=1e-9)
    assert np.all((data.X >= lower) & (data.X <= upper))
    assert data.n_outside_limits == 0
    # starts near the elbow's limit: "ignore" keeps samples beyond it, "reject"
    # redraws those trajectories and keeps every sample inside
    posture = IIWA_POSTURE.copy()
    posture[3] = upper[3] - 0.1
    kwargs = dict(
        task_spaces="xyz",
        n_trajectories=10,
        n_steps=10,
        reference_posture=posture,
        random_state=1,
    )
    ignored = make_urdf_arm(iiwa, IIWA_FRAME, joint_limits="ignore", **kwargs)
    outside = np.any((ignored.X < lower) | (ignored.X > upper), axis=1)
    assert ignored.n_outside_limits == outside.sum() > 0 and ignored.n_redrawn == 0
    rejected = make_urdf_arm(iiwa, IIWA_FRAME, **kwargs)
    assert rejected.n_redrawn > 0 and rejected.n_outside_limits == 0
    assert np.all((rejected.X >= lower) & (rejected.X <= upper))
    assert "trajectories redrawn" in rejected.DESCR


def test_iiwa_data_reproducible_picklable_and_framed(iiwa, iiwa_data):
    kwargs = dict(
        task_spaces=("xyz", "thetax"),
        n_trajectories=3,
        n_steps=5,
        reference_posture=IIWA_POSTURE,
        noise=0.05,
    )
    a = make_urdf_arm(iiwa, IIWA_FRAME, random_state=3, **kwargs)
    b = make_urdf_arm(iiwa, IIWA_FRAME, random_state=np.random.RandomState(3), **kwargs)
    np.testing.assert_array_equal(a.X, b.X)
    np.testing.assert_array_equal(a.U, b.U)
    again = pickle.loads(pickle.dumps(iiwa_data))
    np.testing.assert_array_equal(
        again.plant.jacobian(again.X[:5]), iiwa_data.plant.jacobian(iiwa_data.X[:5])
    )
    X, U, groups = make_urdf_arm(
        iiwa, IIWA_FRAME, return_X_y=True, random_state=3, **kwargs
    )
    np.testing.assert_array_equal(X, a.X)
    framed = make_urdf_arm(iiwa, IIWA_FRAME, as_frame=True, random_state=3, **kwargs)
    assert list(framed.frame.columns[:8]) == [f"q{i}" for i in range(1, 8)] + ["dq1"]
    assert iiwa_data.joint_names[0] == "lbr_iiwa_joint_1"
    assert iiwa_data.params["joint_limits"] == "reject"


def test_singular_reference_posture_warns(iiwa):
    # the middle of the iiwa's limits is q = 0: the arm stretched upwards
    with pytest.warns(UserWarning, match=r"\['xyz'\] are singular"):
        make_urdf_arm(
            iiwa,
            IIWA_FRAME,
            task_spaces=("xyz", "thetax"),
            n_trajectories=1,
            n_steps=2,
            random_state=0,
        )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        make_urdf_arm(
            iiwa,
            IIWA_FRAME,
            task_spaces="xyz",
            n_trajectories=1,
            n_steps=2,
            reference_posture=IIWA_POSTURE,
            random_state=0,
        )


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(joint_limits="clip"), "joint_limits must be 'reject' or 'ignore'"),
        (dict(task_spaces="xyz_theta"), "valid task spaces are: .*'xy_thetax'"),
        (dict(reference_posture=np.full(7, 2.5)), "outside the joint limits"),
        (dict(reference_posture=np.zeros(6)), r"reference_posture must be of shape"),
        (dict(policy=lambda x: x[:, :3]), r"actions of shape \(n, 7\)"),
        (dict(policy="pull"), "policy must be a callable"),
        (dict(position_range=(0.1, -0.1)), "position_range must be"),
        (dict(n_trajectories=0), "n_trajectories must be a positive int"),
        (dict(start_spread=-1.0), "start_spread must be >= 0"),
        (dict(task_frames={"xw": [0, 0, 1]}), "task_frames has the key 'xw'"),
        (dict(frame="hand"), "Unknown frame 'hand'"),
    ],
)
def test_make_urdf_arm_errors(iiwa, kwargs, match):
    args = dict(
        frame=IIWA_FRAME,
        task_spaces="xyz",
        n_trajectories=2,
        n_steps=3,
        reference_posture=IIWA_POSTURE,
        random_state=0,
    )
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        make_urdf_arm(iiwa, **args)


def test_make_urdf_arm_gives_up_on_impossible_limits(iiwa):
    def push_up(x):  # every joint driven towards its upper limit
        return np.full_like(x, 0.2)

    with pytest.raises(ValueError, match="rounds of redrawing"):
        make_urdf_arm(
            iiwa,
            IIWA_FRAME,
            task_spaces="xyz",
            policy=push_up,
            n_trajectories=2,
            n_steps=30,
            reference_posture=IIWA_POSTURE,
            random_state=0,
        )
    locked = dh_urdf(limits=(0.0, 0.0))
    with pytest.raises(ValueError, match="do not allow motion of"):
        make_urdf_arm(locked, "flange", reference_posture=np.zeros(7))
