"""Step 1: learn the nullspace component of motion, one model per task space.

For the samples of one group (one task constraint ``A_k``) we learn ``v(x)``
with ``v(x_n) ~ ns_n`` by minimising the paper's eq. (8),

    E1 = sum_n || P~_n u_n - v(x_n) ||^2,   P~_n = v_n v_n^T / ||v_n||^2,

with Levenberg-Marquardt (see ``_lm``). E1 is non-convex: its global minimum
is zero at ``v = ns`` (noise-free, representable case), and it has local
minima. How we find the global one (measured in
``benchmarks/bench_step1_robustness.py``):

- the features are orthonormalised, so LM works in a well-conditioned space;
- several starts: the direct fit of ``u`` (what the authors' toolbox does),
  the *local-differences* fits (below), and ``n_restarts`` random
  perturbations of those; purely random weights almost never reach the
  global minimum and are not used;
- the deterministic starts run a short screening phase first; the
  perturbed ones only where none of them fitted exactly; the best continue,
  and the one with the lowest training E1 is kept;
- a kept fit that points against ``u`` at some sample (``v . u < 0``, while
  ``ns . u = ||ns||^2 >= 0``) is restarted from the fit of its own
  projections ``P~ u`` and from wider local differences, which leads out of
  the local minima we met (``NullspaceComponentRegressor._escape``).

Local-differences start. Trajectories with different task commands that
pass through the same region differ in their actions by ``A^+ (b_n - b_m)``,
which lies in the task space (the row space of ``A``); what varies smoothly
with the state (the nullspace component) does not. So the residuals of a
local affine fit of the actions on the states span the task space, and
removing their principal directions from ``u`` estimates ``ns`` without
knowing ``A`` (:func:`local_nullspace_targets`). The task-space dimension is
not known either: every rank 1 ... d-1 gives one start and E1 decides. Where
only one trajectory passes, nothing is left to estimate from, and the start
is poor; the direct start and the restarts cover that case.
"""

import numbers
import warnings

import numpy as np
from sklearn.base import BaseEstimator, MultiOutputMixin, RegressorMixin, clone
from sklearn.exceptions import ConvergenceWarning
from sklearn.neighbors import NearestNeighbors
from sklearn.utils import check_random_state
from sklearn.utils._param_validation import HasMethods, Interval, StrOptions
from sklearn.utils.parallel import Parallel, delayed
from sklearn.utils.validation import check_is_fitted, validate_data
from threadpoolctl import ThreadpoolController

from sklearn_nullspace._basis import RBFFeatures, linear_in_features
from sklearn_nullspace._lm import CHUNK_SIZE, Orthonormal, levenberg_marquardt_e1
from sklearn_nullspace._local import (
    mixture_weights,
    place_centers,
    receptive_weights,
    with_bias,
)
from sklearn_nullspace._validation import (
    as_2d_targets,
    check_groups,
    check_known_groups,
    check_targets,
)
from sklearn_nullspace.metrics import projection_error

__all__ = ["NullspaceComponentRegressor"]

# Relative E1 below which a start is taken to be in the zero-residual basin.
_ZERO_RESIDUAL = 1e-10
# Local models whose receptive field holds less weight than this many
# samples per parameter column are skipped (too little data).
_MIN_EFFECTIVE_SAMPLES = 2.0
# Samples lighter than this in a receptive field are left out of its fit.
_MIN_WEIGHT = 1e-6
# Relative singular-value cut-off of the orthonormalised features: directions
# the training states barely excite would need huge weights and extrapolate
# wildly between samples.
_RCOND = 1e-10
# Finite-difference step of the curvature penalty, relative to the spread of
# each state coordinate.
_CURVATURE_STEP = 1e-3
# Mean squared second derivative per unit-norm direction, relative to
# n_features^2 / var(x)^2, below which the features count as uncurved.
_CURVATURE_NOISE = 1e-8
# Neighbourhood size of the local-differences starts (resolves a constraint
# that varies with the state), and the wider one of the escape starts, which
# averages out the spread of the first samples of trajectories that start
# apart (toy sinusoidal problems: two groups of 40 that stalled in local
# minima from 30 neighbours alone; as a search start it displaced better ones).
_NEIGHBOURS = 30
_WIDE_NEIGHBOURS = 100
# Neighbour rows (samples x neighbours) per block in the local-differences
# estimate: bounds its (block, n_neighbors, d) temporaries.
_NEIGHBOUR_BLOCK = 8192 * 30
# LM iterations every start gets before the best are continued (robustness
# benchmark: 15 kept the quality of 30 at 75 % of the time; 8 lost some).
_SCREEN_ITER = 15
# Rounds of escape restarts (NullspaceComponentRegressor._escape), and the
# relative decrease of the objective a restart must bring to be kept.
_ESCAPE_ROUNDS = 3
_ESCAPE_GAIN = 1e-2
# Relative tolerance of the intermediate stages of the anchored continuation.
_STAGE_TOL = 1e-4


_CONTROLLER = []


def _one_blas_thread():
    """Context manager limiting BLAS to one thread.

    The controller (which scans the loaded libraries, ~3 ms) is made once
    per process: a fit runs dozens of short LM runs, and scanning for each
    took 7 % of a small fit.
    """
    if not _CONTROLLER:
        _CONTROLLER.append(ThreadpoolController())
    return _CONTROLLER[0].limit(limits=1, user_api="blas")


def local_nullspace_targets(X, U, rank, n_neighbors=30):
    """Estimate ``ns`` by removing the local task-space directions from ``u``.

    Around each state, an affine fit of the actions of its ``n_neighbors``
    nearest neighbours on their states absorbs everything that varies smoothly
    with the state -- the nullspace component, and the task command along a
    single trajectory. What is left is the spread of the task commands of
    different trajectories through the same region, ``A^+ (b_m - b_mean)``,
    which lies in the task space. Its ``rank`` principal directions estimate
    the task space; projecting them out of ``u`` estimates ``N u = ns``.

    Parameters
    ----------
    X : ndarray of shape (n_samples, n_features)
        States of one task space.
    U : ndarray of shape (n_samples, d)
        Actions.
    rank : int or sequence of int
        Assumed task-space dimension ``k`` (1 <= k < d); a sequence gives one
        estimate per rank from one neighbour search and one set of local fits.
    n_neighbors : int, default=30
        Neighbourhood size (the sample itself included).

    Returns
    -------
    ns_estimate : ndarray of shape (n_samples, d), or a list of them
        One per rank when ``rank`` is a sequence.
    """
    ranks = [rank] if isinstance(rank, numbers.Integral) else list(rank)
    n_neighbors = min(n_neighbors, len(X))
    if n_neighbors <= X.shape[1] + 1:  # too few for an affine fit: nothing to remove
        outs = [U.copy() for _ in ranks]
    else:
        outs = [np.empty_like(U) for _ in ranks]
        nn = NearestNeighbors(n_neighbors=n_neighbors).fit(X)
        block = max(1, _NEIGHBOUR_BLOCK // n_neighbors)
        for start in range(0, len(X), block):
            rows = slice(start, min(start + block, len(X)))
            idx = nn.kneighbors(X[rows], return_distance=False)
            _remove_task_directions(X, U, rows, idx, ranks, outs)
    return outs[0] if isinstance(rank, numbers.Integral) else outs


def _remove_task_directions(X, U, rows, idx, ranks, outs):
    """One block of rows of :func:`local_nullspace_targets` (neighbours ``idx``)."""
    offsets = X[idx] - X[rows, None, :]
    design = np.concatenate([np.ones(offsets.shape[:2] + (1,)), offsets], axis=2)
    design_t = design.transpose(0, 2, 1)
    # Batched matmul, not einsum: several times faster for these small products.
    gram = design_t @ design
    # A tiny ridge keeps degenerate neighbourhoods (collinear states) solvable.
    gram += 1e-10 * np.trace(gram, axis1=1, axis2=2)[:, None, None] * np.eye(design.shape[2])
    local = U[idx]
    coef = np.linalg.solve(gram, design_t @ local)
    residuals = local - design @ coef
    _, vecs = np.linalg.eigh(residuals.transpose(0, 2, 1) @ residuals)
    u = U[rows]
    for out, k in zip(outs, ranks):
        task = vecs[:, :, -k:]  # largest spread: the task directions
        out[rows] = u - np.einsum("nik,nk->ni", task, np.einsum("nik,ni->nk", task, u))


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

        def shifted(k, a, l=None, b=0):
            Z = Xb.copy()
            Z[:, k] += a * h[k]
            if l is not None:
                Z[:, l] += b * h[l]
            return q(Z)

        for k in range(dim):
            D = (shifted(k, 1) - 2.0 * centre + shifted(k, -1)) / h[k] ** 2
            P += D.T @ D
            for l in range(k + 1, dim):
                D = (
                    shifted(k, 1, l, 1) - shifted(k, 1, l, -1) - shifted(k, -1, l, 1)
                    + shifted(k, -1, l, -1)
                ) / (4.0 * h[k] * h[l])
                P += 2.0 * (D.T @ D)  # d2/dkdl and d2/dldk
    # Features linear in x leave only finite-difference noise (relative
    # ~1e-10 for the second differences): report no curvature, or the
    # normalisation in _Subproblem would blow the noise up to a random penalty.
    scale = dim**2 / max(float(np.mean(std**2)), np.finfo(float).tiny) ** 2
    if np.trace(P) <= _CURVATURE_NOISE * scale * ortho.rank:
        P[:] = 0.0
    return P


class _Subproblem:
    """One weighted E1 fit: orthonormal features, actions, weights, penalty.

    ``curvature`` is ``None`` or a callable returning the curvature Gram
    matrix of the orthonormal features (:func:`curvature_gram`) given the
    basis; with ``smoothing > 0`` it is added to the penalty of the
    refinement runs (``refine=True``), normalised to a mean eigenvalue of one
    and scaled by ``smoothing`` times the actions' sum of squares. The search
    over starts uses the ridge penalty alone.
    """

    def __init__(self, features, U, weights, alpha, rcond, smoothing=0.0, curvature=None,
                 owned=True):
        # The features are the fit's largest array and used for nothing else:
        # their buffer becomes Q's (one n x m array per group, not two).
        self.basis = Orthonormal(features, weights, rcond=rcond, overwrite_features=owned)
        self.U = U
        self.weights = weights
        self.ridge = alpha / self.basis.svals**2 if alpha > 0 else np.zeros(self.basis.rank)
        self.penalty = self.ridge if alpha > 0 else None
        w = np.ones(len(U)) if weights is None else weights
        self.scale = float(w @ (U * U).sum(axis=1))
        self.refine_penalty = None
        if smoothing > 0 and curvature is not None:
            P = curvature(self.basis)
            mean_eig = np.trace(P) / len(P)
            if mean_eig > 0:
                P = smoothing * self.scale * P / mean_eig
                if self.penalty is not None:
                    P[np.diag_indices_from(P)] += self.penalty
                self.refine_penalty = P
        mean_sq = self.scale / max(w.sum(), np.finfo(float).tiny)
        self.eps2 = 1e-12 * mean_sq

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
        # One BLAS thread per run: the matrices are small (d*m <= a few hundred),
        # where OpenBLAS threads only cost -- 70x slower Cholesky when the cores
        # are busy -- and parallelism comes from running starts side by side.
        # It also makes the result independent of n_jobs bit for bit.
        penalty = self.refine_penalty if refine else self.penalty
        with _one_blas_thread():
            return self._run(C0, max_iter, tol, lam0, penalty)

    def run_anchored(self, anchor, max_iter, tol):
        """Continuation from the direct fit down to the anchor weight ``anchor``.

        Each stage minimises ``E1 + mu sum_n w_n ||v_n - v_direct(x_n)||^2``
        (in orthonormal coordinates the second term is ``mu ||C - C_direct||^2``)
        from the previous stage's solution, with ``mu`` falling from 1 by
        factors of sqrt(10) to ``anchor``; ``max_iter`` applies per stage.
        """
        direct = self.least_squares(self.U)
        path = _anchor_path(anchor)
        C, n_iter, converged = direct, 0, True
        with _one_blas_thread():
            for stage, mu in enumerate(path):
                # ridge C^2 + mu (C - D)^2 = (ridge + mu) (C - mu D / (ridge + mu))^2 + const
                penalty = self.ridge + mu
                center = direct * (mu / penalty)
                # Intermediate stages only need to land in the right basin.
                stage_tol = tol if stage == len(path) - 1 else max(tol, _STAGE_TOL)
                res = self._run(C, max_iter, stage_tol, None, penalty, center)
                C, n_iter, converged = res.coef, n_iter + res.n_iter, converged and res.converged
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


class _WideTargets:
    """Local-differences estimates of one group from ``_WIDE_NEIGHBOURS``
    neighbours, computed on first use and shared by the group's subproblems."""

    def __init__(self, X, U):
        self.X, self.U, self._targets = X, U, None

    def rows(self, keep):
        """A callable returning the estimates at the rows ``keep``."""

        def targets():
            if self._targets is None:
                self._targets = local_nullspace_targets(
                    self.X, self.U, range(1, self.U.shape[1]), n_neighbors=_WIDE_NEIGHBOURS
                )
            return [T[keep] for T in self._targets]

        return targets


class _ParametricComponent:
    """``v(x) = W phi(x)`` for one group."""

    def __init__(self, basis, coef):
        self.basis = basis
        self.coef = coef

    def predict(self, X):
        return linear_in_features(self.basis, X, self.coef)


class _LocalLinearComponent:
    """Mixture of local linear models ``B_m (x - c_m, 1)`` for one group."""

    def __init__(self, centers, sigma2, coefs):
        self.centers = centers
        self.sigma2 = sigma2
        self.coefs = coefs  # (n_models, d, n_features + 1)

    def predict(self, X):
        mix = mixture_weights(X, self.centers, self.sigma2)
        out = np.zeros((len(X), self.coefs.shape[1]))
        for m, center in enumerate(self.centers):
            out += mix[:, m : m + 1] * (with_bias(X - center) @ self.coefs[m].T)
        return out


class NullspaceComponentRegressor(MultiOutputMixin, RegressorMixin, BaseEstimator):
    """Step 1: learn the nullspace component of the actions, per task space.

    Fits one model ``v_k(x)`` of the nullspace component ``ns = N pi`` for each
    group ``k`` of samples recorded under the same (unknown) task constraint,
    by minimising the projection error E1 (paper eq. 8) with
    Levenberg-Marquardt and the analytic Jacobian.

    Parameters
    ----------
    basis : transformer or None, default=None
        Feature map for ``model="parametric"``; cloned and fitted on each
        group's own states. ``None`` means ``RBFFeatures(n_centers=36)``.
    model : {"parametric", "local_linear"}, default="parametric"
        ``"parametric"``: ``v(x) = W phi(x)`` (paper Sec. III-A).
        ``"local_linear"``: locally weighted linear models with Gaussian
        receptive fields of variance ``sigma2`` (paper Sec. III-B).
    sigma2 : float, default=0.25
        Receptive-field variance of the local linear models.
    init : {"auto", "direct", "differences"}, default="auto"
        Starting fits: ``"direct"`` is the least-squares fit of ``u`` (the
        authors' toolbox), ``"differences"`` the local-differences estimates
        of ``ns`` (module docstring), ``"auto"`` both.
    n_restarts : int, default=4
        Additional starts: random perturbations of the starting fits. In
        ``benchmarks/bench_step1_robustness.py`` 4 matched or beat 8 on every
        problem kind at about 60 % of the cost.
    alpha : float, default=0.0
        Ridge penalty ``alpha * ||W||^2``.
    anchor : float, default=0.0
        Weight ``mu`` of a penalty ``mu * sum_n ||v(x_n) - v_direct(x_n)||^2``
        that keeps ``v`` near the direct (least-squares) fit of the actions;
        dimensionless, since both terms are sums of squared actions. 0 (the
        paper's method) minimises E1 alone. Use it when the nullspace has
        more than one dimension: then every ``P_S ns`` with ``S`` a subspace
        of the nullspace is an exact zero of E1 too, and E1 alone lets ``v``
        shrink into such subspaces (7-DOF arm: E_ns 1.4-3.1 instead of
        0.05-0.31, ``benchmarks/results/kuka_anchor_sweep.md``). The
        largest consistent component -- ``ns`` itself -- is the one closest to
        ``u``, which the penalty selects. With ``anchor > 0`` the fit is a
        continuation from the direct fit, ``mu = 1, 10^-0.5, ...`` down to
        ``anchor``; ``init`` and ``n_restarts`` are then not used. The
        penalty biases ``v`` out of the nullspace, towards the task part of
        the direct fit, by about ``mu`` (E_ns ~ ``mu^2`` where the model can
        represent ``ns``); too small a weight lets ``v`` shrink inside the
        nullspace again. Only the first error misleads step 2 (a shrunk
        ``v = P_S ns`` is still consistent with the true policy), so the
        weight best for the policy is smaller than the one best for E_ns
        (KUKA LWR development sets: 1e-4-0.003 against 0.03). Choose it with
        ``GridSearchCV`` and the two-step learner's score over task-space
        folds (no rule from step 1 alone that we tried does); on the KUKA
        arm it picked 1e-4-0.001, the score's maximum inside grids reaching
        3-10x below, whose true nUPE is 1.2-2x the best in the grid
        (``benchmarks/results/kuka_anchor_selection_p*.md``). Where
        the nullspace is 1-D (the planar arm, the toy) E1 has no such zeros
        and the anchor only adds bias: leave it at 0. ``smoothing`` is not
        applied to anchored fits.
    smoothing : float, default=3e-7
        Curvature penalty of the parametric model: ``smoothing`` times the
        squared norm of the actions times the summed squared second
        derivatives of ``v`` at the training states, the latter normalised so
        that a unit-norm coefficient direction costs one on average
        (:func:`curvature_gram`). E1 hardly constrains ``v`` where a single
        trajectory passes (any ``v`` on the sphere ``v . (u - v) = 0`` fits one
        sample), and the fit uses that freedom to absorb the basis' misfit
        elsewhere; the penalty chooses the smoothest ``v`` there instead. No
        effect with ``model="local_linear"``. The penalty refines the fit
        kept by the start search (the search itself is unpenalised). In
        ``benchmarks/bench_step1_robustness.py`` 3e-7 halved the median E_ns
        of the planar arm (4.2e-3 to 2.0e-3, 19 instead of 13 of 60 groups
        below 1e-3) and left the toy problems unchanged; 1e-6 biased the
        well-determined fits more, 0 turns it off.
    max_iter : int, default=300
        Maximum number of LM iterations per start.
    tol : float, default=1e-10
        Relative tolerance of the LM stopping rules.
    n_jobs : int or None, default=None
        Parallel jobs over groups, local models and starts (joblib).
    random_state : int, RandomState instance or None, default=None
        Seeds the restarts and the default basis. Results are the same for
        any ``n_jobs``.
    verbose : int, default=0
        Verbosity of the joblib loops.

    Attributes
    ----------
    groups_ : ndarray of shape (n_groups,)
        The group labels seen in fit, sorted.
    models_ : dict
        Fitted model of each group label.
    training_error_ : ndarray of shape (n_groups,)
        Training E1 of each group, normalised by the total variance of its
        actions (:func:`~sklearn_nullspace.metrics.projection_error`).
    n_iter_ : ndarray of shape (n_groups,)
        LM iterations of the kept start (summed over local models).
    converged_ : ndarray of shape (n_groups,)
        Whether every kept LM run stopped on its tolerance.
    n_local_models_ : ndarray of shape (n_groups,)
        Local models per group (``model="local_linear"`` only).
    n_skipped_local_models_ : ndarray of shape (n_groups,)
        Local models left out for too little data (``"local_linear"`` only).
    n_features_in_ : int
        Number of features seen during fit.
    feature_names_in_ : ndarray of shape (n_features_in_,)
        Names of features seen during fit, when ``X`` has string column names.

    References
    ----------
    C. Towell, M. Howard, S. Vijayakumar. Learning Nullspace Policies. IROS 2010.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_nullspace import NullspaceComponentRegressor, RBFFeatures
    >>> rng = np.random.default_rng(0)
    >>> X = rng.uniform(-1, 1, size=(200, 2))
    >>> ns = -0.1 * X * [0.0, 1.0]               # N = diag(0, 1), pi = -0.1 x
    >>> U = ns + [1.0, 0.0] * rng.uniform(-1, 1, size=(200, 1))
    >>> est = NullspaceComponentRegressor(RBFFeatures(9, centers="grid"),
    ...                                   random_state=0).fit(X, U)
    >>> bool(np.abs(est.predict(X) - ns).max() < 1e-3)
    True
    """

    __metadata_request__fit = {"groups": True}
    __metadata_request__predict = {"groups": True}
    __metadata_request__score = {"groups": True}

    _parameter_constraints = {
        "basis": [HasMethods(["fit", "transform"]), None],
        "model": [StrOptions({"parametric", "local_linear"})],
        "sigma2": [Interval(numbers.Real, 0, None, closed="neither")],
        "init": [StrOptions({"auto", "direct", "differences"})],
        "n_restarts": [Interval(numbers.Integral, 0, None, closed="left")],
        "alpha": [Interval(numbers.Real, 0, None, closed="left")],
        "anchor": [Interval(numbers.Real, 0, None, closed="left")],
        "smoothing": [Interval(numbers.Real, 0, None, closed="left")],
        "max_iter": [Interval(numbers.Integral, 1, None, closed="left")],
        "tol": [Interval(numbers.Real, 0, None, closed="left")],
        "n_jobs": [numbers.Integral, None],
        "random_state": ["random_state"],
        "verbose": ["verbose"],
    }

    def __init__(
        self,
        basis=None,
        *,
        model="parametric",
        sigma2=0.25,
        init="auto",
        n_restarts=4,
        alpha=0.0,
        anchor=0.0,
        smoothing=3e-7,
        max_iter=300,
        tol=1e-10,
        n_jobs=None,
        random_state=None,
        verbose=0,
    ):
        self.basis = basis
        self.model = model
        self.sigma2 = sigma2
        self.init = init
        self.n_restarts = n_restarts
        self.alpha = alpha
        self.anchor = anchor
        self.smoothing = smoothing
        self.max_iter = max_iter
        self.tol = tol
        self.n_jobs = n_jobs
        self.random_state = random_state
        self.verbose = verbose

    def fit(self, X, y, groups=None):
        """Fit one nullspace-component model per group.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            States.
        y : array-like of shape (n_samples, d) or (n_samples,)
            Observed actions ``u``.
        groups : array-like of shape (n_samples,), default=None
            Task-space label of each sample; ``None`` means one group.

        Returns
        -------
        self : NullspaceComponentRegressor
            The fitted estimator.
        """
        self._validate_params()
        X, Y = validate_data(self, X, y, multi_output=True, y_numeric=True)
        X = np.asarray(X, dtype=np.float64)
        U, self._y_1d = as_2d_targets(Y)
        groups = check_groups(groups, len(X))
        self.groups_ = np.unique(groups)
        rng = check_random_state(self.random_state)
        basis_seed = rng.randint(np.iinfo(np.int32).max)

        problems, owners, locals_ = [], [], {}
        for label in self.groups_:
            mask = groups == label
            Xg, Ug = X[mask], U[mask]
            _check_group_data(label, Xg, Ug, self.model)
            targets = [Ug] if self._anchored() else self._initial_targets(Xg, Ug)
            wide = _WideTargets(Xg, Ug) if self.init in ("auto", "differences") else None
            if self.model == "parametric":
                basis = clone(self.basis) if self.basis is not None else RBFFeatures()
                _seed_basis(basis, basis_seed)
                features = basis.fit_transform(Xg)
                if features.shape[0] < features.shape[1]:
                    raise ValueError(
                        f"group {_label(label)!r} has {len(Xg)} sample(s), fewer than the "
                        f"{features.shape[1]} basis functions of its model."
                    )
                locals_[label] = basis
                # A transformer may hand back its input (an identity map): then
                # the features are not ours to overwrite.
                owned = not np.may_share_memory(features, Xg)

                def curvature(ortho, transform=basis.transform, Xg=Xg):
                    return curvature_gram(transform, Xg, ortho)

                # Anchored fits never refine: skip the curvature penalty (its
                # Gram takes finite differences of every feature at every state).
                smoothing = 0.0 if self._anchored() else self.smoothing
                sub = _Subproblem(
                    features, Ug, None, self.alpha, _RCOND, smoothing, curvature, owned
                )
                problems.append((sub, targets, wide and wide.rows(slice(None))))
                owners.append((label, 0))
            else:
                centers = place_centers(Xg, self.sigma2)
                weights = receptive_weights(Xg, centers, self.sigma2)
                locals_[label] = (centers, np.zeros(len(centers), dtype=bool))
                n_params_col = Xg.shape[1] + 1
                for m in range(len(centers)):
                    keep = weights[:, m] > _MIN_WEIGHT
                    if weights[keep, m].sum() < _MIN_EFFECTIVE_SAMPLES * n_params_col:
                        locals_[label][1][m] = True
                        continue
                    feats = with_bias(Xg[keep] - centers[m])
                    sub = _Subproblem(feats, Ug[keep], weights[keep, m], self.alpha, _RCOND)
                    problems.append(
                        (sub, [T[keep] for T in targets], wide and wide.rows(keep))
                    )
                    owners.append((label, m))

        if self._anchored():
            results = Parallel(n_jobs=self.n_jobs, verbose=self.verbose)(
                delayed(sub.run_anchored)(self.anchor, self.max_iter, self.tol)
                for sub, _, _ in problems
            )
        else:
            starts = [self._starts(sub, targets, rng) for sub, targets, _ in problems]
            subs = [p[0] for p in problems]
            results = self._run_starts(subs, starts)
            results = self._escape(subs, [p[2] for p in problems], results)
            results = self._refine(subs, results)
        self._store(X, U, groups, problems, owners, results, locals_)
        return self

    def _anchored(self):
        return self.anchor > 0

    def _initial_targets(self, Xg, Ug):
        """Targets whose least-squares fits are the deterministic starts."""
        targets = []
        if self.init in ("auto", "direct"):
            targets.append(Ug)
        if self.init in ("auto", "differences"):
            # All ranks from one neighbour search (the costly part at large n).
            targets += local_nullspace_targets(
                Xg, Ug, range(1, Ug.shape[1]), n_neighbors=_NEIGHBOURS
            )
        return targets or [Ug]

    def _starts(self, sub, targets, rng):
        """Deterministic starts, and ``n_restarts`` perturbations of them."""
        base = [sub.least_squares(T) for T in targets]
        perturbed = []
        for i in range(self.n_restarts):
            C = base[i % len(base)]
            # Perturbation of half the coefficients' RMS: measured to keep
            # about half the starts in the global basin (random weights: ~0).
            rms = np.linalg.norm(C) / np.sqrt(C.size) + np.finfo(float).tiny
            perturbed.append(C + 0.5 * rms * rng.standard_normal(C.shape))
        return base, perturbed

    def _run_starts(self, subs, starts):
        """Screen the starts briefly, continue the best, keep the lowest E1.

        The deterministic starts are screened first; the perturbed ones only
        for problems where no deterministic start reached the zero-residual
        basin (nothing can beat an exact fit, so they would be wasted).
        """
        screen_iter = min(_SCREEN_ITER, self.max_iter)
        parallel = Parallel(n_jobs=self.n_jobs, verbose=self.verbose)

        def screen(jobs):
            runs = parallel(delayed(subs[i].run)(C0, screen_iter, self.tol) for i, C0 in jobs)
            for (i, _), res in zip(jobs, runs):
                by_problem[i].append(res)

        def exact(i):
            return any(subs[i].exact(r) for r in by_problem[i])

        by_problem = [[] for _ in subs]
        screen([(i, C0) for i, (base, _) in enumerate(starts) for C0 in base])
        screen(
            [(i, C0) for i, (_, extra) in enumerate(starts) if not exact(i) for C0 in extra]
        )
        todo = []
        for i, runs in enumerate(by_problem):
            order = np.argsort([r.objective for r in runs], kind="stable")
            if exact(i):
                keep = order[:1]
            else:
                keep = order[: max(2, int(np.ceil(len(runs) / 4)))]
            todo += [(i, j) for j in keep if not runs[j].converged]
        remaining = self.max_iter - screen_iter
        if remaining > 0 and todo:
            continued = parallel(
                delayed(subs[i].run)(
                    by_problem[i][j].coef, remaining, self.tol, by_problem[i][j].lam
                )
                for i, j in todo
            )
            for (i, j), res in zip(todo, continued):
                res.n_iter += screen_iter
                by_problem[i][j] = res
        return [min(runs, key=lambda r: r.objective) for runs in by_problem]

    def _escape(self, subs, escapes, results):
        """Restart kept fits that point the wrong way somewhere.

        ``ns . u = ||ns||^2 >= 0``, so a fit with ``v . u < 0`` at some
        sample is wrong there. Such a local minimum often has ``v`` pointing
        against ``ns`` along a whole trajectory: to turn round, ``v`` would
        have to pass through zero, where E1 jumps, so LM cannot leave. Two
        kinds of start lead out:

        - the fit of the kept fit's own projections ``P~_n u_n = (v_n . u_n /
          ||v_n||^2) v_n``, which are the same for ``v`` and ``-v`` and point
          the right way;
        - the local-differences estimates from a wider neighbourhood
          (``escapes``, computed only when needed).

        A restart is kept if it lowers the objective by ``_ESCAPE_GAIN``
        (relative); the projection restart is repeated from an improved fit,
        at most ``_ESCAPE_ROUNDS`` rounds. In
        ``benchmarks/bench_step1_robustness.py`` this took the toy sinusoidal
        groups that had stalled 30-150x above the E1 reached from the truth
        to within 1.3x of it; fits with no wrong-way sample never pay for it
        (the planar arm with 36 RBFs has none).
        """
        results = list(results)
        parallel = Parallel(n_jobs=self.n_jobs, verbose=self.verbose)

        def needed(i):
            return not subs[i].exact(results[i]) and subs[i].wrong_way(results[i].coef)

        todo = [i for i in range(len(subs)) if needed(i)]
        for round_ in range(_ESCAPE_ROUNDS):
            if not todo:
                break
            jobs = []
            for i in todo:
                jobs.append((i, subs[i].reprojected_start(results[i].coef)))
                if round_ == 0 and escapes[i] is not None:
                    jobs += [(i, subs[i].least_squares(T)) for T in escapes[i]()]
            # Screened like the search's starts; only those already below the
            # kept fit go on (every restart that ended lower in the benchmark
            # was, or had a partner start that was, after 15 iterations).
            screen_iter = min(_SCREEN_ITER, self.max_iter)
            restarted = parallel(
                delayed(subs[i].run)(C0, screen_iter, self.tol) for i, C0 in jobs
            )
            go_on = [
                k for k, ((i, _), res) in enumerate(zip(jobs, restarted))
                if not res.converged and res.objective < results[i].objective
            ]
            if self.max_iter > screen_iter and go_on:
                continued = parallel(
                    delayed(subs[jobs[k][0]].run)(
                        restarted[k].coef, self.max_iter - screen_iter, self.tol,
                        restarted[k].lam,
                    )
                    for k in go_on
                )
                for k, res in zip(go_on, continued):
                    res.n_iter += screen_iter
                    restarted[k] = res
            improved = set()
            for (i, _), res in zip(jobs, restarted):
                if res.objective < (1.0 - _ESCAPE_GAIN) * results[i].objective:
                    res.n_iter += results[i].n_iter
                    results[i] = res
                    improved.add(i)
            todo = [i for i in sorted(improved) if needed(i)]
        return results

    def _refine(self, subs, results):
        """Continue each kept fit with the curvature penalty (``smoothing > 0``).

        A refinement, not a search: run on every start, the penalty changed
        which basin the start search ended in (toy sinusoidal problems: E1 50x
        higher on one group of 40); from the kept fit it only settles the
        directions E1 leaves free.
        """
        todo = [i for i, sub in enumerate(subs) if sub.refine_penalty is not None]
        if not todo:
            return results
        parallel = Parallel(n_jobs=self.n_jobs, verbose=self.verbose)
        refined = parallel(
            delayed(subs[i].run)(results[i].coef, self.max_iter, self.tol, refine=True)
            for i in todo
        )
        results = list(results)
        for i, res in zip(todo, refined):
            res.n_iter += results[i].n_iter
            res.converged = res.converged and results[i].converged
            results[i] = res
        return results

    def _store(self, X, U, groups, problems, owners, results, locals_):
        n_groups = len(self.groups_)
        self.models_ = {}
        self.n_iter_ = np.zeros(n_groups, dtype=int)
        self.converged_ = np.ones(n_groups, dtype=bool)
        coefs = {label: {} for label in self.groups_}
        for (label, m), (sub, _, _), res in zip(owners, problems, results):
            g = int(np.searchsorted(self.groups_, label))
            self.n_iter_[g] += res.n_iter
            self.converged_[g] &= res.converged
            coefs[label][m] = sub.basis.to_weights(res.coef)
        if self.model == "local_linear":
            self.n_local_models_ = np.zeros(n_groups, dtype=int)
            self.n_skipped_local_models_ = np.zeros(n_groups, dtype=int)
        for g, label in enumerate(self.groups_):
            if self.model == "parametric":
                self.models_[label] = _ParametricComponent(locals_[label], coefs[label][0])
                continue
            centers, skipped = locals_[label]
            if skipped.all():
                raise ValueError(
                    f"group {_label(label)!r}: every local model has too little data "
                    f"(sigma2={self.sigma2}); use a larger sigma2 or more samples."
                )
            used = np.flatnonzero(~skipped)
            stacked = np.stack([coefs[label][m] for m in used])
            self.models_[label] = _LocalLinearComponent(centers[used], self.sigma2, stacked)
            self.n_local_models_[g] = len(centers)
            self.n_skipped_local_models_[g] = int(skipped.sum())
        self.training_error_ = np.array(
            [
                projection_error(U[groups == lab], self.models_[lab].predict(X[groups == lab]))
                for lab in self.groups_
            ]
        )
        if not self.converged_.all():
            warnings.warn(
                "Levenberg-Marquardt stopped on its iteration limit "
                f"(max_iter={self.max_iter}) for group(s) "
                f"{self.groups_[~self.converged_].tolist()}; increase max_iter.",
                ConvergenceWarning,
            )

    def predict(self, X, groups=None):
        """Predict the nullspace component of each row under its group's constraint.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            States.
        groups : array-like of shape (n_samples,), default=None
            Group label of each row; may be omitted when one group was fitted.

        Returns
        -------
        ns : ndarray of shape (n_samples, d) or (n_samples,)
            Predicted nullspace components.
        """
        check_is_fitted(self)
        X = np.asarray(validate_data(self, X, reset=False), dtype=np.float64)
        groups = self._check_predict_groups(groups, len(X))
        out = None
        for label in np.unique(groups):
            mask = groups == label
            pred = self.models_[label].predict(X[mask])
            if out is None:
                out = np.zeros((len(X), pred.shape[1]))
            out[mask] = pred
        return out[:, 0] if self._y_1d else out

    def _check_predict_groups(self, groups, n_samples):
        if groups is None:
            if len(self.groups_) != 1:
                raise ValueError(
                    f"groups is required: the model was fitted on {len(self.groups_)} "
                    f"groups {self.groups_.tolist()}."
                )
            return np.full(n_samples, self.groups_[0], dtype=self.groups_.dtype)
        groups = check_groups(groups, n_samples)
        check_known_groups(groups, self.groups_)
        return groups

    def score(self, X, y, groups=None, sample_weight=None):
        """One minus the normalised projection error E1; needs no ground truth.

        ``1 - sum_n w_n ||P~_n u_n - v_n||^2 / sum_n w_n ||u_n - mean(u)||^2`` with
        ``v_n`` the prediction for row n's group. 1 is a perfect fit; a model
        that predicts ``v = 0`` also scores 1 (the degenerate solution of E1),
        so use it to compare fits, not to detect collapse.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            States.
        y : array-like of shape (n_samples, d) or (n_samples,)
            Observed actions.
        groups : array-like of shape (n_samples,), default=None
            Group labels (seen in fit).
        sample_weight : array-like of shape (n_samples,), default=None
            Sample weights.

        Returns
        -------
        score : float
        """
        V = self.predict(X, groups)
        V = V.reshape(len(V), -1)
        U = check_targets(y, *V.shape)
        return 1.0 - projection_error(U, V, sample_weight=sample_weight)

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.regressor_tags.poor_score = True  # score() is 1 - E1, not R^2
        return tags


def _anchor_path(anchor):
    """Anchor weights of the continuation: 1, 10^-0.5, ... then ``anchor``."""
    # Stages closer than a factor 10^0.25 to ``anchor`` would repeat the last.
    path = [mu for mu in 10.0 ** (-0.5 * np.arange(40)) if mu > anchor * 10**0.25]
    return path + [anchor]


def _check_group_data(label, Xg, Ug, model):
    min_samples = 2 if model == "parametric" else Xg.shape[1] + 2
    if len(Xg) < min_samples:
        raise ValueError(
            f"group {_label(label)!r} has {len(Xg)} sample(s); the {model} model needs "
            f"at least {min_samples}."
        )
    if not np.any(Ug):
        raise ValueError(
            f"all actions of group {_label(label)!r} are zero: there is no motion to learn "
            "a nullspace component from."
        )


def _label(label):
    """A group label as a plain Python value, for messages."""
    return label.item() if isinstance(label, np.generic) else label


def _seed_basis(basis, seed):
    """Give an unseeded basis the estimator's seed, for repeatable fits."""
    params = basis.get_params(deep=False)
    if "random_state" in params and params["random_state"] is None:
        basis.set_params(random_state=seed)
