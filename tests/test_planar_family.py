"""Planar arms of any number of links, and task spaces given as row matrices."""

import pickle

import numpy as np
import pytest

from sklearn_nullspace.control import rollout
from sklearn_nullspace.datasets import PlanarArm, make_planar_arm

TILTED = np.array([[1.0, 1.0, 0.0]]) / np.sqrt(2)
# two tilted rows: x + y, and theta mixed with y
TILTED_2 = np.array([[1.0, 1.0, 0.0], [0.0, 0.6, 0.8]]) / [[np.sqrt(2)], [1.0]]

# Small data sets with d - 1 rows per task space, named and row-matrix ones.
FAMILY = {
    "2 links, named": lambda **kw: make_planar_arm(
        6, 12, task_spaces=["x", "y", "theta"], link_lengths=(1.2, 0.8), **kw
    ),
    "2 links, tilted": lambda **kw: make_planar_arm(
        6, 12, task_spaces=["x", TILTED], link_lengths=(1.0, 0.7), **kw
    ),
    "3 links, tilted": lambda **kw: make_planar_arm(
        6, 12, task_spaces=["xy", TILTED_2, "x_theta"], **kw
    ),
    "4 links, named": lambda **kw: make_planar_arm(
        6, 12, task_spaces=["xy_theta", "xy"], link_lengths=(0.6, 0.9, 0.7, 0.5), **kw
    ),
    "4 links, tilted": lambda **kw: make_planar_arm(
        6,
        12,
        task_spaces={"full_tilted": np.linalg.qr(np.arange(9.0).reshape(3, 3) + 1)[0]},
        link_lengths=(1.0, 1.0, 0.5, 0.5),
        **kw,
    ),
}


def _central_difference(f, q, h=1e-6):
    """d f / d q_j for a batch q of shape (n, d): returns (n, m, d)."""
    columns = []
    for j in range(q.shape[-1]):
        step = np.zeros(q.shape[-1])
        step[j] = h
        columns.append((f(q + step) - f(q - step)) / (2 * h))
    return np.stack(columns, axis=-1)


@pytest.fixture(scope="module", params=sorted(FAMILY))
def family(request):
    return request.param, FAMILY[request.param](random_state=0)


def test_shapes_and_names(family):
    name, data = family
    n, d = data.X.shape
    assert d == data.plant.n_joints == len(data.params["link_lengths"])
    assert data.N.shape == (n, d, d) and data.A.shape[2] == d
    assert data.feature_names == [f"q{i}" for i in range(1, d + 1)]
    assert data.target_names == [f"dq{i}" for i in range(1, d + 1)]
    assert list(np.unique(data.groups)) == sorted(data.task_spaces)


def test_ground_truth_invariants(family):
    name, data = family
    U, ts, ns, pi, N, A, b = (data[f] for f in ("U", "ts", "ns", "pi", "N", "A", "b"))
    np.testing.assert_allclose(U, ts + ns, atol=1e-12 * np.abs(U).max())
    np.testing.assert_allclose(ns, np.einsum("nij,nj->ni", N, pi), atol=1e-12)
    np.testing.assert_allclose(np.einsum("ni,ni->n", ts, ns), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("nkd,nd->nk", A, ns), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("nkd,nd->nk", A, ts), b, atol=1e-10)
    np.testing.assert_allclose(N, np.swapaxes(N, 1, 2), atol=1e-12)
    np.testing.assert_allclose(N @ N, N, atol=1e-12)
    # away from singularities every task space keeps d - k nullspace directions
    d = data.X.shape[1]
    for space in data.task_spaces:
        rows = data.groups == space
        k = len(data.plant.task_rows(space))
        assert np.all(np.linalg.matrix_rank(data.A[rows]) == k), space
        np.testing.assert_allclose(np.trace(N[rows], axis1=1, axis2=2), d - k)


def test_protocol(family):
    """x_{t+1} = x_t + u_t dt; r = S (x, y, theta); b = gain (r* - r)."""
    name, data = family
    dt, arm = data.params["dt"], data.plant
    same = data.trajectory[1:] == data.trajectory[:-1]
    np.testing.assert_allclose(
        data.X[1:][same], (data.X + dt * data.U)[:-1][same], atol=1e-12
    )
    np.testing.assert_allclose(
        data.b, data.params["task_gain"] * (data.target - data.r), atol=1e-12
    )
    for space in data.task_spaces:
        rows = data.groups == space
        S = arm.task_matrix(space)
        k = S.shape[0]
        pose = arm.forward_kinematics(data.X[rows])
        np.testing.assert_allclose(data.r[rows][:, :k], pose @ S.T, atol=1e-12)
        np.testing.assert_allclose(
            data.A[rows][:, :k], S @ arm.jacobian(data.X[rows]), atol=1e-12
        )
        assert not np.any(data.A[rows][:, k:])
    np.testing.assert_allclose(data.pi, data.policy(data.X), atol=1e-15)


def test_targets_are_reachable(family):
    name, data = family
    arm = data.plant
    for space in data.task_spaces:
        targets = data.target[data.groups == space][:, : len(arm.task_rows(space))]
        if space in arm.task_matrices:
            # r* = S p* of an attained pose p*: the tracking never stalls far
            # from it (a rollout from the first start reaches it)
            start = data.X[(data.groups == space) & (data.step == 0)][:3]
            run = rollout(None, arm, space, targets[:3], start, 1500)
            np.testing.assert_allclose(run.R[:, -1], targets[:3], atol=1e-6)
        else:
            assert np.all(arm.is_reachable(targets, space)), space


@pytest.mark.parametrize("lengths", [(1.0, 0.6), (0.7, 1.3, 0.4), (0.5, 1.0, 0.8, 0.3)])
def test_jacobian_matches_finite_differences(lengths):
    arm = PlanarArm(lengths, task_matrices={"tilt": TILTED, "two": TILTED_2})
    q = np.random.RandomState(1).uniform(-np.pi, np.pi, size=(20, len(lengths)))
    np.testing.assert_allclose(
        arm.jacobian(q), _central_difference(arm.forward_kinematics, q), atol=1e-8
    )
    for space in ("tilt", "two", "x_theta"):
        expected = _central_difference(lambda x, s=space: arm.task_position(x, s), q)
        np.testing.assert_allclose(arm.task_jacobian(q, space), expected, atol=1e-8)


@pytest.mark.parametrize("n_links", [2, 4, 5])
def test_forward_kinematics_and_joint_positions(n_links):
    lengths = np.linspace(0.5, 1.5, n_links)
    arm = PlanarArm(lengths)
    np.testing.assert_allclose(
        arm.forward_kinematics(np.zeros(n_links)), [lengths.sum(), 0.0, 0.0]
    )
    q = np.random.RandomState(0).uniform(-np.pi, np.pi, size=(4, n_links))
    points = arm.joint_positions(q)
    assert points.shape == (4, n_links + 1, 2)
    np.testing.assert_allclose(points[:, -1], arm.forward_kinematics(q)[:, :2])
    np.testing.assert_allclose(
        np.linalg.norm(np.diff(points, axis=-2), axis=-1),
        np.broadcast_to(lengths, (4, n_links)),
    )
    np.testing.assert_allclose(arm.forward_kinematics(q)[:, 2], q.sum(axis=1))


@pytest.mark.parametrize("lengths", [(1.2, 0.7), (0.8, 0.8), (0.6, 1.1, 0.5, 0.9)])
def test_attained_poses_are_reachable(lengths):
    arm = PlanarArm(lengths)
    q = np.random.RandomState(3).uniform(-np.pi, np.pi, size=(500, len(lengths)))
    for space in arm.task_spaces:
        if len(lengths) == 2 and space == "xy_theta":
            continue  # a surface of poses: round-off decides, and k > d anyway
        assert np.all(arm.is_reachable(arm.task_position(q, space), space)), space
    # the pose a draw stands for is the draw itself when the arm attains it
    pose = arm.forward_kinematics(q)
    kept, reachable = arm._reachable_pose(pose)
    assert reachable.all()
    np.testing.assert_allclose(kept, pose, atol=1e-9)


def test_two_link_pose_nearest_orientation():
    arm = PlanarArm((1.0, 0.5))
    draw = np.array([[1.2, 0.3, 2.0], [0.1, 0.1, 0.0], [0.0, 1.4, -7.0]])
    pose, reachable = arm._reachable_pose(draw)
    np.testing.assert_array_equal(reachable, [True, False, True])
    np.testing.assert_array_equal(pose[:, :2], draw[:, :2])
    for p in pose[reachable]:
        # an elbow branch attains (x, y, theta) exactly
        c2 = (p[0] ** 2 + p[1] ** 2 - 1.25) / 1.0
        q2 = np.arccos(c2)
        candidates = []
        for elbow in (q2, -q2):
            q1 = np.arctan2(p[1], p[0]) - np.arctan2(
                0.5 * np.sin(elbow), 1 + 0.5 * np.cos(elbow)
            )
            candidates.append(arm.forward_kinematics([q1, elbow]))
        wrapped = [
            np.r_[c[:2], np.mod(c[2] - p[2] + np.pi, 2 * np.pi)] for c in candidates
        ]
        assert any(np.allclose(w, np.r_[p[:2], np.pi]) for w in wrapped)
    # the nearest orientation is within half a turn of the drawn one
    assert np.all(np.abs(pose[reachable, 2] - draw[reachable, 2]) <= np.pi)


def test_default_per_joint_parameters():
    data = make_planar_arm(
        4, 3, task_spaces="xy", link_lengths=np.ones(4), random_state=0
    )
    assert data.params["attractor_deg"] == (10.0, -10.0, 10.0, -10.0)
    assert data.params["start_low_deg"] == (0.0, 90.0, 0.0, 0.0)
    assert data.params["start_high_deg"] == (10.0, 100.0, 10.0, 10.0)
    starts = np.rad2deg(data.X[data.step == 0])
    assert np.all(starts >= [0, 90, 0, 0]) and np.all(starts <= [10, 100, 10, 10])
    two = make_planar_arm(
        3, 2, task_spaces="x", link_lengths=(1.0, 1.0), random_state=0
    )
    assert two.params["attractor_deg"] == (10.0, -10.0)
    assert two.params["start_low_deg"] == (0.0, 90.0)
    # three links: the paper's values, as when they are given explicitly
    paper = make_planar_arm(5, 4, random_state=1)
    explicit = make_planar_arm(
        5,
        4,
        attractor_deg=(10.0, -10.0, 10.0),
        start_low_deg=(0.0, 90.0, 0.0),
        start_high_deg=(10.0, 100.0, 10.0),
        random_state=1,
    )
    for field in ("X", "U", "ns", "target"):
        np.testing.assert_array_equal(paper[field], explicit[field])
    assert paper.params == explicit.params and "task_matrices" not in paper.params


def test_row_matrix_names_and_records():
    data = make_planar_arm(
        3, 4, task_spaces=["xy", TILTED_2, "y_theta"], random_state=0
    )
    assert data.task_spaces == ["xy", "rows1", "y_theta"]
    assert data.params["task_spaces"] == ("xy", "rows1", "y_theta")
    np.testing.assert_allclose(data.params["task_matrices"]["rows1"], TILTED_2)
    np.testing.assert_array_equal(data.plant.task_matrix("rows1"), TILTED_2)
    np.testing.assert_array_equal(data.plant.task_matrix("y_theta"), np.eye(3)[[1, 2]])
    assert data.plant.task_coordinates("rows1") == ["rows1[0]", "rows1[1]"]
    assert "rows1 S = " in data.DESCR
    named = make_planar_arm(3, 4, task_spaces={"tilt": TILTED}, link_lengths=(1, 1))
    assert named.task_spaces == ["tilt"] and set(named.groups) == {"tilt"}
    # a row matrix that selects rows gives the named task space's constraint
    arm = PlanarArm(task_matrices={"xy_rows": np.eye(3)[:2]})
    q = np.random.RandomState(0).uniform(-1, 1, size=(5, 3))
    np.testing.assert_array_equal(
        arm.task_jacobian(q, "xy_rows"), arm.task_jacobian(q, "xy")
    )
    np.testing.assert_array_equal(
        arm.task_position(q, "xy_rows"), arm.task_position(q, "xy")
    )


def test_reproducible_and_picklable():
    a = FAMILY["2 links, tilted"](random_state=3)
    b = FAMILY["2 links, tilted"](random_state=np.random.RandomState(3))
    for field in ("X", "U", "ns", "A", "target"):
        np.testing.assert_array_equal(a[field], b[field])
    arm = pickle.loads(pickle.dumps(a.plant))
    np.testing.assert_array_equal(
        arm.task_jacobian(a.X, "rows1"), a.plant.task_jacobian(a.X, "rows1")
    )
    assert repr(arm).startswith("PlanarArm(link_lengths=[1.0, 0.7], task_matrices=")


def test_noise_only_on_observations():
    clean = FAMILY["4 links, tilted"](random_state=5)
    noisy = FAMILY["4 links, tilted"](random_state=5, noise=0.05)
    for field in ("ts", "ns", "pi", "N", "A", "target"):
        np.testing.assert_array_equal(clean[field], noisy[field])
    ratio = (noisy.U - clean.U).std(axis=0) / clean.U.std(axis=0)
    np.testing.assert_allclose(ratio, 0.05, rtol=0.3)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: PlanarArm((1.0,)), "at least two links"),
        (lambda: PlanarArm(task_matrices={"xy": TILTED}), "is a named task space"),
        (lambda: PlanarArm(task_matrices=[TILTED]), "must be a dict"),
        (lambda: PlanarArm(task_matrices={"r": [1.0, 1.0, 0.0]}), r"\[\[a, b, c\]\]"),
        (lambda: PlanarArm(task_matrices={"r": np.ones((2, 2))}), r"shape \(k, 3\)"),
        (lambda: PlanarArm(task_matrices={"r": [[1, 1, 0], [2, 2, 0]]}), "rank 2"),
        (lambda: PlanarArm(task_matrices={"r": [[np.nan, 1, 0]]}), "finite"),
        (
            lambda: PlanarArm(task_matrices={"r": TILTED}).is_reachable([0.0], "r"),
            "no rule for the row-matrix",
        ),
        (
            lambda: make_planar_arm(
                2, 2, task_spaces=["xy_theta"], link_lengths=(1, 1)
            ),
            "more than the 2 joints",
        ),
        (
            lambda: make_planar_arm(link_lengths=(1.0, 1.0), attractor_deg=(1, 2, 3)),
            r"attractor_deg must be of shape \(2,\)",
        ),
        (
            lambda: make_planar_arm(task_spaces={"a": TILTED, "b": [[0.0, 0.0, 0.0]]}),
            "task space 'b' must have linearly independent rows",
        ),
        (
            lambda: make_planar_arm(task_spaces=["xy", "rows0"]),
            "Unknown task space 'rows0'",
        ),
    ],
)
def test_invalid_arguments(call, match):
    with pytest.raises(ValueError, match=match):
        call()
