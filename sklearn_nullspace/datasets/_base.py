"""Machinery shared by the simulated plants: validation, the pseudo-inverse
decomposition, trajectory integration, observation noise and the Bunch.

Notation, used by every module of :mod:`sklearn_nullspace.datasets`:

- ``q`` (or ``x`` for the toy), of shape (..., d): the state, joint angles in
  radians for the arms.
- ``u`` (``dq``), of shape (..., d): the action, joint velocities.
- ``r``, of shape (..., k): the task-space coordinates of a task space.
- ``A = J_task(q)``, of shape (..., k, d): the task-space rows of the Jacobian
  (the constraint matrix of the paper's eq. 1).
- ``b = gain * (r* - r)``, of shape (..., k): the task-space command.
- ``N = I - A^+ A``: the nullspace projector; ``ts = A^+ b`` and ``ns = N pi``
  are the task and nullspace components of ``u = ts + ns`` (paper eq. 2-3).
"""

import numbers

import numpy as np
from sklearn.utils import Bunch

_DOC_SNIPPETS = {
    "random_state": """random_state : int, RandomState instance or None, default=None
        Seeds every random draw of the generator (constraints, start states,
        targets, gains, noise), all taken in a fixed order from one
        ``np.random.RandomState``. Pass an int for reproducible output.""",
    "noise": """noise : float, default=0.0
        Observation noise as a fraction of the data's scale: after the
        noise-free simulation, Gaussian noise with standard deviation
        ``noise * std`` is added to each column of ``X`` and of ``U``, ``std``
        being that column's standard deviation over the whole data set. Only
        ``X`` and ``U`` (and the frame) are noisy; the trajectories themselves
        and every ground-truth field (``ts``, ``ns``, ``pi``, ``N``, ``A``,
        ``b``, ``r``) are noise-free. The noise is drawn after everything
        else, so the same ``random_state`` gives the same underlying
        trajectories for any ``noise`` (paper Fig. 4).""",
    "return_X_y": """return_X_y : bool, default=False
        If True, return ``(X, U, groups)`` instead of a Bunch.""",
    "as_frame": """as_frame : bool, default=False
        If True, ``X`` and ``U`` are pandas DataFrames with named columns,
        ``groups`` a Series, and the Bunch has a ``frame`` DataFrame with
        the columns of ``X`` and ``U`` plus ``group``, ``trajectory`` and
        ``step``. The ground-truth fields stay NumPy arrays.""",
    "bunch": """data : :class:`~sklearn.utils.Bunch`
        Dictionary-like object; ``n_samples = n_groups * n_trajectories *
        n_steps``, ordered by group, then trajectory, then step. Fields:

        X : ndarray of shape (n_samples, d)
            Observed states ``x_t`` (possibly noisy).
        U : ndarray of shape (n_samples, d)
            Observed actions ``u_t`` (possibly noisy); ``x_{t+1} = x_t + u_t dt``
            for the noise-free data.
        groups : ndarray of shape (n_samples,)
            Task-space label of each sample.
        trajectory : ndarray of shape (n_samples,) of int
            Globally unique trajectory id (``0 .. n_groups * n_trajectories - 1``).
        step : ndarray of shape (n_samples,) of int
            Index of the sample within its trajectory (``0 .. n_steps - 1``).
        ts, ns, pi : ndarray of shape (n_samples, d)
            Ground-truth task component ``A^+ b``, nullspace component
            ``N pi`` and unconstrained policy ``pi(x)``; ``U = ts + ns``
            without noise.
        N : ndarray of shape (n_samples, d, d)
            Nullspace projectors ``I - A^+ A``.
        A : ndarray of shape (n_samples, k, d)
            Constraint matrices (task Jacobian rows). When task spaces of
            different dimension are mixed, ``k`` is the largest one and the
            rows beyond a task's own dimension are zero (this changes neither
            ``A^+ b`` nor ``N``).
        b : ndarray of shape (n_samples, k)
            Task-space commands, zero-padded like ``A``.
        r, target : ndarray of shape (n_samples, k)
            Task-space position ``r(x_t)`` and target ``r*``, zero-padded.
        feature_names, target_names : list of str
            Column names of ``X`` and ``U``.
        task_spaces : list
            The task spaces, in group order.
        plant : object
            The plant, for :func:`sklearn_nullspace.control.rollout`.
        policy : callable
            The true nullspace policy ``pi``.
        frame : DataFrame or None
            Only with ``as_frame=True``.
        DESCR : str
            Description of the data set.
        params : dict
            The arguments used.""",
}


def _fill_doc(func):
    """Substitute the shared ``%(name)s`` snippets into a docstring."""
    func.__doc__ = func.__doc__ % _DOC_SNIPPETS
    return func


# --------------------------------------------------------------- validation
def _check_count(value, name):
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be a positive int, got {value!r}.")
    if value < 1:
        raise ValueError(f"{name} must be a positive int, got {value!r}.")
    return int(value)


def _check_scalar(value, name, *, low=None, strict=False):
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a real number, got {value!r}.")
    value = float(value)
    if not np.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}.")
    if low is not None and (value <= low if strict else value < low):
        relation = ">" if strict else ">="
        raise ValueError(f"{name} must be {relation} {low}, got {value!r}.")
    return value


def _check_vector(value, name, size=None):
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an array of numbers, got {value!r}.") from exc
    if array.ndim != 1 or (size is not None and array.shape[0] != size):
        expected = f"({size},)" if size is not None else "1-D"
        raise ValueError(
            f"{name} must be of shape {expected}, got shape {array.shape}."
        )
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, got {value!r}.")
    return array


def _check_interval(value, name):
    interval = _check_vector(value, name, size=2)
    if interval[0] > interval[1]:
        raise ValueError(f"{name} must be (low, high) with low <= high, got {value!r}.")
    return interval


def _check_task_spaces(task_spaces, plant):
    """Validate a task-space name or a sequence of names for ``plant``."""
    if isinstance(task_spaces, str):
        task_spaces = [task_spaces]
    task_spaces = list(task_spaces)
    if not task_spaces:
        raise ValueError("task_spaces must name at least one task space.")
    for name in task_spaces:
        plant.task_rows(name)
    if len(set(task_spaces)) != len(task_spaces):
        raise ValueError(f"task_spaces has duplicates: {task_spaces!r}.")
    return task_spaces


def _unknown_task_space(name, valid):
    return ValueError(
        f"Unknown task space {name!r}; valid task spaces are: "
        + ", ".join(repr(v) for v in valid)
        + "."
    )


# ------------------------------------------------------------------ physics
def _decompose(A, b, pi):
    """Return ``(ts, ns, N)`` of ``u = A^+ b + (I - A^+ A) pi`` for a batch.

    ``A`` is (n, k, d), ``b`` (n, k), ``pi`` (n, d).
    """
    A_pinv = np.linalg.pinv(A)
    ts = np.einsum("nij,nj->ni", A_pinv, b)
    N = np.eye(A.shape[-1]) - A_pinv @ A
    ns = np.einsum("nij,nj->ni", N, pi)
    return ts, ns, N


def _integrate(policy, plant, task_space, target, x0, n_steps, dt, gain):
    """Euler-integrate ``x_{t+1} = x_t + u_t dt`` for a batch of trajectories.

    ``x0`` is (n, d), ``target`` (n, k), ``gain`` (n,); ``policy`` maps an
    (n, d) array to an (n, d) array. Returns time-major arrays: ``X`` and
    ``R`` with ``n_steps + 1`` rows, the others with ``n_steps`` rows.

    Task coordinates listed in the plant's ``rate_rows`` (the LWR's
    orientations, whose constraint rows are angular velocities) are not read
    from the posture but integrated, ``r_{t+1} = r_t + dt (A u)_t``, from
    their value at the start, so their rate is exactly the constraint row.
    """
    n, d = x0.shape
    rows = plant.task_rows(task_space)
    k = len(rows)
    integrated = np.isin(rows, getattr(plant, "rate_rows", ()))
    X = np.empty((n_steps + 1, n, d))
    R = np.empty((n_steps + 1, n, k))
    out = {
        name: np.empty((n_steps, *shape))
        for name, shape in [
            ("U", (n, d)),
            ("ts", (n, d)),
            ("ns", (n, d)),
            ("pi", (n, d)),
            ("N", (n, d, d)),
            ("A", (n, k, d)),
            ("b", (n, k)),
        ]
    }
    X[0] = x0
    R[0] = plant.task_position(x0, task_space)
    for t in range(n_steps):
        x = X[t]
        A = plant.task_jacobian(x, task_space)
        b = gain[:, None] * (target - R[t])
        pi = policy(x)
        ts, ns, N = _decompose(A, b, pi)
        u = ts + ns
        X[t + 1] = x + dt * u
        R[t + 1] = plant.task_position(X[t + 1], task_space)
        if integrated.any():
            rate = np.einsum("nkd,nd->nk", A[:, integrated], u)
            R[t + 1][:, integrated] = R[t][:, integrated] + dt * rate
        for name, value in zip(
            ("U", "ts", "ns", "pi", "N", "A", "b"),
            (u, ts, ns, pi, N, A, b),
            strict=True,
        ):
            out[name][t] = value
    out["X"] = X
    out["R"] = R
    return out


def _pad_rows(array, k, axis):
    """Zero-pad ``array`` along ``axis`` to length ``k``."""
    missing = k - array.shape[axis]
    if missing == 0:
        return array
    widths = [(0, 0)] * array.ndim
    widths[axis] = (0, missing)
    return np.pad(array, widths)


def _simulate_groups(policy, plant, task_spaces, starts, targets, gains, n_steps, dt):
    """Simulate every group and stack the samples group, trajectory, step major.

    ``starts``, ``targets`` and ``gains`` are lists with one entry per group.
    """
    k_max = max(len(plant.task_rows(space)) for space in task_spaces)
    n_traj = starts[0].shape[0]
    parts = []
    for g, space in enumerate(task_spaces):
        sim = _integrate(
            policy, plant, space, targets[g], starts[g], n_steps, dt, gains[g]
        )

        def flat(a):
            # (n_steps, n_traj, ...) -> (n_traj * n_steps, ...), trajectory-major
            return np.swapaxes(a, 0, 1).reshape(n_traj * n_steps, *a.shape[2:])

        part = {
            "X": flat(sim["X"][:-1]),
            "U": flat(sim["U"]),
            "ts": flat(sim["ts"]),
            "ns": flat(sim["ns"]),
            "pi": flat(sim["pi"]),
            "N": flat(sim["N"]),
            "A": _pad_rows(flat(sim["A"]), k_max, axis=1),
            "b": _pad_rows(flat(sim["b"]), k_max, axis=1),
            "r": _pad_rows(flat(sim["R"][:-1]), k_max, axis=1),
            "target": _pad_rows(np.repeat(targets[g], n_steps, axis=0), k_max, axis=1),
            "groups": np.full(n_traj * n_steps, space),
            "trajectory": np.repeat(np.arange(n_traj) + g * n_traj, n_steps),
            "step": np.tile(np.arange(n_steps), n_traj),
        }
        parts.append(part)
    return {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}


def _add_noise(data, noise, rng):
    """Add Gaussian noise of ``noise`` times each column's std to X and U."""
    if noise == 0:
        return
    for key in ("X", "U"):
        scale = data[key].std(axis=0)
        data[key] = data[key] + noise * scale * rng.standard_normal(data[key].shape)


def _finish(
    data,
    *,
    feature_names,
    target_names,
    task_spaces,
    plant,
    policy,
    descr,
    params,
    return_X_y,
    as_frame,
    **extra,
):
    """Build the Bunch (or the ``(X, U, groups)`` tuple) of a generator."""
    X, U, groups = data["X"], data["U"], data["groups"]
    frame = None
    if as_frame:
        import pandas as pd

        X = pd.DataFrame(X, columns=feature_names)
        U = pd.DataFrame(U, columns=target_names)
        groups = pd.Series(groups, name="group")
        frame = pd.concat(
            [
                X,
                U,
                groups,
                pd.Series(data["trajectory"], name="trajectory"),
                pd.Series(data["step"], name="step"),
            ],
            axis=1,
        )
    if return_X_y:
        return X, U, groups
    return Bunch(
        X=X,
        U=U,
        groups=groups,
        trajectory=data["trajectory"],
        step=data["step"],
        ts=data["ts"],
        ns=data["ns"],
        pi=data["pi"],
        N=data["N"],
        A=data["A"],
        b=data["b"],
        r=data["r"],
        target=data["target"],
        feature_names=list(feature_names),
        target_names=list(target_names),
        task_spaces=list(task_spaces),
        plant=plant,
        policy=policy,
        frame=frame,
        DESCR=descr,
        params=params,
        **extra,
    )


def _check_flags(return_X_y, as_frame):
    for name, value in (("return_X_y", return_X_y), ("as_frame", as_frame)):
        if not isinstance(value, (bool, np.bool_)):
            raise ValueError(f"{name} must be a bool, got {value!r}.")


class _Plant:
    """Common task-space interface of the plants.

    Subclasses define ``n_joints``, ``dt``, ``_task_rows`` (a dict from task
    space name to the row indices of :meth:`forward_kinematics`),
    :meth:`forward_kinematics` and :meth:`jacobian`, and may list in
    ``rate_rows`` the coordinates that movements integrate from the
    Jacobian rows instead of reading them from the posture.
    """

    rate_rows = ()

    @property
    def task_spaces(self):
        """Tuple of the valid task-space names."""
        return tuple(self._task_rows)

    def task_rows(self, task_space):
        """Row indices of ``task_space`` in :meth:`forward_kinematics`.

        Raises
        ------
        ValueError
            If ``task_space`` is not one of :attr:`task_spaces`.
        """
        try:
            return self._task_rows[task_space]
        except (KeyError, TypeError):
            raise _unknown_task_space(task_space, self.task_spaces) from None

    def task_coordinates(self, task_space):
        """Names of the coordinates of ``task_space``, e.g. ``["x", "theta"]``."""
        rows = self.task_rows(task_space)
        return [self.coordinate_names[i] for i in rows]

    def task_position(self, q, task_space):
        """Task-space coordinates ``r`` of ``task_space``, of shape (..., k)."""
        return self.forward_kinematics(q)[..., self.task_rows(task_space)]

    def task_jacobian(self, q, task_space):
        """Constraint matrix ``A`` of ``task_space``, of shape (..., k, d)."""
        return self.jacobian(q)[..., self.task_rows(task_space), :]

    def _check_q(self, q):
        q = np.asarray(q, dtype=np.float64)
        if q.ndim == 0 or q.shape[-1] != self.n_joints:
            raise ValueError(
                f"q must be of shape (..., {self.n_joints}), got shape {q.shape}."
            )
        return q
