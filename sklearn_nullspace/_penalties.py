"""Penalties of step 1 beyond E1: the curvature (smoothing) and the anchor.

Both are quadratic in the orthonormal coefficients ``C`` of ``v(x) = C q(x)``
(``q`` the orthonormalised features, :class:`~sklearn_nullspace._lm.Orthonormal`):

- the *curvature* penalty ``smoothing * sum_i C_i P C_i^T``, with ``P`` the
  Gram matrix of the features' second derivatives at the training states
  (:func:`curvature_gram`) normalised to a mean eigenvalue of one, chooses
  the smoothest ``v`` where E1 leaves it free (where a single trajectory
  passes);
- the *anchor* ``mu sum_n w_n ||v_n - v_direct(x_n)||^2 = mu ||C - C_direct||^2``
  keeps ``v`` near the direct (least-squares) fit of the actions, which
  selects the largest consistent component where the nullspace has more
  than one dimension; it is applied by a continuation over ``mu``
  (:func:`anchor_path`).
"""

import numpy as np

from sklearn_nullspace._lm import CHUNK_SIZE

# Finite-difference step of the curvature penalty, relative to the spread of
# each state coordinate.
_CURVATURE_STEP = 1e-3
# Mean squared second derivative per unit-norm direction, relative to
# n_features^2 / var(x)^2, below which the features count as uncurved.
_CURVATURE_NOISE = 1e-8


def curvature_gram(transform, X, ortho, rel_step=_CURVATURE_STEP):
    """Gram matrix of the second derivatives of the orthonormal features.

    ``sum_n sum_kl ||d^2 q(x_n) / dx_k dx_l||^2`` as a quadratic form: with
    ``v(x) = C q(x)``, ``sum_i C_i P C_i^T`` is the summed squared Frobenius
    norm of the Hessians of the components of ``v`` at the training states (a
    thin-plate-like roughness). Derivatives are central finite differences of
    ``transform``, so any feature map works; the step is ``rel_step`` times
    each state coordinate's standard deviation.

    Parameters
    ----------
    transform : callable
        The fitted feature map, ``transform(X) -> (n_samples, m)``.
    X : ndarray of shape (n_samples, n_features)
        Training states.
    ortho : Orthonormal
        The orthonormalised features of ``transform(X)``.
    rel_step : float
        Relative finite-difference step.

    Returns
    -------
    P : ndarray of shape (rank, rank)
        Zero when the features have no curvature above the finite-difference
        noise (e.g. features linear in ``x``).
    """
    n, dim = X.shape
    std = X.std(axis=0)
    h = rel_step * np.where(std > 0, std, 1.0)

    def q(Z):
        return (transform(Z) @ ortho.V) / ortho.svals

    P = np.zeros((ortho.rank, ortho.rank))
    # Row blocks: the shifted feature matrices exist one block at a time, so
    # memory stays bounded whatever the number of samples.
    for start in range(0, n, CHUNK_SIZE):
        rows = slice(start, min(start + CHUNK_SIZE, n))
        Xb, centre = X[rows], ortho.Q[rows]

        def shifted(k, a, j=None, b=0, Xb=Xb):
            Z = Xb.copy()
            Z[:, k] += a * h[k]
            if j is not None:
                Z[:, j] += b * h[j]
            return q(Z)

        for k in range(dim):
            D = (shifted(k, 1) - 2.0 * centre + shifted(k, -1)) / h[k] ** 2
            P += D.T @ D
            for j in range(k + 1, dim):
                D = (
                    shifted(k, 1, j, 1)
                    - shifted(k, 1, j, -1)
                    - shifted(k, -1, j, 1)
                    + shifted(k, -1, j, -1)
                ) / (4.0 * h[k] * h[j])
                P += 2.0 * (D.T @ D)  # d2/dkdj and d2/djdk
    # Features linear in x leave only finite-difference noise (relative
    # ~1e-10 for the second differences): report no curvature, or the
    # normalisation in smoothing_penalty would blow the noise up to a random
    # penalty.
    scale = dim**2 / max(float(np.mean(std**2)), np.finfo(float).tiny) ** 2
    if np.trace(P) <= _CURVATURE_NOISE * scale * ortho.rank:
        P[:] = 0.0
    return P


def smoothing_penalty(P, smoothing, ridge=None):
    """The refinement's penalty matrix from a curvature Gram ``P``.

    ``P`` is normalised to a mean eigenvalue of one and scaled by
    ``smoothing``. In orthonormal coordinates ``||C||^2 = sum_n w_n ||v_n||^2``,
    so a ``v`` of average roughness is charged ``smoothing`` times its own
    weighted energy: the penalty is in E1's units whatever the units of the
    actions, the number of samples or the scale of the weights, and
    ``smoothing`` is dimensionless. The ridge, if any, is added on the
    diagonal.

    Returns
    -------
    penalty : ndarray of shape (rank, rank) or None
        None when ``P`` has no curvature (nothing to penalise).
    """
    mean_eig = np.trace(P) / len(P)
    if mean_eig <= 0:
        return None
    P = smoothing * P / mean_eig
    if ridge is not None:
        P[np.diag_indices_from(P)] += ridge
    return P


def anchor_path(anchor):
    """Anchor weights of the continuation: 1, 10^-0.5, ... then ``anchor``."""
    # Stages closer than a factor 10^0.25 to ``anchor`` would repeat the last.
    path = [mu for mu in 10.0 ** (-0.5 * np.arange(40)) if mu > anchor * 10**0.25]
    return path + [anchor]


def anchored_penalty(ridge, mu, direct):
    """Diagonal penalty and centre of one anchored stage.

    ``ridge C^2 + mu (C - D)^2 = (ridge + mu) (C - mu D / (ridge + mu))^2 +
    const``: a ridge around a shifted centre.
    """
    penalty = ridge + mu
    return penalty, direct * (mu / penalty)
