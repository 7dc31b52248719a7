"""Levenberg-Marquardt for the step-1 objective E1, vectorised with BLAS.

Notation. The projection error E1 (paper eq. 8) of a model ``v(x) = W f(x)``,
``W`` of shape (d, m) and features ``f`` (m,). For one sample with
observation ``u``::

    a = u . v,   c = ||v||^2,   s = sqrt(c + eps^2)
    r = (a - c) / s                  # = v_hat . u - ||v||  when eps = 0
    g = dr/dv = (u - 2 v) / s - (a - c) v / s^3

so ``E1 = sum_n w_n r_n^2`` has one scalar residual per sample, and the
Jacobian row of sample n is ``kron(g_n, f_n)``. The Gauss-Newton matrix
``J^T W J = sum_n w_n kron(g_n g_n^T, f_n f_n^T)`` is one symmetric rank-k
update (BLAS ``syrk``) per chunk of samples: no Python loop over samples, and
memory bounded by the chunk size.

``eps`` keeps ``r`` smooth at ``v = 0`` (a degenerate stationary point of E1).
It does not move the zero-residual solution: ``r = 0`` still means
``a = c``, i.e. ``v`` is the projection of ``u`` onto its own direction.

Conditioning. The features are orthonormalised before the optimisation
(``F = Q S V^T``, optimise over ``Q``'s coefficients): a normalised RBF design
matrix can have a condition number of 1e13, which makes the damped normal
equations of LM useless, while in orthonormal coordinates the damping
``lambda I`` is a trust region on ``sum_n ||delta v_n||^2`` -- the same for every
basis. Directions with singular value below ``rcond * s_max`` carry no
information on the training states and are dropped (the minimum-norm answer).
"""

import functools

import numpy as np
from scipy.linalg.blas import dsymv, dsyrk
from scipy.linalg.lapack import dpotrf, dpotrs

# A run whose objective fell by less than STALL_DECREASE (relative) over the
# last STALL_WINDOW iterations is crawling along a flat valley of a
# misspecified fit; measured: it changes E_ns by far less than the fit's error.
STALL_WINDOW = 10
STALL_DECREASE = 1e-6
# Number of samples per block when accumulating J^T J: keeps the Jacobian
# block at chunk * d * m doubles (8 MB for d * m = 300 and the default).
CHUNK_SIZE = 4096


def khatri_rao_rows(G, F):
    """Rows ``kron(g_n, f_n)`` of shape (n_samples, d * m)."""
    return (G[:, :, None] * F[:, None, :]).reshape(len(G), -1)


def khatri_rao_gram(G, F, weights=None, *, chunk_size=CHUNK_SIZE, upper_only=False):
    """Return ``sum_n w_n kron(g_n g_n^T, f_n f_n^T)`` without a loop over samples.

    Parameters
    ----------
    G : ndarray of shape (n_samples, d)
        Per-sample output-space vectors ``g_n``.
    F : ndarray of shape (n_samples, m)
        Per-sample features ``f_n``.
    weights : ndarray of shape (n_samples,), default=None
        Non-negative sample weights ``w_n``; ``None`` means all ones.
    chunk_size : int, default=CHUNK_SIZE
        Samples per block; bounds the memory to ``chunk_size * d * m`` doubles.
    upper_only : bool, default=False
        Return only the upper triangle (the strict lower one is zero), as
        ``scipy.linalg.blas.dsymv`` and ``lapack.dpotrf(lower=0)`` read it.

    Returns
    -------
    gram : ndarray of shape (d * m, d * m)
        The symmetric matrix ``J^T diag(w) J`` with rows ``J_n = kron(g_n, f_n)``.
    """
    n, d = G.shape
    m = F.shape[1]
    gram = np.zeros((d * m, d * m), order="F")
    # One buffer for the Jacobian rows of every chunk: no fresh allocation
    # (and page faults) per chunk and per iteration.
    buffer = np.empty((min(chunk_size, n), d * m))
    for start in range(0, n, chunk_size):
        stop = min(start + chunk_size, n)
        g = G[start:stop]
        if weights is not None:
            g = g * np.sqrt(weights[start:stop])[:, None]
        rows = buffer[: stop - start]
        for a in range(d):  # column block a of kron(g, f) is g_a f
            np.multiply(
                F[start:stop], g[:, a : a + 1], out=rows[:, a * m : (a + 1) * m]
            )
        # rows.T is Fortran-ordered: syrk reads it without a copy and updates
        # the upper triangle in place (half the flops of rows.T @ rows).
        gram = dsyrk(1.0, rows.T, beta=1.0, c=gram, trans=0, lower=0, overwrite_c=1)
    if upper_only:
        return gram
    return gram + np.triu(gram, 1).T


def pack_symmetric(M):
    """Upper triangles, diagonal included, of symmetric ``M`` (n, d, d)."""
    iu, ju = np.triu_indices(M.shape[-1])
    return M[:, iu, ju]


def packed_kron_gram(M_packed, F, weights=None, F_packed=None):
    """Return ``sum_n w_n kron(M_n, f_n f_n^T)`` for symmetric ``M_n``.

    Both factors are symmetric, so only their upper triangles are multiplied:
    one (d(d+1)/2, m(m+1)/2) product over samples, a third of the flops and
    memory of the full (d^2, m^2) one, then unpacked.

    Parameters
    ----------
    M_packed : ndarray of shape (n_samples, d * (d + 1) / 2)
        :func:`pack_symmetric` of the per-sample ``M_n``.
    F : ndarray of shape (n_samples, m)
        Per-sample features ``f_n``.
    weights : ndarray of shape (n_samples,), default=None
        Sample weights ``w_n``; ``None`` means all ones.
    F_packed : ndarray of shape (n_samples, m * (m + 1) / 2), default=None
        :func:`pack_symmetric` of ``f_n f_n^T`` if already made (a caller
        that needs the gram of the same features many times).

    Returns
    -------
    gram : ndarray of shape (d * m, d * m)
        Row and column ``(i, a)`` at ``i * m + a``, the ordering of
        ``coef.reshape(d, m)``.
    """
    m = F.shape[1]
    d = int(round((np.sqrt(8 * M_packed.shape[1] + 1) - 1) / 2))
    if F_packed is None:
        ia, ja = np.triu_indices(m)
        F_packed = F[:, ia] * F[:, ja]
    if weights is not None:
        M_packed = M_packed * weights[:, None]
    products = M_packed.T @ F_packed
    return np.take(products, packed_kron_index(d, m))


@functools.lru_cache(maxsize=16)
def packed_kron_index(d, m):
    """Flat positions in ``products`` (d(d+1)/2, m(m+1)/2) of the (d m, d m) gram.

    Entry ``((i, a), (j, b))`` of ``sum_n kron(M_n, f_n f_n^T)`` is product
    ``(pair(i, j), pair(a, b))``; made once per shape (LM asks every iteration).
    """
    index = (
        symmetric_index(d)[:, None, :, None] * (m * (m + 1) // 2)
        + symmetric_index(m)[None, :, None, :]
    ).reshape(d * m, d * m)
    index.setflags(write=False)
    return index


def symmetric_index(d):
    """(d, d) positions of each entry of a symmetric matrix in its packed form."""
    iu, ju = np.triu_indices(d)
    index = np.empty((d, d), dtype=np.intp)
    index[iu, ju] = index[ju, iu] = np.arange(len(iu))
    return index


def khatri_rao_rhs(G, F, r, weights=None):
    """Return ``J^T diag(w) r`` as a (d, m) array, ``J_n = kron(g_n, f_n)``."""
    wr = r if weights is None else weights * r
    return (G * wr[:, None]).T @ F


def e1_residuals(V, U, eps2):
    """Scalar E1 residuals ``r`` and their gradients ``g = dr/dv``.

    Parameters
    ----------
    V : ndarray of shape (n_samples, d)
        Model outputs ``v_n``.
    U : ndarray of shape (n_samples, d)
        Observed actions ``u_n``.
    eps2 : float
        Squared smoothing scale (see module docstring).

    Returns
    -------
    r : ndarray of shape (n_samples,)
        Residuals ``(a - c) / s``.
    G : ndarray of shape (n_samples, d)
        Gradients of ``r`` with respect to ``v``.
    """
    a = np.einsum("ij,ij->i", U, V)
    c = np.einsum("ij,ij->i", V, V)
    s = np.sqrt(c + eps2)
    excess = (a - c) / s
    G = (U - 2.0 * V) / s[:, None] - (excess / (s * s))[:, None] * V
    return excess, G


def e1_value(V, U, eps2, weights=None):
    """Weighted sum of squared E1 residuals."""
    a = np.einsum("ij,ij->i", U, V)
    c = np.einsum("ij,ij->i", V, V)
    r2 = (a - c) ** 2 / (c + eps2)
    return float(r2.sum() if weights is None else weights @ r2)


def triangular_factor(A, y=None, *, n_rows=None, chunk_size=CHUNK_SIZE):
    """``R`` (and ``Q^T y``) of the QR factorisation of ``A``, chunk by chunk (TSQR).

    Parameters
    ----------
    A : ndarray of shape (n_samples, p) or callable
        The matrix, or ``A(start, stop)`` returning its rows ``start:stop``
        (so the whole of ``A`` never needs to exist at once).
    y : ndarray of shape (n_samples,), default=None
        Right-hand side.
    n_rows : int, default=None
        Number of rows; needed when ``A`` is a callable and ``y`` is None.
    chunk_size : int, default=CHUNK_SIZE
        Rows per block.

    Returns
    -------
    R : ndarray of shape (min(n_samples, p), p)
        Upper-triangular factor with ``R^T R = A^T A``.
    z : ndarray of shape (min(n_samples, p),) or None
        ``Q^T y``, so ``||A x - y||^2 = ||R x - z||^2 + const``.
    """
    rows_of = A if callable(A) else (lambda start, stop: A[start:stop])
    if n_rows is not None:
        n = n_rows
    else:
        n = len(y) if y is not None else A.shape[0]
    # With y, factor [A | y]: the last column of its R is Q^T y, so Q itself
    # is never formed (about half the cost of a QR that returns Q).
    R = None
    for start in range(0, n, chunk_size):
        stop = min(start + chunk_size, n)
        block = rows_of(start, stop)
        if y is not None:
            block = np.column_stack([block, y[start:stop]])
        stacked = block if R is None else np.vstack([R, block])
        R = np.linalg.qr(stacked, mode="r")
    if y is None:
        return R, None
    p = R.shape[1] - 1
    return R[:p, :p], R[:p, p]


class Orthonormal:
    """Orthonormalised features ``Q`` with ``F = Q S V^T`` (thin SVD).

    Coefficients ``C`` on ``Q`` map back to weights on ``F`` by
    ``W = C S^-1 V^T``; only singular values above ``rcond * s_max`` are kept.

    Parameters
    ----------
    F : ndarray of shape (n_samples, m)
        Features.
    weights : ndarray of shape (n_samples,), default=None
        Sample weights; orthonormality is then in the weighted inner product.
    rcond : float, default=1e-10
        Relative singular-value cut-off.
    chunk_size : int, default=CHUNK_SIZE
        Rows per block of the triangular factorisation.
    overwrite_features : bool, default=False
        Compute ``Q`` in ``F``'s own memory (``F`` is destroyed). At a million
        samples the features are the largest array of a fit; this keeps one
        copy of them instead of two. Ignored unless ``F`` is a writeable,
        C-contiguous float64 array.
    """

    def __init__(
        self,
        F,
        weights=None,
        rcond=1e-10,
        chunk_size=CHUNK_SIZE,
        overwrite_features=False,
    ):
        sw = None if weights is None else np.sqrt(weights)
        # SVD of the triangular factor of F, not eigh of F^T F: the latter
        # squares the condition number and invents singular values below
        # ~1e-8 s_max, i.e. keeps noise directions. The weighted rows are
        # made block by block, never as a whole weighted copy of F.
        rows = (
            (lambda start, stop: F[start:stop])
            if sw is None
            else (lambda start, stop: F[start:stop] * sw[start:stop, None])
        )
        R, _ = triangular_factor(rows, n_rows=len(F), chunk_size=chunk_size)
        _, svals, Vt = np.linalg.svd(R, full_matrices=False)
        keep = svals > rcond * max(svals.max(initial=0.0), np.finfo(float).tiny)
        self.svals = svals[keep]
        self.V = Vt[keep].T
        self.rank = int(keep.sum())
        in_place = (
            overwrite_features
            and F.dtype == np.float64
            and F.flags.c_contiguous
            and F.flags.writeable
        )
        if in_place:
            self.Q = _right_multiply_in_place(F, self.V, self.svals, chunk_size)
        else:
            self.Q = (F @ self.V) / self.svals  # orthonormal in the weighted product

    def to_weights(self, C):
        """Weights ``W`` (d, m) on the original features from coefficients ``C``."""
        return (C / self.svals) @ self.V.T

    def from_weights(self, W):
        """Coefficients ``C`` (d, rank) of given weights ``W`` (d, m)."""
        return (W @ self.V) * self.svals


def _right_multiply_in_place(F, V, svals, chunk_size):
    """``(F @ V) / svals`` written over ``F``'s buffer, block by block.

    The result has ``k <= m`` columns, so its rows ``start:stop`` occupy the
    flat positions ``[start k, stop k)`` of the buffer: never beyond the rows
    of ``F`` still to be read. Writing the blocks back in order is safe.
    """
    n, k = len(F), V.shape[1]
    out = F.reshape(-1)[: n * k].reshape(n, k)
    for start in range(0, n, chunk_size):
        stop = min(start + chunk_size, n)
        out[start:stop] = (F[start:stop] @ V) / svals
    return out


class LMResult:
    """Outcome of one Levenberg-Marquardt run.

    Attributes
    ----------
    coef : ndarray of shape (d, rank)
        Coefficients on the orthonormal features.
    e1 : float
        Final weighted E1 (data term only).
    objective : float
        Final objective, E1 plus the penalty term.
    n_iter : int
        Number of Jacobian evaluations (outer iterations).
    converged : bool
        ``False`` when the iteration limit stopped the run.
    message : str
        Why it stopped.
    lam : float or None
        Final damping, to resume the run.
    """

    def __init__(self, coef, e1, objective, n_iter, converged, message, lam=None):
        self.coef = coef
        self.lam = lam
        self.e1 = e1
        self.objective = objective
        self.n_iter = n_iter
        self.converged = converged
        self.message = message


def levenberg_marquardt_e1(
    Q,
    U,
    C0,
    *,
    weights=None,
    penalty=None,
    center=None,
    eps2=0.0,
    max_iter=200,
    tol=1e-10,
    lam0=None,
    chunk_size=CHUNK_SIZE,
):
    """Minimise ``sum_n w_n r_n^2 + sum_i (C_i - c_i) P (C_i - c_i)^T`` over ``C``.

    The model is ``v_n = C q_n`` with orthonormal features ``q_n`` (rows of
    ``Q``). Damping is ``lambda I`` with Nielsen's update of ``lambda``.

    Parameters
    ----------
    Q : ndarray of shape (n_samples, rank)
        Orthonormal features.
    U : ndarray of shape (n_samples, d)
        Observed actions.
    C0 : ndarray of shape (d, rank)
        Initial coefficients.
    weights : ndarray of shape (n_samples,), default=None
        Sample weights.
    penalty : ndarray of shape (rank,) or (rank, rank), default=None
        Quadratic penalty ``P`` on the coefficients, the same for every output
        row ``C_i``: a vector is a per-feature ridge (``P = diag(penalty)``), a
        symmetric positive semi-definite matrix any other quadratic form (for
        instance a roughness penalty).
    center : ndarray of shape (d, rank), default=None
        Coefficients ``c`` the penalty pulls towards; ``None`` means zero.
    eps2 : float, default=0.0
        Squared smoothing scale of the residual at ``v = 0``.
    max_iter : int, default=200
        Maximum number of Jacobian evaluations.
    tol : float, default=1e-10
        Stop when an accepted step lowers the objective by less than ``tol``
        times its value, when the step is shorter than ``tol`` times the
        coefficients, or when the gradient is orthogonal to the residuals
        within ``tol`` (cosine), as in MINPACK. Independently of ``tol``, a
        run stops as stalled when its objective fell by less than
        ``STALL_DECREASE`` (relative) over ``STALL_WINDOW`` iterations.
    lam0 : float, default=None
        Initial damping (to resume a run); ``None`` scales it to ``J^T J``.
    chunk_size : int, default=CHUNK_SIZE
        Samples per block when accumulating ``J^T J``.

    Returns
    -------
    result : LMResult
    """
    d, rank = C0.shape
    n_params = d * rank
    pen = np.zeros(rank) if penalty is None else np.asarray(penalty, dtype=float)
    centre = np.zeros((d, rank)) if center is None else np.asarray(center, dtype=float)
    if pen.ndim == 1:
        pen_flat = np.tile(pen, d)
        pen_hess = None

        def penalty_value(C):
            return float(pen_flat @ ((C - centre).ravel() ** 2))

        def penalty_grad(C):
            return pen_flat * (C - centre).ravel()
    else:
        # Block-diagonal Hessian kron(I_d, P) in the row-major order of C;
        # its upper triangle only, as J^T J below (the strict lower part of
        # H must stay zero for the symmetrising fallback of _damped_step).
        pen_hess = np.triu(np.kron(np.eye(d), pen))

        def penalty_value(C):
            D = C - centre
            return float(np.einsum("ij,jk,ik->", D, pen, D))

        def penalty_grad(C):
            return ((C - centre) @ pen).ravel()

    scale = float(
        np.einsum("ij,ij->", U, U) if weights is None else weights @ (U * U).sum(1)
    )
    tiny = 1e-30 * max(scale, np.finfo(float).tiny)

    C = np.array(C0, dtype=float)
    V = Q @ C.T
    e1 = e1_value(V, U, eps2, weights)
    objective = e1 + penalty_value(C)
    lam = lam0
    nu = 2.0
    history = []
    for n_iter in range(1, max_iter + 1):
        if objective <= tiny:
            return LMResult(
                C, e1, objective, n_iter - 1, True, "objective is zero", lam
            )
        r, G = e1_residuals(V, U, eps2)
        # Upper triangle only: the Cholesky factorisation and dsymv read nothing else.
        H = khatri_rao_gram(G, Q, weights, chunk_size=chunk_size, upper_only=True)
        grad = khatri_rao_rhs(G, Q, r, weights).ravel() + penalty_grad(C)
        if pen_hess is None:
            H[np.diag_indices(n_params)] += pen_flat
        else:
            H += pen_hess
        col_norms = np.sqrt(np.clip(np.diag(H), 0.0, None))
        cosine = np.abs(grad) / (col_norms * np.sqrt(objective) + tiny)
        if cosine.max() <= tol:
            return LMResult(
                C, e1, objective, n_iter, True, "gradient is orthogonal", lam
            )
        if lam is None:
            lam = 1e-3 * max(np.diag(H).max(), tiny)
        while True:
            step = _damped_step(H, grad, lam)
            C_new = C + step.reshape(d, rank)
            V_new = Q @ C_new.T
            e1_new = e1_value(V_new, U, eps2, weights)
            objective_new = e1_new + penalty_value(C_new)
            # Reduction predicted by the quadratic model ||r + J step||^2 + pen.
            predicted = -(2.0 * step @ grad + step @ dsymv(1.0, H, step, lower=0))
            actual = objective - objective_new
            if actual > 0 and predicted > 0:
                rho = actual / predicted
                lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                nu = 2.0
                break
            lam *= nu
            nu *= 2.0
            if lam > 1e16 * max(np.diag(H).max(), tiny) or not np.isfinite(lam):
                return LMResult(
                    C, e1, objective, n_iter, True, "no further decrease", lam
                )
        small_step = np.linalg.norm(step) <= tol * (np.linalg.norm(C) + tol)
        small_decrease = actual <= tol * objective
        C, V, e1, objective = C_new, V_new, e1_new, objective_new
        if small_step or small_decrease:
            return LMResult(
                C, e1, objective, n_iter, True, "relative reduction below tol", lam
            )
        history.append(objective)
        if len(history) > STALL_WINDOW:
            before = history[-STALL_WINDOW - 1]
            if before - objective <= STALL_DECREASE * before:
                return LMResult(C, e1, objective, n_iter, True, "stalled", lam)
    return LMResult(C, e1, objective, max_iter, False, "iteration limit reached", lam)


def _damped_step(H, grad, lam):
    """Solve ``(H + lam I) step = -grad``; ``H`` holds the upper triangle only.

    LAPACK's Cholesky directly (scipy's ``cho_factor`` wrapper costs as much
    as the factorisation at these sizes); a least-squares solve of the
    symmetrised matrix if it is not positive definite.
    """
    A = H.copy(order="F")
    A[np.diag_indices_from(A)] += lam
    factor, info = dpotrf(A, lower=0, clean=0, overwrite_a=1)
    if info == 0:
        step, info = dpotrs(factor, grad, lower=0)
        if info == 0:
            return -step
    A = H + np.triu(H, 1).T
    A[np.diag_indices_from(A)] += lam
    return -np.linalg.lstsq(A, grad, rcond=None)[0]
