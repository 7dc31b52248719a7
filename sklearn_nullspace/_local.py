"""Receptive fields of the locally linear models (paper Sec. III-B).

Each local model ``m`` has an isotropic Gaussian receptive field
``w_m(x) = exp(-||x - c_m||^2 / (2 sigma2))``. Centres are placed greedily so
that every training state is weighted at least ``threshold`` by one centre;
predictions mix the local models with the normalised weights
``w_m(x) / sum_j w_j(x)``.
"""

import numpy as np
from scipy.spatial.distance import cdist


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
