"""A fingertip drawing circles on a surface, seen by a motion tracker.

The human-demonstration setting of Lin, Howard & Vijayakumar (ICRA 2015): a
person slides a fingertip on a surface while drawing circles, so the only
constraint is the surface's normal. The state ``x`` is the fingertip's 3-D
position (metres), the action ``u`` its velocity (m/s). Surface ``g`` is
described by a signed distance ``phi_g(x)`` (positive on the side its normal
points to), its unit normal ``n_g(x) = grad phi_g(x)`` and a point ``p_g``
on it near which the circles are drawn; its constraint is the one row
``A = n_g(x)^T``, of shape (1, 3), with no task command (``b = 0``), so::

    u = N(x) pi(x),   N = I - n n^T.

Two surfaces are modelled:

- ``"plane"``: the plane through ``p`` with unit normal ``a``,
  ``phi(x) = a . (x - p)`` and the constant normal ``n = a``;
- ``"curve"``: the sphere of radius ``R`` (``curvature_radius``) with centre
  ``c = p - R a``, ``phi(x) = |x - c| - R`` and ``n(x) = (x - c) / |x - c|``,
  a smooth normal field also off the surface (everywhere but at ``c``), so
  that ``p`` is the sphere's "top" along its axis ``a``.

The axis ``a`` of each surface is tilted from vertical (``+z``) in a random
direction, and the point ``p`` placed at random, so every data set (and
every group of one) has its own surface.
"""

import numbers

import numpy as np
from sklearn.utils import check_random_state

from ._base import (
    _check_count,
    _check_flags,
    _check_interval,
    _check_scalar,
    _check_vector,
    _finish,
    _Plant,
)
from ._policies import _Policy

SURFACES = ("plane", "curve")


def _check_surface(surface):
    if not isinstance(surface, str) or surface not in SURFACES:
        raise ValueError(
            f"Unknown surface {surface!r}; valid surfaces are "
            + ", ".join(repr(s) for s in SURFACES)
            + "."
        )
    return surface


def _check_rows(value, name, n_rows=None):
    array = np.asarray(value, dtype=np.float64)
    if array.ndim == 1:
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] != 3 or array.shape[0] == 0:
        raise ValueError(
            f"{name} must be of shape (n_surfaces, 3), got shape {array.shape}."
        )
    if n_rows is not None and array.shape[0] != n_rows:
        raise ValueError(
            f"{name} must have one row per surface ({n_rows}), got {array.shape[0]}."
        )
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite.")
    return array


class DrawingSurface(_Plant):
    """A point (fingertip) constrained to slide on one or more surfaces.

    Task space ``g`` (an int, ``0 .. n_surfaces - 1``) is surface ``g``: its
    coordinate is the signed distance ``phi_g(x)`` to the surface and its
    constraint matrix the unit normal row ``A = n_g(x)^T`` (the gradient of
    ``phi_g``). See the module notes for the two surfaces.

    Parameters
    ----------
    axes : array-like of shape (n_surfaces, 3)
        Plane normals, or the sphere's normal at ``points`` (its axis);
        normalised to unit length.
    points : array-like of shape (n_surfaces, 3)
        A point ``p_g`` on each surface, near which the circles are drawn.
    surface : {"plane", "curve"}, default="plane"
        Planes, or spheres of radius ``curvature_radius`` through ``points``
        with centres ``points - curvature_radius * axes``.
    curvature_radius : float, default=0.15
        Radius ``R`` of the spheres in metres (unused for planes).

    Attributes
    ----------
    axes, points : ndarray of shape (n_surfaces, 3)
        The unit axes ``a_g`` and the points ``p_g``.
    centers : ndarray of shape (n_surfaces, 3) or None
        The spheres' centres ``p_g - R a_g``; None for planes.
    n_surfaces : int
    n_joints : int
        State dimension, 3.
    dt : float
        Default time step of :func:`~sklearn_nullspace.control.rollout`,
        0.02 s (a 50 Hz tracker).
    coordinate_names : list of str
        ``["d0", "d1", ...]``, the signed distances of
        :meth:`forward_kinematics`.

    Examples
    --------
    >>> from sklearn_nullspace.datasets import DrawingSurface
    >>> ball = DrawingSurface([[0, 0, 1]], [[0, 0, 0]], surface="curve",
    ...                       curvature_radius=0.1)
    >>> ball.normal([[0.1, 0.0, -0.1]])
    array([[1., 0., 0.]])
    >>> ball.task_position([[0.0, 0.0, 0.05]], 0).round(6)
    array([[0.05]])
    """

    n_joints = 3
    dt = 0.02

    def __init__(self, axes, points, *, surface="plane", curvature_radius=0.15):
        axes = _check_rows(axes, "axes")
        norms = np.linalg.norm(axes, axis=1)
        if np.any(norms == 0):
            raise ValueError("axes must have non-zero rows.")
        self.axes = axes / norms[:, None]
        self.points = _check_rows(points, "points", len(axes))
        self.surface = _check_surface(surface)
        self.curvature_radius = _check_scalar(
            curvature_radius, "curvature_radius", low=0.0, strict=True
        )
        if surface == "curve":
            self.centers = self.points - self.curvature_radius * self.axes
        else:
            self.centers = None
        self.n_surfaces = len(self.axes)
        self._task_rows = {g: [g] for g in range(self.n_surfaces)}
        self.coordinate_names = [f"d{g}" for g in range(self.n_surfaces)]

    def _check_surface_index(self, surface):
        if (
            isinstance(surface, bool)
            or not isinstance(surface, numbers.Integral)
            or not 0 <= surface < self.n_surfaces
        ):
            raise ValueError(
                f"surface must be an int in [0, {self.n_surfaces - 1}], "
                f"got {surface!r}."
            )
        return int(surface)

    def signed_distance(self, x, surface=0):
        """Signed distance ``phi(x)`` to a surface, of shape (...)."""
        x = self._check_q(x)
        g = self._check_surface_index(surface)
        if self.centers is None:
            return (x - self.points[g]) @ self.axes[g]
        return np.linalg.norm(x - self.centers[g], axis=-1) - self.curvature_radius

    def normal(self, x, surface=0):
        """Unit normal ``n(x) = grad phi(x)`` of a surface, of shape (..., 3)."""
        x = self._check_q(x)
        g = self._check_surface_index(surface)
        if self.centers is None:
            return np.broadcast_to(self.axes[g], x.shape).copy()
        offset = x - self.centers[g]
        return offset / np.linalg.norm(offset, axis=-1, keepdims=True)

    def project(self, x, surface=0):
        """The closest point of a surface, of shape (..., 3)."""
        x = self._check_q(x)
        return x - self.signed_distance(x, surface)[..., None] * self.normal(x, surface)

    def forward_kinematics(self, x):
        """Signed distances to all surfaces, of shape (..., n_surfaces)."""
        return np.stack(
            [self.signed_distance(x, g) for g in range(self.n_surfaces)], axis=-1
        )

    def jacobian(self, x):
        """Unit normals of all surfaces, of shape (..., n_surfaces, 3)."""
        return np.stack([self.normal(x, g) for g in range(self.n_surfaces)], axis=-2)

    def __repr__(self):
        curvature = (
            f", curvature_radius={self.curvature_radius!r}"
            if self.surface == "curve"
            else ""
        )
        return (
            f"DrawingSurface(axes={np.round(self.axes, 4).tolist()!r}, "
            f"points={np.round(self.points, 4).tolist()!r}, "
            f"surface={self.surface!r}{curvature})"
        )


def _circle_field(X, center, axis, direction, omega, radius, radial_gain):
    """The turning and attracting terms of :class:`CircleDrawingPolicy`.

    ``center``, ``axis`` (unit) and ``direction`` broadcast over the leading
    axes of ``X`` (e.g. one row per trajectory).
    """
    offset = X - center
    w = offset - np.sum(offset * axis, axis=-1, keepdims=True) * axis
    attract = radial_gain * (1 - np.sum(w**2, axis=-1, keepdims=True) / radius**2)
    turn = np.asarray(direction, dtype=np.float64)[..., None] * np.cross(axis, w)
    return omega * (turn + attract * w)


class CircleDrawingPolicy(_Policy):
    """Draw circles about a point ``p`` of a surface, pressing into the surface.

    With ``a = n(p)`` the surface's normal at the circle's centre,
    ``w = (x - p) - ((x - p) . a) a`` the offset from the axis line through
    ``p`` along ``a``, ``s = |w|``, and ``omega = 2 pi / period``::

        pi(x) = omega [direction a x w + gamma (1 - s^2 / radius^2) w]
                - press n(x).

    The first term turns about the axis (anticlockwise seen from the side
    ``a`` points to for ``direction=1``), the second pulls onto the circle
    ``s = radius`` (a Hopf limit cycle, contracting at rate ``2 gamma
    omega`` near it), and the third pushes the fingertip into the surface
    along its normal: the part the constraint removes. On the plane the
    cycle is the circle of ``radius`` about ``p``; on the sphere the circle
    of points at distance ``radius`` from the axis. Both are travelled at
    ``omega * radius``.

    Parameters
    ----------
    plant : DrawingSurface
        Gives the normal ``n(x)``.
    surface : int, default=0
        Which of the plant's surfaces.
    center : array-like of shape (3,), default=None
        The circle's centre ``p``, projected onto the surface; None means the
        surface's point ``plant.points[surface]``.
    radius : float, default=0.05
        Radius of the circle, metres.
    direction : {1, -1}, default=1
        1 anticlockwise about the axis, -1 clockwise.
    period : float, default=2.0
        Seconds per revolution.
    radial_gain : float, default=0.5
        ``gamma``, the attraction onto the circle.
    press : float, default=0.1
        Speed (m/s) of the push into the surface.

    Attributes
    ----------
    center, axis : ndarray of shape (3,)
        ``p`` (on the surface) and ``a = n(p)``.

    Examples
    --------
    >>> from sklearn_nullspace.datasets import CircleDrawingPolicy, DrawingSurface
    >>> table = DrawingSurface([[0, 0, 1]], [[0, 0, 0]])
    >>> policy = CircleDrawingPolicy(table, radius=0.05, period=2.0)
    >>> policy([[0.05, 0.0, 0.0]]).round(4)      # on the circle: turn and press
    array([[ 0.    ,  0.1571, -0.1   ]])
    """

    n_features = 3

    def __init__(
        self,
        plant,
        surface=0,
        *,
        center=None,
        radius=0.05,
        direction=1,
        period=2.0,
        radial_gain=0.5,
        press=0.1,
    ):
        self.plant = plant
        self.surface = plant._check_surface_index(surface)
        if center is None:
            center = plant.points[self.surface]
        center = _check_vector(center, "center", 3)
        self.center = plant.project(center, self.surface)
        self.axis = plant.normal(self.center, self.surface)
        self.radius = _check_scalar(radius, "radius", low=0.0, strict=True)
        self.direction = _check_direction(direction)
        self.period = _check_scalar(period, "period", low=0.0, strict=True)
        self.radial_gain = _check_scalar(radial_gain, "radial_gain", low=0.0)
        self.press = _check_scalar(press, "press")

    def __call__(self, X):
        X = self._check_X(X)
        cycle = _circle_field(
            X,
            self.center,
            self.axis,
            self.direction,
            2 * np.pi / self.period,
            self.radius,
            self.radial_gain,
        )
        return cycle - self.press * self.plant.normal(X, self.surface)

    def _repr_args(self):
        return {
            "surface": self.surface,
            "center": np.round(self.center, 6).tolist(),
            "radius": self.radius,
            "direction": self.direction,
            "period": self.period,
            "radial_gain": self.radial_gain,
            "press": self.press,
        }


def _check_direction(direction):
    if isinstance(direction, bool) or direction not in (1, -1):
        raise ValueError(f"direction must be 1 or -1, got {direction!r}.")
    return int(direction)


def _random_axes(rng, n, max_tilt):
    """Unit vectors uniform on the cap within ``max_tilt`` radians of +z."""
    cos_tilt = rng.uniform(np.cos(max_tilt), 1.0, size=n)
    azimuth = rng.uniform(0.0, 2 * np.pi, size=n)
    sin_tilt = np.sqrt(1 - cos_tilt**2)
    return np.column_stack(
        [sin_tilt * np.cos(azimuth), sin_tilt * np.sin(azimuth), cos_tilt]
    )


def _on_surface(plant, g, center, offset, angle):
    """Points of surface ``g`` at ``offset`` from the axis through ``center``.

    ``center`` (n, 3) lies on the surface; the points are at the polar
    ``angle`` (n,) about its normal. On the sphere they are at distance
    ``offset`` from the axis line, not along the surface.
    """
    axis = plant.normal(center, g)
    e1 = np.cross(np.eye(3)[np.argmin(np.abs(axis), axis=1)], axis)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(axis, e1)
    radial = np.cos(angle)[:, None] * e1 + np.sin(angle)[:, None] * e2
    if plant.centers is None:
        return center + offset[:, None] * radial
    R = plant.curvature_radius
    height = np.sqrt(R**2 - offset**2)
    return plant.centers[g] + height[:, None] * axis + offset[:, None] * radial


def _simulate_surface(plant, g, field, press, x0, n_steps, dt):
    """Euler-integrate ``x <- x + dt N pi`` (then project, on the sphere).

    ``field`` maps the (n, 3) positions to the policy's cycle terms, the push
    ``-press n(x)`` is added here. Returns time-major arrays: positions with
    ``n_steps + 1`` rows, the per-step quantities with ``n_steps`` rows.
    """
    n = x0.shape[0]
    P = np.empty((n_steps + 1, n, 3))
    normal = np.empty((n_steps, n, 3))
    pi = np.empty((n_steps, n, 3))
    ns = np.empty((n_steps, n, 3))
    r = np.empty((n_steps, n))
    P[0] = x0
    for t in range(n_steps):
        x = P[t]
        normal[t] = plant.normal(x, g)
        pi[t] = field(x) - press * normal[t]
        ns[t] = pi[t] - np.sum(normal[t] * pi[t], axis=-1, keepdims=True) * normal[t]
        r[t] = plant.signed_distance(x, g)
        step = x + dt * ns[t]
        P[t + 1] = step if plant.centers is None else plant.project(step, g)
    return P, normal, pi, ns, r


def make_surface_drawing(
    n_trajectories=20,
    n_steps=100,
    *,
    surface="plane",
    n_surfaces=1,
    radius=0.05,
    period=2.0,
    radial_gain=0.5,
    press=0.1,
    curvature_radius=0.15,
    max_tilt_deg=30.0,
    center_range=(-0.1, 0.1),
    center_spread=1.0,
    start_spread=0.3,
    dt=0.02,
    noise=0.01,
    glitch_rate=0.005,
    glitch_size=3.0,
    random_state=None,
    return_X_y=False,
    as_frame=False,
):
    """Generate fingertip circles drawn on a surface, as a motion tracker sees them.

    For each of ``n_surfaces`` surfaces (one group each) an axis ``a``
    tilted from vertical by up to ``max_tilt_deg`` and a point
    ``p ~ U[center_range]^3`` are drawn (see :class:`DrawingSurface`). Then
    ``n_trajectories`` trajectories of ``n_steps`` samples are simulated on
    it. Each draws circles of ``radius``, clockwise or anticlockwise (at
    random), about its own centre, a point of the surface at most
    ``center_spread * radius`` from ``p`` (uniform on that disc of the
    tangent plane, then put on the surface), under
    :class:`CircleDrawingPolicy`::

        u_t = N(x_t) pi(x_t),   N = I - n(x_t) n(x_t)^T,
        x_{t+1} = x_t + dt u_t   (then projected onto the sphere),

    starting at points of the surface at ``radius * (1 + start_spread *
    U[-1, 1])`` from the circle's axis, at uniform phases. The tracker then reports
    the ``n_steps + 1`` positions of each trajectory with Gaussian noise of
    standard deviation ``noise * radius``, and (with probability
    ``glitch_rate`` per position) a glitch that moves the position by
    ``glitch_size * radius`` in a random direction. The observed ``X`` are
    the reported positions and ``U`` their finite differences
    ``(X_{t+1} - X_t) / dt``; a glitch at position ``t`` corrupts sample
    ``t`` (its ``X`` and ``U``) and sample ``t - 1`` (its ``U``).

    Parameters
    ----------
    n_trajectories : int, default=20
        Trajectories per surface.
    n_steps : int, default=100
        Samples per trajectory (one revolution at the defaults).
    surface : {"plane", "curve"}, default="plane"
        A plane, or a sphere of radius ``curvature_radius`` (normal
        ``(x - c) / |x - c|``).
    n_surfaces : int, default=1
        Number of surfaces, each a group with its own random axis and point.
    radius : float, default=0.05
        Radius of the circles in metres.
    period : float, default=2.0
        Seconds per revolution (``period / dt`` samples per circle).
    radial_gain : float, default=0.5
        Attraction onto the circle, see :class:`CircleDrawingPolicy`.
    press : float, default=0.1
        Speed in m/s of the policy's push into the surface, the part of
        ``pi`` the constraint removes.
    curvature_radius : float, default=0.15
        Radius of the sphere in metres; it must exceed ``radius * max(1 +
        start_spread, center_spread)``. Unused for planes.
    max_tilt_deg : float, default=30.0
        Largest angle between a surface's axis and vertical, degrees in
        [0, 90]; axes are uniform on that cap of the unit sphere.
    center_range : (float, float), default=(-0.1, 0.1)
        Interval of each coordinate of the surfaces' points ``p``, metres.
    center_spread : float, default=1.0
        Largest distance of a trajectory's circle centre from ``p``, in
        multiples of ``radius``: a person does not draw every circle about
        the same point. On the sphere it makes circles cross at different
        angles, so that the local velocities span the tangent plane (see
        Notes); 0 draws every circle about ``p``.
    start_spread : float, default=0.3
        Relative spread of the start distances from the axis, in [0, 1).
    dt : float, default=0.02
        Time step in seconds (a 50 Hz tracker).
    noise : float, default=0.01
        Standard deviation of the position noise as a fraction of
        ``radius``. The velocities, finite differences of noisy positions,
        get noise of about ``sqrt(2) noise radius / dt`` per coordinate
        (at the defaults 0.035 m/s, 22 % of the drawing speed 0.157 m/s).
    glitch_rate : float, default=0.005
        Probability, in [0, 1], that a reported position is a tracking
        glitch.
    glitch_size : float, default=3.0
        Displacement of a glitch, in multiples of ``radius``.
    random_state : int, RandomState instance or None, default=None
        Seeds every random draw (axes, points, then per surface the circle
        centres, start phases, start distances and directions, then the
        noise and the glitches), taken in that order from one
        ``np.random.RandomState``.
        Pass an int for reproducible output. The noise and the glitches are
        drawn last, and in full whatever ``noise`` and ``glitch_rate`` are,
        so the same ``random_state`` gives the same trajectories for any
        ``noise`` and ``glitch_rate``, and the same noise for any
        ``glitch_rate``.
    return_X_y : bool, default=False
        If True, return ``(X, U, groups)`` instead of a Bunch.
    as_frame : bool, default=False
        If True, ``X`` and ``U`` are pandas DataFrames with named columns,
        ``groups`` a Series, and the Bunch has a ``frame`` DataFrame with
        the columns of ``X`` and ``U`` plus ``group``, ``trajectory`` and
        ``step``. The ground-truth fields stay NumPy arrays.

    Returns
    -------
    data : :class:`~sklearn.utils.Bunch`
        Dictionary-like object; ``n_samples = n_surfaces * n_trajectories *
        n_steps``, ordered by surface, then trajectory, then step. Fields:

        X : ndarray of shape (n_samples, 3)
            Observed positions (noisy, with glitches).
        U : ndarray of shape (n_samples, 3)
            Observed velocities, finite differences of the observed positions.
        groups : ndarray of shape (n_samples,) of int
            Surface index of each sample.
        trajectory : ndarray of shape (n_samples,) of int
            Globally unique trajectory id.
        step : ndarray of shape (n_samples,) of int
            Index of the sample within its trajectory.
        ts, ns, pi : ndarray of shape (n_samples, 3)
            Ground truth at the noise-free position ``x_t``: ``ts = 0``, the
            commanded velocity ``ns = N pi`` and the policy ``pi(x_t)`` of the
            sample's own trajectory (``policies[trajectory]``).
        N : ndarray of shape (n_samples, 3, 3)
            Nullspace projectors ``I - n n^T``, rank 2.
        A : ndarray of shape (n_samples, 1, 3)
            Constraint rows ``n(x_t)^T``.
        b : ndarray of shape (n_samples, 1)
            Task commands, 0.
        r, target : ndarray of shape (n_samples, 1)
            Signed distance ``phi(x_t)`` to the surface (0 up to rounding)
            and its target 0.
        normal : ndarray of shape (n_samples, 3)
            The unit normals ``n(x_t)`` (``A[:, 0]``).
        position : ndarray of shape (n_samples, 3)
            The noise-free positions ``x_t``.
        direction : ndarray of shape (n_samples,) of int
            The drawing direction of the sample's trajectory: 1
            anticlockwise about the surface's axis, -1 clockwise.
        glitch : ndarray of shape (n_samples,) of bool
            Whether a glitch corrupted the sample's ``X`` or ``U``.
        feature_names, target_names : list of str
            ``["x", "y", "z"]`` and ``["dx", "dy", "dz"]``.
        task_spaces : list of int
            The surfaces ``0 .. n_surfaces - 1``.
        plant : DrawingSurface
            The surfaces, for :func:`sklearn_nullspace.control.rollout`.
        policies : list of CircleDrawingPolicy
            The true policy of each trajectory (its surface, centre and
            direction), indexed by ``trajectory``.
        policy : CircleDrawingPolicy
            ``policies[0]``, the policy of the first trajectory. The policy
            differs between trajectories; ``pi`` holds each sample's.
        frame : DataFrame or None
            Only with ``as_frame=True``.
        DESCR : str
            Description of the data set.
        params : dict
            The arguments used, and the drawn ``axes`` and ``points``.

    (X, U, groups) : tuple
        With ``return_X_y=True``.

    See Also
    --------
    DrawingSurface : the plant, for rollouts.
    CircleDrawingPolicy : the drawing policy.
    make_toy, make_planar_arm, make_kuka_lwr : the other plants.

    Notes
    -----
    The ground truth (``ts``, ``ns``, ``pi``, ``N``, ``A``, ``b``, ``r``,
    ``normal``, ``position``) is noise-free. On the plane, without noise and
    glitches, ``U`` equals the commanded ``ns`` up to rounding. On the
    sphere every Euler step is projected back onto the surface, so
    ``ts = 0`` stays the ground truth of the commanded velocity while the
    noise-free finite differences ``U`` contain the projection's correction
    along the normal, of size ``|u|^2 dt / (2 R)`` (1 % of the speed at the
    defaults). The Euler-integrated limit cycle's radius is about 3 % larger
    than ``radius`` at the defaults (the rotation step's outward drift
    balanced by the radial attraction).

    Defaults. 100 samples per circle (a 50 Hz tracker, 2 s circles) make
    steps of 6 % of the radius, and the 1 % position noise then gives
    velocity noise of about a fifth of the speed per coordinate (the ratio
    of ``sqrt(2) noise`` to the step): noisy, as tracked fingertips are, but
    the normal is still learnt to a fraction of a degree on the plane
    (``examples/plot_surface_constraint.py`` prints the angles). Every circle
    on a sphere lies in a plane, so circles about one point
    (``center_spread=0``) are also explained by that plane, and a local
    estimate finds the circle's plane instead of the surface;
    ``center_spread`` removes that ambiguity. Glitches are gross outliers
    (their velocities are tens of times the speed): remove them
    (``glitch``) or use a robust method.

    :func:`~sklearn_nullspace.control.rollout` runs any policy on the
    plant with ``task_space=g`` and ``target=0``: the task command
    ``gain (0 - phi(x))`` holds the point on the surface. Rollouts do not
    project: on the plane a policy's motion stays on it, on the sphere
    ``gain = 1 / dt`` keeps it within about ``|u|^2 dt^2 / (2 R)`` of the
    surface (0.05 mm at the defaults; 2 mm with ``gain = 1``).

    References
    ----------
    .. [1] H.-C. Lin, M. Howard and S. Vijayakumar, "Learning null space
       projections", IEEE ICRA 2015.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_nullspace.datasets import make_surface_drawing
    >>> data = make_surface_drawing(random_state=0)
    >>> data.X.shape, data.U.shape, data.A.shape
    ((2000, 3), (2000, 3), (2000, 1, 3))
    >>> sorted(set(data.direction.tolist()))
    [-1, 1]
    >>> clean = ~data.glitch
    >>> eigenvalues, eigenvectors = np.linalg.eigh(data.U[clean].T @ data.U[clean])
    >>> bool(abs(eigenvectors[:, 0] @ data.normal[0]) > 0.99)
    True
    """
    rng = check_random_state(random_state)
    n_trajectories = _check_count(n_trajectories, "n_trajectories")
    n_steps = _check_count(n_steps, "n_steps")
    surface = _check_surface(surface)
    n_surfaces = _check_count(n_surfaces, "n_surfaces")
    radius = _check_scalar(radius, "radius", low=0.0, strict=True)
    period = _check_scalar(period, "period", low=0.0, strict=True)
    radial_gain = _check_scalar(radial_gain, "radial_gain", low=0.0)
    press = _check_scalar(press, "press")
    curvature_radius = _check_scalar(
        curvature_radius, "curvature_radius", low=0.0, strict=True
    )
    max_tilt_deg = _check_scalar(max_tilt_deg, "max_tilt_deg", low=0.0)
    if max_tilt_deg > 90:
        raise ValueError(f"max_tilt_deg must be <= 90, got {max_tilt_deg!r}.")
    center_range = _check_interval(center_range, "center_range")
    start_spread = _check_scalar(start_spread, "start_spread", low=0.0)
    if start_spread >= 1:
        raise ValueError(f"start_spread must be < 1, got {start_spread!r}.")
    center_spread = _check_scalar(center_spread, "center_spread", low=0.0)
    reach = radius * max(1 + start_spread, center_spread)
    if surface == "curve" and curvature_radius <= reach:
        raise ValueError(
            "curvature_radius must exceed radius * max(1 + start_spread, "
            f"center_spread) = {reach!r} so that every circle fits on the "
            f"sphere, got {curvature_radius!r}."
        )
    dt = _check_scalar(dt, "dt", low=0.0, strict=True)
    noise = _check_scalar(noise, "noise", low=0.0)
    glitch_rate = _check_scalar(glitch_rate, "glitch_rate", low=0.0)
    if glitch_rate > 1:
        raise ValueError(f"glitch_rate must be <= 1, got {glitch_rate!r}.")
    glitch_size = _check_scalar(glitch_size, "glitch_size", low=0.0)
    _check_flags(return_X_y, as_frame)

    axes = _random_axes(rng, n_surfaces, np.deg2rad(max_tilt_deg))
    points = rng.uniform(*center_range, size=(n_surfaces, 3))
    plant = DrawingSurface(
        axes, points, surface=surface, curvature_radius=curvature_radius
    )
    omega = 2 * np.pi / period

    parts, policies = [], []
    for g in range(n_surfaces):
        spread = center_spread * radius * np.sqrt(rng.uniform(size=n_trajectories))
        around = rng.uniform(0.0, 2 * np.pi, size=n_trajectories)
        centers = _on_surface(
            plant, g, np.tile(plant.points[g], (n_trajectories, 1)), spread, around
        )
        phase = rng.uniform(0.0, 2 * np.pi, size=n_trajectories)
        distance = radius * (1 + start_spread * rng.uniform(-1, 1, n_trajectories))
        directions = rng.choice([1, -1], size=n_trajectories)
        circle_axes = plant.normal(centers, g)
        x0 = _on_surface(plant, g, centers, distance, phase)

        def field(x, centers=centers, circle_axes=circle_axes, directions=directions):
            return _circle_field(
                x, centers, circle_axes, directions, omega, radius, radial_gain
            )

        parts.append(
            (directions, *_simulate_surface(plant, g, field, press, x0, n_steps, dt))
        )
        policies.extend(
            CircleDrawingPolicy(
                plant,
                g,
                center=center,
                radius=radius,
                direction=direction,
                period=period,
                radial_gain=radial_gain,
                press=press,
            )
            for center, direction in zip(centers, directions, strict=True)
        )

    def flat(a):
        # (n_steps, n_traj, ...) -> (n_traj * n_steps, ...), trajectory-major
        return np.swapaxes(a, 0, 1).reshape(-1, *a.shape[2:])

    P = np.concatenate([np.swapaxes(part[1], 0, 1) for part in parts])
    # the tracker: noise, then glitches, on all n_steps + 1 positions
    n_traj_total = n_surfaces * n_trajectories
    jitter = rng.standard_normal(P.shape)
    glitched = rng.uniform(size=P.shape[:2]) < glitch_rate
    kick = rng.standard_normal(P.shape)
    kick /= np.linalg.norm(kick, axis=-1, keepdims=True)
    observed = P + noise * radius * jitter
    observed += np.where(glitched[..., None], glitch_size * radius * kick, 0.0)

    normal = np.concatenate([flat(part[2]) for part in parts])
    n_samples = len(normal)
    data = {
        "X": observed[:, :-1].reshape(n_samples, 3),
        "U": (np.diff(observed, axis=1) / dt).reshape(n_samples, 3),
        "pi": np.concatenate([flat(part[3]) for part in parts]),
        "ns": np.concatenate([flat(part[4]) for part in parts]),
        "r": np.concatenate([flat(part[5]) for part in parts])[:, None],
        "groups": np.repeat(np.arange(n_surfaces), n_trajectories * n_steps),
        "trajectory": np.repeat(np.arange(n_traj_total), n_steps),
        "step": np.tile(np.arange(n_steps), n_traj_total),
    }
    data["ts"] = np.zeros((n_samples, 3))
    data["N"] = np.eye(3) - normal[:, :, None] * normal[:, None, :]
    data["A"] = normal[:, None, :].copy()
    data["b"] = np.zeros((n_samples, 1))
    data["target"] = np.zeros((n_samples, 1))
    glitch = (glitched[:, :-1] | glitched[:, 1:]).reshape(n_samples)
    direction = np.repeat(np.concatenate([part[0] for part in parts]), n_steps)

    params = dict(
        n_trajectories=n_trajectories,
        n_steps=n_steps,
        surface=surface,
        n_surfaces=n_surfaces,
        radius=radius,
        period=period,
        radial_gain=radial_gain,
        press=press,
        curvature_radius=curvature_radius,
        max_tilt_deg=max_tilt_deg,
        center_range=tuple(center_range.tolist()),
        center_spread=center_spread,
        start_spread=start_spread,
        dt=dt,
        noise=noise,
        glitch_rate=glitch_rate,
        glitch_size=glitch_size,
        random_state=random_state,
        axes=plant.axes.copy(),
        points=plant.points.copy(),
    )
    shape = (
        f"spheres of radius {curvature_radius} m" if surface == "curve" else "planes"
    )
    tilts = np.rad2deg(np.arccos(np.clip(plant.axes[:, 2], -1, 1)))
    descr = (
        "Fingertip circles drawn on a surface (after Lin et al. 2015)\n"
        "------------------------------------------------------------\n"
        f"{n_samples} samples = {n_surfaces} surfaces x {n_trajectories} "
        f"trajectories x {n_steps} steps at {1 / dt:g} Hz; state x = fingertip "
        "position (m), action u = its velocity (m/s).\n"
        f"Surfaces: {shape}, axes tilted {np.round(tilts, 1).tolist()} deg from "
        f"vertical; constraint A = n(x)^T, u = (I - n n^T) pi(x), b = 0.\n"
        f"Policy: circles of radius {radius} m, {period} s per revolution, "
        f"either direction, centres within {center_spread} x radius of the "
        f"surface's point, radial gain {radial_gain}, press {press} m/s.\n"
        f"Tracker: position noise {noise} x radius, glitches of {glitch_size} x "
        f"radius at rate {glitch_rate} ({int(glitch.sum())} samples affected); "
        "U = finite differences of the observed positions.\n"
    )
    return _finish(
        data,
        feature_names=["x", "y", "z"],
        target_names=["dx", "dy", "dz"],
        task_spaces=list(range(n_surfaces)),
        plant=plant,
        policy=policies[0],
        descr=descr,
        params=params,
        return_X_y=return_X_y,
        as_frame=as_frame,
        normal=normal,
        position=P[:, :-1].reshape(n_samples, 3),
        direction=direction,
        glitch=glitch,
        policies=policies,
    )
