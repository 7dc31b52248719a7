"""Normalised errors of the paper (eqs. 6 and 8, and the policy errors of Sec. IV).

Each error is a mean squared error divided by a *total variance*: the sum
over output dimensions of the per-dimension variance of a reference, so 1.0
is as bad as predicting the reference's mean. As in the authors' toolbox,
the constrained policy error is normalised by the variance of the true
policy ``pi``, not of ``N pi``: keep it so, or the numbers are not comparable.
Variances use ``ddof=0``.

``nullspace_error``, ``unconstrained_policy_error`` and
``constrained_policy_error`` need ground truth, so they are for experiments on
simulated plants. ``projection_error`` needs only the observed actions.

Three more score a *learnt constraint*, a nullspace projection ``N_pred_n``
per sample; they are those of the authors' CCL toolbox (Lin, Howard &
Vijayakumar, ICRA 2015). ``projected_observation_error`` (nPOE) needs no
ground truth, only the observed nullspace motion; ``projected_policy_error``
(nPPE, normalised by the variance of the true policy, as nCPE is) needs the
true policy and constraint; ``subspace_error`` (not normalised) needs the true
constraint.

``neg_log_inconsistency_scorer`` is a scorer for ``GridSearchCV``: minus the
log of a fold's relative inconsistency ``1 - estimator.score``, so that the
search's mean over folds is minus the log of their geometric mean.
"""

import numpy as np
from sklearn.utils.metadata_routing import MetadataRequest
from sklearn.utils.validation import check_array

from sklearn_nullspace._validation import check_scale

__all__ = [
    "nullspace_error",
    "projection_error",
    "inconsistency_error",
    "unconstrained_policy_error",
    "constrained_policy_error",
    "projected_observation_error",
    "projected_policy_error",
    "subspace_error",
    "total_variance",
    "neg_log_inconsistency_scorer",
]


def _as_2d(name, a):
    a = check_array(a, ensure_2d=False, dtype=np.float64, input_name=name)
    check_scale(a, name)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2:
        raise ValueError(f"{name} must be 1-D or 2-D, got shape {a.shape}.")
    return a


def _pair(name_true, y_true, name_pred, y_pred):
    y_true, y_pred = _as_2d(name_true, y_true), _as_2d(name_pred, y_pred)
    if y_true.shape != y_pred.shape:
        raise ValueError(
            f"{name_true} and {name_pred} must have the same shape, got "
            f"{y_true.shape} and {y_pred.shape}."
        )
    return y_true, y_pred


def _weights(sample_weight, n):
    if sample_weight is None:
        return None
    w = check_array(
        sample_weight, ensure_2d=False, dtype=np.float64, input_name="sample_weight"
    )
    if w.ndim != 1:
        raise ValueError(f"sample_weight must be 1-D, got shape {w.shape}.")
    if len(w) != n:
        raise ValueError(
            f"sample_weight has {len(w)} entries but there are {n} samples."
        )
    if np.any(w < 0):
        raise ValueError("sample_weight must be non-negative.")
    if not np.any(w > 0):
        raise ValueError(
            "sample_weight is zero for every sample: the weighted error is undefined."
        )
    return w


def _projections(name, N, shape=None):
    """Validate an (n_samples, d, d) array of projections named ``name``.

    Finite float64 values within :func:`check_scale`'s bounds. With ``shape``
    given, ``N`` must have exactly that shape; otherwise any (n, d, d) shape.
    """
    N = check_array(
        N, ensure_2d=False, allow_nd=True, dtype=np.float64, input_name=name
    )
    check_scale(N, name)
    if shape is not None:
        if N.shape != tuple(shape):
            raise ValueError(
                f"{name} must have shape (n_samples, d, d) = {tuple(shape)}, got "
                f"{N.shape}."
            )
    elif N.ndim != 3 or N.shape[1] != N.shape[2]:
        raise ValueError(
            f"{name} must have shape (n_samples, d, d) (a d x d projection per "
            f"sample), got {N.shape}."
        )
    return N


def _project(a, onto):
    """Row-wise projection of ``a`` onto the direction of ``onto`` (0 where it is 0)."""
    norm2 = (onto * onto).sum(axis=1)
    safe = np.where(norm2 > 0, norm2, 1.0)
    return ((a * onto).sum(axis=1) / safe)[:, None] * onto


def total_variance(Y, *, sample_weight=None):
    """Sum over columns of the (weighted) variance of ``Y``.

    Parameters
    ----------
    Y : array-like of shape (n_samples, d)
        Reference values.
    sample_weight : array-like of shape (n_samples,), default=None
        Sample weights.

    Returns
    -------
    total : float
    """
    Y = _as_2d("Y", Y)
    w = _weights(sample_weight, len(Y))
    mean = np.average(Y, axis=0, weights=w)
    return float(np.average(((Y - mean) ** 2).sum(axis=1), weights=w))


def _normalised(sq_err, reference, sample_weight, name):
    w = _weights(sample_weight, len(sq_err))
    mse = float(np.average(sq_err, weights=w))
    total = total_variance(reference, sample_weight=w)
    if total <= 0:
        raise ValueError(
            f"{name} has zero variance (all its rows are equal), so the error "
            "normalised by that variance is undefined."
        )
    return mse / total


def nullspace_error(ns_true, ns_pred, *, sample_weight=None):
    """Normalised error in the nullspace component, E_ns (paper eq. 6).

    ``mean_n ||ns_n - ns_pred_n||^2 / total_variance(ns_true)``.

    Parameters
    ----------
    ns_true : array-like of shape (n_samples, d)
        True nullspace components ``N pi``.
    ns_pred : array-like of shape (n_samples, d)
        Predicted nullspace components.
    sample_weight : array-like of shape (n_samples,), default=None
        Sample weights.

    Returns
    -------
    error : float
    """
    ns_true, ns_pred = _pair("ns_true", ns_true, "ns_pred", ns_pred)
    return _normalised(
        ((ns_true - ns_pred) ** 2).sum(axis=1), ns_true, sample_weight, "ns_true"
    )


def projection_error(u, ns_pred, *, sample_weight=None):
    """Normalised projection error E1 (paper eq. 8); needs no ground truth.

    ``mean_n ||P~_n u_n - v_n||^2 / total_variance(u)`` with
    ``P~_n = v_n v_n^T / ||v_n||^2`` and ``v = ns_pred``. Where ``v_n = 0`` the
    projection is zero and the row contributes nothing.

    Parameters
    ----------
    u : array-like of shape (n_samples, d)
        Observed actions.
    ns_pred : array-like of shape (n_samples, d)
        Predicted nullspace components ``v``.
    sample_weight : array-like of shape (n_samples,), default=None
        Sample weights.

    Returns
    -------
    error : float
    """
    u, v = _pair("u", u, "ns_pred", ns_pred)
    return _normalised(((_project(u, v) - v) ** 2).sum(axis=1), u, sample_weight, "u")


def inconsistency_error(y, pi_pred, *, sample_weight=None):
    """Normalised inconsistency of a policy with observations (paper eq. 5).

    ``mean_n ||y_n - P_n pi_pred_n||^2 / total_variance(y)`` with
    ``P_n = y_n y_n^T / ||y_n||^2``: the CCL objective, zero when the policy's
    component along every observation equals the observation. Rows with
    ``y_n = 0`` have ``P_n = 0`` and contribute nothing. Needs no ground truth.

    Parameters
    ----------
    y : array-like of shape (n_samples, d)
        Observed (nullspace) motion.
    pi_pred : array-like of shape (n_samples, d)
        Policy outputs at the same states.
    sample_weight : array-like of shape (n_samples,), default=None
        Sample weights.

    Returns
    -------
    error : float
    """
    y, pi = _pair("y", y, "pi_pred", pi_pred)
    return _normalised(((y - _project(pi, y)) ** 2).sum(axis=1), y, sample_weight, "y")


def unconstrained_policy_error(pi_true, pi_pred, *, sample_weight=None):
    """Normalised unconstrained policy error, nUPE.

    ``mean_n ||pi_n - pi_pred_n||^2 / total_variance(pi_true)``.

    Parameters
    ----------
    pi_true : array-like of shape (n_samples, d)
        True policy.
    pi_pred : array-like of shape (n_samples, d)
        Learnt policy.
    sample_weight : array-like of shape (n_samples,), default=None
        Sample weights.

    Returns
    -------
    error : float
    """
    pi_true, pi_pred = _pair("pi_true", pi_true, "pi_pred", pi_pred)
    return _normalised(
        ((pi_true - pi_pred) ** 2).sum(axis=1), pi_true, sample_weight, "pi_true"
    )


def constrained_policy_error(pi_true, pi_pred, N, *, sample_weight=None):
    """Normalised constrained policy error, nCPE.

    ``mean_n ||N_n (pi_n - pi_pred_n)||^2 / total_variance(pi_true)``: how well
    the learnt policy reproduces the nullspace motion under the given
    constraints. Normalised by the variance of ``pi`` (as in the authors'
    toolbox), not of ``N pi``.

    Parameters
    ----------
    pi_true : array-like of shape (n_samples, d)
        True policy.
    pi_pred : array-like of shape (n_samples, d)
        Learnt policy.
    N : array-like of shape (n_samples, d, d)
        Nullspace projections ``I - A^+ A`` of each sample.
    sample_weight : array-like of shape (n_samples,), default=None
        Sample weights.

    Returns
    -------
    error : float
    """
    pi_true, pi_pred = _pair("pi_true", pi_true, "pi_pred", pi_pred)
    n, d = pi_true.shape
    N = _projections("N", N, (n, d, d))
    diff = np.einsum("nij,nj->ni", N, pi_true - pi_pred)
    return _normalised((diff**2).sum(axis=1), pi_true, sample_weight, "pi_true")


def projected_observation_error(y, N_pred, *, sample_weight=None):
    """Normalised projected observation error, nPOE; needs no ground truth.

    ``mean_n ||y_n - N_pred_n y_n||^2 / total_variance(y)``: how much of the
    observed nullspace motion a learnt constraint would remove, normalised by
    the total variance of ``y`` (the CCL toolbox's nPOE, Lin, Howard &
    Vijayakumar 2015). With ``N_pred_n = I - A_n^+ A_n`` it is
    ``mean_n ||A_n^+ A_n y_n||^2 / total_variance(y)``, zero when every
    observation lies in the learnt nullspace.

    It is 0 for ``N_pred = I`` (no constraint) and, for orthogonal
    projections, never falls (and in general rises) with every row added to
    the constraint, so it scores constraints of a fixed size but cannot choose
    the number of constraints: fewer rows always look at least as good.

    Parameters
    ----------
    y : array-like of shape (n_samples, d)
        Observed nullspace motion: step 1's nullspace components ``v``, or the
        actions ``u`` themselves when the data have no task part.
    N_pred : array-like of shape (n_samples, d, d)
        Learnt nullspace projections ``I - A_pred^+ A_pred`` of each sample.
    sample_weight : array-like of shape (n_samples,), default=None
        Sample weights, for the mean and for the variance.

    Returns
    -------
    error : float
        0 is a perfect fit; 1 is as large as the variance of ``y``.

    Raises
    ------
    ValueError
        If ``N_pred`` is not of shape ``(n_samples, d, d)`` for ``y`` of shape
        ``(n_samples, d)``, if an input is not finite, or if ``y`` has zero
        variance.
    """
    y = _as_2d("y", y)
    n, d = y.shape
    N_pred = _projections("N_pred", N_pred, (n, d, d))
    diff = y - np.einsum("nij,nj->ni", N_pred, y)
    return _normalised((diff**2).sum(axis=1), y, sample_weight, "y")


def projected_policy_error(pi_true, N_true, N_pred, *, sample_weight=None):
    """Normalised projected policy error, nPPE; needs the true policy and constraint.

    ``mean_n ||N_n pi_n - N_pred_n pi_n||^2 / total_variance(pi_true)``: how
    far the true policy projected by the learnt constraint is from the true
    nullspace motion ``N pi`` (the CCL toolbox's nPPE, Lin, Howard &
    Vijayakumar 2015). Normalised by the variance of ``pi``, not of ``N pi``,
    as nCPE (:func:`constrained_policy_error`) is, so the two compare.
    Zero for ``N_pred = N_true``.

    Parameters
    ----------
    pi_true : array-like of shape (n_samples, d)
        True policy.
    N_true : array-like of shape (n_samples, d, d)
        True nullspace projections ``I - A^+ A`` of each sample.
    N_pred : array-like of shape (n_samples, d, d)
        Learnt nullspace projections of each sample.
    sample_weight : array-like of shape (n_samples,), default=None
        Sample weights, for the mean and for the variance.

    Returns
    -------
    error : float

    Raises
    ------
    ValueError
        If ``N_true`` or ``N_pred`` is not of shape ``(n_samples, d, d)`` for
        ``pi_true`` of shape ``(n_samples, d)``, if an input is not finite, or
        if ``pi_true`` has zero variance.
    """
    pi_true = _as_2d("pi_true", pi_true)
    n, d = pi_true.shape
    N_true = _projections("N_true", N_true, (n, d, d))
    N_pred = _projections("N_pred", N_pred, (n, d, d))
    diff = np.einsum("nij,nj->ni", N_true - N_pred, pi_true)
    return _normalised((diff**2).sum(axis=1), pi_true, sample_weight, "pi_true")


def subspace_error(N_true, N_pred, *, sample_weight=None):
    """Mean squared Frobenius distance between true and learnt projections.

    ``mean_n ||N_pred_n - N_n||_F^2`` (weighted by ``sample_weight``), *not*
    normalised. Needs the true constraint.

    For orthogonal projections ``P`` and ``Q`` onto subspaces of dimensions
    ``p`` and ``q``, ``||P - Q||_F^2 = p + q - 2 tr(PQ)
    = |p - q| + 2 sum_i sin^2(theta_i)`` over the ``min(p, q)`` principal
    angles ``theta_i`` between the subspaces; for equal ranks it is exactly
    ``||P - Q||_F^2 = 2 sum_i sin^2(theta_i)``. Each sample's term is
    therefore at most ``p + q`` (at most ``2 d`` in all), and it is 0 only
    when the two subspaces coincide; the error is 0 only when they coincide
    at every sample of positive weight.

    Parameters
    ----------
    N_true : array-like of shape (n_samples, d, d)
        True nullspace projections ``I - A^+ A`` of each sample.
    N_pred : array-like of shape (n_samples, d, d)
        Learnt nullspace projections of each sample.
    sample_weight : array-like of shape (n_samples,), default=None
        Sample weights.

    Returns
    -------
    error : float

    Raises
    ------
    ValueError
        If ``N_true`` is not of shape ``(n_samples, d, d)``, if ``N_pred``'s
        shape differs from it, or if an input is not finite.
    """
    N_true = _projections("N_true", N_true)
    N_pred = _projections("N_pred", N_pred, N_true.shape)
    w = _weights(sample_weight, len(N_true))
    sq_err = ((N_pred - N_true) ** 2).sum(axis=(1, 2))
    return float(np.average(sq_err, weights=w))


def _neg_log_error(score):
    """``-log(1 - score)``, with ``1 - score`` clipped at eps (elementwise)."""
    # below eps, 1 - score is the score's round-off: every such fold ties
    error = 1.0 - np.asarray(score, dtype=np.float64)
    return -np.log(np.maximum(error, np.finfo(float).eps))


class _NegLogInconsistencyScorer:
    """``-log(max(1 - estimator.score(X, y, ...), eps))``: see the instance."""

    def __call__(self, estimator, X, y, groups=None, sample_weight=None):
        params = {} if groups is None else {"groups": groups}
        if sample_weight is not None:
            params["sample_weight"] = sample_weight
        score = float(estimator.score(X, y, **params))
        if not np.isfinite(score):
            raise ValueError(f"the estimator's score is not finite ({score}).")
        return float(_neg_log_error(score))

    def get_metadata_routing(self):
        # A scorer asks for what its estimator's score needs (scikit-learn
        # has no public scorer base class to inherit this from).
        request = MetadataRequest(owner=type(self).__name__)
        request.score.add_request(param="groups", alias=True)
        request.score.add_request(param="sample_weight", alias=True)
        return request

    def __repr__(self):
        return "neg_log_inconsistency_scorer"


neg_log_inconsistency_scorer = _NegLogInconsistencyScorer()
"""Scorer for ``GridSearchCV(scoring=...)``: minus the log of ``1 - score``.

The estimator's own ``score`` (of :class:`~sklearn_nullspace.TwoStepNullspaceLearner`
or any estimator here) is ``1 - e`` with ``e`` a relative inconsistency;
this scorer returns ``-log(e)``, so the mean over folds that ``GridSearchCV``
ranks by is minus the log of the folds' *geometric* mean error. Held-out
task spaces are predicted to very different levels (one to 1e-6, another
to 1e-2), and the arithmetic mean of the plain scores listens only to the
worst fold; the geometric mean weighs each fold's relative change alike,
as :class:`~sklearn_nullspace.ConstraintConsistentPolicyCV` does for step
2's ridge. Use it with folds over task spaces (``docs/model-selection.md``
has the measurements). With metadata routing on it receives ``groups`` and
``sample_weight`` and passes them to ``score``.
"""
