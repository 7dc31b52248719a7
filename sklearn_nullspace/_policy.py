"""Step 2: constraint-consistent learning (CCL) of the policy, in closed form.

Given samples ``(x_n, v_n)`` where ``v_n`` is the (estimated) nullspace
component of motion, CCL fits the policy that is most consistent with them
(paper eq. 5, applied to step 1's outputs):

    min sum_n || v_n - P_n pi(x_n) ||^2,   P_n = v_n v_n^T / ||v_n||^2.

For ``v_n != 0`` each term is ``(||v_n|| - v_hat_n . pi(x_n))^2``: linear in the
policy weights. For ``pi = W phi(x)`` the design rows are
``kron(v_hat_n, phi_n)`` and the targets ``||v_n||``, so the solution is one
symmetric linear solve of ``sum_n kron(v_hat v_hat^T, phi phi^T)``. It works
whatever the rank of the constraints: ``v_hat . pi = ||ns||`` holds for the
true policy whenever ``v`` is parallel to ``ns``.

Rows with ``v_n ~ 0`` carry no direction and are left out.

Weighting. Step 1's estimate of ``v_n`` is never exact, and an error ``dv``
turns its direction by about ``||dv|| / ||v_n||``: where the nullspace
component is small, ``v_hat_n`` is mostly error, and the term above asks the
policy to match a wrong constraint with the full weight of a good one. With
``weighting="norm"`` (the default) each term is weighted by ``||v_n||^2``,
which makes it ``(||v_n||^2 - v_n . pi(x_n))^2``: the errors of all terms then
have about the same size (the weights of generalised least squares), and
the exact case is unchanged. ``weighting="uniform"`` is the paper's eq. (5).
"""

import copy
import numbers

import numpy as np
from sklearn.base import BaseEstimator, MultiOutputMixin, RegressorMixin, clone
from sklearn.utils._param_validation import HasMethods, Interval, StrOptions
from sklearn.utils.validation import (
    _check_sample_weight,
    check_is_fitted,
)

from sklearn_nullspace._basis import RBFFeatures, linear_in_features
from sklearn_nullspace._lm import (
    CHUNK_SIZE,
    khatri_rao_gram,
    khatri_rao_rhs,
    khatri_rao_rows,
    triangular_factor,
)
from sklearn_nullspace._local import (
    LocalLinearMixture,
    place_centers,
    receptive_weights,
    with_bias,
)
from sklearn_nullspace._threads import single_threaded_method
from sklearn_nullspace._validation import (
    check_targets,
    validate_states,
    validate_states_targets,
)
from sklearn_nullspace.metrics import inconsistency_error

__all__ = ["ConstraintConsistentPolicy"]

# Rows with ||v|| below this fraction of the RMS norm carry no direction.
_ZERO_NORM = 1e-10
_MIN_WEIGHT = 1e-6


def consistent_least_squares(
    features, V, weights=None, alpha="gcv", rcond=1e-12, chunk_size=CHUNK_SIZE
):
    """Closed-form CCL weights for features (n, m) and targets V (n, d).

    Minimises ``sum_n w_n (||v_n|| - v_hat_n . W f_n)^2 + alpha ||W||^2``.
    Small weights matter: the part of the policy that every constraint hides
    is unidentified, and small weights on normalised RBFs mean a smooth policy
    there (orthonormalising the features first, as step 1 does, made the
    policy far worse: ``docs/settings.md``). The design rows ``kron(v_hat_n, f_n)`` are
    reduced chunk by chunk to a triangular factor (TSQR), so memory stays at
    ``chunk_size * d * m`` and the conditioning is not squared as in the
    normal equations. One SVD of that factor then gives the solution for any
    ``alpha``, which makes generalised cross-validation free.

    Parameters
    ----------
    features : ndarray of shape (n_samples, m) or callable
        Features ``f_n``, or ``features(start, stop)`` returning the rows
        ``start:stop`` (so that the n x m feature matrix need never exist).
    V : ndarray of shape (n_samples, d)
        Targets (nonzero rows).
    weights : ndarray of shape (n_samples,), default=None
        Sample weights.
    alpha : float or "gcv", default="gcv"
        Ridge penalty, or ``"gcv"`` to pick it by generalised cross-validation
        over a log grid.
    rcond : float, default=1e-12
        Relative singular-value cut-off (the ``alpha -> 0`` limit is lstsq).
    chunk_size : int, default=CHUNK_SIZE
        Rows per TSQR block.

    Returns
    -------
    coef : ndarray of shape (d, m)
        Policy weights ``W``.
    alpha : float
        The penalty used.
    """
    return _ConsistentFactor(features, V, weights, rcond, chunk_size).solve(alpha)


class _ConsistentFactor:
    """SVD of the CCL design (:func:`consistent_least_squares`), solvable for any alpha.

    ``gram=True`` takes the eigendecomposition of the normal equations
    instead of the TSQR factor: half the flops (a symmetric rank-k update
    against a QR), for designs conditioned well enough that squaring the
    condition number costs nothing, such as a local model's ``(x - c, 1)``.
    Its singular values are cut at ``max(rcond, 1e-7)`` relative: below
    about 1e-8, squaring leaves them to round-off.
    """

    def __init__(
        self, features, V, weights=None, rcond=1e-12, chunk_size=CHUNK_SIZE, gram=False
    ):
        n, self.d = V.shape
        norms = np.linalg.norm(V, axis=1)
        directions = V / np.where(norms > 0, norms, 1.0)[:, None]
        w = np.ones(n) if weights is None else weights
        self.total = float(w @ norms**2)
        if gram:
            # sum_n w_n kron(v_hat v_hat^T, f f^T) = V S^2 V^T,
            # and U^T z = S^-1 V^T A^T t.
            eig, vecs = np.linalg.eigh(
                khatri_rao_gram(directions, features, weights, chunk_size=chunk_size)
            )
            svals, Vt = np.sqrt(np.clip(eig, 0.0, None)), vecs.T
            rhs = Vt @ khatri_rao_rhs(directions, features, norms, weights).ravel()
            proj = rhs / np.where(svals > 0, svals, 1.0)
            rcond = max(rcond, 1e-7)
        else:
            sw = np.sqrt(w)
            feature_rows = (
                features
                if callable(features)
                else (lambda start, stop: features[start:stop])
            )
            R, z = triangular_factor(
                lambda start, stop: khatri_rao_rows(
                    directions[start:stop] * sw[start:stop, None],
                    feature_rows(start, stop),
                ),
                norms * sw,
                chunk_size=chunk_size,
            )
            U_r, svals, Vt = np.linalg.svd(R, full_matrices=False)
            proj = U_r.T @ z
        keep = svals > rcond * max(svals.max(initial=0.0), np.finfo(float).tiny)
        self.svals, self.proj, self.Vt = svals[keep], proj[keep], Vt[keep]
        self.m = Vt.shape[1] // self.d
        # n = total weight, so a weight of 2 acts like a repeated row.
        self.n_eff = float(n if weights is None else np.sum(weights))

    def solve(self, alpha):
        """Weights ``(d, m)`` and the penalty used (``"gcv"``: chosen here)."""
        if alpha == "gcv":
            alpha = _gcv_alpha(self.svals, self.proj, self.total, self.n_eff)
        coef = self.Vt.T @ (self.proj * self.svals / (self.svals**2 + alpha))
        return coef.reshape(self.d, self.m), float(alpha)


def _gcv_alpha(svals, proj, total, n):
    """Ridge penalty minimising ``n RSS / (n - dof)^2`` over a log grid.

    With ``R = U S V^T`` and ``p = U^T z``, the residual sum of squares of the
    ridge solution is ``total - ||p||^2 + sum (alpha / (s^2 + alpha))^2 p^2``
    and its degrees of freedom ``sum s^2 / (s^2 + alpha)``.
    """
    if svals.size == 0:
        return 0.0
    grid = svals.max() ** 2 * np.logspace(-16, 0, 65)
    outside = max(total - float(proj @ proj), 0.0)
    shrink = grid[:, None] / (svals**2 + grid[:, None])
    rss = outside + ((shrink * proj) ** 2).sum(axis=1)
    dof = (1.0 - shrink).sum(axis=1)
    gcv = n * rss / np.maximum(n - dof, 1.0) ** 2
    return float(grid[np.argmin(gcv)])


class ConstraintConsistentPolicy(MultiOutputMixin, RegressorMixin, BaseEstimator):
    """Step 2: the policy most consistent with observed nullspace motion (CCL).

    Fit it on step 1's predictions to recover the policy (the two-step
    method), or on raw actions for the paper's eq. (5) baseline (valid only
    when the task-space commands ``b`` are zero).

    Parameters
    ----------
    basis : transformer or None, default=None
        Feature map for ``model="parametric"``, cloned and fitted on all states.
        ``None`` means ``RBFFeatures(n_centers=100)``.
    model : {"parametric", "local_linear"}, default="parametric"
        ``"parametric"``: ``pi(x) = W phi(x)``; ``"local_linear"``: locally
        weighted linear models with receptive-field variance ``sigma2``.
    sigma2 : float, default=0.25
        Receptive-field variance of the local linear models.
    alpha : float or "gcv", default="gcv"
        Ridge penalty ``alpha * ||W||^2`` on the weights, or ``"gcv"`` to choose
        it by generalised cross-validation (closed form, no refits). The
        penalty is the policy's prior where the seen constraints hide it:
        without one, step 1's small errors are amplified along the poorly
        identified directions. GCV treats step 1's errors as independent and
        can pick too small a penalty where they are smooth and correlated;
        then choose it by held-out task spaces
        (``TwoStepNullspaceLearner(policy_alphas=...)``) or with
        ``GridSearchCV``. See ``docs/settings.md`` for the measurements.
    weighting : {"norm", "uniform"}, default="norm"
        ``"norm"`` weights each sample by ``||y_n||^2`` (relative to the mean),
        so that its residual is ``||y_n||^2 - y_n . pi(x_n)``: where the
        nullspace component is small, step 1's error dominates its direction,
        and those samples would otherwise constrain the policy as strongly as
        any other with a wrong direction (module docstring). Use
        ``"uniform"`` (the paper's eq. 5) for exact nullspace components.
        Multiplies ``sample_weight``.
    random_state : int, RandomState instance or None, default=None
        Seeds the default basis's k-means.

    Attributes
    ----------
    basis_ : transformer
        Fitted feature map (``"parametric"``).
    coef_ : ndarray of shape (d, n_basis)
        Policy weights (``"parametric"``).
    centers_ : ndarray of shape (n_local_models, n_features)
        Local-model centres (``"local_linear"``).
    local_coefs_ : ndarray of shape (n_local_models, d, n_features + 1)
        Local models ``B_m`` acting on ``(x - c_m, 1)`` (``"local_linear"``).
    alpha_ : float or ndarray of shape (n_local_models,)
        Ridge penalty used (chosen by GCV when ``alpha="gcv"``); one per local
        model for ``"local_linear"``.
    n_dropped_ : int
        Training rows left out because their target had (near) zero norm.
    n_features_in_ : int
        Number of features seen during fit.
    feature_names_in_ : ndarray of shape (n_features_in_,)
        Names of features seen during fit, when ``X`` has string column names.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_nullspace import ConstraintConsistentPolicy, LinearFeatures
    >>> rng = np.random.default_rng(0)
    >>> X = rng.uniform(-1, 1, size=(100, 2))
    >>> pi = -X                                   # the policy to recover
    >>> masks = np.where(rng.random((100, 1)) < .5, [1., 0.], [0., 1.])
    >>> V = masks * pi                            # seen under two constraints
    >>> est = ConstraintConsistentPolicy(LinearFeatures()).fit(X, V)
    >>> bool(np.allclose(est.predict(X), pi))
    True
    """

    _parameter_constraints = {
        "basis": [HasMethods(["fit", "transform"]), None],
        "model": [StrOptions({"parametric", "local_linear"})],
        "sigma2": [Interval(numbers.Real, 0, None, closed="neither")],
        "alpha": [Interval(numbers.Real, 0, None, closed="left"), StrOptions({"gcv"})],
        "weighting": [StrOptions({"norm", "uniform"})],
        "random_state": ["random_state"],
    }

    def __init__(
        self,
        basis=None,
        *,
        model="parametric",
        sigma2=0.25,
        alpha="gcv",
        weighting="norm",
        random_state=None,
    ):
        self.basis = basis
        self.model = model
        self.sigma2 = sigma2
        self.alpha = alpha
        self.weighting = weighting
        self.random_state = random_state

    @single_threaded_method
    def fit(self, X, y, sample_weight=None):
        """Fit the policy to nullspace-component samples.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            States.
        y : array-like of shape (n_samples, d) or (n_samples,)
            Nullspace components (step 1's predictions), or raw actions.
        sample_weight : array-like of shape (n_samples,), default=None
            Sample weights.

        Returns
        -------
        self : ConstraintConsistentPolicy
            The fitted estimator.
        """
        return self._fit_path(X, y, sample_weight, [self.alpha])[0]

    def _fit_path(self, X, y, sample_weight, alphas):
        """Fitted estimators, one per ridge penalty in ``alphas``.

        The first is ``self``, the others shallow copies sharing its basis
        (and, for ``"parametric"``, one factorisation of the design: each
        extra penalty costs one small solve, which is what makes
        :func:`select_policy_alpha` cheap).
        """
        self._validate_params()
        X, V, self._y_1d = validate_states_targets(self, X, y)
        w = _check_sample_weight(sample_weight, X, ensure_non_negative=True)
        if not np.any(w > 0):
            raise ValueError("sample_weight is zero for every sample: nothing to fit.")
        norms = np.linalg.norm(V, axis=1)
        rms = np.sqrt(np.mean(norms**2))
        if rms == 0:
            raise ValueError(
                "all targets Y are zero: they carry no direction to learn a policy "
                "from."
            )
        informative = (norms > _ZERO_NORM * rms) & (w > 0)
        self.n_dropped_ = int((~informative).sum())
        X, V, w = X[informative], V[informative], w[informative]
        if self.weighting == "norm":
            # Relative to the weighted mean, so the total weight (GCV's n)
            # is unchanged and a weight of 2 still acts like a repeated row.
            sq = norms[informative] ** 2
            w = w * sq / (np.sum(w * sq) / np.sum(w))
        if self.model == "parametric":
            basis = clone(self.basis) if self.basis is not None else RBFFeatures(100)
            if (
                "random_state" in basis.get_params()
                and basis.get_params()["random_state"] is None
            ):
                basis.set_params(random_state=self.random_state)
            basis.fit(X)
            self.basis_ = basis
            # Features made block by block inside the factorisation: memory
            # stays at one block, whatever the number of samples.
            factor = _ConsistentFactor(
                lambda start, stop: basis.transform(X[start:stop]), V, w
            )
            path = []
            for k, alpha in enumerate(alphas):
                est = self if k == 0 else copy.copy(self)
                est.coef_, est.alpha_ = factor.solve(alpha)
                path.append(est)
            return path
        else:
            centers = place_centers(X, self.sigma2)
            weights = receptive_weights(X, centers, self.sigma2) * w[:, None]
            factors = []
            for m, center in enumerate(centers):
                keep = weights[:, m] > _MIN_WEIGHT
                feats = with_bias(X[keep] - center)
                factors.append(
                    _ConsistentFactor(feats, V[keep], weights[keep, m], gram=True)
                )
            self.centers_ = centers
            path = []
            for k, alpha in enumerate(alphas):
                est = self if k == 0 else copy.copy(self)
                fits = [factor.solve(alpha) for factor in factors]
                est.local_coefs_ = np.stack([coef for coef, _ in fits])
                est.alpha_ = np.array([a for _, a in fits])
                path.append(est)
            return path

    @single_threaded_method
    def predict(self, X):
        """Predict the (unconstrained) policy ``pi(x)``.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            States.

        Returns
        -------
        pi : ndarray of shape (n_samples, d) or (n_samples,)
            Policy outputs.
        """
        check_is_fitted(self)
        X = np.asarray(validate_states(self, X), dtype=np.float64)
        if self.model == "parametric":
            out = linear_in_features(self.basis_, X, self.coef_)
        else:
            mixture = LocalLinearMixture(self.centers_, self.sigma2, self.local_coefs_)
            out = mixture.predict(X)
        return out[:, 0] if self._y_1d else out

    @single_threaded_method
    def score(self, X, y, sample_weight=None):
        """One minus the normalised inconsistency; needs no ground truth.

        ``1 - sum_n w_n ||y_n - P_n pi(x_n)||^2 / sum_n w_n ||y_n - mean(y)||^2``
        with ``P_n = y_n y_n^T / ||y_n||^2`` (paper eq. 5 on held-out data).

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            States.
        y : array-like of shape (n_samples, d) or (n_samples,)
            Nullspace components or actions.
        sample_weight : array-like of shape (n_samples,), default=None
            Sample weights.

        Returns
        -------
        score : float
        """
        pi = self.predict(X)
        pi = pi.reshape(len(pi), -1)
        V = check_targets(y, *pi.shape)
        return 1.0 - inconsistency_error(V, pi, sample_weight=sample_weight)

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.regressor_tags.poor_score = True  # score() is consistency, not R^2
        return tags
