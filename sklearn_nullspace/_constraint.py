"""Learning the task constraint ``A(x)`` from motion (the toolbox's first pillar).

The paper never learns ``A``; the authors' CCL toolbox does (Lin, Howard &
Vijayakumar, ICRA 2015), and so does this module. A group's constraint is
modelled as

    A(x) = Lambda(x) Phi(x),    Lambda(x) = sum_k psi_k(x) Theta_k,

with ``Phi(x)`` (r x d) candidate rows (the identity for a constant
constraint, a robot's geometric Jacobian when the task is some combination
of its end-effector coordinates) and ``psi_k`` scalar features of the state
(the constant 1, or normalised RBFs for a constraint that changes with the
state, such as the normal of a curved surface). Only the row space of ``A``
matters: ``N = I - A^+ A``.

Two objectives, by what the data hold:

- **Nullspace motion** ``y`` (step 1's components, or actions with no task
  part, such as a fingertip sliding on a surface): ``A(x) y = 0``, so
  minimise the energy of ``y`` in the row space, ``sum_n ||P_n y_n||^2`` with
  ``P = A^+ A`` (Lin et al. 2015). For a constant ``A`` the minimiser is the
  eigenvectors of ``sum_n (Phi y)(Phi y)^T`` with the smallest eigenvalues,
  which is also every fit's starting point.
- **Raw actions** ``u = A^+ b + N pi`` together with ``y``: the task part
  ``A^+ b`` changes from trajectory to trajectory, but ``N u = N pi`` is a
  smooth function of the state only under the true constraint. So fit ``A``
  jointly with a per-group policy model ``W f(x)``: minimise
  ``sum_n ||N_n (u_n - W f(x_n))||^2``. This uses the large task motion
  instead of step 1's small errors out of the nullspace, which is what makes
  it robust where ``y`` is tilted a few degrees into the task space (the
  7-DOF arm, ``docs/constraints.md``).

Both are solved by Levenberg-Marquardt on ``Theta`` (and ``W``) with the
analytic derivative of the projector (``dP y = N dA^T G^-1 A y + A^+ dA N y``),
with robust reweighting against tracking glitches.
"""

import itertools
import numbers

import numpy as np
from scipy.linalg import cho_factor, cho_solve
from sklearn.base import BaseEstimator, clone
from sklearn.utils import check_random_state
from sklearn.utils._param_validation import Interval, StrOptions
from sklearn.utils.validation import _check_sample_weight, check_is_fitted

from sklearn_nullspace._basis import RBFFeatures
from sklearn_nullspace._lm import pack_symmetric, packed_kron_gram
from sklearn_nullspace._threads import single_threaded_method
from sklearn_nullspace._validation import (
    check_groups,
    check_known_groups,
    check_targets,
    validate_states,
    validate_states_targets,
)
from sklearn_nullspace.metrics import projected_observation_error

__all__ = ["TaskConstraintEstimator"]

# Robust reweighting (Tukey's biweight): residual norms beyond this multiple
# of their median get no weight (about 4.7 standard deviations for Gaussian
# errors along one row), so ordinary noise keeps nearly full weight. Weights
# that fall off sooner (Cauchy at 3x the median) tilted the learnt surface
# normals towards the noise.
_BIWEIGHT_CUTOFF = 7.0
_ROBUST_ROUNDS = 3
# Fewest samples of the joint fits that choose the number of constraints.
# (A stall test on them, to cut the iterations of sizes that crawl, was
# tried and dropped: a stalled fit of c_max, far from converged, once made
# the scan stop one size short, on a noisy planar arm.)
_SCAN_SAMPLES = 1000
# RBFs of their per-group policy model, and of the default ``basis``: the
# jumps are orders of magnitude, so a richer ``basis`` serves only the fit of
# the chosen size.
_DEFAULT_RBFS = 30


def _row_space(A):
    """``(A^+ = A^T G^-1, N = I - A^+ A)`` for a batch ``A`` (n, c, d)."""
    G = A @ A.transpose(0, 2, 1)
    try:
        G_inv = np.linalg.inv(G)
    except np.linalg.LinAlgError:  # rows dependent at some state
        G_inv = np.linalg.pinv(G, hermitian=True)
    pinv = A.transpose(0, 2, 1) @ G_inv
    N = np.eye(A.shape[-1]) - pinv @ A
    return pinv, N


class _ConstraintModel:
    """``A(x) = (sum_k psi_k(x) Theta_k) Phi(x)`` on one group's samples.

    ``Phi`` (n, r, d) are the candidate rows scaled to unit RMS norm and
    ``psi`` (n, K) the state features; ``theta`` is (K, c, r).
    """

    def __init__(self, Phi, psi):
        self.Phi, self.psi = Phi, psi

    def constraint(self, theta):
        lam = np.einsum("nk,kcr->ncr", self.psi, theta)
        return lam @ self.Phi

    def derivative(self, theta, y):
        """``(P y, N y, N, dPy/dtheta)``, the last of shape (n, d, K c r)."""
        A = self.constraint(theta)
        pinv, N = _row_space(A)
        s = np.einsum("nij,nj->ni", N, y)
        Py = y - s
        z = np.einsum("ndc,nd->nc", pinv, y)  # G^-1 A y
        NPhi = self.Phi @ N  # rows N Phi_j^T (N is symmetric)
        along = np.einsum("nrd,nd->nr", self.Phi, s)  # Phi_j . N y
        T = z[:, :, None, None] * NPhi[:, None] + (
            pinv.transpose(0, 2, 1)[:, :, None, :] * along[:, None, :, None]
        )  # (n, c, r, d)
        n, c, r, d = T.shape
        jac = self.psi[:, :, None, None, None] * T[:, None]  # (n, K, c, r, d)
        return Py, s, N, jac.reshape(n, -1, d).transpose(0, 2, 1)


def _levenberg_marquardt(evaluate, params, max_iter, tol, retract=None, mu=1e-3):
    """Minimise ``evaluate(params) -> (f, g, H)`` by damped Gauss-Newton.

    ``evaluate(params, value_only=True)`` returns ``f`` alone. ``retract``,
    if given, maps each accepted point to an equivalent one (same value):
    the constraint's objective depends only on the row space, so without it
    the steps can drift along the rows' scale until some rows dwarf the
    others and the projector loses them to rounding (a spurious zero).
    ``mu`` is the initial damping, relative to the diagonal: a run that
    resumes from another's answer passes that run's final damping, so that
    it does not spend its first iterations re-learning that full steps work.
    Returns the parameters, the final value, the iterations used and the
    final damping.
    """
    f, g, H = evaluate(params)
    for it in range(1, max_iter + 1):
        diag = np.diag(H).copy()
        diag[diag <= 0] = 1.0
        while True:
            try:
                step = np.linalg.solve(H + mu * np.diag(diag), -g)
            except np.linalg.LinAlgError:
                step = None
            if step is not None:
                trial = params + step
                f_trial = evaluate(trial, value_only=True)
                if f_trial < f:
                    break
            mu *= 4.0
            if mu > 1e10:
                return params, f, it, mu
        decrease = f - f_trial
        params, mu = trial, max(mu / 3.0, 1e-10)
        if retract is not None:
            params = retract(params)
        f_prev = f
        f, g, H = evaluate(params)
        if retract is not None:
            # What the retracted point gained: at rounding level a step the
            # retraction undoes is no decrease (and would cycle).
            decrease = f_prev - f
        if decrease <= tol * f_trial:
            return params, f, it, mu
    return params, f, max_iter, mu


class TaskConstraintEstimator(BaseEstimator):
    """Learn each group's task constraint ``A(x)`` from its motion.

    Fit it on nullspace motions (step 1's components, or actions with no task
    part) to learn, per group of samples recorded under one constraint, the
    rows ``A(x)`` that the motion never moves along; pass the raw actions as
    well (``actions=``) where they have a task part, which makes the estimate
    far more robust (module docstring). The learnt projections
    ``N = I - A^+ A`` feed step 2 (``ConstraintConsistentPolicy(projections=)``),
    and ``TwoStepNullspaceLearner(constraint=...)`` does that for you.

    Parameters
    ----------
    candidate_rows : callable or None, default=None
        ``candidate_rows(X)`` maps states (n, n_features) to candidate rows
        (n, r, d), such as a robot's geometric Jacobian (linear rows then
        angular rows); the constraint is ``A = Lambda Phi(x)`` with ``Lambda``
        learnt. The rows are scaled to unit RMS norm over each group before
        ``Lambda`` is fitted, so rows in different units (metres and
        radians per radian of joint motion) count alike; ``N`` does not
        depend on that scaling. Must be picklable for the fitted estimator to
        be saved (a module-level function, or a plant's bound method). None
        means the identity: ``A`` a combination of the ``d`` coordinates.
    model : {"auto", "constant", "selection", "state_dependent"}, default="auto"
        ``"constant"``: ``Lambda`` constant per group (``A`` still depends on
        the state through ``candidate_rows``). ``"selection"``: ``Lambda``
        selects ``c`` of the candidate rows (a task on some of the robot's
        base-frame coordinates), the subset with the least objective among
        all of them (plain least squares, no iterations); it cannot express
        a tilted task frame (``docs/constraints.md``). ``"state_dependent"``:
        ``Lambda(x)`` a smooth function of the state (normalised RBFs,
        ``state_basis``), for a constraint that changes with the state and
        has no candidate rows, such as the normal of a curved surface
        (Lin et al. 2015). ``"auto"`` means ``"constant"``.
    n_constraints : "auto" or int, default="auto"
        Rows of ``A`` per group. ``"auto"`` fits every size from 1 to
        ``min(r, d - 1)`` and picks the one where the objective jumps most
        (``constraint_ratios_``): for nullspace motions the energy in the row
        space grows most with the next row, for actions the joint residual
        falls most with this row. If no jump reaches ``gap``, the group gets
        no constraint (``N = I``).
    gap : float, default=3.0
        Smallest jump that counts as a constraint for
        ``n_constraints="auto"``: below it the group gets none. Rows the data
        do not need change the objective by small factors (about
        ``(c + 1) / c`` for isotropic errors), rows they need by one or more
        orders of magnitude when the actions are given, and by the ratio of
        the motion's energy to the noise's otherwise (``docs/constraints.md``).
    basis : transformer or None, default=None
        Features ``f(x)`` of the per-group policy model of the joint fit
        (only with ``actions``); None means ``RBFFeatures(30)``. The model's
        misfit of the policy tilts the learnt rows, so give a richer basis
        for a policy that 30 RBFs fit poorly (many joints, a cusp) when each
        group has many trajectories; with few, many features absorb the
        task motion instead (``docs/constraints.md``). The scan of
        ``n_constraints="auto"`` always uses ``RBFFeatures(30)``: it needs
        only the jumps.
    state_basis : transformer or None, default=None
        Features ``psi(x)`` of ``Lambda(x)`` for ``model="state_dependent"``;
        None means ``RBFFeatures(5)``: few, wide features, since a
        constraint field is smooth and noisy velocities overfit more.
    alpha : float, default=1e-6
        Ridge of the joint fit's policy weights and, for
        ``"state_dependent"``, of ``Lambda(x)``'s departure from the constant
        fit, relative to the mean diagonal of its block of the Gauss-Newton
        matrix (so it does not depend on the data's units).
    loss : {"robust", "squared"}, default="robust"
        ``"robust"`` (Tukey's biweight, three reweighting rounds) gives no
        weight to samples whose residual is more than 7 times the median
        (tracking glitches, outliers) and nearly full weight to the rest;
        ``"squared"`` is plain least squares.
    max_samples : int or None, default=4000
        Samples per group used by the fit, drawn at random without
        replacement when a group has more. The constraint has few parameters;
        this bounds the cost.
    max_iter : int, default=100
        Levenberg-Marquardt iterations per fit.
    tol : float, default=1e-9
        Relative decrease of the objective at which a fit stops.
    random_state : int, RandomState instance or None, default=None
        Seeds the subsample and the bases' k-means.

    Attributes
    ----------
    groups_ : ndarray of shape (n_groups,)
        Group labels seen in fit.
    n_constraints_ : ndarray of shape (n_groups,) of int
        Rows of each group's constraint.
    constraint_ratios_ : list of ndarray
        Per group, the objective's jump at each size ``c = 1 ..`` (see
        ``n_constraints``); how clear the choice was. With ``actions`` the
        scan stops once the larger sizes' jumps, which multiply to a known
        bound, cannot beat the largest one so far: the array then ends at
        that size. Empty when ``n_constraints`` is an int.
    thetas_ : list of ndarray of shape (K, c, r)
        Per group, the fitted ``Theta`` acting on the scaled candidate rows.
    row_scales_ : list of ndarray of shape (r,)
        Per group, the RMS norms the candidate rows were divided by.
    state_bases_ : list of transformer or None
        Per group, the fitted ``state_basis`` (``"state_dependent"``).
    objective_ : ndarray of shape (n_groups,)
        Final objective per group, relative to the motion's energy (nullspace
        motions) or to the residual of the unconstrained fit (actions).
    n_iter_ : ndarray of shape (n_groups,) of int
        Iterations of the fit of the chosen size.
    uses_actions_ : bool
        Whether ``actions`` were given to fit.
    n_features_in_ : int
        Number of features seen during fit.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_nullspace import TaskConstraintEstimator
    >>> rng = np.random.default_rng(0)
    >>> normal = np.array([0.0, 0.6, 0.8])
    >>> V = rng.normal(size=(200, 3))
    >>> V -= np.outer(V @ normal, normal)          # motion on a plane
    >>> est = TaskConstraintEstimator().fit(V, V)
    >>> est.n_constraints_
    array([1])
    >>> bool(np.allclose(np.abs(est.predict_constraint(V[:1])[0, 0]), normal))
    True
    """

    __metadata_request__fit = {"groups": True, "actions": True}
    __metadata_request__score = {"groups": True}

    _parameter_constraints = {
        "candidate_rows": [callable, None],
        "model": [StrOptions({"auto", "constant", "selection", "state_dependent"})],
        "n_constraints": [
            StrOptions({"auto"}),
            Interval(numbers.Integral, 1, None, closed="left"),
        ],
        "gap": [Interval(numbers.Real, 1, None, closed="neither")],
        "basis": "no_validation",
        "state_basis": "no_validation",
        "alpha": [Interval(numbers.Real, 0, None, closed="left")],
        "loss": [StrOptions({"robust", "squared"})],
        "max_samples": [Interval(numbers.Integral, 1, None, closed="left"), None],
        "max_iter": [Interval(numbers.Integral, 1, None, closed="left")],
        "tol": [Interval(numbers.Real, 0, None, closed="left")],
        "random_state": ["random_state"],
    }

    def __init__(
        self,
        candidate_rows=None,
        *,
        model="auto",
        n_constraints="auto",
        gap=3.0,
        basis=None,
        state_basis=None,
        alpha=1e-6,
        loss="robust",
        max_samples=4000,
        max_iter=100,
        tol=1e-9,
        random_state=None,
    ):
        self.candidate_rows = candidate_rows
        self.model = model
        self.n_constraints = n_constraints
        self.gap = gap
        self.basis = basis
        self.state_basis = state_basis
        self.alpha = alpha
        self.loss = loss
        self.max_samples = max_samples
        self.max_iter = max_iter
        self.tol = tol
        self.random_state = random_state

    # ------------------------------------------------------------------ fit
    @single_threaded_method
    def fit(self, X, y, groups=None, actions=None, sample_weight=None):
        """Learn one constraint per group.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            States.
        y : array-like of shape (n_samples, d)
            Nullspace motions: step 1's components, or actions with no task
            part.
        groups : array-like of shape (n_samples,), default=None
            Label of each sample's constraint (task space); None means one.
        actions : array-like of shape (n_samples, d), default=None
            The raw actions, task part included. Given, the constraint is
            fitted jointly with a per-group policy model to them (the module
            docstring), starting from the fit to ``y``.
        sample_weight : array-like of shape (n_samples,), default=None
            Sample weights.

        Returns
        -------
        self : TaskConstraintEstimator
            The fitted estimator.
        """
        self._validate_params()
        X, Y, _ = validate_states_targets(self, X, y)
        X = np.asarray(X, dtype=np.float64)
        U = (
            None
            if actions is None
            else check_targets(actions, *Y.shape, name="actions")
        )
        w = _check_sample_weight(sample_weight, X, ensure_non_negative=True)
        groups = check_groups(groups, len(X))
        self.groups_ = np.unique(groups)
        self.uses_actions_ = U is not None
        self._d = Y.shape[1]
        rng = check_random_state(self.random_state)
        seeds = rng.randint(np.iinfo(np.int32).max, size=len(self.groups_))
        results = []
        for label, seed in zip(self.groups_, seeds, strict=True):
            rows = np.flatnonzero((groups == label) & (w > 0))
            if rows.size == 0:
                raise ValueError(
                    f"group {label!r} has no sample with a positive weight."
                )
            results.append(self._fit_group(X, Y, U, w, rows, int(seed)))
        (
            self.n_constraints_,
            self.constraint_ratios_,
            self.thetas_,
            self.row_scales_,
            self.state_bases_,
            self.objective_,
            self.n_iter_,
        ) = (list(v) for v in zip(*results, strict=True))
        self.n_constraints_ = np.array(self.n_constraints_, dtype=int)
        self.objective_ = np.array(self.objective_)
        self.n_iter_ = np.array(self.n_iter_, dtype=int)
        return self

    def _rows(self, X):
        if self.candidate_rows is None:
            return np.broadcast_to(np.eye(self._d), (len(X), self._d, self._d))
        Phi = np.asarray(self.candidate_rows(X), dtype=np.float64)
        if Phi.ndim != 3 or Phi.shape[0] != len(X) or Phi.shape[2] != self._d:
            raise ValueError(
                f"candidate_rows must return an array of shape (n_samples, r, "
                f"{self._d}), got shape {Phi.shape}."
            )
        if not np.all(np.isfinite(Phi)):
            raise ValueError("candidate_rows returned non-finite values.")
        return Phi

    def _fit_group(self, X, Y, U, w, rows, seed):
        rng = np.random.RandomState(seed)
        if self.max_samples is not None and rows.size > self.max_samples:
            rows = np.sort(rng.choice(rows, self.max_samples, replace=False))
        Xg, Yg, wg = X[rows], Y[rows], w[rows]
        Phi = self._rows(Xg)
        scale = np.sqrt(np.average(np.sum(Phi**2, axis=2), axis=0, weights=wg))
        if np.any(scale == 0):
            raise ValueError("a candidate row is zero at every state of a group.")
        Phi = Phi / scale[None, :, None]
        r, d = Phi.shape[1:]
        if self.model == "state_dependent":
            state_basis = _fitted_basis(self.state_basis, RBFFeatures(5), Xg, seed)
            psi = state_basis.transform(Xg)
        else:
            state_basis, psi = None, np.ones((len(Xg), 1))
        model = _ConstraintModel(Phi, psi)
        Ug = None if U is None else U[rows]
        F = None if U is None else _policy_features(self.basis, Xg, seed)
        fitter = _GroupFit(model, Yg, Ug, F, wg, self)
        c_max = min(r, d - 1)
        if c_max == 0:
            # One coordinate (or no candidate row): a row would remove all of
            # the motion, so the only constraint consistent with it is none.
            empty = np.zeros((psi.shape[1], 0, r))
            return 0, np.array([]), empty, scale, state_basis, 0.0, 0
        if self.n_constraints != "auto" and self.n_constraints > c_max:
            raise ValueError(
                f"n_constraints={self.n_constraints} is more than the {c_max} "
                f"rows a constraint can have here (min(r, d - 1) with r = {r} "
                f"candidate rows and d = {d})."
            )
        if self.n_constraints == "auto":
            # The joint fits of the scan are plain least squares (a third of
            # the cost); the chosen size is refitted with the loss below.
            # They also use at most a quarter of the samples (at least
            # _SCAN_SAMPLES): the jumps are orders of magnitude.
            scan = fitter
            if U is not None:
                if self.basis is not None:
                    F_scan = _policy_features(None, Xg, seed)
                    scan = _GroupFit(model, Yg, Ug, F_scan, wg, self)
                n_scan = max(_SCAN_SAMPLES, len(Xg) // 4)
                if n_scan < len(Xg):
                    scan = scan.subset(
                        np.sort(rng.choice(len(Xg), n_scan, replace=False))
                    )
            scan_loss = "squared" if U is not None else self.loss
            fits, ratios = scan.scan(c_max, scan_loss, self.gap)
            best = int(np.argmax(ratios))
            c = best + 1 if ratios[best] >= self.gap else 0
            if c and (scan is not fitter or scan_loss != self.loss):
                fits[c] = fitter.fit(c, self.loss)
        else:
            ratios, c = np.array([]), self.n_constraints
            fits = {c: fitter.fit(c, self.loss)}
        if c == 0:
            return 0, ratios, np.zeros((psi.shape[1], 0, r)), scale, state_basis, 0.0, 0
        theta, objective, n_iter = fits[c]
        return c, ratios, theta, scale, state_basis, objective, n_iter

    # -------------------------------------------------------------- predict
    def _group_index(self, X, groups):
        check_is_fitted(self)
        X = np.asarray(validate_states(self, X), dtype=np.float64)
        if groups is None:
            if len(self.groups_) > 1:
                raise ValueError(
                    "groups is required: the constraints were learnt for groups "
                    f"{self.groups_.tolist()}; say which one each row is in."
                )
            groups = np.full(len(X), self.groups_[0], dtype=self.groups_.dtype)
        groups = check_groups(groups, len(X))
        check_known_groups(groups, self.groups_)
        return X, groups

    @single_threaded_method
    def predict_constraint(self, X, groups=None):
        """The learnt constraint rows at each state, orthonormalised.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            States.
        groups : array-like of shape (n_samples,), default=None
            Group labels seen in fit (optional with one group). A group not
            seen in fit raises ``ValueError``: its constraint is unknown.

        Returns
        -------
        A : ndarray of shape (n_samples, c_max, d)
            Orthonormal rows spanning the learnt row space; ``c_max`` is the
            largest ``n_constraints_``, and a group with fewer constraints has
            zero rows after its own.
        """
        X, groups = self._group_index(X, groups)
        c_max = int(self.n_constraints_.max(initial=0))
        out = np.zeros((len(X), c_max, self._d))
        for g, label in enumerate(self.groups_):
            mask = groups == label
            c = self.n_constraints_[g]
            if not mask.any() or c == 0:
                continue
            Phi = self._rows(X[mask]) / self.row_scales_[g][None, :, None]
            basis = self.state_bases_[g]
            psi = (
                np.ones((mask.sum(), 1)) if basis is None else basis.transform(X[mask])
            )
            A = _ConstraintModel(Phi, psi).constraint(self.thetas_[g])
            # Orthonormal rows of the same row space (Q of A^T).
            Q = np.linalg.qr(A.transpose(0, 2, 1))[0]
            out[mask, :c] = Q.transpose(0, 2, 1)
        return out

    @single_threaded_method
    def predict_projection(self, X, groups=None):
        """Nullspace projections ``N = I - A^+ A`` of the learnt constraints.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            States.
        groups : array-like of shape (n_samples,), default=None
            Group labels seen in fit (optional with one group).

        Returns
        -------
        N : ndarray of shape (n_samples, d, d)
        """
        A = self.predict_constraint(X, groups)
        return np.eye(self._d) - A.transpose(0, 2, 1) @ A

    @single_threaded_method
    def score(self, X, y, groups=None, sample_weight=None):
        """One minus the normalised projected observation error, ``1 - nPOE``.

        ``nPOE = mean_n ||y_n - N_n y_n||^2 / total_variance(y)`` with the
        learnt ``N``; needs no ground truth. It rewards every extra row, so
        use it to compare constraints of one size, not to choose the size.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            States.
        y : array-like of shape (n_samples, d)
            Nullspace motions.
        groups : array-like of shape (n_samples,), default=None
            Group labels seen in fit (optional with one group).
        sample_weight : array-like of shape (n_samples,), default=None
            Sample weights.

        Returns
        -------
        score : float
        """
        N = self.predict_projection(X, groups)
        Y = check_targets(y, len(N), self._d)
        return 1.0 - projected_observation_error(Y, N, sample_weight=sample_weight)

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.required = True
        return tags


def _fitted_basis(basis, default, X, seed):
    """``basis`` (None: ``default``), cloned, given the group's seed, fitted."""
    basis = clone(basis if basis is not None else default)
    if "random_state" in basis.get_params():
        basis.set_params(random_state=seed)
    return basis.fit(X)


def _policy_features(basis, X, seed):
    """Features of the joint fit's per-group policy model (None: the default)."""
    return _fitted_basis(basis, RBFFeatures(_DEFAULT_RBFS), X, seed).transform(X)


class _GroupFit:
    """The fits of one group's constraint, for any number of rows."""

    def __init__(self, model, Y, U, F, w, est):
        self.model, self.Y, self.U, self.F, self.w = model, Y, U, F, w
        self.est = est
        self._FF = None  # packed f f^T of the policy features, made once
        Phi_y = np.einsum("nrd,nd->nr", model.Phi, Y)
        # The start: directions only, so that no sample (a tracking glitch,
        # say) weighs more than one.
        sq = np.sum(Y**2, axis=1)
        w_dir = w / np.where(sq > 0, sq, np.inf)
        eig, vecs = np.linalg.eigh((Phi_y * w_dir[:, None]).T @ Phi_y)
        self.order = vecs  # columns by increasing energy of the motion
        self.energy = float(np.sum(w * np.sum(Y**2, axis=1)))
        if self.energy == 0:
            raise ValueError(
                "y is zero in a group: it carries no motion to learn from."
            )
        self._reference = None

    @property
    def reference(self):
        """The unconstrained fit's residual: the scale of the joint objective."""
        if self._reference is None:
            self._reference = self._joint_value(None)
        return self._reference

    def subset(self, rows):
        """The same fits on the samples ``rows`` only."""
        model = _ConstraintModel(self.model.Phi[rows], self.model.psi[rows])
        U = None if self.U is None else self.U[rows]
        F = None if self.F is None else self.F[rows]
        return _GroupFit(model, self.Y[rows], U, F, self.w[rows], self.est)

    def _start(self, c):
        K = self.model.psi.shape[1]
        return np.broadcast_to(self.order[:, :c].T, (K, c, self.order.shape[0])).copy()

    def fit(self, c, loss):
        """``(theta, objective relative to its scale, iterations)`` with ``c`` rows."""
        if self.est.model == "selection":
            return self._fit_selection(c)
        theta0 = self._start(c)
        theta, W = theta0, None
        rounds = _ROBUST_ROUNDS if loss == "robust" else 1
        weights = self.w
        if rounds > 1 and self.U is None:
            # Weights from the (direction-based) start, so that the first
            # round is not pulled towards the outliers.
            weights = self._robust(self.model.derivative(theta0, self.Y)[0])
        mu = 1e-3
        for round_ in range(rounds):
            # Each round resumes from the last one's answer and damping.
            if self.U is None:
                theta, value, n_iter, mu = self._fit_nullspace(
                    theta, theta0, weights, mu
                )
                resid = self.model.derivative(theta, self.Y)[0]
            else:
                theta, W, value, n_iter, mu = self._fit_joint(
                    theta, theta0, W, weights, mu
                )
                y = self.U - self.F @ W.T
                resid = np.einsum("nij,nj->ni", self._projector(theta), y)
            if round_ < rounds - 1:
                weights = self._robust(resid)
        if self.U is None:
            # Relative to the energy under the final weights (outliers out).
            scale = float(np.sum(weights * np.sum(self.Y**2, axis=1)))
        else:
            scale = self.reference
        return self._normalise(theta), value / scale, n_iter

    def _fit_selection(self, c):
        """The best selection of ``c`` candidate rows (all subsets tried)."""
        r = self.model.Phi.shape[1]
        best_theta, best_value = None, np.inf
        for subset in itertools.combinations(range(r), c):
            theta = np.eye(r)[list(subset)][None]
            if self.U is None:
                Py = self.Y - np.einsum("nij,nj->ni", self._projector(theta), self.Y)
                value = float(np.sum(self.w * np.sum(Py**2, axis=1)))
            else:
                value = self._joint_value(theta)
            if value < best_value:
                best_theta, best_value = theta, value
        scale = self.energy if self.U is None else self.reference
        return best_theta, best_value / scale, 0

    def _robust(self, resid):
        """Biweights of residuals (n, d), relative to their median norm."""
        norms = np.linalg.norm(resid, axis=1)
        median = np.median(norms[self.w > 0])
        if median == 0:
            return self.w
        t = np.clip(norms / (_BIWEIGHT_CUTOFF * median), 0.0, 1.0)
        return self.w * (1.0 - t**2) ** 2

    def _normalise(self, theta):
        # A constant Lambda: orthonormal rows (same row space, better scaled).
        if theta.shape[0] == 1:
            theta = np.linalg.qr(theta[0].T)[0].T[None]
        return theta

    def _projector(self, theta):
        return _row_space(self.model.constraint(theta))[1]

    def _ridge(self, H_block):
        return self.est.alpha * max(
            float(np.mean(np.diag(H_block))), np.finfo(float).tiny
        )

    def _fit_nullspace(self, theta, theta0, weights, mu):
        shape = theta.shape
        penalty = [0.0]

        def evaluate(params, value_only=False):
            th = params.reshape(shape)
            diff = params - theta0.ravel()
            if value_only:
                Py = self.Y - np.einsum("nij,nj->ni", self._projector(th), self.Y)
                return float(np.sum(weights * np.sum(Py**2, axis=1))) + penalty[
                    0
                ] * float(diff @ diff)
            Py, _, _, jac = self.model.derivative(th, self.Y)
            sw = np.sqrt(weights)[:, None]
            rho = Py * sw
            f = float(np.sum(rho**2)) + penalty[0] * float(diff @ diff)
            J = jac * sw[:, :, None]
            J2 = J.reshape(-1, J.shape[2])
            H = J2.T @ J2
            g = J2.T @ rho.ravel()
            if shape[0] > 1 and penalty[0] == 0.0:
                penalty[0] = self._ridge(H)
            return f, g + penalty[0] * diff, H + penalty[0] * np.eye(len(params))

        # A constant Lambda (no penalty): keep its rows orthonormal.
        retract = (
            (lambda p: self._normalise(p.reshape(shape)).ravel())
            if shape[0] == 1
            else None
        )
        params, value, n_iter, mu = _levenberg_marquardt(
            evaluate,
            theta.ravel(),
            self.est.max_iter,
            self.est.tol,
            retract,
            mu,
        )
        return params.reshape(shape), value, n_iter, mu

    def _joint_value(self, theta):
        """Residual of the joint fit's policy model solved for fixed ``theta``."""
        n, d = self.U.shape
        N = (
            np.broadcast_to(np.eye(d), (n, d, d))
            if theta is None
            else self._projector(theta)
        )
        W = self._solve_policy(N, self.w)
        y = self.U - self.F @ W.T
        rho = np.einsum("nij,nj->ni", N, y)
        return float(np.sum(self.w * np.sum(rho**2, axis=1)))

    def _policy_gram(self, N, weights):
        """``sum_n w_n kron(N_n, f_n f_n^T)``, the policy block of the gram."""
        if self._FF is None:
            ia, ja = np.triu_indices(self.F.shape[1])
            self._FF = self.F[:, ia] * self.F[:, ja]
        return packed_kron_gram(pack_symmetric(N), self.F, weights, F_packed=self._FF)

    def _solve_policy(self, N, weights):
        d, m = self.U.shape[1], self.F.shape[1]
        H = self._policy_gram(N, weights)
        rhs = np.einsum(
            "ni,nk->ik", np.einsum("nij,nj->ni", N, self.U) * weights[:, None], self.F
        )
        H[np.diag_indices_from(H)] += self._ridge(H)
        try:  # positive definite but for rounding (the ridge)
            solution = cho_solve(cho_factor(H), rhs.ravel())
        except np.linalg.LinAlgError:
            solution = np.linalg.lstsq(H, rhs.ravel(), rcond=None)[0]
        return solution.reshape(d, m)

    def _fit_joint(self, theta, theta0, W, weights, mu):
        shape = theta.shape
        n_theta = theta.size
        d, m = self.U.shape[1], self.F.shape[1]
        if W is None:
            W = self._solve_policy(self._projector(theta), weights)
        ridges = {}

        def evaluate(params, value_only=False):
            th = params[:n_theta].reshape(shape)
            Wp = params[n_theta:].reshape(d, m)
            y = self.U - self.F @ Wp.T
            sw = np.sqrt(weights)
            diff = params[:n_theta] - theta0.ravel()
            if value_only:
                s = np.einsum("nij,nj->ni", self._projector(th), y)
                return (
                    float(np.sum(weights * np.sum(s**2, axis=1)))
                    + ridges["W"] * float(Wp.ravel() @ Wp.ravel())
                    + ridges["theta"] * float(diff @ diff)
                )
            Py, s, N, jac = self.model.derivative(th, y)
            rho = s * sw[:, None]  # N y
            if not ridges:
                ridges["W"] = self._ridge(self._policy_gram(N, weights))
                ridges["theta"] = 0.0
            f = (
                float(np.sum(rho**2))
                + ridges["W"] * float(Wp.ravel() @ Wp.ravel())
                + ridges["theta"] * float(diff @ diff)
            )
            # d(N y)/dtheta = -dP y; d(N y)/dW = -N (e_a f^T).
            J = -jac * sw[:, None, None]
            J2 = J.reshape(-1, n_theta)
            H_tt = J2.T @ J2
            if shape[0] > 1 and ridges["theta"] == 0.0:
                ridges["theta"] = self._ridge(H_tt)
            Fw = self.F * sw[:, None]
            NJ = (N @ J).reshape(len(J), d * n_theta)
            H_tw = -(NJ.T @ Fw).reshape(d, n_theta, m).transpose(1, 0, 2)
            H_tw = H_tw.reshape(n_theta, d * m)
            H_ww = self._policy_gram(N, weights)
            g_t = J2.T @ rho.ravel() + ridges["theta"] * diff
            g_w = -(rho.T @ Fw).ravel() + ridges["W"] * Wp.ravel()
            H = np.block([[H_tt, H_tw], [H_tw.T, H_ww]])
            H[:n_theta, :n_theta] += ridges["theta"] * np.eye(n_theta)
            H[n_theta:, n_theta:] += ridges["W"] * np.eye(d * m)
            return f, np.concatenate([g_t, g_w]), H

        retract = None
        if shape[0] == 1:  # a constant Lambda: keep its rows orthonormal

            def retract(p):
                theta_p = self._normalise(p[:n_theta].reshape(shape))
                return np.concatenate([theta_p.ravel(), p[n_theta:]])

        params, value, n_iter, mu = _levenberg_marquardt(
            evaluate,
            np.concatenate([theta.ravel(), W.ravel()]),
            self.est.max_iter,
            self.est.tol,
            retract,
            mu,
        )
        theta = params[:n_theta].reshape(shape)
        return theta, params[n_theta:].reshape(d, m), value, n_iter, mu

    def scan(self, c_max, loss, gap):
        """The fits of sizes ``1 .. c_max`` and the objective's jump at each.

        Nullspace motions: the jump at ``c`` is ``E(c + 1) / E(c)``, the
        growth of the energy in the row space with the next row
        (``E(c_max + 1) = `` all of it). Actions: ``R(c - 1) / R(c)``, the
        fall of the residual with this row (``R(0) = `` the unconstrained
        fit's). With actions the scan stops early: the residual falls with
        the size (a larger row space removes more of every sample), so the
        jumps above ``c`` multiply to ``R(c) / R(c_max)`` and none of them
        exceeds that; once it is no more than the largest jump so far, or
        less than ``gap``, no larger size can be chosen and none is fitted.
        Those are the costly fits: their extra rows are poorly determined
        and LM crawls along them. Returns ``({c: fit}, jumps)``, the jumps
        of the sizes ``1 .. len(jumps)``.
        """
        tiny = np.finfo(float).tiny
        if self.U is None:
            fits = {c: self.fit(c, loss) for c in range(1, c_max + 1)}
            nxt = [fits[c + 1][1] if c < c_max else 1.0 for c in range(1, c_max + 1)]
            ratios = [nxt[c - 1] / max(fits[c][1], tiny) for c in range(1, c_max + 1)]
            return fits, np.array(ratios)
        # The largest size first: a bound on every jump after the current one
        # (only if its fit converged: too high a residual there would stop
        # the scan short).
        fits = {c_max: self.fit(c_max, loss)}
        last = max(fits[c_max][1], tiny)
        bounded = fits[c_max][2] < self.est.max_iter
        ratios, prev = [], 1.0
        for c in range(1, c_max + 1):
            if c not in fits:
                fits[c] = self.fit(c, loss)
            value = max(fits[c][1], tiny)
            ratios.append(prev / value)
            prev = value
            bound = value / last
            if bounded and (bound <= max(ratios) or bound < gap):
                break
        return fits, np.array(ratios)
