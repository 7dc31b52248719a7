"""The planar three-link arm of the paper's section IV-B.

Joint angles ``q = (q1, q2, q3)`` are in radians (relative angles, ``q1``
measured from the base x axis); parameters given in degrees carry a
``_deg`` suffix. The end-effector coordinates are::

    x = sum_i l_i cos(q1 + ... + qi),   y = sum_i l_i sin(q1 + ... + qi),
    theta = q1 + q2 + q3.

Task spaces are named by their coordinates: ``"x"``, ``"y"``, ``"theta"``,
``"xy"``, ``"x_theta"``, ``"y_theta"`` and ``"xy_theta"`` (the full pose,
which leaves no redundancy).
"""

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


class PlanarArm(_Plant):
    """Kinematics of a planar arm with three revolute joints.

    Parameters
    ----------
    link_lengths : array-like of shape (3,), default=(1.0, 1.0, 1.0)
        Link lengths in metres.

    Attributes
    ----------
    n_joints : int
        3.
    dt : float
        Default time step of :func:`~sklearn_nullspace.control.rollout`,
        0.02 s (50 Hz, as in the paper).
    coordinate_names : list of str
        ``["x", "y", "theta"]``, the rows of :meth:`forward_kinematics`.
    task_spaces : tuple of str
        The valid task-space names.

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
    """

    n_joints = 3
    dt = 0.02
    coordinate_names = ["x", "y", "theta"]
    _task_rows = _PLANAR_TASK_ROWS

    def __init__(self, link_lengths=(1.0, 1.0, 1.0)):
        lengths = _check_vector(link_lengths, "link_lengths", 3)
        if np.any(lengths <= 0):
            raise ValueError(f"link_lengths must be positive, got {link_lengths!r}.")
        self.link_lengths = lengths

    def joint_positions(self, q):
        """Positions of the base, the two elbows and the tip, of shape (..., 4, 2)."""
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
        """``d(x, y, theta) / dq``, of shape (..., 3, 3)."""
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

        Reachability per task space (``L = l1 + l2 + l3``, ``w`` the wrist,
        the base of the last link):

        - ``"x"``, ``"y"``: ``|x| <= L``, ``|y| <= L``; ``"theta"``: always.
        - ``"xy"``: ``r_min <= |(x, y)| <= L`` with
          ``r_min = max(0, 2 max(l) - L)``.
        - ``"x_theta"``: ``|x - l3 cos theta| <= l1 + l2`` (then a ``y``
          exists that puts ``w`` in the two-link annulus); ``"y_theta"``
          likewise with ``y - l3 sin theta``.
        - ``"xy_theta"``: ``|l1 - l2| <= |w| <= l1 + l2``.

        Parameters
        ----------
        target : array-like of shape (..., k)
            Targets in the task space's coordinates.
        task_space : str
            A task-space name.
        margin : float, default=0.0
            Required distance from the outer boundary (metres).

        Returns
        -------
        reachable : ndarray of bool, of shape (...)
        """
        rows = self.task_rows(task_space)
        target = np.asarray(target, dtype=np.float64)
        if target.ndim == 0 or target.shape[-1] != len(rows):
            raise ValueError(
                f"target must be of shape (..., {len(rows)}) for task space "
                f"{task_space!r}, got shape {target.shape}."
            )
        l1, l2, l3 = self.link_lengths
        reach = l1 + l2 + l3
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
            return np.abs(values["x"] - l3 * np.cos(theta)) <= l1 + l2 - margin
        if task_space == "y_theta":
            return np.abs(values["y"] - l3 * np.sin(theta)) <= l1 + l2 - margin
        dist = np.hypot(
            values["x"] - l3 * np.cos(theta), values["y"] - l3 * np.sin(theta)
        )
        return (dist <= l1 + l2 - margin) & (dist >= abs(l1 - l2))

    def __repr__(self):
        return f"PlanarArm(link_lengths={self.link_lengths.tolist()!r})"


def _draw_reachable(rng, arm, task_space, n, ranges, max_rounds=1000):
    """Draw ``n`` reachable targets of ``task_space`` by rejection."""
    rows = arm.task_rows(task_space)
    targets = np.empty((n, len(rows)))
    missing = np.arange(n)
    for _ in range(max_rounds):
        draw = np.column_stack(
            [rng.uniform(lo, hi, size=len(missing)) for lo, hi in ranges]
        )
        draw = draw[:, rows]
        targets[missing] = draw
        missing = missing[~arm.is_reachable(draw, task_space)]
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
    attractor_deg=(10.0, -10.0, 10.0),
    beta=1.0,
    task_gain=1.0,
    x_range=(-1.0, 1.0),
    y_range=(0.0, 2.0),
    theta_range_deg=(0.0, 180.0),
    start_low_deg=(0.0, 90.0, 0.0),
    start_high_deg=(10.0, 100.0, 10.0),
    dt=0.02,
    noise=0.0,
    random_state=None,
    return_X_y=False,
    as_frame=False,
):
    """Generate the paper's planar three-link arm data (section IV-B).

    In each task space ``n_trajectories`` trajectories of ``n_steps`` samples
    are simulated at ``1 / dt`` Hz. Each starts from
    ``q ~ U[start_low_deg, start_high_deg]`` and tracks a reachable target
    ``r*`` (the task space's coordinates of ``(x*, y*, theta*)``, drawn from
    ``x_range``, ``y_range``, ``theta_range_deg``) with::

        b = task_gain (r* - r(q)),
        u = J^+ b + (I - J^+ J) pi(q),   pi(q) = beta (q0 - q),
        q <- q + u dt,

    ``J`` the task space's rows of the Jacobian and ``q0 = attractor_deg``.
    States are joint angles in radians, actions joint velocities in rad/s.

    Parameters
    ----------
    n_trajectories : int, default=40
        Trajectories per task space.
    n_steps : int, default=40
        Samples per trajectory.
    task_spaces : str or sequence of str, default=("xy", "x_theta", "y_theta")
        The task spaces, one group each; see :class:`PlanarArm` for the names.
    link_lengths : array-like of shape (3,), default=(1.0, 1.0, 1.0)
        Link lengths in metres.
    attractor_deg : array-like of shape (3,), default=(10.0, -10.0, 10.0)
        The policy's rest posture ``q0``, in degrees.
    beta : float, default=1.0
        Policy gain, 1/s.
    task_gain : float, default=1.0
        ``beta_ts`` of the task command, 1/s.
    x_range, y_range : (float, float), default=(-1.0, 1.0) and (0.0, 2.0)
        Intervals of the position targets, metres.
    theta_range_deg : (float, float), default=(0.0, 180.0)
        Interval of the orientation targets, degrees.
    start_low_deg, start_high_deg : array-like of shape (3,), \
default=(0.0, 90.0, 0.0) and (10.0, 100.0, 10.0)
        Bounds of the uniform start postures, degrees.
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
        ``["q1", "q2", "q3"]`` and ``target_names`` ``["dq1", "dq2", "dq3"]``.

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
    """
    rng = check_random_state(random_state)
    n_trajectories = _check_count(n_trajectories, "n_trajectories")
    n_steps = _check_count(n_steps, "n_steps")
    arm = PlanarArm(link_lengths)
    task_spaces = _check_task_spaces(task_spaces, arm)
    attractor = np.deg2rad(_check_vector(attractor_deg, "attractor_deg", 3))
    beta = _check_scalar(beta, "beta")
    task_gain = _check_scalar(task_gain, "task_gain")
    ranges = [
        _check_interval(x_range, "x_range"),
        _check_interval(y_range, "y_range"),
        np.deg2rad(_check_interval(theta_range_deg, "theta_range_deg")),
    ]
    start_low = np.deg2rad(_check_vector(start_low_deg, "start_low_deg", 3))
    start_high = np.deg2rad(_check_vector(start_high_deg, "start_high_deg", 3))
    if np.any(start_low > start_high):
        raise ValueError("start_low_deg must not exceed start_high_deg.")
    dt = _check_scalar(dt, "dt", low=0.0, strict=True)
    noise = _check_scalar(noise, "noise", low=0.0)
    _check_flags(return_X_y, as_frame)
    policy = LinearAttractorPolicy(attractor, beta)

    starts, targets, gains = [], [], []
    for space in task_spaces:
        starts.append(rng.uniform(start_low, start_high, size=(n_trajectories, 3)))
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
    n_samples = len(data["X"])
    descr = (
        "Planar three-link arm nullspace data (Towell et al. 2010, section IV-B)\n"
        "-----------------------------------------------------------------------\n"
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
    )
    return _finish(
        data,
        feature_names=["q1", "q2", "q3"],
        target_names=["dq1", "dq2", "dq3"],
        task_spaces=task_spaces,
        plant=arm,
        policy=policy,
        descr=descr,
        params=params,
        return_X_y=return_X_y,
        as_frame=as_frame,
    )
