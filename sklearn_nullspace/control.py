"""Redundancy resolution with a nullspace policy, and task rollouts.

A task is a constraint ``A u = b`` on the action: ``A = J(q)``, of shape
(k, d), the task-space rows of a plant's Jacobian, and ``b``, of shape (k,),
the task-space command. Among its solutions the pseudo-inverse (paper eq. 2)
picks::

    u = A^+ b + (I - A^+ A) pi(x),

the minimum-norm task command plus the part of a nullspace policy ``pi``
(the true one, a fitted estimator, or any callable) that the task leaves
free. :func:`resolve` evaluates this for a batch of states; :func:`rollout`
integrates a whole movement ``x_{t+1} = x_t + u_t dt`` towards a target
``r*`` with ``b = gain (r* - r(x_t))``, in any task space of a plant --
including task spaces absent from the training data (paper Fig. 5, Table V).

References
----------
.. [1] C. Towell, M. Howard and S. Vijayakumar, "Learning nullspace
   policies", IROS 2010, sections II and IV-B.
"""

import numbers

import numpy as np
from sklearn.utils import Bunch

from .datasets import KukaLWR, PlanarArm
from .datasets._base import _check_count, _check_scalar, _decompose, _integrate

__all__ = ["resolve", "rollout"]

_NAMED_PLANTS = {"planar_arm": PlanarArm, "kuka_lwr": KukaLWR}


def _policy_function(policy, d):
    """Wrap ``policy`` into a checked function from (n, d) states to (n, d)."""
    if policy is None:

        def evaluate(x):
            return np.zeros((x.shape[0], d))

        return evaluate
    if hasattr(policy, "predict"):
        raw = policy.predict
    elif callable(policy):
        raw = policy
    else:
        raise TypeError(
            "policy must be a callable, an object with a predict method, or "
            f"None, got {type(policy).__name__}."
        )

    def evaluate(x):
        out = np.asarray(raw(x), dtype=np.float64)
        if out.shape != (x.shape[0], d):
            raise ValueError(
                f"policy returned shape {out.shape} for {x.shape[0]} states; "
                f"expected ({x.shape[0]}, {d})."
            )
        if not np.all(np.isfinite(out)):
            raise ValueError("policy returned NaN or infinite actions.")
        return out

    return evaluate


def _as_finite(value, name):
    array = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} contains NaN or infinity.")
    return array


def resolve(policy, A, b, x, *, return_components=False):
    """Resolve redundancy: ``u = A^+ b + (I - A^+ A) pi(x)`` for a batch.

    Parameters
    ----------
    policy : callable, object with ``predict``, or None
        The nullspace policy ``pi``; ``policy(x)`` (or ``policy.predict(x)``)
        must map states of shape (n_samples, n_features) to actions of shape
        (n_samples, d). None means ``pi = 0`` (minimum-norm task command).
    A : array-like of shape (n_samples, k, d) or (k, d)
        Constraint matrices; a single (k, d) matrix applies to every sample.
    b : array-like of shape (n_samples, k) or (k,)
        Task-space commands.
    x : array-like of shape (n_samples, n_features) or (n_features,)
        States at which the policy is evaluated.
    return_components : bool, default=False
        If True, also return the task and nullspace components.

    Returns
    -------
    u : ndarray of shape (n_samples, d), or (d,) for a single state
        The resolved actions.
    ts, ns : ndarray like ``u``
        Only with ``return_components=True``: ``A^+ b`` and
        ``(I - A^+ A) pi(x)``.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_nullspace.control import resolve
    >>> A = np.array([[1.0, 0.0]])       # the task fixes the first velocity
    >>> resolve(lambda x: -x, A, [0.5], [[2.0, 3.0]])
    array([[ 0.5, -3. ]])
    """
    x = _as_finite(x, "x")
    single = x.ndim == 1
    if single:
        x = x[None, :]
    if x.ndim != 2:
        raise ValueError(
            "x must be of shape (n_samples, n_features) or (n_features,), "
            f"got shape {x.shape}."
        )
    n = x.shape[0]
    A = _as_finite(A, "A")
    if A.ndim == 2:
        A = np.broadcast_to(A, (n, *A.shape))
    if A.ndim != 3 or A.shape[0] != n:
        raise ValueError(
            f"A must be of shape ({n}, k, d) or (k, d) for {n} states, "
            f"got shape {A.shape}."
        )
    _, k, d = A.shape
    b = _as_finite(b, "b")
    if b.ndim == 1:
        b = np.broadcast_to(b, (n, *b.shape))
    if b.shape != (n, k):
        raise ValueError(
            f"b must be of shape ({n}, {k}) or ({k},) to match A, got shape {b.shape}."
        )
    pi = _policy_function(policy, d)(x)
    ts, ns, _ = _decompose(A, b, pi)
    u = ts + ns
    if single:
        u, ts, ns = u[0], ts[0], ns[0]
    if return_components:
        return u, ts, ns
    return u


def _get_plant(plant):
    if isinstance(plant, str):
        try:
            return _NAMED_PLANTS[plant]()
        except KeyError:
            raise ValueError(
                f"Unknown plant {plant!r}; valid names are "
                + ", ".join(repr(p) for p in _NAMED_PLANTS)
                + ", or pass a plant object."
            ) from None
    for attribute in ("task_position", "task_jacobian", "task_rows", "n_joints"):
        if not hasattr(plant, attribute):
            raise TypeError(
                f"plant must be a plant object (e.g. PlanarArm(), KukaLWR(), "
                f"ToySystem(...)) or a name; {type(plant).__name__} has no "
                f"{attribute!r}."
            )
    return plant


def rollout(policy, plant, task_space, target, x0, n_steps=200, *, dt=None, gain=1.0):
    """Integrate a task in a task space under a nullspace policy.

    From ``x0``, repeat for ``t = 0 .. n_steps - 1``::

        r_t = r(x_t),  A_t = J_task(x_t),  b_t = gain (r* - r_t),   (*)
        u_t = A_t^+ b_t + (I - A_t^+ A_t) pi(x_t),  x_{t+1} = x_t + u_t dt.

    (*) except the plant's ``rate_rows`` (the LWR's orientations), which
    start at ``r(x_0)`` and integrate ``r_{t+1} = r_t + dt (A_t u_t)``. This
    is how the datasets were generated, so the true policy reproduces them;
    a fitted policy shows how it would resolve redundancy in any task space,
    seen in training or not. Several trajectories run at once when
    ``x0`` is 2-D.

    Parameters
    ----------
    policy : callable, object with ``predict``, or None
        The nullspace policy, e.g. ``data.policy`` of a generator, a fitted
        estimator or a function; None means ``pi = 0``.
    plant : plant object or {"planar_arm", "kuka_lwr"}
        A :class:`~sklearn_nullspace.datasets.ToySystem`,
        :class:`~sklearn_nullspace.datasets.PlanarArm` or
        :class:`~sklearn_nullspace.datasets.KukaLWR` (or an object with the
        same ``task_position`` / ``task_jacobian`` / ``task_rows`` /
        ``n_joints`` interface); a name builds the default plant.
    task_space : str or int
        A task space of the plant, e.g. ``"xy"`` or ``"theta"``.
    target : float or array-like of shape (k,) or (n_trajectories, k)
        Task-space target ``r*`` (radians for angles).
    x0 : array-like of shape (d,) or (n_trajectories, d)
        Start state(s).
    n_steps : int, default=200
        Number of steps.
    dt : float, default=None
        Time step; None means the plant's ``dt`` (0.02 s for the planar arm,
        1 for the toy and the LWR).
    gain : float or array-like of shape (n_trajectories,), default=1.0
        Task gain ``beta_ts``.

    Returns
    -------
    result : :class:`~sklearn.utils.Bunch`
        With, for one trajectory (a leading ``n_trajectories`` axis when
        ``x0`` is 2-D):

        X : ndarray of shape (n_steps + 1, d)
            States ``x_0 .. x_{n_steps}`` (joint trajectory).
        R : ndarray of shape (n_steps + 1, k)
            Task-space trajectory ``r_t`` (for the LWR's orientation
            coordinates the integrated angular velocity, see
            :class:`~sklearn_nullspace.datasets.KukaLWR`).
        U, ts, ns, pi : ndarray of shape (n_steps, d)
            Actions and their task and nullspace components, the policy.
        N : ndarray of shape (n_steps, d, d)
        A : ndarray of shape (n_steps, k, d)
        b : ndarray of shape (n_steps, k)
        time : ndarray of shape (n_steps + 1,)
        target, task_space, plant, dt, gain
            The inputs.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_nullspace.control import rollout
    >>> from sklearn_nullspace.datasets import make_planar_arm
    >>> data = make_planar_arm(n_trajectories=2, random_state=0)
    >>> run = rollout(data.policy, data.plant, "theta", np.deg2rad(45),
    ...               np.deg2rad([90.0, 45.0, -20.0]), n_steps=400)
    >>> round(float(np.rad2deg(run.R[-1, 0])), 1)
    45.0
    """
    plant = _get_plant(plant)
    rows = plant.task_rows(task_space)
    k, d = len(rows), plant.n_joints
    n_steps = _check_count(n_steps, "n_steps")
    if dt is None:
        dt = plant.dt
    dt = _check_scalar(dt, "dt", low=0.0, strict=True)

    x0 = _as_finite(x0, "x0")
    batched = x0.ndim == 2
    x0 = np.atleast_2d(x0)
    if x0.ndim != 2 or x0.shape[1] != d:
        raise ValueError(
            f"x0 must be of shape ({d},) or (n_trajectories, {d}), "
            f"got shape {x0.shape}."
        )
    n = x0.shape[0]
    target = _as_finite(target, "target")
    if target.ndim == 0:
        target = target[None]
    if target.shape not in ((k,), (n, k)):
        raise ValueError(
            f"target must be of shape ({k},) or ({n}, {k}) for task space "
            f"{task_space!r}, got shape {target.shape}."
        )
    target = np.broadcast_to(target, (n, k))
    if isinstance(gain, numbers.Real):
        gain = _check_scalar(gain, "gain")
    gain = _as_finite(gain, "gain")
    if gain.shape not in ((), (n,)):
        raise ValueError(
            f"gain must be a float or of shape ({n},), got shape {gain.shape}."
        )
    gain = np.broadcast_to(gain, (n,))

    sim = _integrate(
        _policy_function(policy, d), plant, task_space, target, x0, n_steps, dt, gain
    )
    result = Bunch(
        time=dt * np.arange(n_steps + 1),
        target=target if batched else target[0],
        task_space=task_space,
        plant=plant,
        dt=dt,
        gain=gain if batched else float(gain[0]),
    )
    for name, value in sim.items():
        value = np.swapaxes(value, 0, 1)  # trajectory-major
        result[name] = value if batched else value[0]
    return result
