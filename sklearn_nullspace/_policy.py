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

Projections. When the nullspace projection ``N_n = I - A_n^+ A_n`` of each
sample is known (or learnt), step 2 can use every nullspace direction of a
sample, not only that of ``v_n`` (Armesto et al., ICRA 2017):

    min sum_n w_n || N_n (y_n - pi(x_n)) ||^2 + alpha ||W||^2.

Still linear least squares in ``W``: with ``g_1 .. g_k`` an orthonormal basis
of the range of ``N_n`` (``k = rank N_n``), sample n gives the ``k`` design
rows ``kron(g_i, f_n)`` with targets ``g_i . y_n``, factored as above. ``y``
may be the raw actions: ``N u = N pi`` for the true policy, so the task part
drops out. For ``N_n = v_hat_n v_hat_n^T`` this is the objective above, and
``weighting="norm"`` (weights ``||N_n y_n||^2``) keeps that identity, so the
projected fit generalises the direction-only one under either weighting.
"""

import copy
import numbers

import numpy as np
from sklearn.base import BaseEstimator, MultiOutputMixin, RegressorMixin, clone
from sklearn.model_selection import GroupKFold, LeaveOneGroupOut, check_cv
from sklearn.utils._param_validation import HasMethods, Interval, StrOptions
from sklearn.utils.validation import (
    _check_sample_weight,
    check_array,
    check_is_fitted,
)

from sklearn_nullspace._basis import RBFFeatures, linear_in_features
from sklearn_nullspace._lm import (
    CHUNK_SIZE,
    khatri_rao_rows,
    pack_symmetric,
    packed_kron_index,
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
    check_groups,
    check_targets,
    validate_states,
    validate_states_targets,
)
from sklearn_nullspace.metrics import inconsistency_error, total_variance

__all__ = ["ConstraintConsistentPolicy", "ConstraintConsistentPolicyCV"]

# Rows with ||v|| below this fraction of the RMS norm carry no direction.
_ZERO_NORM = 1e-10
_MIN_WEIGHT = 1e-6
# Direction spread (direction_spread) above which a task space's constraint
# counts as turning with the state: about 2 degrees RMS off the dominant
# direction, above what step 1's errors give a constant constraint on
# noise-free data.
_TURNING_SPREAD = 1e-3
# Spread below which a task space's directions are constant to round-off: a
# constant constraint with a one-dimensional nullspace fitted exactly, such
# as a task on a fixed combination of joints (a planar arm's orientation).
_CONSTANT_SPREAD = 1e-8


def _two_spaces_held_out(spreads):
    """Which of two task spaces ``cv=None`` holds out (no projections).

    A fold trained on a task space whose directions turn sees the policy
    along every direction, so its held-out score measures the prior; a fold
    trained on a constant constraint sees one direction and rewards a ridge
    that crushes the rest. Both turning: hold out each (indices ``[0, 1]``).
    One turning and the other constant to round-off: hold out the constant
    one only. Otherwise (``[]``: GCV) a "turning" spread may be step 1's
    error on a constant constraint.
    """
    turning = [s > _TURNING_SPREAD for s in spreads]
    if all(turning):
        return [0, 1]
    exact = [s < _CONSTANT_SPREAD for s in spreads]
    if any(turning) and any(exact):
        return [exact.index(True)]
    return []


# ConstraintConsistentPolicyCV's margin of ties for step 1's components
# (tolerance="auto"): where the best combined held-out error is above
# _FLOOR_LEVEL, the folds sit on step 1's error floor and the strongest ridge
# within _FLOOR_TOLERANCE of the best wins; below it, the best. Level chosen
# on bench_generalisation's instances 0-39, confirmed on 40-59; margin 0.25
# rather than 0.5 because 0.5 cost the paper's planar arm (docs/settings.md).
_FLOOR_LEVEL = 0.1
_FLOOR_TOLERANCE = 0.25


def _auto_tolerance(best_error, projected):
    """The margin of ``tolerance="auto"`` for a best combined error."""
    if projected:
        return 0.0
    return _FLOOR_TOLERANCE if best_error > _FLOOR_LEVEL else 0.0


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

    :meth:`from_gram` makes it from the normal equations instead of the
    TSQR factor, for designs conditioned well enough that squaring the
    condition number costs nothing, such as a local model's ``(x - c, 1)``
    (:func:`_local_factors`). Its singular values are cut at
    ``max(rcond, 1e-7)`` relative: below about 1e-8, squaring leaves them to
    round-off.

    ``rows`` (a :class:`_ProjectedRows`) replaces the one row per sample,
    ``kron(v_hat_n, f_n)`` with target ``||v_n||``, by the rows of the
    projected objective: ``k_n = rank(N_n)`` rows per sample, each with the
    features ``f_n`` of its sample. ``V`` then only gives ``d``, and the
    weights are still one per sample.
    """

    def __init__(
        self,
        features,
        V,
        weights=None,
        rcond=1e-12,
        chunk_size=CHUNK_SIZE,
        rows=None,
    ):
        n, self.d = V.shape
        if rows is None:
            norms = np.linalg.norm(V, axis=1)
            directions = V / np.where(norms > 0, norms, 1.0)[:, None]
            # n = total weight, so a weight of 2 acts like a repeated row.
            n_eff = float(n if weights is None else np.sum(weights))
        else:
            directions, norms, owner = rows.G, rows.t, rows.owner
            weights = None if weights is None else weights[owner]
            features = _rows_of_samples(features, owner)
            # GCV's n is the number of scalar observations: every sample adds
            # rank(N_n) of them, each counted with the sample's weight.
            n_eff = float(len(norms) if weights is None else np.sum(weights))
        w = np.ones(len(norms)) if weights is None else weights
        self.total = float(w @ norms**2)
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
        self.n_eff = n_eff

    @classmethod
    def from_gram(cls, gram, rhs, total, n_eff, d, rcond=1e-12):
        """The factor of a problem given by its normal equations.

        ``gram`` (d m, d m) and ``rhs`` (d m,) as the gram path makes them,
        ``total`` the weighted squared norm of the targets, ``n_eff`` GCV's
        number of observations.
        """
        factor = cls.__new__(cls)
        eig, vecs = np.linalg.eigh(gram)
        svals, Vt = np.sqrt(np.clip(eig, 0.0, None)), vecs.T
        proj = (Vt @ rhs) / np.where(svals > 0, svals, 1.0)
        rcond = max(rcond, 1e-7)
        keep = svals > rcond * max(svals.max(initial=0.0), np.finfo(float).tiny)
        factor.svals, factor.proj, factor.Vt = svals[keep], proj[keep], Vt[keep]
        factor.d, factor.m = d, len(rhs) // d
        factor.total, factor.n_eff = float(total), float(n_eff)
        return factor

    @property
    def scale(self):
        """The mean eigenvalue of the normal matrix, ``trace(R^T R) / (d m)``.

        A ridge ``rel * scale`` is relative: the same ``rel`` means the same
        shrinkage whatever the number of samples, features or outputs.
        """
        return float(np.sum(self.svals**2)) / max(self.d * self.m, 1)

    def solve(self, alpha, relative=False):
        """Weights ``(d, m)`` and the penalty used (``"gcv"``: chosen here).

        ``relative=True`` reads a float ``alpha`` in units of :attr:`scale`.
        """
        if alpha == "gcv":
            alpha = _gcv_alpha(self.svals, self.proj, self.total, self.n_eff)
        elif relative:
            alpha = alpha * self.scale
        coef = self.Vt.T @ (self.proj * self.svals / (self.svals**2 + alpha))
        return coef.reshape(self.d, self.m), float(alpha)


class _ProjectedRows:
    """The rows of ``sum_n ||N_n (y_n - W f_n)||^2`` in output space.

    With ``N_n^T N_n = Q diag(mu) Q^T``, ``||N_n r||^2 = sum_i mu_i (q_i . r)^2``:
    row ``g = sqrt(mu_i) q_i`` (design row ``kron(g, f_n)``, the ordering of
    ``coef.reshape(d, m)``) with target ``g . y_n``, one per eigenvalue
    ``mu_i > 1/2``. For a projector (``mu`` is 0 or 1) these are an orthonormal
    basis of its range: ``rank(N_n)`` rows instead of ``d``, the same
    objective.

    Attributes
    ----------
    G : ndarray of shape (n_rows, d)
        Output-space rows, sample by sample.
    t : ndarray of shape (n_rows,)
        Their targets ``g . y_n``.
    owner : ndarray of shape (n_rows,)
        The sample of each row (non-decreasing).
    rank : ndarray of shape (n_samples,)
        Rows per sample, ``rank(N_n)``.
    M : ndarray of shape (n_samples, d * (d + 1) / 2)
        Per sample ``sum_i g_i g_i^T``, packed upper triangle.
    My : ndarray of shape (n_samples, d)
        Per sample ``M_n y_n``.
    sq : ndarray of shape (n_samples,)
        Per sample ``||N_n y_n||^2`` over the kept directions.
    """

    def __init__(self, N, Y):
        mu, Q = np.linalg.eigh(np.einsum("nki,nkj->nij", N, N))
        kept = mu > 0.5
        # (n, d, d) -> rows q_i^T, selected sample by sample in order.
        rows = np.swapaxes(Q, 1, 2) * np.sqrt(np.clip(mu, 0.0, None))[:, :, None]
        self.G = rows[kept]
        self.owner = np.nonzero(kept)[0]
        self.t = np.einsum("ij,ij->i", self.G, Y[self.owner])
        self.rank = kept.sum(axis=1)
        # Per sample: M = sum_i g_i g_i^T (packed: it is symmetric), M y and
        # ||N y||^2 (the local models' gram path), made once rather than per
        # local model; the last as a sum of squares, exact where N y = 0.
        G_full = rows * kept[:, :, None]
        M = np.einsum("nki,nkj->nij", G_full, G_full)
        self.M = pack_symmetric(M)
        self.My = np.einsum("nij,nj->ni", M, Y)
        self.sq = np.bincount(self.owner, weights=self.t**2, minlength=len(kept))

    def subset(self, mask):
        """The rows of the samples in the boolean ``mask``, renumbered."""
        sub = copy.copy(self)
        in_rows = mask[self.owner]
        sub.G, sub.t = self.G[in_rows], self.t[in_rows]
        sub.owner = (np.cumsum(mask) - 1)[self.owner[in_rows]]
        sub.rank, sub.sq = self.rank[mask], self.sq[mask]
        sub.M, sub.My = self.M[mask], self.My[mask]
        return sub


class _DirectionRows:
    """The per-sample terms of the default objective, as :class:`_ProjectedRows`.

    One row per sample, the direction ``v_hat`` with target ``||v||``:
    ``M = v_hat v_hat^T``, ``M v = v``, ``||v||^2`` and rank 1.
    """

    def __init__(self, V):
        sq = np.einsum("ij,ij->i", V, V)
        directions = V / np.sqrt(np.where(sq > 0, sq, 1.0))[:, None]
        self.M = pack_symmetric(directions[:, :, None] * directions[:, None, :])
        self.My, self.sq, self.rank = V, sq, np.ones(len(V))


def _local_factors(X, centers, weights, rows, chunk_size=CHUNK_SIZE):
    """Every local model's factor of the objective, in one pass.

    Local model ``k`` needs ``sum_n W_nk kron(M_n, f f^T)`` with
    ``f = (x_n - c_k, 1) = T_k (x_n, 1)``. Its moments about the origin,
    ``sum_n W_nk kron(M_n, z z^T)`` with ``z = (x_n, 1)``, are one product of
    the packed per-sample terms with the weight matrix ``W`` for all models
    at once (a large BLAS product instead of one thin product per model,
    each reading all the samples); ``kron(I, T_k)`` then moves each to its
    centre. Weights at or below ``_MIN_WEIGHT`` count as zero, as in the
    unprojected path.
    """
    n, p = X.shape
    d = rows.My.shape[1]
    m = p + 1
    W = np.where(weights > _MIN_WEIGHT, weights, 0.0)
    ia, ja = np.triu_indices(m)
    moments = np.zeros((rows.M.shape[1] * len(ia), len(centers)))
    cross = np.zeros((d * m, len(centers)))
    # Samples per block: the block's packed terms stay at about
    # chunk_size * 256 doubles (8 MB by default) whatever d and m.
    block = max(1, min(chunk_size, chunk_size * 256 // len(moments)))
    for start in range(0, n, block):
        stop = min(start + block, n)
        z = with_bias(X[start:stop])
        terms = rows.M[start:stop, :, None] * (z[:, ia] * z[:, ja])[:, None, :]
        moments += terms.reshape(stop - start, -1).T @ W[start:stop]
        terms = rows.My[start:stop, :, None] * z[:, None, :]
        cross += terms.reshape(stop - start, -1).T @ W[start:stop]
    totals, n_effs = rows.sq @ W, rows.rank @ W
    # Entry ((i, a), (j, b)) of a gram is moment (pair(i, j), pair(a, b)).
    entry = packed_kron_index(d, m)
    factors = []
    for k, center in enumerate(centers):
        shift = np.eye(m)
        shift[:p, p] = -center
        T = np.kron(np.eye(d), shift)
        factors.append(
            _ConsistentFactor.from_gram(
                T @ moments[entry, k] @ T.T, T @ cross[:, k], totals[k], n_effs[k], d
            )
        )
    return factors


def _rows_of_samples(features, owner):
    """Features indexed by row: sample ``owner[r]``'s features for row ``r``.

    A callable is called once per block of rows, for the samples that block
    spans (``owner`` is non-decreasing), so that memory stays at one block.
    """
    if not callable(features):
        return features[owner]

    def rows(start, stop):
        first, last = owner[start], owner[stop - 1] + 1
        return features(first, last)[owner[start:stop] - first]

    return rows


def direction_spread(V):
    """Share of the directions' energy off their dominant direction.

    ``1 - lambda_max`` of the mean outer product of the unit directions
    ``v / ||v||`` (a trace-one matrix): 0 when every sample's component
    points the same way (a constant one-dimensional nullspace), up to
    ``1 - 1/d`` when the directions fill the space. Components of norm zero
    carry no direction and are left out.

    Parameters
    ----------
    V : ndarray of shape (n_samples, d)
        Nullspace components.

    Returns
    -------
    spread : float
        0 when no sample has a direction.
    """
    norms = np.linalg.norm(V, axis=1)
    rms = float(np.sqrt(np.mean(norms**2))) if len(V) else 0.0
    keep = norms > _ZERO_NORM * rms
    if not np.any(keep):
        return 0.0
    directions = V[keep] / norms[keep, None]
    second_moment = directions.T @ directions / len(directions)
    return float(max(1.0 - np.linalg.eigvalsh(second_moment)[-1], 0.0))


def _check_projections(projections, n_samples, d):
    """Return ``projections`` as float64 (n_samples, d, d), checked to be projectors.

    Symmetric and idempotent within ``1e-6 sqrt(d)`` in the Frobenius norm of
    each sample's matrix (a projector's is ``sqrt(rank) <= sqrt(d)``, so the
    tolerance is relative); a ValueError names the first sample that is not.
    """
    N = check_array(
        projections,
        ensure_2d=False,
        allow_nd=True,
        dtype=np.float64,
        input_name="projections",
    )
    if N.shape != (n_samples, d, d):
        raise ValueError(
            f"projections must have shape (n_samples, d, d) = {(n_samples, d, d)}, "
            f"got {N.shape}."
        )
    tol = 1e-6 * np.sqrt(d)
    for name, defect in (
        ("symmetric", N - np.swapaxes(N, 1, 2)),
        ("idempotent (N N = N)", N @ N - N),
    ):
        size = np.sqrt(np.einsum("nij,nij->n", defect, defect))
        bad = np.flatnonzero(size > tol)
        if bad.size:
            raise ValueError(
                f"projections must be orthogonal projectors (N = I - A^+ A), but "
                f"{bad.size} of them are not {name}: the first, sample {bad[0]}, is "
                f"off by {size[bad[0]]:.3g} in the Frobenius norm (tolerance "
                f"{tol:.3g})."
            )
    return N


def _gcv_alpha(svals, proj, total, n):
    """Ridge penalty minimising ``n RSS / (n - dof)^2`` over a log grid."""
    if svals.size == 0:
        return 0.0
    grid = svals.max() ** 2 * np.logspace(-16, 0, 65)
    return float(grid[np.argmin(_gcv(svals, proj, total, n, grid))])


def _gcv(svals, proj, total, n, alphas):
    """Generalised cross-validation ``n RSS / (n - dof)^2`` of each ridge.

    With ``R = U S V^T`` and ``p = U^T z``, the residual sum of squares of the
    ridge solution is ``total - ||p||^2 + sum (alpha / (s^2 + alpha))^2 p^2``
    and its degrees of freedom ``sum s^2 / (s^2 + alpha)``.
    """
    alphas = np.asarray(alphas, dtype=np.float64)
    outside = max(total - float(proj @ proj), 0.0)
    shrink = alphas[:, None] / (svals**2 + alphas[:, None])
    rss = outside + ((shrink * proj) ** 2).sum(axis=1)
    dof = (1.0 - shrink).sum(axis=1)
    return n * rss / np.maximum(n - dof, 1.0) ** 2


class ConstraintConsistentPolicy(MultiOutputMixin, RegressorMixin, BaseEstimator):
    """Step 2: the policy most consistent with observed nullspace motion (CCL).

    Fit it on step 1's predictions to recover the policy (the two-step
    method), or on raw actions for the paper's eq. (5) baseline (valid only
    when the task-space commands ``b`` are zero). Given each sample's
    nullspace projection (``fit(X, y, projections=N)``), it minimises
    ``sum_n ||N_n (y_n - pi(x_n))||^2`` instead, using every nullspace
    direction of a sample; then raw actions are valid targets whatever
    ``b`` (module docstring). Pipelines and ``GridSearchCV`` pass
    ``projections`` on to :meth:`fit` and :meth:`score` under metadata
    routing (``sklearn.set_config(enable_metadata_routing=True)``) without a
    ``set_*_request`` call; without routing they do not pass it to
    :meth:`score`, so held-out scores would be the direction-only ones.

    Parameters
    ----------
    basis : transformer or None, default=None
        Feature map for ``model="parametric"``, cloned and fitted on all states.
        ``None`` means ``RBFFeatures(n_centers=100)``.
    model : {"parametric", "local_linear"}, default="parametric"
        ``"parametric"``: ``pi(x) = W phi(x)``; ``"local_linear"``: locally
        weighted linear models with receptive-field variance ``sigma2``.
    sigma2 : float, default=0.25
        Receptive-field variance of the local linear models, absolute: in
        squared units of ``X``.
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
        With ``projections``, ``"norm"`` weights each sample by
        ``||N_n y_n||^2`` relative to the mean over the objective's rows,
        which keeps the objective the same as without projections when
        ``N_n`` is the projection onto ``y_n``; ``"uniform"`` weights every
        row alike, the natural choice when ``y`` are actions with noise of
        the same size everywhere. Multiplies ``sample_weight``.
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
        Training samples left out as carrying nothing: of zero
        ``sample_weight``, or with a target of (near) zero norm. With
        ``projections``: of zero weight, or with ``N_n = 0`` (no nullspace
        direction), or, with ``weighting="norm"`` only, with a (near) zero
        projected target ``N_n y_n``; under ``"uniform"`` such a sample is
        kept, since ``N_n pi(x_n) = 0`` is an observation.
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

    Knowing the projections, raw actions with a task part will do:

    >>> N = masks[:, :, None] * np.eye(2)          # diag(mask): N = I - A^+ A
    >>> U = V + (1 - masks) * rng.normal(size=(100, 2))  # plus A^+ b
    >>> est = ConstraintConsistentPolicy(LinearFeatures()).fit(X, U, projections=N)
    >>> bool(np.allclose(est.predict(X), pi))
    True
    """

    # Routers (Pipeline, GridSearchCV) pass ``projections`` on without a
    # set_*_request call; routers slice it along its first axis, by sample.
    __metadata_request__fit = {"projections": True}
    __metadata_request__score = {"projections": True}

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
    def fit(self, X, y, projections=None, sample_weight=None):
        """Fit the policy to nullspace-component samples.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            States.
        y : array-like of shape (n_samples, d) or (n_samples,)
            Nullspace components (step 1's predictions), or raw actions.
        projections : array-like of shape (n_samples, d, d), default=None
            Nullspace projections ``N_n = I - A_n^+ A_n`` of each sample, known
            or learnt. Given them, the fit minimises
            ``sum_n w_n ||N_n (y_n - pi(x_n))||^2`` and uses every nullspace
            direction of a sample, not only that of ``y_n``; ``y`` may then be
            the raw actions (their task part ``A^+ b`` is projected away).
            Each must be symmetric and idempotent. ``None``: the direction of
            ``y_n`` only (the class's default objective).
        sample_weight : array-like of shape (n_samples,), default=None
            Sample weights.

        Returns
        -------
        self : ConstraintConsistentPolicy
            The fitted estimator.
        """
        return self._fit_path(
            X, y, sample_weight, [self.alpha], projections=projections
        )[0]

    def _fit_path(
        self,
        X,
        y,
        sample_weight,
        alphas,
        projections=None,
        *,
        relative=False,
        layout=None,
    ):
        """Fitted estimators, one per ridge penalty in ``alphas``.

        The first is ``self``, the others shallow copies sharing its basis
        (and one factorisation of the design: each extra penalty costs one
        small solve, which is what makes choosing the ridge cheap).
        ``relative=True`` reads the penalties in units of the normal matrix's
        mean eigenvalue (:attr:`_ConsistentFactor.scale`). ``layout`` is a
        basis already fitted (``"parametric"``) or the local models' centres
        (``"local_linear"``), as :meth:`_layout` returns, shared by the
        folds of a cross-validation.
        """
        self._validate_params()
        X, V, self._y_1d = validate_states_targets(self, X, y)
        w = _check_sample_weight(sample_weight, X, ensure_non_negative=True)
        X, V, w, rows = self._problem(X, V, w, projections)
        if layout is None:
            layout = self._layout(X)
        return self._solve_path(
            self._factors(X, V, w, rows, layout), layout, alphas, relative
        )

    def _factors(self, X, V, w, rows, layout):
        """The objective's factors: one (``"parametric"``) or one per local model."""
        if self.model == "parametric":
            # Features made block by block inside the factorisation: memory
            # stays at one block, whatever the number of samples.
            return [
                _ConsistentFactor(
                    lambda start, stop: layout.transform(X[start:stop]), V, w, rows=rows
                )
            ]
        weights = receptive_weights(X, layout, self.sigma2) * w[:, None]
        return _local_factors(
            X, layout, weights, _DirectionRows(V) if rows is None else rows
        )

    def _solve_path(self, factors, layout, alphas, relative):
        """``self`` and shallow copies, each solved for one of ``alphas``."""
        path = []
        for k, alpha in enumerate(alphas):
            est = self if k == 0 else copy.copy(self)
            fits = [factor.solve(alpha, relative) for factor in factors]
            if self.model == "parametric":
                est.basis_ = layout
                est.coef_, est.alpha_ = fits[0]
            else:
                est.centers_ = layout
                est.local_coefs_ = np.stack([coef for coef, _ in fits])
                est.alpha_ = np.array([a for _, a in fits])
            path.append(est)
        return path

    def _problem(self, X, V, w, projections):
        """The samples that carry something, their weights and (projected) rows.

        Returns ``X``, ``V`` and ``w`` of the kept samples and the
        :class:`_ProjectedRows` of the projected objective (``None``
        without ``projections``); sets ``n_dropped_``.
        """
        if not np.any(w > 0):
            raise ValueError("sample_weight is zero for every sample: nothing to fit.")
        if projections is not None:
            rows, informative, w = self._projected_problem(projections, V, w)
            self.n_dropped_ = int((~informative).sum())
            return X[informative], V[informative], w, rows
        norms = np.linalg.norm(V, axis=1)
        rms = np.sqrt(np.mean(norms**2))
        if rms == 0:
            raise ValueError(
                "all targets Y are zero: they carry no direction to learn a "
                "policy from."
            )
        informative = (norms > _ZERO_NORM * rms) & (w > 0)
        self.n_dropped_ = int((~informative).sum())
        X, V, w = X[informative], V[informative], w[informative]
        if self.weighting == "norm":
            # Relative to the weighted mean, so the total weight (GCV's n)
            # is unchanged and a weight of 2 still acts like a repeated row.
            sq = norms[informative] ** 2
            w = w * sq / (np.sum(w * sq) / np.sum(w))
        return X, V, w, None

    def _layout(self, X):
        """The fitted basis (``"parametric"``) or the local models' centres."""
        if self.model == "local_linear":
            return place_centers(X, self.sigma2)
        basis = clone(self.basis) if self.basis is not None else RBFFeatures(100)
        if (
            "random_state" in basis.get_params()
            and basis.get_params()["random_state"] is None
        ):
            basis.set_params(random_state=self.random_state)
        return basis.fit(X)

    def _projected_problem(self, projections, V, w):
        """Rows, kept samples and weights of the projected objective.

        A sample is left out when it has no rows (``N_n = 0``: a constraint
        of full rank hides the policy) or no weight; with
        ``weighting="norm"`` also when ``||N_n y_n||`` is below ``1e-10`` of
        its RMS (its weight would be zero).
        """
        rows = _ProjectedRows(_check_projections(projections, *V.shape), V)
        informative = (rows.rank > 0) & (w > 0)
        if not informative.any():
            raise ValueError(
                "every projection with a nonzero sample_weight is zero: no "
                "nullspace direction to learn a policy from."
            )
        if self.weighting == "norm":
            sq = rows.sq
            rms = np.sqrt(np.mean(sq[informative]))
            if rms == 0:
                raise ValueError(
                    "all projected targets N_n y_n are zero, so weighting='norm' "
                    "has no scale; use weighting='uniform'."
                )
            informative &= sq > (_ZERO_NORM * rms) ** 2
        rows = rows.subset(informative)
        w = w[informative]
        if self.weighting == "norm":
            # Relative to the weighted mean over rows, so the total row weight
            # (GCV's n) is that of "uniform".
            sq, k = sq[informative], rows.rank
            w = w * sq / (np.sum(w * k * sq) / np.sum(w * k))
        return rows, informative, w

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
    def score(self, X, y, projections=None, sample_weight=None):
        """One minus the normalised inconsistency; needs no ground truth.

        Without ``projections``:
        ``1 - sum_n w_n ||y_n - P_n pi(x_n)||^2 / sum_n w_n ||y_n - mean(y)||^2``
        with ``P_n = y_n y_n^T / ||y_n||^2`` (paper eq. 5 on held-out data).
        With them, the objective of the projected fit:
        ``1 - sum_n w_n ||N_n (y_n - pi(x_n))||^2 / sum_n w_n ||z_n - mean(z)||^2``,
        ``z_n = N_n y_n``: 1 when the policy reproduces the observed
        nullspace motion, 0 as good as predicting its mean. For
        ``N_n = P_n`` the two are the same.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            States.
        y : array-like of shape (n_samples, d) or (n_samples,)
            Nullspace components or actions.
        projections : array-like of shape (n_samples, d, d), default=None
            Nullspace projections ``N_n`` of each sample, as in :meth:`fit`:
            score a policy fitted with projections on held-out samples with
            theirs.
        sample_weight : array-like of shape (n_samples,), default=None
            Sample weights.

        Returns
        -------
        score : float
        """
        pi = self.predict(X)
        pi = pi.reshape(len(pi), -1)
        V = check_targets(y, *pi.shape)
        if projections is None:
            return 1.0 - inconsistency_error(V, pi, sample_weight=sample_weight)
        N = _check_projections(projections, *pi.shape)
        Z = np.einsum("nij,nj->ni", N, V)
        # total_variance validates sample_weight (and rejects all zeros).
        total = total_variance(Z, sample_weight=sample_weight)
        if total <= 0:
            raise ValueError(
                "the projected targets N_n y_n have zero variance (all equal), so "
                "the score normalised by it is undefined."
            )
        residual = np.einsum("nij,nj->ni", N, V - pi)
        w = None if sample_weight is None else np.asarray(sample_weight, dtype=float)
        mse = float(np.average((residual**2).sum(axis=1), weights=w))
        return 1.0 - mse / total

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.regressor_tags.poor_score = True  # score() is consistency, not R^2
        return tags


#: The default relative ridges of :class:`ConstraintConsistentPolicyCV`.
DEFAULT_ALPHAS = tuple(10.0 ** np.arange(-16, 0))


class ConstraintConsistentPolicyCV(ConstraintConsistentPolicy):
    """Step 2 with its ridge chosen by cross-validation over task spaces.

    :class:`ConstraintConsistentPolicy` fitted once per fold and candidate
    ridge, in the manner of :class:`~sklearn.linear_model.RidgeCV`. The
    ridge is the policy's prior where the seen constraints hide it, so the
    question that chooses it is: does the policy learnt *without* a task
    space predict that task space's nullspace motion? The default folds hold
    out one task space (``groups``) at a time; the score of a fold is the
    estimator's own :meth:`score` on the held-out samples (with their
    ``projections`` when given), which needs no ground truth. Each fold's
    design is factored once and every candidate is one small solve. The
    basis (or the local models' centres) is placed once on all the states
    and shared by the folds: it uses no targets.

    Which ridge wins. Each fold's held-out error is the relative
    inconsistency ``1 - score``, with the held-out samples weighted as the
    fit weights its own (``weighting``). The folds' errors are combined by
    their geometric mean: held-out task spaces predicted to 1e-6 and to
    1e-2 then count alike in relative terms, where an arithmetic mean of
    the scores would listen only to the worst. Ridges whose combined error
    is within ``tolerance`` of the best one's are ties, and the strongest of
    them is chosen: where step 1's own errors in the held-out components
    put a high floor under every candidate's error, the folds cannot tell
    the ridges apart below it, while the weakly constrained directions still
    want the prior (``docs/settings.md`` has the measurements).

    Parameters
    ----------
    basis, model, sigma2, weighting, random_state
        As for :class:`ConstraintConsistentPolicy`.
    alphas : array-like of float, default=10**arange(-16, 0)
        Candidate ridges, *relative*: the penalty is ``alpha`` times the
        mean eigenvalue of the design's normal matrix (of each fold's and of
        the final fit's; of each local model's for ``"local_linear"``), so a
        value means the same shrinkage whatever the number of samples,
        features and outputs or the scale of ``y``.
    cv : None, int, cross-validation generator or iterable, default=None
        ``None``: leave one task space out (``LeaveOneGroupOut`` over
        ``groups``) when there are three or more task spaces, or two with
        ``projections``. With two task spaces and no projections, each fold
        fits one task space's directions alone: where that task space's
        constraint is constant, the fit sees nothing off its own nullspace
        and the held-out score rewards a ridge that crushes the policy;
        where the constraint turns with the state (a robot arm's), the
        other directions are seen elsewhere and holding one out works. So
        with two task spaces the folds are used when, in both, the
        directions of ``y`` spread: more than 1e-3 of their energy off
        their dominant direction (about 2 degrees). Where they spread in
        one and are constant to round-off (below 1e-8) in the other, a
        constant constraint fitted exactly (a task on a fixed combination
        of joints beside a Cartesian one), only the constant one is held
        out (``n_splits_`` is 1). Otherwise the ridge is
        chosen among ``alphas`` by generalised cross-validation (closed
        form; summed over the local models). ``n_splits_`` says which
        (``docs/settings.md`` has the measurements). An int:
        ``GroupKFold(cv)`` over ``groups``. A generator (its ``split(X, y,
        groups)`` is called) or an iterable of ``(train, test)`` index
        arrays: used as given, e.g. ``GroupKFold`` over trajectories
        (``docs/model-selection.md``).
    tolerance : "auto" or float, default="auto"
        Relative margin of the ties above: the largest of ``alphas`` whose
        combined held-out error is at most ``(1 + tolerance)`` times the
        best one's is chosen; 0 picks the best error (the largest among
        exact ties). ``"auto"``, for step 1's components (no
        ``projections``): 0.25 where the best combined error is above 0.1,
        so that step 1's errors put a floor under the folds' errors and
        hide the ridges' differences, and 0 below it, where the folds
        resolve them; 0 with ``projections``, where the targets carry no
        such error and a held-out difference of 1 % can be a factor of 20
        in the policy (``tests/test_policy_cv.py``). Give a number to fix
        the margin. Not used with GCV.

    Attributes
    ----------
    alpha_ : float
        The chosen relative ridge: the largest of ``alphas`` within
        ``tolerance`` of the best combined held-out error (with GCV: the
        best GCV value, the largest among exact ties).
    penalty_ : float or ndarray of shape (n_local_models,)
        The absolute penalty of the final fit (one per local model for
        ``"local_linear"``).
    best_score_ : float
        ``"mean_test_score"`` of ``alpha_`` (minus its GCV value, when
        chosen by GCV).
    cv_results_ : dict of ndarray
        Over ``alphas``: ``"alphas"``; ``"split<i>_test_score"``, the
        held-out score of each fold (``1 -`` its relative error, weighted as
        above); ``"mean_test_score"``, one minus the geometric mean of the
        folds' errors; ``"std_test_score"``, the folds' scores' standard
        deviation (with GCV: ``"mean_test_score"`` only, minus the GCV
        value).
    n_splits_ : int
        Folds used (0 with GCV).
    basis_, coef_, centers_, local_coefs_, n_dropped_, n_features_in_, feature_names_in_
        As for :class:`ConstraintConsistentPolicy`.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_nullspace import ConstraintConsistentPolicyCV, LinearFeatures
    >>> rng = np.random.default_rng(0)
    >>> X = rng.uniform(-1, 1, size=(300, 2))
    >>> groups = rng.integers(3, size=300)         # three task spaces
    >>> angles = np.array([0.0, 1.0, 2.0])[groups]
    >>> A = np.column_stack([np.cos(angles), np.sin(angles)])
    >>> N = np.eye(2) - A[:, :, None] * A[:, None, :]
    >>> V = np.einsum("nij,nj->ni", N, -X)         # nullspace motion of pi = -x
    >>> est = ConstraintConsistentPolicyCV(LinearFeatures()).fit(X, V, groups)
    >>> bool(np.allclose(est.predict(X), -X, atol=1e-6))
    True
    """

    __metadata_request__fit = {"projections": True, "groups": True}

    _parameter_constraints = {
        key: value
        for key, value in ConstraintConsistentPolicy._parameter_constraints.items()
        if key != "alpha"
    } | {
        "alphas": ["array-like"],
        "cv": [None, "cv_object"],
        "tolerance": [
            StrOptions({"auto"}),
            Interval(numbers.Real, 0, None, closed="left"),
        ],
    }

    def __init__(
        self,
        basis=None,
        *,
        model="parametric",
        sigma2=0.25,
        alphas=DEFAULT_ALPHAS,
        cv=None,
        tolerance="auto",
        weighting="norm",
        random_state=None,
    ):
        self.basis = basis
        self.model = model
        self.sigma2 = sigma2
        self.alphas = alphas
        self.cv = cv
        self.tolerance = tolerance
        self.weighting = weighting
        self.random_state = random_state

    @single_threaded_method
    def fit(self, X, y, groups=None, projections=None, sample_weight=None):
        """Choose the ridge by held-out task spaces, then fit on all samples.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            States.
        y : array-like of shape (n_samples, d) or (n_samples,)
            Nullspace components (step 1's predictions), or raw actions with
            ``projections``.
        groups : array-like of shape (n_samples,), default=None
            Task-space label of each sample (the folds of ``cv=None``).
        projections : array-like of shape (n_samples, d, d), default=None
            Nullspace projections of each sample, as for
            :meth:`ConstraintConsistentPolicy.fit`; the folds' scores then
            use the held-out samples' projections.
        sample_weight : array-like of shape (n_samples,), default=None
            Sample weights of the fits and of the held-out scores.

        Returns
        -------
        self : ConstraintConsistentPolicyCV
            The fitted estimator.
        """
        self._validate_params()
        alphas = np.asarray(self.alphas, dtype=np.float64).ravel()
        if alphas.size == 0 or not np.all(np.isfinite(alphas)) or np.any(alphas < 0):
            raise ValueError(
                f"alphas must be non-negative finite floats, got {self.alphas!r}."
            )
        X, V, y_1d = validate_states_targets(self, X, y)
        groups = check_groups(groups, len(X))
        w = _check_sample_weight(sample_weight, X, ensure_non_negative=True)
        N = None
        if projections is not None:
            N = _check_projections(projections, *V.shape)
        kept_X, kept_V, kept_w, rows = self._problem(X, V, w, N)
        layout = self._layout(kept_X)
        splits = self._splits(X, V, groups, projected=N is not None)
        factors = None
        if splits:
            scores = np.array(
                [
                    self._fold_scores(X, V, w, N, tr, te, alphas, layout)
                    for tr, te in splits
                ]
            )
            if np.isnan(scores).all(axis=0).any():
                raise ValueError(
                    "no fold could be scored (every held-out part has zero weight "
                    "or zero variance); give more task spaces or another cv."
                )
            # 1 - score is the relative error; below eps it is the score's
            # round-off, so every candidate there ties.
            errors = np.maximum(1.0 - scores, np.finfo(float).eps)
            combined = np.exp(np.nanmean(np.log(errors), axis=0))
            mean = 1.0 - combined
            tolerance = self.tolerance
            if tolerance == "auto":
                tolerance = _auto_tolerance(combined.min(), N is not None)
            tied = np.flatnonzero(combined <= (1.0 + tolerance) * combined.min())
            results = {f"split{i}_test_score": s for i, s in enumerate(scores)}
            results.update(std_test_score=np.nanstd(scores, axis=0))
        else:
            # GCV needs only the factors of the whole fit, kept for the solve.
            factors = self._factors(kept_X, kept_V, kept_w, rows, layout)
            mean = -sum(
                _gcv(f.svals, f.proj, f.total, f.n_eff, alphas * f.scale)
                for f in factors
            )
            results = {}
            # Exact ties (noise-free data often score alike for every small
            # ridge) keep the strongest ridge: the smoother policy explains
            # them as well.
            tied = np.flatnonzero(mean == np.max(mean))
        best = int(tied[np.argmax(alphas[tied])])
        if factors is None:
            factors = self._factors(kept_X, kept_V, kept_w, rows, layout)
        self._solve_path(factors, layout, [alphas[best]], relative=True)
        self._y_1d = y_1d
        self.penalty_ = self.alpha_
        self.alpha_ = float(alphas[best])
        self.best_score_ = float(mean[best])
        self.cv_results_ = {"alphas": alphas, "mean_test_score": mean, **results}
        self.n_splits_ = len(splits)
        return self

    def _splits(self, X, V, groups, projected):
        """The (train, test) folds, or an empty list for GCV."""
        if self.cv is None:
            labels = np.unique(groups)
            if len(labels) < 2:
                return []
            if len(labels) == 2 and not projected:
                # Holding one of two out identifies nothing off the trained
                # task space's directions unless its constraint turns.
                spreads = [direction_spread(V[groups == label]) for label in labels]
                return [
                    (
                        np.flatnonzero(groups != labels[i]),
                        np.flatnonzero(groups == labels[i]),
                    )
                    for i in _two_spaces_held_out(spreads)
                ]
            return list(LeaveOneGroupOut().split(X, V, groups))
        if isinstance(self.cv, numbers.Integral):
            return list(GroupKFold(n_splits=self.cv).split(X, V, groups))
        return list(check_cv(self.cv).split(X, V, groups))

    def _fold_scores(self, X, V, w, N, train, test, alphas, layout):
        """Held-out score of every candidate fitted on ``train`` (NaN: unscorable)."""
        fold = copy.copy(self)
        try:
            path = fold._fit_path(
                X[train],
                V[train],
                w[train],
                list(alphas),
                None if N is None else N[train],
                relative=True,
                layout=layout,
            )
        except ValueError:  # nothing to fit in this fold (all zero, no rows)
            return np.full(len(alphas), np.nan)
        held = {} if N is None else {"projections": N[test]}
        weight = w[test]
        if self.weighting == "norm":
            # the held-out samples weighted as the fit weights its own
            Z = V[test] if N is None else np.einsum("nij,nj->ni", N[test], V[test])
            weight = weight * np.sum(Z**2, axis=1)
        scores = np.full(len(alphas), np.nan)
        for i, est in enumerate(path):
            try:
                scores[i] = ConstraintConsistentPolicy.score(
                    est, X[test], V[test], sample_weight=weight, **held
                )
            except ValueError:  # zero weight or variance in the held-out part
                pass
        return scores
