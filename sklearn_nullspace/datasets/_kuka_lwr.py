"""The 7-DOF KUKA LWR-III of the paper's section IV-C.

Kinematics in standard Denavit-Hartenberg form, joint ``i`` contributing
``T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`` with ``a_i = 0``,
``d = (0.31, 0, 0.40, 0, 0.39, 0, 0.078)`` m and
``alpha = (pi/2, -pi/2, -pi/2, pi/2, pi/2, -pi/2, 0)``; the end effector is
the origin of frame 7 (the flange). Angles are in radians. At ``q = 0`` the
arm points straight up with the flange at ``(0, 0, 1.178)`` and the base's
orientation.

Task coordinates ``r = (x, y, z, theta_x, theta_y, theta_z)``. The
constraint rows ``A`` are the geometric Jacobian: the flange's linear
velocity and its angular velocity ``omega`` about the base axes. Angular
velocity is the rate of no function of the posture, so the orientation
coordinates are defined in two parts:

- at a posture (:meth:`KukaLWR.forward_kinematics`, ``task_position``),
  ``theta = log(R R_ref^T)``, the rotation vector (base frame) of the flange
  rotation ``R`` relative to its rotation ``R_ref`` at the reference
  posture. Its rate equals ``omega`` to first order in ``|theta|``
  (``d theta / dt = omega - theta x omega / 2 + O(|theta|^2)``);
- along a movement (the generators and
  :func:`~sklearn_nullspace.control.rollout`), ``theta`` starts at that value
  and then integrates the angular velocity, ``theta_{t+1} = theta_t + dt
  omega_t``: the rotation accumulated about each fixed base axis. Its rate is
  exactly the constraint row, so ``b = gain (theta* - theta)`` converges as
  ``(1 - gain dt)^t`` like a position. (Reading ``log(R R_ref^T)`` at every
  step instead couples the controlled rotation to the uncontrolled ones and
  leaves tracking errors of a few hundredths of a radian in orientation-only
  task spaces while the nullspace motion lasts.)

Task spaces are named by the controlled coordinates: the position letters,
then ``_theta`` and the rotation axes, e.g. ``"xyz"``, ``"xy_thetax"``,
``"xz_thetax"``, ``"yz_thetax"`` (the paper's four), ``"thetax"`` or
``"xyz_thetaxyz"`` (the full pose).

Task frames. By default every task space reads its coordinates in the base
frame, so its constraint matrix is a selection of the Jacobian's rows,
``A = J[rows]``. A task space may instead be expressed in a *task frame*
rotated against the base (a tilted table, a tool frame), given by the
rotation ``R`` whose columns are the task frame's axes in base coordinates
(``task_frames`` of :class:`KukaLWR` and :func:`make_kuka_lwr`). Its
coordinates and constraint rows are then::

    r = S [R^T p ; R^T theta],     A = S blkdiag(R^T, R^T) J,

with ``S`` selecting the named coordinates (``"x"`` is now the task frame's
x axis). ``R^T theta`` is the rotation vector of the flange rotation
relative to the reference, both seen from the task frame
(``log((R^T R_flange) (R^T R_ref)^T)``), and along movements it integrates
``R^T omega``, the angular velocity about the task frame's axes: the rate is
again exactly the constraint row. ``A`` is then ``Lambda J`` with
``Lambda = S blkdiag(R^T, R^T)``, a mixture of the base-frame rows rather
than a selection of them. :meth:`KukaLWR.forward_kinematics` and
:meth:`KukaLWR.jacobian` stay base-frame quantities; the frames change only
the task-space views (``task_position``, ``task_jacobian``).
"""

from collections.abc import Mapping
from itertools import combinations

import numpy as np
from scipy.spatial.transform import Rotation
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
from ._policies import JointLimitAvoidancePolicy

LWR_D = np.array([0.31, 0.0, 0.40, 0.0, 0.39, 0.0, 0.078])
LWR_ALPHA = np.array(
    [np.pi / 2, -np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, 0.0]
)

#: Default posture of :func:`make_kuka_lwr` (radians): elbow bent, the
#: flange in front of and to the right of the base, pointing down and
#: forwards, with its position and x-rotation Jacobians well conditioned.
LWR_DEFAULT_POSTURE = np.array([-0.5, -0.8, 0.3, 1.6, -0.3, -0.9, -0.5])


def _lwr_task_rows():
    rows = {}
    axes = "xyz"
    for n_pos in range(4):
        for pos in combinations(range(3), n_pos):
            for n_rot in range(4):
                for rot in combinations(range(3), n_rot):
                    if not pos and not rot:
                        continue
                    name = "".join(axes[i] for i in pos)
                    if rot:
                        name += (
                            ("_" if pos else "")
                            + "theta"
                            + "".join(axes[i] for i in rot)
                        )
                    rows[name] = [*pos, *(3 + i for i in rot)]
    return rows


#: Largest ``|R^T R - I|`` entry accepted for a task-frame rotation matrix
#: (matrices typed or read from text with six or more decimals pass).
_ROTATION_ATOL = 1e-6


def _check_rotation(value, name):
    """A rotation vector (3,) or matrix (3, 3) as a validated 3x3 matrix.

    A matrix is returned as given (after the checks), so a matrix and the
    rotation vector it was made from with ``Rotation.from_rotvec`` give
    identical task frames.
    """
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"{name} must be a rotation vector of shape (3,) or a rotation "
            f"matrix of shape (3, 3), got {value!r}."
        ) from exc
    if array.shape not in ((3,), (3, 3)):
        raise ValueError(
            f"{name} must be a rotation vector of shape (3,) or a rotation "
            f"matrix of shape (3, 3), got shape {array.shape}."
        )
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, got {value!r}.")
    if array.shape == (3,):
        return Rotation.from_rotvec(array).as_matrix()
    error = np.abs(array.T @ array - np.eye(3)).max()
    if error > _ROTATION_ATOL:
        raise ValueError(
            f"{name} is not a rotation matrix: its columns are not orthonormal "
            f"(max |R^T R - I| = {error:.3g} > {_ROTATION_ATOL})."
        )
    if np.linalg.det(array) < 0:
        raise ValueError(
            f"{name} is not a rotation matrix: its determinant is -1 (a "
            "reflection); a rotation has determinant +1."
        )
    return array.copy()


def _check_task_frames(task_frames, task_spaces):
    """None, one 3x3 matrix for all task spaces, or a dict name -> matrix."""
    if task_frames is None:
        return None
    if isinstance(task_frames, Mapping):
        frames = {}
        for space, rotation in task_frames.items():
            if not isinstance(space, str) or space not in task_spaces:
                raise ValueError(
                    f"task_frames has the key {space!r}, which is not a task "
                    "space; valid task spaces are: "
                    + ", ".join(repr(v) for v in task_spaces)
                    + "."
                )
            frames[space] = _check_rotation(rotation, f"task_frames[{space!r}]")
        return frames
    return _check_rotation(task_frames, "task_frames")


def _frames_as_lists(task_frames):
    """``task_frames`` (checked) with nested lists instead of arrays."""
    if task_frames is None:
        return None
    if isinstance(task_frames, dict):
        return {space: R.tolist() for space, R in task_frames.items()}
    return task_frames.tolist()


def random_task_frames(task_spaces, max_angle, random_state=None):
    """Draw a random task frame for each task space of the LWR.

    Each frame is a rotation about an axis drawn uniformly on the unit
    sphere by an angle drawn from ``U[0, max_angle]``, for benches of
    constraint learners on task spaces tilted against the base frame. The
    task spaces of :class:`~sklearn_nullspace.datasets.URDFArm` have the
    same names, so the frames serve :func:`make_urdf_arm` too.

    Parameters
    ----------
    task_spaces : str or sequence of str
        Task spaces of :class:`KukaLWR`, e.g. ``["xyz", "xy_thetax"]``.
    max_angle : float
        Largest rotation angle, rad, in ``[0, pi]``.
    random_state : int, RandomState instance or None, default=None
        Seeds the draws, taken per task space in order (the axis, then the
        angle) from one ``np.random.RandomState``. Pass an int for
        reproducible output.

    Returns
    -------
    task_frames : dict of str to ndarray of shape (3,)
        Rotation vectors ``angle * axis``, for ``task_frames`` of
        :class:`KukaLWR`, :func:`make_kuka_lwr`, :class:`URDFArm` or
        :func:`make_urdf_arm`.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_nullspace.datasets import random_task_frames
    >>> frames = random_task_frames(["xyz", "xy_thetax"], np.pi / 3, 0)
    >>> sorted(frames), bool(np.linalg.norm(frames["xyz"]) <= np.pi / 3)
    (['xy_thetax', 'xyz'], True)
    """
    rng = check_random_state(random_state)
    task_spaces = _check_task_spaces(task_spaces, KukaLWR())
    max_angle = _check_scalar(max_angle, "max_angle", low=0.0)
    if max_angle > np.pi:
        raise ValueError(f"max_angle must be <= pi, got {max_angle!r}.")
    frames = {}
    for space in task_spaces:
        axis = rng.standard_normal(3)
        axis /= np.linalg.norm(axis)
        frames[space] = rng.uniform(0.0, max_angle) * axis
    return frames


class _SerialArm(_Plant):
    """Task spaces on the pose of a serial arm's end frame, in task frames.

    The machinery :class:`KukaLWR` and
    :class:`~sklearn_nullspace.datasets.URDFArm` share (module notes): the
    task-space names, the orientation coordinates relative to a reference
    posture, and the task frames. Subclasses define ``n_joints``,
    ``end_effector_pose(q)`` (..., 4, 4) and ``jacobian(q)`` (..., 6, d), the
    geometric Jacobian in the base frame (linear rows, then angular), and call
    :meth:`_set_task_spaces` from ``__init__``.
    """

    coordinate_names = ["x", "y", "z", "theta_x", "theta_y", "theta_z"]
    rate_rows = (3, 4, 5)
    _task_rows = _lwr_task_rows()

    def _set_task_spaces(self, reference_posture, task_frames):
        self.reference_posture = _check_vector(
            reference_posture, "reference_posture", self.n_joints
        )
        self.task_frames = _check_task_frames(task_frames, self.task_spaces)
        self._R_ref = self.end_effector_pose(self.reference_posture)[:3, :3]

    def task_frame(self, task_space):
        """Rotation ``R`` of the task frame of ``task_space``, of shape (3, 3).

        Its columns are the task frame's axes in base coordinates; the
        identity for a task space in the base frame.
        """
        self.task_rows(task_space)
        R = self._tilt(task_space)
        return np.eye(3) if R is None else R.copy()

    def _tilt(self, task_space):
        """The frame of ``task_space``, or None for the base frame.

        An exact identity counts as the base frame, so that it reproduces
        the base-frame arithmetic (and data) bit for bit.
        """
        frames = self.task_frames
        R = frames.get(task_space) if isinstance(frames, dict) else frames
        if R is None or np.array_equal(R, np.eye(3)):
            return None
        return R

    def task_position(self, q, task_space):
        """Task-space coordinates ``r`` of ``task_space``, of shape (..., k).

        ``S [R^T p ; R^T theta]``: the end frame's (the LWR's flange's)
        position and orientation coordinates of :meth:`forward_kinematics`
        in the task frame ``R``
        (:meth:`task_frame`), restricted to the task space's coordinates.
        """
        rows = self.task_rows(task_space)
        R = self._tilt(task_space)
        r = self.forward_kinematics(q)
        if R is not None:
            # row vectors: (R^T p)^T = p^T R
            r = np.concatenate([r[..., :3] @ R, r[..., 3:] @ R], axis=-1)
        return r[..., rows]

    def task_jacobian(self, q, task_space):
        """Constraint matrix ``A`` of ``task_space``, of shape (..., k, d).

        ``S blkdiag(R^T, R^T) J``: the rows of the base-frame
        :meth:`jacobian` rotated into the task frame ``R``, restricted to
        the task space's coordinates.
        """
        rows = self.task_rows(task_space)
        R = self._tilt(task_space)
        J = self.jacobian(q)
        if R is not None:
            J = np.concatenate([R.T @ J[..., :3, :], R.T @ J[..., 3:, :]], axis=-2)
        return J[..., rows, :]

    def orientation(self, R):
        """Rotation vector ``log(R R_ref^T)`` of rotations ``R`` (..., 3, 3)."""
        R = np.asarray(R, dtype=np.float64)
        rel = R @ self._R_ref.T
        flat = rel.reshape(-1, 3, 3)
        return Rotation.from_matrix(flat).as_rotvec().reshape(R.shape[:-2] + (3,))

    def forward_kinematics(self, q):
        """End-frame coordinates ``(x, y, z, theta_x, theta_y, theta_z)``, (..., 6).

        The position of the end frame (the LWR's flange) and its orientation
        ``theta`` relative to the reference posture (:meth:`orientation`).
        In the base frame, whatever the task frames (:meth:`task_position`
        gives a task space's coordinates in its frame).
        """
        pose = self.end_effector_pose(q)
        return np.concatenate(
            [pose[..., :3, 3], self.orientation(pose[..., :3, :3])], axis=-1
        )


class KukaLWR(_SerialArm):
    """Kinematics of the 7-DOF KUKA lightweight arm (LWR-III).

    Parameters
    ----------
    reference_posture : array-like of shape (7,), default=None
        Posture whose flange rotation is the zero of the orientation
        coordinates ``theta``; None means :data:`LWR_DEFAULT_POSTURE`.
    task_frames : array-like or dict, default=None
        Frames in which the task spaces read their coordinates (see the
        module notes): None (every task space in the base frame), one
        rotation for all task spaces, or a dict from task-space name to a
        rotation (the others in the base frame). A rotation is a rotation
        vector of shape (3,) (rad) or a rotation matrix of shape (3, 3)
        whose columns are the task frame's axes in base coordinates.

    Attributes
    ----------
    n_joints : int
        7.
    dt : float
        Default time step of :func:`~sklearn_nullspace.control.rollout`, 1.0
        (the paper's unit time steps).
    d, alpha : ndarray of shape (7,)
        The DH offsets (m) and twists (rad).
    reference_posture : ndarray of shape (7,)
    task_frames : None, ndarray of shape (3, 3) or dict of str to ndarray
        The frames as rotation matrices; :meth:`task_frame` gives the frame
        of one task space.
    coordinate_names : list of str
        ``["x", "y", "z", "theta_x", "theta_y", "theta_z"]``, in the task
        frame of each task space.
    rate_rows : tuple of int
        ``(3, 4, 5)``: the orientation coordinates, integrated from the
        angular velocity along movements (see the module notes).
    task_spaces : tuple of str
        The valid task-space names (every non-empty subset of the six
        coordinates).

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_nullspace.datasets import KukaLWR
    >>> lwr = KukaLWR()
    >>> lwr.end_effector_pose(np.zeros(7))[:3, 3]
    array([0.   , 0.   , 1.178])
    >>> lwr.task_jacobian(np.zeros((5, 7)), "xy_thetax").shape
    (5, 3, 7)

    A task frame turned by 90 degrees about the base z axis (its x axis is
    the base y axis, its y axis the base -x axis):

    >>> tilted = KukaLWR(task_frames={"xyz": [0.0, 0.0, np.pi / 2]})
    >>> q = np.array([0.5, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    >>> tilted.forward_kinematics(q)[:3].round(3)  # base frame
    array([-0.365, -0.2  ,  1.072])
    >>> tilted.task_position(q, "xyz").round(3)  # task frame
    array([-0.2  ,  0.365,  1.072])
    """

    n_joints = 7
    dt = 1.0

    def __init__(self, reference_posture=None, task_frames=None):
        self.d = LWR_D.copy()
        self.alpha = LWR_ALPHA.copy()
        if reference_posture is None:
            reference_posture = LWR_DEFAULT_POSTURE
        self._set_task_spaces(reference_posture, task_frames)

    def link_frames(self, q):
        """Homogeneous transforms of frames 0 (base) to 7 (flange).

        Parameters
        ----------
        q : array-like of shape (..., 7)
            Joint angles in radians.

        Returns
        -------
        frames : ndarray of shape (..., 8, 4, 4)
        """
        q = self._check_q(q)
        ct, st = np.cos(q), np.sin(q)
        ca, sa = np.cos(self.alpha), np.sin(self.alpha)
        zero, one = np.zeros_like(ct), np.ones_like(ct)
        dh = np.stack(
            [
                np.stack([ct, -st * ca, st * sa, zero], axis=-1),
                np.stack([st, ct * ca, -ct * sa, zero], axis=-1),
                np.stack([zero, sa * one, ca * one, self.d * one], axis=-1),
                np.stack([zero, zero, zero, one], axis=-1),
            ],
            axis=-2,
        )  # (..., 7, 4, 4)
        frames = np.empty(q.shape[:-1] + (8, 4, 4))
        frames[..., 0, :, :] = np.eye(4)
        for i in range(7):
            frames[..., i + 1, :, :] = frames[..., i, :, :] @ dh[..., i, :, :]
        return frames

    def end_effector_pose(self, q):
        """Flange pose in the base frame, of shape (..., 4, 4)."""
        return self.link_frames(q)[..., -1, :, :]

    def joint_positions(self, q):
        """Origins of frames 0 to 7, of shape (..., 8, 3) (for drawing)."""
        return self.link_frames(q)[..., :3, 3]

    def jacobian(self, q):
        """Geometric Jacobian of the flange in the base frame, (..., 6, 7).

        Column ``i`` is ``(z_i x (p - o_i), z_i)`` with ``z_i``, ``o_i`` the
        axis and origin of frame ``i`` (joint ``i + 1`` turns about ``z_i``)
        and ``p`` the flange position. In the base frame, whatever the task
        frames (:meth:`task_jacobian` gives a task space's rows in its frame).
        """
        frames = self.link_frames(q)
        z = frames[..., :7, :3, 2]
        origins = frames[..., :7, :3, 3]
        p = frames[..., 7:, :3, 3]
        linear = np.cross(z, p - origins)
        return np.concatenate([linear, z], axis=-1).swapaxes(-1, -2)

    def __repr__(self):
        args = f"reference_posture={self.reference_posture.tolist()!r}"
        if self.task_frames is not None:
            args += f", task_frames={_frames_as_lists(self.task_frames)!r}"
        return f"KukaLWR({args})"


def _draw_tasks(
    rng, arm, space, n_trajectories, posture, start_spread, ranges, gain_range
):
    """Start postures, targets and gains of one task space's trajectories.

    Drawn in this order from ``rng``: starts ``posture + U[-start_spread,
    start_spread]^d``, targets (per coordinate of the task space, from
    ``ranges``, one interval per coordinate of :meth:`forward_kinematics`;
    in a tilted task frame with position coordinates all three base
    coordinates of the point first, then its orientation coordinates), gains
    ``U[gain_range]``. Returns arrays of shape (n, d), (n, k) and (n,).
    """
    rows = arm.task_rows(space)
    start = posture + rng.uniform(
        -start_spread, start_spread, size=(n_trajectories, arm.n_joints)
    )
    R = arm._tilt(space)
    if R is None or min(rows) >= 3:
        target = [rng.uniform(*ranges[i], size=n_trajectories) for i in rows]
    else:
        point = np.column_stack(
            [rng.uniform(*ranges[i], size=n_trajectories) for i in range(3)]
        )
        point = point @ R  # rows R^T p*, in the task frame
        target = [
            point[:, i] if i < 3 else rng.uniform(*ranges[i], size=n_trajectories)
            for i in rows
        ]
    gain = rng.uniform(*gain_range, size=n_trajectories)
    return start, np.column_stack(target), gain


def _describe_frames(lwr, task_spaces):
    """One DESCR line on the task frames of ``task_spaces``."""
    tilted = [space for space in task_spaces if lwr._tilt(space) is not None]
    if not tilted:
        return "Task frames: the base frame (A = J[rows])."
    parts = []
    for space in task_spaces:
        if space not in tilted:
            parts.append(f"{space} base frame")
            continue
        rotvec = Rotation.from_matrix(lwr.task_frame(space)).as_rotvec()
        angle = np.rad2deg(np.linalg.norm(rotvec))
        parts.append(f"{space} {np.round(rotvec, 4).tolist()} ({angle:.1f} deg)")
    return (
        "Task frames R (rotation vectors, rad; r = S [R^T p; R^T theta], "
        "A = S blkdiag(R^T, R^T) J): " + "; ".join(parts) + "."
    )


@_fill_doc
def make_kuka_lwr(
    n_trajectories=250,
    n_steps=40,
    *,
    p=2.0,
    alpha=0.005,
    task_spaces=("xyz", "xy_thetax", "xz_thetax", "yz_thetax"),
    posture=None,
    start_spread=0.4,
    x_range=(0.25, 0.75),
    y_range=(-0.5, 0.0),
    z_range=(0.0, 0.5),
    orientation_range=(0.0, np.pi / 3),
    gain_range=(0.0, 0.04),
    task_frames=None,
    dt=1.0,
    noise=0.0,
    random_state=None,
    return_X_y=False,
    as_frame=False,
):
    """Generate the paper's KUKA LWR-III data (section IV-C).

    In each task space ``n_trajectories`` trajectories of ``n_steps`` samples
    are simulated. Each starts from ``q ~ posture + U[-start_spread,
    start_spread]^7`` and tracks a target ``r*`` at its own speed
    ``gain ~ U[gain_range]``::

        b = gain (r* - r),
        u = J^+ b + (I - J^+ J) pi(q),   pi(q) = -alpha grad sum_i |q_i|^p,
        q <- q + u dt.

    Position targets are drawn from ``x_range``, ``y_range``, ``z_range`` (m,
    base frame); orientation targets are
    ``theta* = theta(posture) + U[orientation_range]`` with
    ``theta(posture) = 0``. Positions ``r`` are read from the posture; each
    orientation coordinate starts at ``theta(start posture)`` and then
    integrates the angular velocity about its base axis (see
    :class:`KukaLWR`). Only the task space's own coordinates are used.

    With ``task_frames``, a task space with a frame ``R`` reads its
    coordinates in that frame, ``r = S [R^T p ; R^T theta]`` with
    ``A = S blkdiag(R^T, R^T) J`` (see :class:`KukaLWR`): its position
    target is a base-frame point ``p*`` drawn from the same ranges and
    expressed in the task frame, ``R^T p*``, of which the task space's
    coordinates are kept; its orientation targets are drawn as above
    (``theta(posture) = 0`` in every frame).

    Parameters
    ----------
    n_trajectories : int, default=250
        Trajectories per task space.
    n_steps : int, default=40
        Samples per trajectory.
    p : float, default=2.0
        Exponent of the potential ``Phi = sum |q_i|^p`` (paper: 2.0, 1.8, 1.5).
    alpha : float, default=0.005
        Gain of the policy ``pi = -alpha grad Phi``, per step.
    task_spaces : str or sequence of str, \
default=("xyz", "xy_thetax", "xz_thetax", "yz_thetax")
        The task spaces, one group each; see :class:`KukaLWR` for the names.
    posture : array-like of shape (7,), default=None
        Default posture ``q0`` (rad) around which starts are drawn, also the
        zero of the orientation coordinates; None means
        :data:`LWR_DEFAULT_POSTURE`.
    start_spread : float, default=0.4
        Half-width of the uniform start distribution, rad.
    x_range, y_range, z_range : (float, float), default=(0.25, 0.75), \
(-0.5, 0.0) and (0.0, 0.5)
        Intervals of the position targets, m.
    orientation_range : (float, float), default=(0.0, pi / 3)
        Interval of the orientation targets relative to ``theta(posture)``, rad.
    gain_range : (float, float), default=(0.0, 0.04)
        Interval of the per-trajectory task gain ``beta_ts``, per step.
    task_frames : array-like or dict, default=None
        Task frames, passed to :class:`KukaLWR`: None (the base frame for
        every task space, the paper's data), one rotation for all task
        spaces, or a dict from task-space name to a rotation, each a
        rotation vector of shape (3,) or a rotation matrix of shape (3, 3)
        (columns: the task frame's axes in base coordinates). See also
        :func:`random_task_frames`. ``params`` records them as rotation
        matrices (nested lists).
    dt : float, default=1.0
        Time step (the paper's unit steps: gains are per step).
    %(noise)s
    %(random_state)s
    %(return_X_y)s
    %(as_frame)s

    Returns
    -------
    %(bunch)s

        ``groups`` are the task-space names, ``feature_names`` ``q1 .. q7``
        and ``target_names`` ``dq1 .. dq7``; the Bunch also has ``gain``, of
        shape (n_samples,), each sample's task gain.

    (X, U, groups) : tuple
        With ``return_X_y=True``.

    See Also
    --------
    KukaLWR : the plant.
    sklearn_nullspace.control.rollout : new movements under any policy.

    Notes
    -----
    Choices the paper leaves open: 250 trajectories *per task space* (10 000
    samples per space); the default posture :data:`LWR_DEFAULT_POSTURE`,
    chosen away from singularities of all four task spaces; ``alpha = 0.005``,
    which makes the mean task and nullspace speeds of the default data of the
    same size; the orientation coordinate (a rotation vector relative to the
    default posture's flange rotation); unit time steps. The random draws
    are, in order, per task space: start postures, then targets, then gains,
    then the noise. The targets are drawn per coordinate of the task space;
    in a task space with a task frame (other than the identity, which gives
    the base-frame data bit for bit) and position coordinates, all three
    base coordinates ``x*, y*, z*`` are drawn first, then its orientation
    coordinates.

    References
    ----------
    .. [1] C. Towell, M. Howard and S. Vijayakumar, "Learning nullspace
       policies", IROS 2010, section IV-C.

    Examples
    --------
    >>> from sklearn_nullspace.datasets import make_kuka_lwr
    >>> data = make_kuka_lwr(n_trajectories=10, p=1.8, random_state=0)
    >>> data.X.shape, data.A.shape, data.feature_names[:2]
    ((1600, 7), (1600, 3, 7), ['q1', 'q2'])
    """
    rng = check_random_state(random_state)
    n_trajectories = _check_count(n_trajectories, "n_trajectories")
    n_steps = _check_count(n_steps, "n_steps")
    if posture is None:
        posture = LWR_DEFAULT_POSTURE
    posture = _check_vector(posture, "posture", 7)
    lwr = KukaLWR(reference_posture=posture, task_frames=task_frames)
    task_spaces = _check_task_spaces(task_spaces, lwr)
    policy = JointLimitAvoidancePolicy(p=p, alpha=alpha)
    start_spread = _check_scalar(start_spread, "start_spread", low=0.0)
    ranges = [
        _check_interval(x_range, "x_range"),
        _check_interval(y_range, "y_range"),
        _check_interval(z_range, "z_range"),
    ]
    orientation_range = _check_interval(orientation_range, "orientation_range")
    ranges += [orientation_range] * 3
    gain_range = _check_interval(gain_range, "gain_range")
    dt = _check_scalar(dt, "dt", low=0.0, strict=True)
    noise = _check_scalar(noise, "noise", low=0.0)
    _check_flags(return_X_y, as_frame)

    starts, targets, gains = [], [], []
    for space in task_spaces:
        start, target, gain = _draw_tasks(
            rng, lwr, space, n_trajectories, posture, start_spread, ranges, gain_range
        )
        starts.append(start)
        targets.append(target)
        gains.append(gain)
    data = _simulate_groups(
        policy, lwr, task_spaces, starts, targets, gains, n_steps, dt
    )
    _add_noise(data, noise, rng)
    gain = np.repeat(np.concatenate(gains), n_steps)

    params = dict(
        n_trajectories=n_trajectories,
        n_steps=n_steps,
        p=policy.p,
        alpha=policy.alpha,
        task_spaces=tuple(task_spaces),
        posture=tuple(posture.tolist()),
        start_spread=start_spread,
        x_range=tuple(ranges[0].tolist()),
        y_range=tuple(ranges[1].tolist()),
        z_range=tuple(ranges[2].tolist()),
        orientation_range=tuple(orientation_range.tolist()),
        gain_range=tuple(gain_range.tolist()),
        task_frames=_frames_as_lists(lwr.task_frames),
        dt=dt,
        noise=noise,
        random_state=random_state,
    )
    n_samples = len(data["X"])
    descr = (
        "KUKA LWR-III nullspace data (Towell et al. 2010, section IV-C)\n"
        "--------------------------------------------------------------\n"
        f"{n_samples} samples = {len(task_spaces)} task spaces {task_spaces} x "
        f"{n_trajectories} trajectories x {n_steps} steps, dt = {dt}.\n"
        "States q (rad), actions dq (rad/step); standard DH kinematics.\n"
        f"Nullspace policy pi = -{policy.alpha} grad sum |q_i|^{policy.p}.\n"
        f"Task: b = beta_ts (r* - r), beta_ts ~ U{list(params['gain_range'])} per "
        f"trajectory; x* ~ U{list(params['x_range'])}, "
        f"y* ~ U{list(params['y_range'])}, "
        f"z* ~ U{list(params['z_range'])} m, theta* ~ theta0 + "
        f"U{[round(v, 4) for v in params['orientation_range']]} rad; "
        f"start q ~ q0 + U[-{start_spread}, {start_spread}], "
        f"q0 = {np.round(posture, 3).tolist()}; noise = {noise}.\n"
        f"{_describe_frames(lwr, task_spaces)}\n"
    )
    return _finish(
        data,
        feature_names=[f"q{i}" for i in range(1, 8)],
        target_names=[f"dq{i}" for i in range(1, 8)],
        task_spaces=task_spaces,
        plant=lwr,
        policy=policy,
        descr=descr,
        params=params,
        return_X_y=return_X_y,
        as_frame=as_frame,
        gain=gain,
    )
