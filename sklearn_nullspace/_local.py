"""Locally linear models with Gaussian receptive fields (paper Sec. III-B).

Each local model ``m`` has an isotropic Gaussian receptive field
``w_m(x) = exp(-||x - c_m||^2 / (2 sigma2))`` and a linear map ``B_m`` of
``(x - c_m, 1)``. Centres are placed greedily so that every training state is
weighted at least ``threshold`` by one centre; predictions mix the local
models with the normalised weights ``w_m(x) / sum_j w_j(x)``.

One mixture, :class:`LocalLinearMixture`, makes the predictions of every
locally linear model in the package: step 1's components
(``NullspaceComponentRegressor(model="local_linear")``), step 2's policy
(``ConstraintConsistentPolicy(model="local_linear")``) and the direct
baseline :class:`LocalLinearRegressor`. They differ only in how each local
model is fitted.
"""

import numbers

import numpy as np
from scipy.spatial.distance import cdist
from sklearn.base import BaseEstimator, MultiOutputMixin, RegressorMixin
from sklearn.utils._param_validation import Interval
from sklearn.utils.validation import (
    _check_sample_weight,
    _num_samples,
    check_is_fitted,
)

from sklearn_nullspace._threads import single_threaded_method
from sklearn_nullspace._validation import (
    validate_states,
    validate_states_targets,
)

__all__ = ["LocalLinearRegressor"]


def place_centers(X, sigma2, threshold=0.7):
    """Greedy covering: a new centre at each state no centre weights enough.

    Parameters
    ----------
    X : ndarray of shape (n_samples, n_features)
        States, scanned in order.
    sigma2 : float
        Receptive-field variance.
    threshold : float, default=0.7
        Minimum weight every state gets from its best centre.

    Returns
    -------
    centers : ndarray of shape (n_centers, n_features)
    """
    # w >= threshold  <=>  ||x - c||^2 <= radius2
    radius2 = -2.0 * sigma2 * np.log(threshold)
    covered = np.zeros(len(X), dtype=bool)
    centers = []
    # One pass per centre (tens), each vectorised over all samples.
    while not covered.all():
        first = int(np.argmin(covered))
        center = X[first]
        centers.append(center)
        covered |= ((X - center) ** 2).sum(axis=1) <= radius2
    return np.asarray(centers)


def receptive_weights(X, centers, sigma2):
    """Unnormalised weights ``w_m(x_n)``, of shape (n_samples, n_centers)."""
    return np.exp(-0.5 * cdist(X, centers, "sqeuclidean") / sigma2)


def mixture_weights(X, centers, sigma2):
    """Normalised weights ``w_m / sum_j w_j`` that stay finite far from all centres."""
    log_w = -0.5 * cdist(X, centers, "sqeuclidean") / sigma2
    log_w -= log_w.max(axis=1, keepdims=True)
    w = np.exp(log_w)
    return w / w.sum(axis=1, keepdims=True)


def with_bias(X):
    """The local-model features ``xbar = (x, 1)``."""
    return np.column_stack([X, np.ones(len(X))])


class LocalLinearMixture:
    """Normalised mixture of local linear models ``B_m (x - c_m, 1)``.

    Parameters
    ----------
    centers : ndarray of shape (n_models, n_features)
        Receptive-field centres ``c_m``.
    sigma2 : float
        Receptive-field variance.
    coefs : ndarray of shape (n_models, n_outputs, n_features + 1)
        Local maps ``B_m``.
    """

    def __init__(self, centers, sigma2, coefs):
        self.centers = centers
        self.sigma2 = sigma2
        self.coefs = coefs

    def predict(self, X):
        """Mixed predictions at ``X``, of shape (n_samples, n_outputs)."""
        mix = mixture_weights(X, self.centers, self.sigma2)
        out = np.zeros((len(X), self.coefs.shape[1]))
        for m, center in enumerate(self.centers):
            out += mix[:, m : m + 1] * (with_bias(X - center) @ self.coefs[m].T)
        return out


class LocalLinearRegressor(MultiOutputMixin, RegressorMixin, BaseEstimator):
    """Locally weighted linear regression: the paper's direct baseline.

    Each local model is the weighted least-squares fit of ``(x - c_m, 1)`` to
    the targets, with the weights of its Gaussian receptive field; the
    prediction mixes the local models with normalised weights. Fitted on
    actions ``u``, this is the paper's direct policy learning (eq. 4) with
    locally linear models, the baseline of its 7-DOF experiment: it learns
    the average action, task part included, not the nullspace policy.

    Parameters
    ----------
    sigma2 : float, default=0.25
        Receptive-field variance, in squared units of ``X`` (the paper's 0.25
        for joint angles in radians). Smaller fields follow the data more
        closely and need more samples per field.

    Attributes
    ----------
    centers_ : ndarray of shape (n_local_models, n_features_in_)
        Receptive-field centres: every training state is weighted at least
        0.7 by one of them.
    coefs_ : ndarray of shape (n_local_models, n_outputs, n_features_in_ + 1)
        Local models ``B_m`` acting on ``(x - c_m, 1)``.
    n_features_in_ : int
        Number of features seen during fit.
    feature_names_in_ : ndarray of shape (n_features_in_,)
        Names of features seen during fit, when ``X`` has string column names.

    See Also
    --------
    ConstraintConsistentPolicy : The same local models fitted by CCL.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_nullspace import LocalLinearRegressor
    >>> rng = np.random.default_rng(0)
    >>> X = rng.uniform(-1, 1, size=(200, 2))
    >>> y = np.column_stack([np.sin(X[:, 0]), X[:, 1] ** 2])
    >>> est = LocalLinearRegressor(sigma2=0.1).fit(X, y)
    >>> bool(est.score(X, y) > 0.95)
    True
    """

    _parameter_constraints = {
        "sigma2": [Interval(numbers.Real, 0, None, closed="neither")],
    }

    def __init__(self, sigma2=0.25):
        self.sigma2 = sigma2

    @single_threaded_method
    def fit(self, X, y, sample_weight=None):
        """Place the receptive fields and fit every local model.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            States.
        y : array-like of shape (n_samples, n_outputs) or (n_samples,)
            Targets, e.g. actions ``u``.
        sample_weight : array-like of shape (n_samples,), default=None
            Sample weights, multiplied into the receptive-field weights.

        Returns
        -------
        self : LocalLinearRegressor
            The fitted estimator.
        """
        self._validate_params()
        X, Y, self._y_1d = validate_states_targets(self, X, y)
        w = _check_sample_weight(sample_weight, X, ensure_non_negative=True)
        if not np.any(w > 0):
            raise ValueError("sample_weight is zero for every sample: nothing to fit.")
        self.centers_ = place_centers(X[w > 0], self.sigma2)
        weights = receptive_weights(X, self.centers_, self.sigma2)
        if sample_weight is not None:
            weights *= w[:, None]
        # All local models' weighted normal equations in (x, 1) at once, by
        # two matmuls over the samples: a local fit in (x - c, 1) is the same
        # line, its offset moved to c.
        xb = with_bias(X)
        n, p = xb.shape
        outer = (xb[:, :, None] * xb[:, None, :]).reshape(n, p * p)
        gram = (weights.T @ outer).reshape(-1, p, p)
        rhs = weights.T @ (xb[:, :, None] * Y[:, None, :]).reshape(n, -1)
        rhs = rhs.reshape(-1, p, Y.shape[1])
        coefs = np.linalg.pinv(gram, rcond=1e-12, hermitian=True) @ rhs
        slopes = coefs[:, :-1]
        moved = np.einsum("mi,mij->mj", self.centers_, slopes)[:, None, :]
        offsets = coefs[:, -1:] + moved
        self.coefs_ = np.concatenate([slopes, offsets], axis=1).transpose(0, 2, 1)
        return self

    @single_threaded_method
    def predict(self, X):
        """Predict the mixture of the local models at ``X``.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            States.

        Returns
        -------
        y : ndarray of shape (n_samples, n_outputs) or (n_samples,)
        """
        check_is_fitted(self)
        X = np.asarray(validate_states(self, X), dtype=np.float64)
        out = LocalLinearMixture(self.centers_, self.sigma2, self.coefs_).predict(X)
        return out[:, 0] if self._y_1d else out

    @single_threaded_method
    def score(self, X, y, sample_weight=None):
        """Coefficient of determination R^2 of the predictions.

        As :meth:`sklearn.base.RegressorMixin.score`, but it needs two or more
        samples (R^2 of one sample is undefined).

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            States.
        y : array-like of shape (n_samples, n_outputs) or (n_samples,)
            True targets.
        sample_weight : array-like of shape (n_samples,), default=None
            Sample weights.

        Returns
        -------
        score : float
        """
        if _num_samples(X) < 2:
            raise ValueError(
                "score needs two or more samples: R^2 of one is undefined."
            )
        return super().score(X, y, sample_weight=sample_weight)
