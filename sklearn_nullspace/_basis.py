"""Fixed feature maps ``phi(x)`` for the linear-in-parameters models.

Both step 1 (``v(x) = W phi(x)``) and step 2 (``pi(x) = W' phi(x)``) of the
two-step method use a feature map chosen by the user; these are the two the
paper uses: normalised Gaussian radial basis functions and the linear
features ``(x, 1)``. Both are ordinary scikit-learn transformers, so any other
transformer (``PolynomialFeatures``, ``SplineTransformer``...) works as well.
"""

import numbers

import numpy as np
from scipy.spatial.distance import cdist, pdist
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.cluster import KMeans
from sklearn.utils._param_validation import Interval, StrOptions
from sklearn.utils.validation import check_is_fitted

from sklearn_nullspace._threads import single_threaded_method
from sklearn_nullspace._validation import (
    MAX_MAGNITUDE,
    MIN_MAGNITUDE,
    validate_states,
)

__all__ = ["RBFFeatures", "LinearFeatures"]

# Rows per block in RBFFeatures.transform.
_TRANSFORM_BLOCK = 8192


def linear_in_features(basis, X, coef):
    """``basis.transform(X) @ coef.T`` in row blocks.

    Predictions of models linear in their features: the n_samples x n_basis
    feature matrix never exists at once, only one block of it.
    """
    out = np.empty((len(X), len(coef)))
    for start in range(0, len(X), _TRANSFORM_BLOCK):
        rows = slice(start, min(start + _TRANSFORM_BLOCK, len(X)))
        out[rows] = basis.transform(X[rows]) @ coef.T
    return out


class RBFFeatures(TransformerMixin, BaseEstimator):
    """Normalised Gaussian radial basis functions.

    Each feature is ``K(x - c_i) / sum_j K(x - c_j)`` (or the plain ``K(x - c_i)``
    with ``normalize=False``), ``K(z) = exp(-||z||^2 / (2 width^2))``, around
    ``n_centers`` centres placed on the training states.

    Parameters
    ----------
    n_centers : int, default=36
        Number of basis functions. With ``centers="grid"`` it must be a perfect
        power ``k ** n_features`` (a ``k x ... x k`` grid), e.g. 36 in 2-D.
    width : "mean_distance" or float, default="mean_distance"
        Standard deviation of the Gaussian kernels. ``"mean_distance"`` uses the
        mean of the distances between all pairs of centres, as in the paper and
        the authors' toolbox. A float is used as is (in the units of ``X``).
    centers : {"kmeans", "grid"}, default="kmeans"
        ``"kmeans"`` runs :class:`sklearn.cluster.KMeans` on the training states;
        ``"grid"`` spans a regular grid over their bounding box (the paper's
        toy set-up).
    normalize : bool, default=True
        Divide by the sum of the kernels, so the features sum to one.
    random_state : int, RandomState instance or None, default=None
        Seeds k-means. Pass an int for repeatable centres.

    Attributes
    ----------
    centers_ : ndarray of shape (n_centers, n_features_in_)
        The centres.
    width_ : float
        The kernel width used.
    n_features_in_ : int
        Number of features seen during fit.
    feature_names_in_ : ndarray of shape (n_features_in_,)
        Names of features seen during fit, when ``X`` has string column names.

    See Also
    --------
    LinearFeatures : The features ``(x, 1)``.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_nullspace import RBFFeatures
    >>> X = np.random.default_rng(0).uniform(-2, 2, size=(100, 2))
    >>> phi = RBFFeatures(n_centers=9, centers="grid").fit_transform(X)
    >>> phi.shape, bool(np.allclose(phi.sum(axis=1), 1.0))
    ((100, 9), True)
    """

    _parameter_constraints = {
        "n_centers": [Interval(numbers.Integral, 1, None, closed="left")],
        "width": [
            StrOptions({"mean_distance"}),
            Interval(numbers.Real, MIN_MAGNITUDE, MAX_MAGNITUDE, closed="both"),
        ],
        "centers": [StrOptions({"kmeans", "grid"})],
        "normalize": ["boolean"],
        "random_state": ["random_state"],
    }

    def __init__(
        self,
        n_centers=36,
        *,
        width="mean_distance",
        centers="kmeans",
        normalize=True,
        random_state=None,
    ):
        self.n_centers = n_centers
        self.width = width
        self.centers = centers
        self.normalize = normalize
        self.random_state = random_state

    @single_threaded_method
    def fit(self, X, y=None):
        """Place the centres on ``X`` and choose the width.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Training states.
        y : None
            Ignored.

        Returns
        -------
        self : RBFFeatures
            The fitted transformer.
        """
        self._validate_params()
        X = validate_states(self, X, reset=True, dtype=[np.float64, np.float32])
        if self.centers == "grid":
            self.centers_ = self._grid_centers(X)
        else:
            if X.shape[0] < self.n_centers:
                raise ValueError(
                    f"RBFFeatures with n_centers={self.n_centers} needs at least as "
                    f"many samples, got {X.shape[0]} sample(s)."
                )
            kmeans = KMeans(self.n_centers, n_init=3, random_state=self.random_state)
            self.centers_ = kmeans.fit(X).cluster_centers_.astype(np.float64)
        if self.width == "mean_distance":
            distances = pdist(self.centers_)
            width = distances.mean() if distances.size else 1.0
            self.width_ = float(width) if width > 0 else 1.0
        else:
            self.width_ = float(self.width)
        return self

    def _grid_centers(self, X):
        n_features = X.shape[1]
        per_axis = round(self.n_centers ** (1.0 / n_features))
        if per_axis**n_features != self.n_centers:
            raise ValueError(
                f'centers="grid" needs n_centers to be k ** n_features; '
                f"n_centers={self.n_centers} is not a power of {n_features} "
                f"(n_features={n_features})."
            )
        axes = [
            np.linspace(lo, hi, per_axis)
            for lo, hi in zip(X.min(0), X.max(0), strict=True)
        ]
        mesh = np.meshgrid(*axes, indexing="ij")
        return np.column_stack([m.ravel() for m in mesh]).astype(np.float64)

    @single_threaded_method
    def transform(self, X):
        """Evaluate the basis functions.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            States.

        Returns
        -------
        phi : ndarray of shape (n_samples, n_centers)
            Feature values, float64.
        """
        check_is_fitted(self)
        X = np.asarray(
            validate_states(self, X, dtype=[np.float64, np.float32]),
            dtype=np.float64,
        )
        phi = np.empty((len(X), len(self.centers_)))
        # Row blocks: the distance and exponential temporaries stay at
        # _TRANSFORM_BLOCK x n_centers, so a million samples need one
        # n_samples x n_centers array (the output), not three.
        for start in range(0, len(X), _TRANSFORM_BLOCK):
            rows = slice(start, min(start + _TRANSFORM_BLOCK, len(X)))
            phi[rows] = self._kernels(X[rows])
        return phi

    def _kernels(self, X):
        exponent = -0.5 * cdist(X, self.centers_, "sqeuclidean")
        exponent /= self.width_**2
        if not self.normalize:
            return np.exp(exponent)
        # Shift by the row maximum so points far from every centre stay finite.
        exponent -= exponent.max(axis=1, keepdims=True)
        phi = np.exp(exponent)
        phi /= phi.sum(axis=1, keepdims=True)
        return phi

    def get_feature_names_out(self, input_features=None):
        """Names ``rbf0, rbf1, ...`` of the output features."""
        check_is_fitted(self)
        return np.asarray([f"rbf{i}" for i in range(len(self.centers_))], dtype=object)


class LinearFeatures(TransformerMixin, BaseEstimator):
    """The linear features ``xbar = (x, 1)``.

    With these, a model ``W xbar`` is a globally linear (affine) map of the
    state, the paper's linear policy model.

    Attributes
    ----------
    n_features_in_ : int
        Number of features seen during fit.
    feature_names_in_ : ndarray of shape (n_features_in_,)
        Names of features seen during fit, when ``X`` has string column names.

    See Also
    --------
    RBFFeatures : Normalised Gaussian radial basis functions.

    Examples
    --------
    >>> from sklearn_nullspace import LinearFeatures
    >>> LinearFeatures().fit_transform([[1.0, 2.0]])
    array([[1., 2., 1.]])
    """

    @single_threaded_method
    def fit(self, X, y=None):
        """Record the number of input features.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Training states.
        y : None
            Ignored.

        Returns
        -------
        self : LinearFeatures
            The fitted transformer.
        """
        validate_states(self, X, reset=True, dtype=[np.float64, np.float32])
        return self

    @single_threaded_method
    def transform(self, X):
        """Append a column of ones.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            States.

        Returns
        -------
        xbar : ndarray of shape (n_samples, n_features + 1)
            ``(x, 1)`` per row, float64.
        """
        check_is_fitted(self)
        X = validate_states(self, X, dtype=[np.float64, np.float32])
        return np.column_stack([np.asarray(X, dtype=np.float64), np.ones(len(X))])

    def get_feature_names_out(self, input_features=None):
        """Input feature names followed by ``"1"``."""
        check_is_fitted(self)
        names = getattr(self, "feature_names_in_", None)
        if names is None:
            names = [f"x{i}" for i in range(self.n_features_in_)]
        return np.asarray([*names, "1"], dtype=object)
