"""Any serial arm from its URDF, as a plant with the KUKA LWR's task spaces.

:class:`URDFArm` reads a serial chain of revolute and prismatic joints from
a URDF (through :class:`~sklearn_nullspace.kinematics.FrameJacobian`, so it
needs the optional ``robots`` extra) and offers, for one frame of it (the
*end frame*: a flange, a tool, a fingertip), the task spaces of
:class:`~sklearn_nullspace.datasets.KukaLWR`: named subsets of the end
frame's coordinates ``r = (x, y, z, theta_x, theta_y, theta_z)``, in the
base frame (the URDF's root link) or in rotated task frames, with the same
definitions (see :mod:`sklearn_nullspace.datasets._kuka_lwr`):

- positions ``p`` read from the posture, constraint rows the linear rows of
  the geometric Jacobian ``J`` (pinocchio's ``LOCAL_WORLD_ALIGNED``);
- orientations ``theta = log(R R_ref^T)`` relative to the end frame's rotation
  at a reference posture, integrated from the angular velocity along
  movements (``rate_rows``), constraint rows the angular rows of ``J``;
- in a task frame ``R``: ``r = S [R^T p ; R^T theta]``,
  ``A = S blkdiag(R^T, R^T) J``.

:func:`make_urdf_arm` simulates demonstrations with the LWR's protocol
(:func:`~sklearn_nullspace.datasets.make_kuka_lwr`) and returns the same
fields. Joint states ``q`` are in the URDF's units (rad for revolute, m for
prismatic joints), actions ``u = dq`` per time step.

Joint limits. The URDF's position limits are respected by rejection: a
trajectory that leaves them at any of its states is drawn again (start,
target and gain), so every sample of the data is inside the limits, as on a
real arm, at the price of a slight bias away from movements towards the
limits. ``joint_limits="ignore"`` keeps every trajectory instead and only
counts the samples outside.
"""

import os
import warnings

import numpy as np
from sklearn.utils import check_random_state

from ..kinematics import FrameJacobian
from ._base import (
    _add_noise,
    _check_count,
    _check_flags,
    _check_interval,
    _check_scalar,
    _check_task_spaces,
    _fill_doc,
    _finish,
    _integrate,
    _simulate_groups,
)
from ._kuka_lwr import _describe_frames, _draw_tasks, _frames_as_lists, _SerialArm
from ._policies import JointLimitAvoidancePolicy

# Rounds of redrawing the trajectories that leave the joint limits before
# giving up: each round redraws only the rejected ones, so even a 10 %
# acceptance rate fills 250 trajectories in about 50 rounds.
_MAX_ROUNDS = 100
# A task Jacobian whose singular values span more than this ratio at the
# reference posture is singular there for practical purposes.
_SINGULAR_RATIO = 1e-6


class URDFArm(_SerialArm):
    """Kinematics of a serial arm read from a URDF, with task spaces on a frame.

    The same interface as :class:`KukaLWR` (``task_position``,
    ``task_jacobian``, ``forward_kinematics``, ``jacobian``, ...), so
    :func:`~sklearn_nullspace.control.rollout` and the generators use it
    alike. Needs pinocchio: ``pip install "sklearn-nullspace[robots]"``.

    Parameters
    ----------
    urdf : str or path-like
        Path of a URDF file, or its XML text (meshes are not read).
    frame : str
        The end frame whose pose the task spaces control: a link's name,
        or any frame of the model (see
        :attr:`~sklearn_nullspace.kinematics.FrameJacobian.frame_names`).
    reference_posture : array-like of shape (n_joints,), default=None
        Posture whose end-frame rotation is the zero of the orientation
        coordinates ``theta``; None means the middle of the joint limits.
    task_frames : array-like or dict, default=None
        Frames in which the task spaces read their coordinates, as for
        :class:`KukaLWR`: None (the base frame), one rotation for all task
        spaces, or a dict from task-space name to a rotation (a rotation
        vector of shape (3,), rad, or a matrix of shape (3, 3) whose columns
        are the task frame's axes in base coordinates).

    Attributes
    ----------
    urdf, frame
        As given.
    kinematics : :class:`~sklearn_nullspace.kinematics.FrameJacobian`
        The end frame's kinematics (world-aligned rows).
    n_joints : int
        Number of joints ``d``.
    joint_names : list of str
        The URDF's joint names, in the order of the state's columns.
    lower_limits, upper_limits : ndarray of shape (n_joints,)
        Joint position limits from the URDF.
    dt : float
        Default time step of :func:`~sklearn_nullspace.control.rollout`, 1.0.
    reference_posture : ndarray of shape (n_joints,)
    task_frames : None, ndarray of shape (3, 3) or dict of str to ndarray
        The frames as rotation matrices (:meth:`task_frame`).
    coordinate_names : list of str
        ``["x", "y", "z", "theta_x", "theta_y", "theta_z"]``.
    rate_rows : tuple of int
        ``(3, 4, 5)``: the orientation coordinates, integrated along
        movements.
    task_spaces : tuple of str
        The valid task-space names, those of :class:`KukaLWR`.

    See Also
    --------
    make_urdf_arm : demonstrations of this arm.
    KukaLWR : the paper's 7-DOF arm, from its DH table.

    Examples
    --------
    >>> import os
    >>> import numpy as np
    >>> import pybullet_data
    >>> from sklearn_nullspace.datasets import URDFArm
    >>> urdf = os.path.join(pybullet_data.getDataPath(), "kuka_iiwa/model.urdf")
    >>> arm = URDFArm(urdf, "lbr_iiwa_link_7")
    >>> arm.n_joints, arm.joint_names[0]
    (7, 'lbr_iiwa_joint_1')
    >>> arm.task_jacobian(np.zeros((5, 7)), "xy_thetax").shape
    (5, 3, 7)
    """

    dt = 1.0

    def __init__(self, urdf, frame, *, reference_posture=None, task_frames=None):
        self.urdf = urdf
        self.frame = frame
        self.kinematics = FrameJacobian(urdf, frame, reference="world")
        self.n_joints = self.kinematics.n_joints
        self.joint_names = self.kinematics.joint_names
        self.lower_limits = self.kinematics.lower_limits
        self.upper_limits = self.kinematics.upper_limits
        if reference_posture is None:
            reference_posture = 0.5 * (self.lower_limits + self.upper_limits)
        self._set_task_spaces(reference_posture, task_frames)

    def end_effector_pose(self, q):
        """End-frame pose in the base frame, of shape (..., 4, 4)."""
        position, rotation = self.kinematics.frame_pose(q)
        pose = np.zeros(position.shape[:-1] + (4, 4))
        pose[..., :3, :3] = rotation
        pose[..., :3, 3] = position
        pose[..., 3, 3] = 1.0
        return pose

    def jacobian(self, q):
        """Geometric Jacobian of the end frame in the base frame, (..., 6, d).

        Linear rows (the velocity of the frame's origin), then angular rows,
        along the base axes; in the base frame whatever the task frames
        (:meth:`task_jacobian` gives a task space's rows in its frame).
        """
        return self.kinematics(q)

    def joint_positions(self, q):
        """The base origin, every joint's origin and the end frame's origin.

        Of shape (..., n_joints + 2, 3), for drawing the arm as a chain.
        """
        origins = self.kinematics.joint_origins(q)
        end = self.kinematics.frame_pose(q)[0][..., None, :]
        base = np.zeros_like(end)
        return np.concatenate([base, origins, end], axis=-2)

    def within_limits(self, q):
        """Whether every joint of each state is inside its limits, (...,)."""
        q = self._check_q(q)
        return np.all((q >= self.lower_limits) & (q <= self.upper_limits), axis=-1)

    def __repr__(self):
        args = f"{self.kinematics._urdf_label()}, {self.frame!r}"
        args += f", reference_posture={self.reference_posture.tolist()!r}"
        if self.task_frames is not None:
            args += f", task_frames={_frames_as_lists(self.task_frames)!r}"
        return f"URDFArm({args})"


def _check_policy(policy, arm):
    """The policy and a plain function of it, checked once at the posture."""
    if policy is None:
        policy = JointLimitAvoidancePolicy(p=2.0, alpha=0.005)
    if callable(policy):
        function = policy
    elif callable(getattr(policy, "predict", None)):
        function = policy.predict
    else:
        raise ValueError(
            "policy must be a callable mapping states (n, d) to actions (n, d) "
            f"or an object with a predict method, got {type(policy).__name__}."
        )
    probe = np.asarray(function(arm.reference_posture[None]), dtype=np.float64)
    if probe.shape != (1, arm.n_joints) or not np.all(np.isfinite(probe)):
        raise ValueError(
            f"policy must map states of shape (n, {arm.n_joints}) to finite "
            f"actions of shape (n, {arm.n_joints}); it returned shape "
            f"{probe.shape} for one state."
        )
    return policy, function


def _warn_if_singular(arm, task_spaces):
    singular = []
    for space in task_spaces:
        A = arm.task_jacobian(arm.reference_posture, space)
        s = np.linalg.svd(A, compute_uv=False)
        if s[-1] <= _SINGULAR_RATIO * s[0]:
            singular.append(space)
    if singular:
        warnings.warn(
            f"The task spaces {singular} are singular at the reference posture "
            f"{np.round(arm.reference_posture, 3).tolist()} (a task Jacobian loses "
            "rank), and the demonstrations start around it; pass a bent "
            "reference_posture.",
            UserWarning,
            stacklevel=3,
        )


def _outside(X, arm):
    """Trajectories (columns of a time-major (T, n, d) array) leaving the limits."""
    below = X < arm.lower_limits
    above = X > arm.upper_limits
    return np.any(below | above, axis=(0, 2))


@_fill_doc
def make_urdf_arm(
    urdf,
    frame,
    *,
    task_spaces=("xyz", "xy_thetax", "xz_thetax", "yz_thetax"),
    task_frames=None,
    policy=None,
    n_trajectories=250,
    n_steps=40,
    reference_posture=None,
    start_spread=0.4,
    position_range=(-0.25, 0.25),
    orientation_range=(0.0, np.pi / 3),
    gain_range=(0.0, 0.04),
    joint_limits="reject",
    dt=1.0,
    noise=0.0,
    random_state=None,
    return_X_y=False,
    as_frame=False,
):
    """Generate demonstrations of any serial arm given by its URDF.

    The protocol of :func:`make_kuka_lwr` on the arm of :class:`URDFArm`: in
    each task space ``n_trajectories`` trajectories of ``n_steps`` samples.
    Each starts from ``q ~ q0 + U[-start_spread, start_spread]^d`` and tracks
    a target ``r*`` at its own speed ``gain ~ U[gain_range]``::

        b = gain (r* - r),
        u = A^+ b + (I - A^+ A) pi(q),   q <- q + u dt,

    with ``A`` the task space's rows of the end frame's geometric Jacobian.
    Position targets are the end frame's position at the reference posture
    ``q0`` plus ``U[position_range]`` along each base axis (a point drawn in
    the base frame, expressed in the task frame where there is one);
    orientation targets are ``theta* ~ U[orientation_range]``, relative to the
    end frame's rotation at ``q0``. Needs pinocchio: ``pip install
    "sklearn-nullspace[robots]"``.

    Parameters
    ----------
    urdf : str or path-like
        Path of a URDF file, or its XML text: a serial chain of revolute and
        prismatic joints.
    frame : str
        The end frame of the task spaces (a link's or a frame's name).
    task_spaces : str or sequence of str, \
default=("xyz", "xy_thetax", "xz_thetax", "yz_thetax")
        The task spaces, one group each; the names of :class:`KukaLWR`.
    task_frames : array-like or dict, default=None
        Task frames, as for :func:`make_kuka_lwr`: None (the base frame),
        one rotation for all task spaces, or a dict from task-space name to
        a rotation vector (3,) or matrix (3, 3). See also
        :func:`random_task_frames`.
    policy : callable or None, default=None
        The nullspace policy ``pi``: maps states (n, d) to actions (n, d)
        per time step (an object with ``predict`` works too). None means
        ``JointLimitAvoidancePolicy(p=2.0, alpha=0.005)``, the LWR's, which
        pulls every joint towards 0 (the middle of symmetric limits); for
        limits around another centre ``c``, pass e.g.
        ``LinearAttractorPolicy(c, beta=0.01)``.
    n_trajectories : int, default=250
        Trajectories per task space.
    n_steps : int, default=40
        Samples per trajectory.
    reference_posture : array-like of shape (d,), default=None
        Posture ``q0`` around which starts are drawn, also the zero of the
        orientation coordinates and the centre of the position targets;
        None means the middle of the joint limits. A stretched posture is
        singular for position tasks, with a ``UserWarning``: pass a bent one.
    start_spread : float, default=0.4
        Half-width of the uniform start distribution, in joint units.
    position_range : (float, float), default=(-0.25, 0.25)
        Interval of the position targets relative to the end frame's
        position at ``q0``, per base axis, m.
    orientation_range : (float, float), default=(0.0, pi / 3)
        Interval of the orientation targets relative to ``theta(q0) = 0``, rad.
    gain_range : (float, float), default=(0.0, 0.04)
        Interval of the per-trajectory task gain ``beta_ts``, per step.
    joint_limits : {"reject", "ignore"}, default="reject"
        ``"reject"``: a trajectory whose states leave the URDF's joint limits
        anywhere (its start included) is drawn again (start, target and gain)
        until all are inside, so every sample respects the limits;
        ``n_redrawn`` counts the redraws. ``"ignore"``: keep every
        trajectory; ``n_outside_limits`` counts the samples outside.
    dt : float, default=1.0
        Time step (gains are per step).
    %(noise)s
    %(random_state)s
    %(return_X_y)s
    %(as_frame)s

    Returns
    -------
    %(bunch)s

        ``groups`` are the task-space names, ``feature_names`` ``q1 .. qd``
        and ``target_names`` ``dq1 .. dqd`` (as for :func:`make_kuka_lwr`);
        the Bunch also has ``gain`` (n_samples,), each sample's task gain,
        ``joint_names``, the URDF's names of ``q1 .. qd``, ``n_redrawn``, the
        number of trajectories drawn again because they left the joint
        limits, and ``n_outside_limits``, the number of samples of ``X``
        outside them (0 with ``joint_limits="reject"``).

    (X, U, groups) : tuple
        With ``return_X_y=True``.

    Raises
    ------
    ValueError
        For bad arguments, a reference posture outside the joint limits, or
        when the trajectories keep leaving the limits (after 100 rounds of
        redrawing); see also :class:`~sklearn_nullspace.kinematics.FrameJacobian`.

    See Also
    --------
    URDFArm : the plant.
    make_kuka_lwr : the paper's arm, from its DH table.
    sklearn_nullspace.control.rollout : new movements under any policy.

    Notes
    -----
    The random draws are, in order, per task space: the start postures,
    targets and gains of all its trajectories (as for
    :func:`make_kuka_lwr`), then, for each round of redrawing, those of the
    rejected trajectories; the noise is drawn last.

    Examples
    --------
    >>> import os
    >>> import pybullet_data
    >>> from sklearn_nullspace.datasets import make_urdf_arm
    >>> urdf = os.path.join(pybullet_data.getDataPath(), "kuka_iiwa/model.urdf")
    >>> data = make_urdf_arm(
    ...     urdf, "lbr_iiwa_link_7", n_trajectories=5, n_steps=10,
    ...     reference_posture=[-0.5, -0.8, 0.3, 1.6, -0.3, -0.9, -0.5],
    ...     random_state=0,
    ... )
    >>> data.X.shape, data.A.shape, data.n_outside_limits
    ((200, 7), (200, 3, 7), 0)
    """
    rng = check_random_state(random_state)
    n_trajectories = _check_count(n_trajectories, "n_trajectories")
    n_steps = _check_count(n_steps, "n_steps")
    if joint_limits not in ("reject", "ignore"):
        raise ValueError(
            f"joint_limits must be 'reject' or 'ignore', got {joint_limits!r}."
        )
    arm = URDFArm(
        urdf, frame, reference_posture=reference_posture, task_frames=task_frames
    )
    posture = arm.reference_posture
    task_spaces = _check_task_spaces(task_spaces, arm)
    if joint_limits == "reject":
        locked = [
            name
            for name, low, high in zip(
                arm.joint_names, arm.lower_limits, arm.upper_limits, strict=True
            )
            if not low < high
        ]
        if locked:
            raise ValueError(
                "joint_limits='reject' needs lower < upper for every joint; the "
                f"URDF's limits do not allow motion of {locked} (a <limit> "
                "without lower and upper means 0 and 0). Fix the URDF or pass "
                "joint_limits='ignore'."
            )
        if not arm.within_limits(posture):
            raise ValueError(
                f"reference_posture {posture.tolist()} is outside the joint limits "
                f"[{arm.lower_limits.tolist()}, {arm.upper_limits.tolist()}]."
            )
    policy, function = _check_policy(policy, arm)
    start_spread = _check_scalar(start_spread, "start_spread", low=0.0)
    position_range = _check_interval(position_range, "position_range")
    orientation_range = _check_interval(orientation_range, "orientation_range")
    gain_range = _check_interval(gain_range, "gain_range")
    dt = _check_scalar(dt, "dt", low=0.0, strict=True)
    noise = _check_scalar(noise, "noise", low=0.0)
    _check_flags(return_X_y, as_frame)
    _warn_if_singular(arm, task_spaces)

    centre = arm.kinematics.frame_pose(posture)[0]
    ranges = [centre[i] + position_range for i in range(3)]
    ranges += [orientation_range] * 3
    starts, targets, gains = [], [], []
    n_redrawn = 0
    for space in task_spaces:
        draw = (posture, start_spread, ranges, gain_range)
        start, target, gain = _draw_tasks(rng, arm, space, n_trajectories, *draw)
        pending = np.arange(n_trajectories if joint_limits == "reject" else 0)
        for round_ in range(_MAX_ROUNDS + 1):
            if pending.size == 0:
                break
            sim = _integrate(
                function,
                arm,
                space,
                target[pending],
                start[pending],
                n_steps,
                dt,
                gain[pending],
            )
            pending = pending[_outside(sim["X"], arm)]
            if pending.size and round_ == _MAX_ROUNDS:
                raise ValueError(
                    f"After {_MAX_ROUNDS} rounds of redrawing, {pending.size} of "
                    f"{n_trajectories} trajectories of task space {space!r} still "
                    "leave the joint limits. Reduce start_spread, n_steps or "
                    "the policy's gain, move reference_posture away from the "
                    "limits, or pass joint_limits='ignore'."
                )
            if pending.size:
                n_redrawn += pending.size
                redraw = _draw_tasks(rng, arm, space, pending.size, *draw)
                start[pending], target[pending], gain[pending] = redraw
        starts.append(start)
        targets.append(target)
        gains.append(gain)
    data = _simulate_groups(
        function, arm, task_spaces, starts, targets, gains, n_steps, dt
    )
    n_outside = int(np.sum(~arm.within_limits(data["X"])))
    _add_noise(data, noise, rng)
    gain = np.repeat(np.concatenate(gains), n_steps)

    params = dict(
        urdf=urdf if isinstance(urdf, str) else os.fspath(urdf),
        frame=frame,
        task_spaces=tuple(task_spaces),
        task_frames=_frames_as_lists(arm.task_frames),
        policy=repr(policy),
        n_trajectories=n_trajectories,
        n_steps=n_steps,
        reference_posture=tuple(posture.tolist()),
        start_spread=start_spread,
        position_range=tuple(position_range.tolist()),
        orientation_range=tuple(orientation_range.tolist()),
        gain_range=tuple(gain_range.tolist()),
        joint_limits=joint_limits,
        dt=dt,
        noise=noise,
        random_state=random_state,
    )
    n_samples = len(data["X"])
    d = arm.n_joints
    descr = (
        f"Serial arm from the URDF {arm.kinematics._urdf_label()}, end frame "
        f"{frame!r}\n"
        "----------------------------------------------------------------\n"
        f"{n_samples} samples = {len(task_spaces)} task spaces {task_spaces} x "
        f"{n_trajectories} trajectories x {n_steps} steps, dt = {dt}.\n"
        f"States q1 .. q{d} = joints {arm.joint_names} (rad or m), actions dq "
        "per step; kinematics by pinocchio.\n"
        f"Nullspace policy pi = {policy!r}.\n"
        f"Task: b = beta_ts (r* - r), beta_ts ~ U{list(params['gain_range'])} "
        f"per trajectory; p* ~ p(q0) + U{list(params['position_range'])}^3 m, "
        f"p(q0) = {np.round(centre, 4).tolist()}; theta* ~ "
        f"U{[round(v, 4) for v in params['orientation_range']]} rad; start q ~ "
        f"q0 + U[-{start_spread}, {start_spread}], "
        f"q0 = {np.round(posture, 3).tolist()}; noise = {noise}.\n"
        f"Joint limits ({joint_limits}): {n_redrawn} trajectories redrawn, "
        f"{n_outside} samples outside.\n"
        f"{_describe_frames(arm, task_spaces)}\n"
    )
    return _finish(
        data,
        feature_names=[f"q{i}" for i in range(1, d + 1)],
        target_names=[f"dq{i}" for i in range(1, d + 1)],
        task_spaces=task_spaces,
        plant=arm,
        policy=policy,
        descr=descr,
        params=params,
        return_X_y=return_X_y,
        as_frame=as_frame,
        gain=gain,
        joint_names=list(arm.joint_names),
        n_redrawn=n_redrawn,
        n_outside_limits=n_outside,
    )
