"""One step-1 problem: the projection error E1 of one group (or local model).

For the samples of one group (one task constraint ``A_k``) step 1 learns
``v(x)`` with ``v(x_n) ~ ns_n`` by minimising the paper's eq. (8),

    E1 = sum_n w_n || P~_n u_n - v(x_n) ||^2,   P~_n = v_n v_n^T / ||v_n||^2,

with Levenberg-Marquardt (:mod:`sklearn_nullspace._lm`). An
:class:`E1Problem` holds what every run on that group shares: the
orthonormalised features, the actions and weights, the ridge and the
refinement's penalty. The search over starts lives in
:mod:`sklearn_nullspace._search`.
"""

import numpy as np
import scipy.linalg

from sklearn_nullspace._lm import (
    Orthonormal,
    e1_residuals,
    khatri_rao_gram,
    khatri_rao_rhs,
    levenberg_marquardt_e1,
)
from sklearn_nullspace._local import place_centers, receptive_weights, with_bias
from sklearn_nullspace._penalties import (
    anchor_path,
    anchored_penalty,
    smoothing_penalty,
)
from sklearn_nullspace._threads import single_threaded

# Relative E1 below which a start is taken to be in the zero-residual basin.
_ZERO_RESIDUAL = 1e-10
# Relative tolerance of the intermediate stages of the anchored continuation.
_STAGE_TOL = 1e-4
# Local models whose receptive field holds less weight than this many
# samples per parameter column are skipped (too little data).
_MIN_EFFECTIVE_SAMPLES = 2.0
# Samples lighter than this in a receptive field are left out of its fit.
_MIN_WEIGHT = 1e-6


class E1Problem:
    """One weighted E1 fit: orthonormal features, actions, weights, penalty.

    Parameters
    ----------
    features : ndarray of shape (n_samples, m)
        The model's features at the samples; with ``owned=True`` their buffer
        is reused for the orthonormal features.
    U : ndarray of shape (n_samples, d)
        Actions.
    weights : ndarray of shape (n_samples,) or None
        Sample weights (a local model's receptive field), or None.
    alpha : float
        Ridge penalty on the feature weights.
    rcond : float
        Relative singular-value cut-off of the orthonormalisation.
    smoothing : float, default=0.0
        Weight of the curvature penalty of the refinement runs.
    curvature : callable or None, default=None
        ``curvature(basis)`` returns the curvature Gram matrix of the
        orthonormal features (:func:`~sklearn_nullspace._penalties.curvature_gram`).
        With ``smoothing > 0`` it becomes the penalty of the runs with
        ``refine=True`` (:func:`~sklearn_nullspace._penalties.smoothing_penalty`);
        the search over starts uses the ridge alone.
    owned : bool, default=True
        Whether ``features`` may be overwritten.
    """

    def __init__(
        self,
        features,
        U,
        weights,
        alpha,
        rcond,
        smoothing=0.0,
        curvature=None,
        owned=True,
    ):
        # The features are the fit's largest array and used for nothing else:
        # their buffer becomes Q's (one n x m array per group, not two).
        self.basis = Orthonormal(
            features, weights, rcond=rcond, overwrite_features=owned
        )
        self.U = U
        self.weights = weights
        if alpha > 0:
            self.ridge = alpha / self.basis.svals**2
        else:
            self.ridge = np.zeros(self.basis.rank)
        self.penalty = self.ridge if alpha > 0 else None
        w = np.ones(len(U)) if weights is None else weights
        self.scale = float(w @ (U * U).sum(axis=1))
        self._curvature, self._curvature_gram = curvature, None
        self.set_smoothing(smoothing)
        mean_sq = self.scale / max(w.sum(), np.finfo(float).tiny)
        self.eps2 = 1e-12 * mean_sq

    def set_smoothing(self, smoothing):
        """Make ``smoothing`` the weight of the refinement's curvature penalty."""
        self.refine_penalty = None
        if smoothing > 0 and self._curvature is not None:
            if self._curvature_gram is None:  # the same for every weight
                self._curvature_gram = self._curvature(self.basis)
            self.refine_penalty = smoothing_penalty(
                self._curvature_gram, smoothing, self.penalty
            )

    def held_out_outputs(self, C, parts, refined):
        """Outputs on each part of the rows of the fit without that part.

        The fit without the rows ``B`` is approximated by one Gauss-Newton
        step from the kept fit's coefficients ``C`` on the objective without
        them (with the refinement's penalty if ``refined``)::

            C_B = C - (H - H_B)^-1 (g - g_B),

        with ``H`` and ``g`` the Gauss-Newton matrix and gradient of the
        whole objective at ``C`` and ``H_B``, ``g_B`` the rows' share. The
        features stay those of all the rows. It costs two Gram matrices and
        one solve per part instead of a refit with its start search.

        Parameters
        ----------
        C : ndarray of shape (d, rank)
            Coefficients of a kept fit of this problem.
        parts : list of ndarray of int
            Row indices of each held-out part.
        refined : bool
            Whether ``C`` minimises the refinement's objective (else the
            search's, the ridge alone).

        Returns
        -------
        outputs : list of ndarray of shape (len(part), d)
            ``v`` at each part's rows under its approximate refit.
        """
        Q = self.basis.Q
        d, rank = C.shape
        r, G = e1_residuals(Q @ C.T, self.U, self.eps2)
        w = self.weights
        H = khatri_rao_gram(G, Q, w)
        grad = khatri_rao_rhs(G, Q, r, w).ravel()
        penalty = self.refine_penalty if refined else self.penalty
        if penalty is not None:
            if penalty.ndim == 1:
                H[np.diag_indices_from(H)] += np.tile(penalty, d)
                grad += np.tile(penalty, d) * C.ravel()
            else:
                H += np.kron(np.eye(d), penalty)
                grad += (C @ penalty).ravel()
        outputs = []
        for rows in parts:
            wb = None if w is None else w[rows]
            H_kept = H - khatri_rao_gram(G[rows], Q[rows], wb)
            g_kept = grad - khatri_rao_rhs(G[rows], Q[rows], r[rows], wb).ravel()
            try:
                step = scipy.linalg.solve(H_kept, -g_kept, assume_a="pos")
            except (np.linalg.LinAlgError, scipy.linalg.LinAlgError):
                # Features the kept rows do not excite: the least-norm step.
                step = scipy.linalg.lstsq(H_kept, -g_kept)[0]
            outputs.append(Q[rows] @ (C + step.reshape(d, rank)).T)
        return outputs

    def exact(self, res):
        """Whether an LM result is in the zero-residual basin."""
        return res.e1 <= _ZERO_RESIDUAL * self.scale

    def wrong_way(self, C):
        """Whether the model with coefficients ``C`` has any ``v . u < 0``."""
        V = self.basis.Q @ C.T
        return bool(np.any(np.einsum("ij,ij->i", V, self.U) < 0))

    def reprojected_start(self, C):
        """Least-squares fit of ``P~ u`` under the model with coefficients ``C``."""
        V = self.basis.Q @ C.T
        vv = np.einsum("ij,ij->i", V, V)
        coef = np.einsum("ij,ij->i", V, self.U) / np.maximum(vv, self.eps2)
        return self.least_squares(V * coef[:, None])

    def least_squares(self, T):
        """Coefficients of the (weighted) least-squares fit of targets ``T``."""
        Tw = T if self.weights is None else T * self.weights[:, None]
        return (self.basis.Q.T @ Tw).T

    def run(self, C0, max_iter, tol, lam0=None, refine=False):
        """One LM run from ``C0``; ``refine=True`` adds the curvature penalty."""
        # One BLAS thread per run (also in joblib's worker processes): the
        # matrices are small (d*m <= a few hundred), where OpenBLAS threads
        # only cost -- 70x slower Cholesky when the cores are busy -- and
        # parallelism comes from running starts side by side.
        penalty = self.refine_penalty if refine else self.penalty
        with single_threaded():
            return self._run(C0, max_iter, tol, lam0, penalty)

    def run_anchored(self, anchor, max_iter, tol):
        """Continuation from the direct fit down to the anchor weight ``anchor``.

        Each stage minimises ``E1 + mu sum_n w_n ||v_n - v_direct(x_n)||^2``
        (in orthonormal coordinates the second term is ``mu ||C - C_direct||^2``)
        from the previous stage's solution, with ``mu`` falling from 1 by
        factors of sqrt(10) to ``anchor``; ``max_iter`` applies per stage.
        """
        direct = self.least_squares(self.U)
        path = anchor_path(anchor)
        C, n_iter, converged = direct, 0, True
        with single_threaded():
            for stage, mu in enumerate(path):
                penalty, center = anchored_penalty(self.ridge, mu, direct)
                # Intermediate stages only need to land in the right basin.
                last = stage == len(path) - 1
                stage_tol = tol if last else max(tol, _STAGE_TOL)
                res = self._run(C, max_iter, stage_tol, None, penalty, center)
                C, n_iter = res.coef, n_iter + res.n_iter
                converged = converged and res.converged
        res.n_iter, res.converged = n_iter, converged
        return res

    def _run(self, C0, max_iter, tol, lam0, penalty, center=None):
        return levenberg_marquardt_e1(
            self.basis.Q,
            self.U,
            C0,
            weights=self.weights,
            penalty=penalty,
            center=center,
            eps2=self.eps2,
            max_iter=max_iter,
            tol=tol,
            lam0=lam0,
        )


def local_linear_problems(X, U, sigma2, alpha, rcond, sample_weight=None):
    """The E1 problems of one group's locally linear model (paper Sec. III-B).

    Each local model is fitted on the samples its receptive field weights
    more than ``_MIN_WEIGHT``, with those weights, in the features
    ``(x - c_m, 1)``; a field holding less weight than
    ``_MIN_EFFECTIVE_SAMPLES`` samples per parameter column is skipped.
    ``sample_weight`` multiplies the receptive-field weights.

    Returns
    -------
    centers : ndarray of shape (n_centers, n_features)
    skipped : ndarray of shape (n_centers,) of bool
    problems : list of (int, ndarray of bool, E1Problem)
        Per kept local model: its index, the samples it uses, its problem.
    """
    centers = place_centers(X, sigma2)
    weights = receptive_weights(X, centers, sigma2)
    if sample_weight is not None:
        weights *= sample_weight[:, None]
    skipped = np.zeros(len(centers), dtype=bool)
    problems = []
    for m in range(len(centers)):
        keep = weights[:, m] > _MIN_WEIGHT
        if weights[keep, m].sum() < _MIN_EFFECTIVE_SAMPLES * (X.shape[1] + 1):
            skipped[m] = True
            continue
        features = with_bias(X[keep] - centers[m])
        problems.append(
            (m, keep, E1Problem(features, U[keep], weights[keep, m], alpha, rcond))
        )
    return centers, skipped, problems
