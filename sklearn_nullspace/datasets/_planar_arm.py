"""Planar arms with ``n >= 2`` revolute joints; three links are the paper's IV-B.

Joint angles ``q = (q1, ..., qn)`` are in radians (relative angles, ``q1``
measured from the base x axis); parameters given in degrees carry a
``_deg`` suffix. The end-effector coordinates are::

    x = sum_i l_i cos(q1 + ... + qi),   y = sum_i l_i sin(q1 + ... + qi),
    theta = q1 + ... + qn.

Task spaces are named by their coordinates: ``"x"``, ``"y"``, ``"theta"``,
``"xy"``, ``"x_theta"``, ``"y_theta"`` and ``"xy_theta"`` (the full pose,
which leaves no redundancy on three links).

Row-matrix task spaces. A task space may also be any full-rank matrix ``S``
of shape (k, 3) of combinations of the ``(x, y, theta)`` rows, e.g. the
tilted row ``[[1, 1, 0]] / sqrt(2)``: its coordinates and constraint are::

    r = S (x, y, theta),     A = S J,

with ``J`` the ``(x, y, theta)`` Jacobian (:meth:`PlanarArm.jacobian`). A
named task space is the special case of ``S`` a selection of rows
(:meth:`PlanarArm.task_matrix`). Row-matrix task spaces carry names too
(their ``groups`` label): the keys of ``task_matrices`` of
:class:`PlanarArm`, or, in :func:`make_planar_arm`, the dict keys or
``"rows<i>"`` for the matrix at position ``i`` of ``task_spaces``.
"""

from collections.abc import Mapping

import numpy as np
from sklearn.utils import check_random_state

from ._base import (
    _add_noise,
    _check_count,
    _check_flags,
    _check_interval,
    _check_scalar,
    _check_task_spaces,
    _check_vector,
    _fill_doc,
    _finish,
    _Plant,
    _simulate_groups,
)
from ._policies import LinearAttractorPolicy

_PLANAR_TASK_ROWS = {
    "x": [0],
    "y": [1],
    "theta": [2],
    "xy": [0, 1],
    "x_theta": [0, 2],
    "y_theta": [1, 2],
    "xy_theta": [0, 1, 2],
}

_NUMBER_WORDS = {2: "two", 3: "three", 4: "four", 5: "five", 6: "six"}


def _check_task_matrix(value, name):
    """A row-matrix task space as a float array of shape (k, 3), full rank."""
    try:
        S = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"task space {name!r} must be a task-space name or an array of "
            f"shape (k, 3), got {value!r}."
        ) from exc
    if S.ndim != 2 or S.shape[1] != 3 or not 1 <= S.shape[0] <= 3:
        hint = " (wrap a single row as [[a, b, c]])" if S.shape == (3,) else ""
        raise ValueError(
            f"task space {name!r} must be an array of shape (k, 3) with "
            f"1 <= k <= 3{hint}, got shape {S.shape}."
        )
    if not np.all(np.isfinite(S)):
        raise ValueError(f"task space {name!r} must be finite, got {value!r}.")
    if np.linalg.matrix_rank(S) < S.shape[0]:
        raise ValueError(
            f"task space {name!r} must have linearly independent rows (rank "
            f"{S.shape[0]}), got rank {np.linalg.matrix_rank(S)}: {S.tolist()!r}."
        )
    return S


def _annulus(lengths):
    """Inner and outer radius of the points a chain of ``lengths`` reaches.

    The inner radius is ``max(0, l_max - sum of the other links)``, written
    so that two links give ``|l1 - l2|`` exactly.
    """
    longest = int(np.argmax(lengths))
    rest = np.delete(lengths, longest)
    return max(0.0, lengths[longest] - rest.sum()), lengths.sum()


class PlanarArm(_Plant):
    """Kinematics of a planar arm with ``n >= 2`` revolute joints.

    Parameters
    ----------
    link_lengths : array-like of shape (n_joints,), default=(1.0, 1.0, 1.0)
        Link lengths in metres, one per joint; at least two.
    task_matrices : dict of str to array-like of shape (k, 3), default=None
        Row-matrix task spaces (module notes): from a name to a matrix ``S``
        of ``k`` linearly independent combinations of the ``(x, y, theta)``
        rows, ``r = S (x, y, theta)`` and ``A = S J``. Names must differ
        from the named task spaces (``"xy"``, ...).

    Attributes
    ----------
    n_joints : int
        Number of joints, ``len(link_lengths)``.
    dt : float
        Default time step of :func:`~sklearn_nullspace.control.rollout`,
        0.02 s (50 Hz, as in the paper).
    link_lengths : ndarray of shape (n_joints,)
    task_matrices : dict of str to ndarray of shape (k, 3)
        The row-matrix task spaces (empty without ``task_matrices``).
    coordinate_names : list of str
        ``["x", "y", "theta"]``, the rows of :meth:`forward_kinematics`.
    task_spaces : tuple of str
        The valid task-space names: the named ones, then those of
        ``task_matrices``.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_nullspace.datasets import PlanarArm
    >>> arm = PlanarArm()
    >>> arm.forward_kinematics(np.deg2rad([90.0, -90.0, 0.0])).round(6)
    array([2., 1., 0.])
    >>> arm.task_jacobian(np.zeros(3), "xy")
    array([[-0., -0., -0.],
           [ 3.,  2.,  1.]])

    Two links, and a task space along the tilted row ``x + y``:

    >>> arm = PlanarArm([1.0, 0.5], task_matrices={"diag": [[1.0, 1.0, 0.0]]})
    >>> arm.n_joints, arm.task_spaces[-1]
    (2, 'diag')
    >>> arm.task_jacobian(np.zeros(2), "diag")
    array([[1.5, 0.5]])
    """

    dt = 0.02
    coordinate_names = ["x", "y", "theta"]

    def __init__(self, link_lengths=(1.0, 1.0, 1.0), task_matrices=None):
        lengths = _check_vector(link_lengths, "link_lengths")
        if lengths.shape[0] < 2:
            raise ValueError(
                f"link_lengths must have at least two links, got {link_lengths!r}."
            )
        if np.any(lengths <= 0):
            raise ValueError(f"link_lengths must be positive, got {link_lengths!r}.")
        self.link_lengths = lengths
        self.n_joints = lengths.shape[0]
        if task_matrices is None:
            task_matrices = {}
        if not isinstance(task_matrices, Mapping):
            raise ValueError(
                "task_matrices must be a dict from task-space name to an array "
                f"of shape (k, 3), got {type(task_matrices).__name__}."
            )
        self.task_matrices = {}
        for name, value in task_matrices.items():
            if not isinstance(name, str) or not name:
                raise ValueError(
                    f"task_matrices keys must be non-empty strings, got {name!r}."
                )
            if name in _PLANAR_TASK_ROWS:
                raise ValueError(
                    f"task_matrices has the key {name!r}, which is a named task "
                    "space; give the row matrix another name."
                )
            self.task_matrices[name] = _check_task_matrix(value, name)
        # a row-matrix task space reads no single row of forward_kinematics:
        # its "rows" are the indices of its own coordinates S (x, y, theta)
        self._task_rows = dict(_PLANAR_TASK_ROWS)
        for name, S in self.task_matrices.items():
            self._task_rows[name] = list(range(S.shape[0]))

    def task_matrix(self, task_space):
        """Row matrix ``S`` of ``task_space``, of shape (k, 3).

        ``r = S (x, y, theta)`` and ``A = S J``; for a named task space the
        rows of the identity it selects.
        """
        rows = self.task_rows(task_space)
        if task_space in self.task_matrices:
            return self.task_matrices[task_space].copy()
        return np.eye(3)[rows]

    def task_coordinates(self, task_space):
        """Names of the coordinates of ``task_space``.

        ``["x", "theta"]`` for ``"x_theta"``; ``["<name>[0]", ...]`` for a
        row-matrix task space.
        """
        if task_space in self.task_matrices:
            k = self.task_matrices[task_space].shape[0]
            return [f"{task_space}[{i}]" for i in range(k)]
        return super().task_coordinates(task_space)

    def task_position(self, q, task_space):
        """Task-space coordinates ``r = S (x, y, theta)``, of shape (..., k)."""
        if task_space in self.task_matrices:
            return self.forward_kinematics(q) @ self.task_matrices[task_space].T
        return super().task_position(q, task_space)

    def task_jacobian(self, q, task_space):
        """Constraint matrix ``A = S J`` of ``task_space``, of shape (..., k, n)."""
        if task_space in self.task_matrices:
            return self.task_matrices[task_space] @ self.jacobian(q)
        return super().task_jacobian(q, task_space)

    def joint_positions(self, q):
        """Positions of the base, the elbows and the tip, of shape (..., n + 1, 2)."""
        q = self._check_q(q)
        angles = np.cumsum(q, axis=-1)
        links = self.link_lengths[:, None] * np.stack(
            [np.cos(angles), np.sin(angles)], axis=-1
        )
        points = np.cumsum(links, axis=-2)
        return np.concatenate([np.zeros(q.shape[:-1] + (1, 2)), points], axis=-2)

    def forward_kinematics(self, q):
        """End-effector ``(x, y, theta)``, of shape (..., 3)."""
        q = self._check_q(q)
        angles = np.cumsum(q, axis=-1)
        x = np.sum(self.link_lengths * np.cos(angles), axis=-1)
        y = np.sum(self.link_lengths * np.sin(angles), axis=-1)
        return np.stack([x, y, angles[..., -1]], axis=-1)

    def jacobian(self, q):
        """``d(x, y, theta) / dq``, of shape (..., 3, n)."""
        q = self._check_q(q)
        angles = np.cumsum(q, axis=-1)
        # joint j moves every link i >= j: sum the link terms from the tip down
        dx = -np.cumsum((self.link_lengths * np.sin(angles))[..., ::-1], axis=-1)[
            ..., ::-1
        ]
        dy = np.cumsum((self.link_lengths * np.cos(angles))[..., ::-1], axis=-1)[
            ..., ::-1
        ]
        return np.stack([dx, dy, np.ones_like(dx)], axis=-2)

    def is_reachable(self, target, task_space, *, margin=0.0):
        """Whether some configuration attains ``target`` in ``task_space``.

        Reachability per named task space (``L = l1 + ... + ln``; the wrist
        ``w``, the base of the last link, reaches the annulus
        ``r_w <= |w| <= L - ln`` of the first ``n - 1`` links, with
        ``r_w = max(0, l_max - the sum of the other links)`` over those
        links, ``|l1 - l2|`` on three links):

        - ``"x"``, ``"y"``: ``|x| <= L``, ``|y| <= L``; ``"theta"``: always.
        - ``"xy"``: ``r_min <= |(x, y)| <= L`` with
          ``r_min = max(0, 2 max(l) - L)``.
        - ``"x_theta"``: ``|x - ln cos theta| <= L - ln`` (then a ``y``
          exists that puts ``w`` in its annulus); ``"y_theta"`` likewise
          with ``y - ln sin theta``.
        - ``"xy_theta"``: ``r_w <= |w| <= L - ln``.

        A row-matrix task space has no closed-form rule:
        :func:`make_planar_arm` draws its targets as ``S p*`` of reachable
        full poses ``p*`` instead, and this method raises.

        Parameters
        ----------
        target : array-like of shape (..., k)
            Targets in the task space's coordinates.
        task_space : str
            A named task space.
        margin : float, default=0.0
            Required distance from the outer boundary (metres).

        Returns
        -------
        reachable : ndarray of bool, of shape (...)

        Raises
        ------
        ValueError
            For a row-matrix task space, or a target of the wrong shape.
        """
        rows = self.task_rows(task_space)
        if task_space in self.task_matrices:
            raise ValueError(
                f"is_reachable has no rule for the row-matrix task space "
                f"{task_space!r}; make_planar_arm draws its targets as S p* of "
                "reachable full poses p*."
            )
        target = np.asarray(target, dtype=np.float64)
        if target.ndim == 0 or target.shape[-1] != len(rows):
            raise ValueError(
                f"target must be of shape (..., {len(rows)}) for task space "
                f"{task_space!r}, got shape {target.shape}."
            )
        last = self.link_lengths[-1]
        reach = self.link_lengths.sum()
        wrist_inner, wrist_outer = _annulus(self.link_lengths[:-1])
        values = dict(
            zip(
                (self.coordinate_names[i] for i in rows),
                np.moveaxis(target, -1, 0),
                strict=True,
            )
        )
        if task_space == "theta":
            return np.ones(target.shape[:-1], dtype=bool)
        if task_space in ("x", "y"):
            return np.abs(values[task_space]) <= reach - margin
        if task_space == "xy":
            dist = np.hypot(values["x"], values["y"])
            inner = max(0.0, 2 * self.link_lengths.max() - reach)
            return (dist <= reach - margin) & (dist >= inner)
        theta = values["theta"]
        if task_space == "x_theta":
            return np.abs(values["x"] - last * np.cos(theta)) <= wrist_outer - margin
        if task_space == "y_theta":
            return np.abs(values["y"] - last * np.sin(theta)) <= wrist_outer - margin
        dist = np.hypot(
            values["x"] - last * np.cos(theta), values["y"] - last * np.sin(theta)
        )
        return (dist <= wrist_outer - margin) & (dist >= wrist_inner)

    def _reachable_pose(self, pose):
        """The reachable full pose a drawn ``(x*, y*, theta*)`` stands for.

        With three or more links the draw itself, kept if reachable as a
        full pose (the ``"xy_theta"`` rule). Two links reach a surface of
        poses, one ``theta`` per elbow branch at each reachable ``(x, y)``:
        ``(x*, y*)`` is kept if reachable, and ``theta*`` replaced by the
        orientation, of either branch and any number of turns, nearest it.

        Returns
        -------
        pose : ndarray of shape (n, 3)
        reachable : ndarray of bool, of shape (n,)
        """
        if self.n_joints > 2:
            return pose, self.is_reachable(pose, "xy_theta")
        l1, l2 = self.link_lengths
        x, y, theta = pose.T
        reachable = self.is_reachable(pose[:, :2], "xy")
        cos_elbow = np.clip((x**2 + y**2 - l1**2 - l2**2) / (2 * l1 * l2), -1, 1)
        best = np.full(len(pose), np.inf)
        out = pose.copy()
        for elbow in (np.arccos(cos_elbow), -np.arccos(cos_elbow)):
            shoulder = np.arctan2(y, x) - np.arctan2(
                l2 * np.sin(elbow), l1 + l2 * np.cos(elbow)
            )
            branch = shoulder + elbow
            branch += 2 * np.pi * np.round((theta - branch) / (2 * np.pi))
            closer = np.abs(branch - theta) < best
            best = np.where(closer, np.abs(branch - theta), best)
            out[closer, 2] = branch[closer]
        return out, reachable

    def __repr__(self):
        args = f"link_lengths={self.link_lengths.tolist()!r}"
        if self.task_matrices:
            matrices = {name: S.tolist() for name, S in self.task_matrices.items()}
            args += f", task_matrices={matrices!r}"
        return f"PlanarArm({args})"


def _parse_task_spaces(task_spaces):
    """Names in order and the row matrices, from ``task_spaces``.

    A str is one named task space; a dict maps names to row matrices; in a
    sequence each item is a name or a row matrix, the matrix at position
    ``i`` named ``"rows<i>"``.
    """
    if isinstance(task_spaces, str):
        return [task_spaces], {}
    if isinstance(task_spaces, Mapping):
        return list(task_spaces), dict(task_spaces)
    names, matrices = [], {}
    for i, space in enumerate(task_spaces):
        if isinstance(space, str):
            names.append(space)
        else:
            names.append(f"rows{i}")
            matrices[f"rows{i}"] = space
    return names, matrices


def _per_joint(value, name, n_joints, default):
    """A per-joint parameter in degrees; None gives ``default(n_joints)``."""
    if value is None:
        value = default(n_joints)
    return np.deg2rad(_check_vector(value, name, n_joints))


def _default_attractor_deg(n_joints):
    # the paper's (10, -10, 10), continued with alternating signs
    return 10.0 * (-1.0) ** np.arange(n_joints)


def _default_start_low_deg(n_joints):
    # the paper's (0, 90, 0): the second joint bent, away from the straight arm
    low = np.zeros(n_joints)
    low[1] = 90.0
    return low


def _default_start_high_deg(n_joints):
    return _default_start_low_deg(n_joints) + 10.0


def _draw_reachable(rng, arm, task_space, n, ranges, max_rounds=1000):
    """Draw ``n`` reachable targets of ``task_space`` by rejection.

    Each round draws full poses ``(x*, y*, theta*)`` from ``ranges``; a named
    task space keeps its coordinates of the pose if they are reachable, a
    row-matrix one ``S p*`` of the reachable pose ``p*`` the draw stands for
    (:meth:`PlanarArm._reachable_pose`).
    """
    rows = arm.task_rows(task_space)
    matrix = arm.task_matrices.get(task_space)
    targets = np.empty((n, len(rows)))
    missing = np.arange(n)
    for _ in range(max_rounds):
        draw = np.column_stack(
            [rng.uniform(lo, hi, size=len(missing)) for lo, hi in ranges]
        )
        if matrix is None:
            draw = draw[:, rows]
            targets[missing] = draw
            missing = missing[~arm.is_reachable(draw, task_space)]
        else:
            pose, reachable = arm._reachable_pose(draw)
            targets[missing] = pose @ matrix.T
            missing = missing[~reachable]
        if missing.size == 0:
            return targets
    raise ValueError(
        f"Could not draw reachable targets for task space {task_space!r}: almost "
        "none of the target ranges is reachable; widen the ranges or lengthen "
        "the links."
    )


@_fill_doc
def make_planar_arm(
    n_trajectories=40,
    n_steps=40,
    *,
    task_spaces=("xy", "x_theta", "y_theta"),
    link_lengths=(1.0, 1.0, 1.0),
    attractor_deg=None,
    beta=1.0,
    task_gain=1.0,
    x_range=(-1.0, 1.0),
    y_range=(0.0, 2.0),
    theta_range_deg=(0.0, 180.0),
    start_low_deg=None,
    start_high_deg=None,
    dt=0.02,
    noise=0.0,
    random_state=None,
    return_X_y=False,
    as_frame=False,
):
    """Generate planar-arm data: by default the paper's three-link arm (IV-B).

    In each task space ``n_trajectories`` trajectories of ``n_steps`` samples
    are simulated at ``1 / dt`` Hz. Each starts from
    ``q ~ U[start_low_deg, start_high_deg]`` and tracks a reachable target
    ``r*`` (the task space's coordinates of ``(x*, y*, theta*)``, drawn from
    ``x_range``, ``y_range``, ``theta_range_deg``) with::

        b = task_gain (r* - r(q)),
        u = J^+ b + (I - J^+ J) pi(q),   pi(q) = beta (q0 - q),
        q <- q + u dt,

    ``J`` the task space's constraint rows (rows of the Jacobian, or their
    combinations ``S J`` for a row-matrix task space) and
    ``q0 = attractor_deg``. States are joint angles in radians, actions
    joint velocities in rad/s. The arm has as many joints as
    ``link_lengths`` has links.

    Parameters
    ----------
    n_trajectories : int, default=40
        Trajectories per task space.
    n_steps : int, default=40
        Samples per trajectory.
    task_spaces : str, sequence or dict, default=("xy", "x_theta", "y_theta")
        The task spaces, one group each: a name (see :class:`PlanarArm`), a
        sequence whose items are names or row matrices of shape (k, 3)
        (``r = S (x, y, theta)``, ``A = S J``; the matrix at position ``i``
        is named ``"rows<i>"``), or a dict from names of your choice to row
        matrices. The names are the ``groups`` labels; ``data.plant`` knows
        the matrices (:meth:`PlanarArm.task_matrix`). No task space may
        have more coordinates than the arm has joints.
    link_lengths : array-like of shape (n_joints,), default=(1.0, 1.0, 1.0)
        Link lengths in metres; two or more links.
    attractor_deg : array-like of shape (n_joints,), default=None
        The policy's rest posture ``q0``, in degrees. None means the
        paper's ``(10, -10, 10)`` on three links, and in general 10 degrees
        with alternating signs, ``(10, -10, 10, -10, ...)``.
    beta : float, default=1.0
        Policy gain, 1/s.
    task_gain : float, default=1.0
        ``beta_ts`` of the task command, 1/s.
    x_range, y_range : (float, float), default=(-1.0, 1.0) and (0.0, 2.0)
        Intervals of the position targets, metres.
    theta_range_deg : (float, float), default=(0.0, 180.0)
        Interval of the orientation targets, degrees.
    start_low_deg, start_high_deg : array-like of shape (n_joints,), \
default=None
        Bounds of the uniform start postures, degrees. None means the
        paper's ``(0, 90, 0)`` and ``(10, 100, 10)`` on three links, and in
        general every joint in ``[0, 10]`` but the second in ``[90, 100]``
        (the bent elbow keeps the arm away from its straight, singular
        posture).
    dt : float, default=0.02
        Time step in seconds.
    %(noise)s
    %(random_state)s
    %(return_X_y)s
    %(as_frame)s

    Returns
    -------
    %(bunch)s

        ``groups`` are the task-space names, ``feature_names``
        ``["q1", ..., "qn"]`` and ``target_names`` ``["dq1", ..., "dqn"]``.
        ``params`` records the task spaces by name and, if there are any,
        the row matrices in ``params["task_matrices"]`` (a dict from name to
        nested lists).

    (X, U, groups) : tuple
        With ``return_X_y=True``.

    See Also
    --------
    PlanarArm : the plant, with its reachability rules.
    sklearn_nullspace.control.rollout : new movements under any policy.

    Notes
    -----
    Choices the paper leaves open: unit link lengths; ``theta = q1 + q2 + q3``;
    a target is kept only if it is reachable in its own task space
    (:meth:`PlanarArm.is_reachable`; unreachable draws are redrawn). With
    unit links every target of the default ranges is reachable, so no draw
    is rejected. Task errors are plain differences (angles are not wrapped;
    the default targets and postures are less than 180 degrees apart). The
    random draws are, in order, per task space: start postures, then targets
    (with redraws), then the noise.

    A row-matrix task space's target is ``r* = S p*`` for a full pose
    ``p* = (x*, y*, theta*)`` drawn from the same ranges and redrawn until
    the arm can attain it (three or more links: the ``"xy_theta"`` rule of
    :meth:`PlanarArm.is_reachable`; two links, whose poses form a surface:
    ``(x*, y*)`` reachable, and ``theta*`` replaced by the nearest
    orientation the arm has there). So every target is reachable, as in
    the tilted task frames of :func:`make_kuka_lwr`, which express a drawn
    point in the task frame.

    References
    ----------
    .. [1] C. Towell, M. Howard and S. Vijayakumar, "Learning nullspace
       policies", IROS 2010, section IV-B.

    Examples
    --------
    >>> from sklearn_nullspace.datasets import make_planar_arm
    >>> data = make_planar_arm(random_state=0)
    >>> data.X.shape, data.A.shape
    ((4800, 3), (4800, 2, 3))
    >>> sorted(set(data.groups.tolist()))
    ['x_theta', 'xy', 'y_theta']

    A two-link arm in the task space ``x`` and along a tilted row:

    >>> import numpy as np
    >>> tilted = np.array([[1.0, 1.0, 0.0]]) / np.sqrt(2)
    >>> data = make_planar_arm(10, 20, task_spaces=["x", tilted],
    ...                        link_lengths=(1.0, 0.8), random_state=0)
    >>> data.X.shape, data.task_spaces
    ((400, 2), ['x', 'rows1'])
    """
    rng = check_random_state(random_state)
    n_trajectories = _check_count(n_trajectories, "n_trajectories")
    n_steps = _check_count(n_steps, "n_steps")
    names, matrices = _parse_task_spaces(task_spaces)
    arm = PlanarArm(link_lengths, task_matrices=matrices)
    n_joints = arm.n_joints
    task_spaces = _check_task_spaces(names, arm)
    for space in task_spaces:
        k = len(arm.task_rows(space))
        if k > n_joints:
            raise ValueError(
                f"task space {space!r} has {k} coordinates, more than the "
                f"{n_joints} joints of the arm can track."
            )
    attractor = _per_joint(
        attractor_deg, "attractor_deg", n_joints, _default_attractor_deg
    )
    beta = _check_scalar(beta, "beta")
    task_gain = _check_scalar(task_gain, "task_gain")
    ranges = [
        _check_interval(x_range, "x_range"),
        _check_interval(y_range, "y_range"),
        np.deg2rad(_check_interval(theta_range_deg, "theta_range_deg")),
    ]
    start_low = _per_joint(
        start_low_deg, "start_low_deg", n_joints, _default_start_low_deg
    )
    start_high = _per_joint(
        start_high_deg, "start_high_deg", n_joints, _default_start_high_deg
    )
    if np.any(start_low > start_high):
        raise ValueError("start_low_deg must not exceed start_high_deg.")
    dt = _check_scalar(dt, "dt", low=0.0, strict=True)
    noise = _check_scalar(noise, "noise", low=0.0)
    _check_flags(return_X_y, as_frame)
    policy = LinearAttractorPolicy(attractor, beta)

    starts, targets, gains = [], [], []
    for space in task_spaces:
        starts.append(
            rng.uniform(start_low, start_high, size=(n_trajectories, n_joints))
        )
        targets.append(_draw_reachable(rng, arm, space, n_trajectories, ranges))
        gains.append(np.full(n_trajectories, task_gain))
    data = _simulate_groups(
        policy, arm, task_spaces, starts, targets, gains, n_steps, dt
    )
    _add_noise(data, noise, rng)

    params = dict(
        n_trajectories=n_trajectories,
        n_steps=n_steps,
        task_spaces=tuple(task_spaces),
        link_lengths=tuple(arm.link_lengths.tolist()),
        attractor_deg=tuple(np.rad2deg(attractor).tolist()),
        beta=beta,
        task_gain=task_gain,
        x_range=tuple(ranges[0].tolist()),
        y_range=tuple(ranges[1].tolist()),
        theta_range_deg=tuple(np.rad2deg(ranges[2]).tolist()),
        start_low_deg=tuple(np.rad2deg(start_low).tolist()),
        start_high_deg=tuple(np.rad2deg(start_high).tolist()),
        dt=dt,
        noise=noise,
        random_state=random_state,
    )
    if arm.task_matrices:
        params["task_matrices"] = {
            name: S.tolist() for name, S in arm.task_matrices.items()
        }
    n_samples = len(data["X"])
    links = _NUMBER_WORDS.get(n_joints, str(n_joints))
    title = f"Planar {links}-link arm nullspace data"
    if n_joints == 3:
        title += " (Towell et al. 2010, section IV-B)"
    matrices_line = ""
    if arm.task_matrices:
        matrices_line = (
            "Row-matrix task spaces (r = S (x, y, theta), A = S J): "
            + "; ".join(
                f"{name} S = {np.round(S, 4).tolist()}"
                for name, S in arm.task_matrices.items()
            )
            + ".\n"
        )
    descr = (
        f"{title}\n"
        f"{'-' * len(title)}\n"
        f"{n_samples} samples = {len(task_spaces)} task spaces {task_spaces} x "
        f"{n_trajectories} trajectories x {n_steps} steps at {1 / dt:g} Hz.\n"
        f"States q (rad), actions dq (rad/s); links {arm.link_lengths.tolist()} m.\n"
        f"Nullspace policy pi = {beta} (q0 - q), "
        f"q0 = {list(params['attractor_deg'])} deg.\n"
        f"Task: b = {task_gain} (r* - r); targets x* ~ U{list(params['x_range'])}, "
        f"y* ~ U{list(params['y_range'])}, theta* ~ U{list(params['theta_range_deg'])} "
        "deg, reachable only; start q ~ "
        f"U[{list(params['start_low_deg'])}, {list(params['start_high_deg'])}] deg; "
        f"noise = {noise}.\n"
        f"{matrices_line}"
    )
    return _finish(
        data,
        feature_names=[f"q{i}" for i in range(1, n_joints + 1)],
        target_names=[f"dq{i}" for i in range(1, n_joints + 1)],
        task_spaces=task_spaces,
        plant=arm,
        policy=policy,
        descr=descr,
        params=params,
        return_X_y=return_X_y,
        as_frame=as_frame,
    )
