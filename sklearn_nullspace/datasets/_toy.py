"""The 2-D toy system of the paper's section IV-A.

The state ``x`` is a point of the plane and the action ``u`` its velocity.
Group ``g`` is constrained by one row ``A_g = alpha_hat_g^T`` (a unit vector):
its task coordinate is ``r = A_g x`` and the task command
``b = task_gain (r* - r)`` moves the point along ``alpha_hat_g`` towards
``r*``, while the nullspace policy acts along the perpendicular direction.
"""

import numpy as np
from sklearn.utils import check_random_state

from ._base import (
    _add_noise,
    _check_count,
    _check_flags,
    _check_interval,
    _check_scalar,
    _check_vector,
    _fill_doc,
    _finish,
    _Plant,
    _simulate_groups,
)
from ._policies import LimitCyclePolicy, LinearAttractorPolicy, SinusoidalPolicy

TOY_POLICIES = ("linear", "sinusoidal", "limit_cycle")


class ToySystem(_Plant):
    """Point in the plane under 1-D linear task constraints.

    Task space ``g`` (an int, ``0 .. n_constraints - 1``) has the coordinate
    ``r_g = c_g . x`` and the constant constraint matrix ``A = c_g^T``, ``c_g``
    being row ``g`` of :attr:`constraints`.

    Parameters
    ----------
    constraints : array-like of shape (n_constraints, 2)
        One constraint direction per row; rows are normalised to unit length.

    Attributes
    ----------
    constraints : ndarray of shape (n_constraints, 2)
        The unit constraint directions ``alpha_hat``.
    n_joints : int
        State dimension, 2.
    dt : float
        Default time step of :func:`~sklearn_nullspace.control.rollout`, 1.0.

    Examples
    --------
    >>> from sklearn_nullspace.datasets import ToySystem
    >>> toy = ToySystem([[1.0, 0.0], [1.0, 1.0]])
    >>> toy.task_position([[2.0, 3.0]], 1).round(3)
    array([[3.536]])
    """

    n_joints = 2
    dt = 1.0

    def __init__(self, constraints):
        C = np.asarray(constraints, dtype=np.float64)
        if C.ndim != 2 or C.shape[1] != 2 or C.shape[0] == 0:
            raise ValueError(
                f"constraints must be of shape (n_constraints, 2), got shape {C.shape}."
            )
        norms = np.linalg.norm(C, axis=1)
        if not np.all(np.isfinite(C)) or np.any(norms == 0):
            raise ValueError("constraints must be finite and have non-zero rows.")
        self.constraints = C / norms[:, None]
        self._task_rows = {g: [g] for g in range(len(C))}
        self.coordinate_names = [f"r{g}" for g in range(len(C))]

    def forward_kinematics(self, x):
        """Coordinates ``c_g . x`` of all task spaces, of shape (..., n_constraints)."""
        return self._check_q(x) @ self.constraints.T

    def jacobian(self, x):
        """The constant constraint rows, of shape (..., n_constraints, 2)."""
        x = self._check_q(x)
        return np.broadcast_to(
            self.constraints, x.shape[:-1] + self.constraints.shape
        ).copy()

    def __repr__(self):
        return f"ToySystem(constraints={self.constraints.tolist()!r})"


def _toy_policy(policy, beta, attractor, rho2, omega, cycle_scale):
    if callable(policy):
        return policy
    if policy == "linear":
        return LinearAttractorPolicy(_check_vector(attractor, "attractor", 2), beta)
    if policy == "sinusoidal":
        return SinusoidalPolicy(beta)
    if policy == "limit_cycle":
        return LimitCyclePolicy(rho2=rho2, omega=omega, scale=cycle_scale, beta=beta)
    raise ValueError(
        f"Unknown policy {policy!r}; valid policies are "
        + ", ".join(repr(p) for p in TOY_POLICIES)
        + ", or a callable."
    )


@_fill_doc
def make_toy(
    n_trajectories=40,
    n_steps=40,
    *,
    policy="linear",
    n_constraints=2,
    constraints=None,
    beta=0.1,
    attractor=(0.0, 0.0),
    rho2=2.0,
    omega=-2.0,
    cycle_scale=1.0,
    task_gain=0.1,
    target_range=(-2.0, 2.0),
    start_range=(-2.0, 2.0),
    dt=1.0,
    noise=0.0,
    random_state=None,
    return_X_y=False,
    as_frame=False,
):
    """Generate the paper's 2-D toy data (section IV-A).

    For each of ``n_constraints`` groups a constraint direction
    ``alpha_hat = alpha / |alpha|``, ``alpha_i ~ U[0, 1]``, is drawn; then
    ``n_trajectories`` trajectories of ``n_steps`` samples are simulated, each
    from a start ``x_0 ~ U[start_range]^2`` towards a task target
    ``r* ~ U[target_range]``::

        b = task_gain (r* - alpha_hat . x),
        u = A^+ b + (I - A^+ A) pi(x),   A = alpha_hat^T,
        x <- x + u dt.

    Each sample records ``(x_t, u_t)`` before the update. The groups are
    labelled ``0 .. n_constraints - 1``.

    Parameters
    ----------
    n_trajectories : int, default=40
        Trajectories per group.
    n_steps : int, default=40
        Samples per trajectory.
    policy : {"linear", "sinusoidal", "limit_cycle"} or callable, default="linear"
        The nullspace policy: the linear attractor ``beta (attractor - x)``,
        the gradient of ``-beta sin(x1) cos(x2)``, or the limit cycle of
        :class:`LimitCyclePolicy`; a callable maps (n, 2) states to (n, 2)
        actions (the policy parameters below are then unused).
    n_constraints : int, default=2
        Number of groups ``K``, each with its own constraint.
    constraints : array-like of shape (n_constraints, 2), default=None
        Fixed constraint directions (normalised) instead of random ones.
    beta : float, default=0.1
        Gain of the policy (all three; for the limit cycle a speed factor).
    attractor : array-like of shape (2,), default=(0.0, 0.0)
        Attractor of the linear policy.
    rho2 : float, default=2.0
        Squared radius of the limit cycle (scaled coordinates).
    omega : float, default=-2.0
        Angular velocity of the limit cycle.
    cycle_scale : float, default=1.0
        Position scale of the limit cycle: its radius is
        ``cycle_scale * sqrt(rho2) = 1.41``, inside the data range (the
        paper's 0.01 would make it far smaller than the data).
    task_gain : float, default=0.1
        ``beta_ts`` of the task command.
    target_range : (float, float), default=(-2.0, 2.0)
        Interval of the task targets ``r*``, one per trajectory.
    start_range : (float, float), default=(-2.0, 2.0)
        Interval of each coordinate of the start states.
    dt : float, default=1.0
        Euler time step (the gains are per step).
    %(noise)s
    %(random_state)s
    %(return_X_y)s
    %(as_frame)s

    Returns
    -------
    %(bunch)s

        The toy Bunch also has ``constraints``, of shape (n_constraints, 2).
        ``groups`` are ints, ``feature_names`` ``["x1", "x2"]`` and
        ``target_names`` ``["u1", "u2"]``.

    (X, U, groups) : tuple
        With ``return_X_y=True``.

    See Also
    --------
    ToySystem : the plant, for rollouts.
    make_planar_arm, make_kuka_lwr : the other plants.

    Notes
    -----
    Choices the paper leaves open: the constraint is drawn once per group (all
    trajectories of a group share it, as in the authors' toolbox; the paper's
    text draws one per trajectory), the start states are ``U[-2, 2]^2``, the
    time step is 1 and the limit cycle is rescaled (see
    :class:`LimitCyclePolicy`). The random draws are, in order: all
    constraints, then per group the start states and the targets, then the
    noise.

    References
    ----------
    .. [1] C. Towell, M. Howard and S. Vijayakumar, "Learning nullspace
       policies", IROS 2010, section IV-A.

    Examples
    --------
    >>> from sklearn_nullspace.datasets import make_toy
    >>> data = make_toy(random_state=0)
    >>> data.X.shape, data.U.shape, data.N.shape, data.A.shape
    ((3200, 2), (3200, 2), (3200, 2, 2), (3200, 1, 2))
    >>> X, U, groups = make_toy(n_trajectories=5, random_state=0, return_X_y=True)
    >>> sorted(set(groups.tolist()))
    [0, 1]
    """
    rng = check_random_state(random_state)
    n_trajectories = _check_count(n_trajectories, "n_trajectories")
    n_steps = _check_count(n_steps, "n_steps")
    n_constraints = _check_count(n_constraints, "n_constraints")
    beta = _check_scalar(beta, "beta")
    task_gain = _check_scalar(task_gain, "task_gain")
    target_range = _check_interval(target_range, "target_range")
    start_range = _check_interval(start_range, "start_range")
    dt = _check_scalar(dt, "dt", low=0.0, strict=True)
    noise = _check_scalar(noise, "noise", low=0.0)
    _check_flags(return_X_y, as_frame)
    pi = _toy_policy(policy, beta, attractor, rho2, omega, cycle_scale)

    if constraints is None:
        constraints = rng.uniform(0.0, 1.0, size=(n_constraints, 2))
    else:
        constraints = np.asarray(constraints, dtype=np.float64)
        if constraints.ndim != 2 or constraints.shape[0] != n_constraints:
            raise ValueError(
                f"constraints must be of shape (n_constraints, 2) = "
                f"({n_constraints}, 2), got shape {constraints.shape}; "
                "set n_constraints to match."
            )
    plant = ToySystem(constraints)
    groups = list(range(n_constraints))

    starts, targets, gains = [], [], []
    for _ in groups:
        starts.append(rng.uniform(*start_range, size=(n_trajectories, 2)))
        targets.append(rng.uniform(*target_range, size=(n_trajectories, 1)))
        gains.append(np.full(n_trajectories, task_gain))
    data = _simulate_groups(pi, plant, groups, starts, targets, gains, n_steps, dt)
    _add_noise(data, noise, rng)

    params = dict(
        n_trajectories=n_trajectories,
        n_steps=n_steps,
        policy=policy,
        n_constraints=n_constraints,
        constraints=plant.constraints.copy(),
        beta=beta,
        attractor=tuple(np.asarray(attractor, dtype=float).tolist()),
        rho2=rho2,
        omega=omega,
        cycle_scale=cycle_scale,
        task_gain=task_gain,
        target_range=tuple(target_range.tolist()),
        start_range=tuple(start_range.tolist()),
        dt=dt,
        noise=noise,
        random_state=random_state,
    )
    n_samples = len(data["X"])
    descr = (
        "Toy 2-D nullspace data (Towell et al. 2010, section IV-A)\n"
        "---------------------------------------------------------\n"
        f"{n_samples} samples = {n_constraints} groups x {n_trajectories} "
        f"trajectories x {n_steps} steps; state x in R^2, action u = dx/dt.\n"
        f"Nullspace policy: {pi!r}.\n"
        f"Constraints A_g = alpha_hat_g^T: {np.round(plant.constraints, 4).tolist()}.\n"
        f"Task: b = {task_gain} (r* - A x), r* ~ U{target_range.tolist()} per "
        "trajectory; "
        f"x0 ~ U{start_range.tolist()}^2; Euler steps dt = {dt}; noise = {noise}.\n"
    )
    return _finish(
        data,
        feature_names=["x1", "x2"],
        target_names=["u1", "u2"],
        task_spaces=groups,
        plant=plant,
        policy=pi,
        descr=descr,
        params=params,
        return_X_y=return_X_y,
        as_frame=as_frame,
        constraints=plant.constraints.copy(),
    )
