"""The step-1 Levenberg-Marquardt core against finite differences and closed forms."""

import numpy as np
import pytest

from sklearn_nullspace._lm import (
    Orthonormal,
    e1_residuals,
    e1_value,
    khatri_rao_gram,
    khatri_rao_rhs,
    khatri_rao_rows,
    levenberg_marquardt_e1,
    pack_symmetric,
    packed_kron_gram,
)


@pytest.mark.parametrize("eps2", [0.0, 1e-3])
def test_residual_gradient_matches_finite_differences(eps2):
    rng = np.random.default_rng(0)
    V, U = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    _, G = e1_residuals(V, U, eps2)
    h = 1e-6
    for j in range(3):
        step = np.zeros(3)
        step[j] = h
        fd = (
            e1_residuals(V + step, U, eps2)[0] - e1_residuals(V - step, U, eps2)[0]
        ) / (2 * h)
        np.testing.assert_allclose(G[:, j], fd, rtol=1e-6, atol=1e-8)


def test_residual_is_projection_error():
    # r = v_hat . u - ||v||, and ||P~u - v|| = |r| (docs/method.md).
    rng = np.random.default_rng(1)
    V, U = rng.normal(size=(20, 4)), rng.normal(size=(20, 4))
    r, _ = e1_residuals(V, U, 0.0)
    vhat = V / np.linalg.norm(V, axis=1, keepdims=True)
    np.testing.assert_allclose(r, (vhat * U).sum(1) - np.linalg.norm(V, axis=1))
    P_u = (vhat * U).sum(1)[:, None] * vhat
    np.testing.assert_allclose(np.abs(r), np.linalg.norm(P_u - V, axis=1))
    np.testing.assert_allclose(e1_value(V, U, 0.0), (r**2).sum())


def test_jacobian_rows_match_finite_differences_in_weights():
    rng = np.random.default_rng(2)
    F, U = rng.normal(size=(30, 5)), rng.normal(size=(30, 2))
    W = rng.normal(size=(2, 5))
    r0, G = e1_residuals(F @ W.T, U, 0.0)
    J = khatri_rao_rows(G, F)
    h = 1e-6
    for k in range(W.size):
        dW = np.zeros(W.size)
        dW[k] = h
        dW = dW.reshape(W.shape)
        fd = (
            e1_residuals(F @ (W + dW).T, U, 0.0)[0]
            - e1_residuals(F @ (W - dW).T, U, 0.0)[0]
        ) / (2 * h)
        np.testing.assert_allclose(J[:, k], fd, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("chunk_size", [7, 4096])
def test_gram_and_rhs_match_explicit_jacobian(chunk_size):
    rng = np.random.default_rng(3)
    G, F = rng.normal(size=(40, 3)), rng.normal(size=(40, 6))
    w, r = rng.uniform(0.1, 2, 40), rng.normal(size=40)
    J = np.stack([np.kron(g, f) for g, f in zip(G, F, strict=True)])
    np.testing.assert_allclose(
        khatri_rao_gram(G, F, w, chunk_size=chunk_size),
        J.T @ (w[:, None] * J),
        atol=1e-12,
    )
    np.testing.assert_allclose(
        khatri_rao_rhs(G, F, r, w).ravel(), J.T @ (w * r), atol=1e-12
    )


def test_packed_kron_gram_is_the_sum_of_kronecker_products():
    rng = np.random.default_rng(4)
    B = rng.normal(size=(30, 5, 2))
    M = B @ B.transpose(0, 2, 1)  # symmetric, rank 2
    F, w = rng.normal(size=(30, 4)), rng.uniform(0.1, 2, 30)
    expected = sum(
        wn * np.kron(Mn, np.outer(f, f)) for wn, Mn, f in zip(w, M, F, strict=True)
    )
    np.testing.assert_allclose(
        packed_kron_gram(pack_symmetric(M), F, w), expected, atol=1e-12
    )
    ia, ja = np.triu_indices(4)
    np.testing.assert_allclose(
        packed_kron_gram(pack_symmetric(M), F, F_packed=F[:, ia] * F[:, ja]),
        packed_kron_gram(pack_symmetric(M), F, np.ones(30)),
        atol=1e-12,
    )


def test_orthonormal_round_trip_and_cut_off():
    rng = np.random.default_rng(4)
    base = rng.normal(size=(100, 4))
    F = np.column_stack([base, base[:, 0] + 1e-14 * rng.normal(size=100)])  # rank 4
    ortho = Orthonormal(F, rcond=1e-10)
    assert ortho.rank == 4
    np.testing.assert_allclose(ortho.Q.T @ ortho.Q, np.eye(4), atol=1e-10)
    C = rng.normal(size=(2, 4))
    W = ortho.to_weights(C)
    np.testing.assert_allclose(F @ W.T, ortho.Q @ C.T, atol=1e-9)
    np.testing.assert_allclose(ortho.from_weights(W), C, atol=1e-9)


def test_lm_reaches_zero_residual_solution_from_nearby():
    # v = ns is a zero of E1 when u = ns + (something orthogonal to ns).
    rng = np.random.default_rng(5)
    F = Orthonormal(rng.normal(size=(200, 4))).Q
    C_true = rng.normal(size=(2, 4))
    ns = F @ C_true.T
    perp = np.column_stack([-ns[:, 1], ns[:, 0]]) * rng.uniform(-2, 2, (200, 1))
    U = ns + perp
    res = levenberg_marquardt_e1(
        F, U, C_true + 0.05 * rng.normal(size=C_true.shape), max_iter=100
    )
    assert res.converged
    assert res.e1 < 1e-20
    np.testing.assert_allclose(res.coef, C_true, atol=1e-8)


def test_lm_is_scale_equivariant():
    rng = np.random.default_rng(6)
    F = Orthonormal(rng.normal(size=(100, 3))).Q
    U = rng.normal(size=(100, 2))
    C0 = (F.T @ U).T
    a = levenberg_marquardt_e1(F, U, C0, max_iter=50)
    b = levenberg_marquardt_e1(F, 10.0 * U, 10.0 * C0, max_iter=50)
    np.testing.assert_allclose(b.coef, 10.0 * a.coef, rtol=1e-6, atol=1e-9)


def test_lm_reports_iteration_limit():
    rng = np.random.default_rng(7)
    F = Orthonormal(rng.normal(size=(100, 3))).Q
    U = rng.normal(size=(100, 2))
    res = levenberg_marquardt_e1(F, U, (F.T @ U).T, max_iter=2, tol=0.0)
    assert not res.converged and res.n_iter == 2


def test_lm_centred_penalty_solution_is_stationary():
    # E1 + sum_j pen_j (C_ij - center_ij)^2: at the returned C its gradient
    # (by central differences of the objective) vanishes.
    rng = np.random.default_rng(5)
    Q = np.linalg.qr(rng.normal(size=(200, 6)))[0] * np.sqrt(200)
    C_true = rng.normal(size=(3, 6))
    U = Q @ C_true.T + 0.3 * rng.normal(size=(200, 3))
    center = C_true + 0.2 * rng.normal(size=(3, 6))
    pen = np.full(6, 30.0)
    start = center + 0.5 * rng.normal(size=center.shape)
    res = levenberg_marquardt_e1(Q, U, start, penalty=pen, center=center, max_iter=500)

    def objective(C):
        return e1_value(Q @ C.T, U, 0.0) + float((pen * (C - center) ** 2).sum())

    def fd_gradient(C, h=1e-6):
        grad = np.zeros_like(C)
        for idx in np.ndindex(C.shape):
            step = np.zeros_like(C)
            step[idx] = h
            grad[idx] = (objective(C + step) - objective(C - step)) / (2 * h)
        return grad

    assert np.abs(fd_gradient(res.coef)).max() < 1e-4 * np.abs(fd_gradient(start)).max()
    # ... and the penalty pulled it off the unpenalised optimum's E1.
    assert np.isclose(res.objective, objective(res.coef))
    assert res.objective - res.e1 > 1e-6


def _objective(Q, U, C, P):
    return e1_value(Q @ C.T, U, 0.0) + float(np.einsum("ij,jk,ik->", C, P, C))


def test_matrix_penalty_solution_is_stationary():
    # At the returned coefficients the gradient of E1 + sum_i C_i P C_i^T
    # (central finite differences of the objective itself) vanishes: the
    # penalty's gradient and Hessian in the LM are those of that objective.
    rng = np.random.default_rng(5)
    Q = Orthonormal(rng.normal(size=(80, 6))).Q
    V = Q @ rng.normal(size=(3, 6)).T
    T = rng.normal(size=(80, 3))
    U = V + T - ((T * V).sum(1) / (V * V).sum(1))[:, None] * V  # ns = V, ts orthogonal
    B = rng.normal(size=(6, 6))
    P = 0.5 * B @ B.T
    C0 = (Q.T @ U).T
    res = levenberg_marquardt_e1(Q, U, C0, penalty=P, max_iter=500, tol=1e-14)
    assert np.isclose(res.objective, _objective(Q, U, res.coef, P), rtol=1e-12)
    h = 1e-6
    grad = np.zeros(res.coef.size)
    for k in range(res.coef.size):
        dC = np.zeros(res.coef.size)
        dC[k] = h
        dC = dC.reshape(res.coef.shape)
        grad[k] = (
            _objective(Q, U, res.coef + dC, P) - _objective(Q, U, res.coef - dC, P)
        ) / (2 * h)
    # relative to the gradient at the start, which is far from zero
    grad0 = np.zeros(res.coef.size)
    for k in range(res.coef.size):
        dC = np.zeros(res.coef.size)
        dC[k] = h
        dC = dC.reshape(res.coef.shape)
        grad0[k] = (_objective(Q, U, C0 + dC, P) - _objective(Q, U, C0 - dC, P)) / (
            2 * h
        )
    assert np.linalg.norm(grad) < 1e-4 * np.linalg.norm(grad0)


def test_diagonal_matrix_penalty_equals_vector_penalty():
    rng = np.random.default_rng(6)
    Q = Orthonormal(rng.normal(size=(60, 5))).Q
    U = rng.normal(size=(60, 2))
    pen = rng.uniform(0.1, 1.0, size=5)
    C0 = (Q.T @ U).T
    a = levenberg_marquardt_e1(Q, U, C0, penalty=pen, max_iter=50)
    b = levenberg_marquardt_e1(Q, U, C0, penalty=np.diag(pen), max_iter=50)
    np.testing.assert_allclose(a.coef, b.coef, rtol=1e-9, atol=1e-12)
    assert a.n_iter == b.n_iter


def test_damped_step_fallback_solves_the_symmetric_system():
    # H holds the upper triangle only; when H + lam I is not positive
    # definite the step is the least-squares solve of the full symmetric matrix.
    from sklearn_nullspace._lm import _damped_step

    rng = np.random.default_rng(7)
    B = rng.normal(size=(5, 5))
    full = B + B.T - 8.0 * np.eye(5)  # indefinite
    grad = rng.normal(size=5)
    step = _damped_step(np.triu(full), grad, 0.5)
    A = full + 0.5 * np.eye(5)
    np.testing.assert_allclose(
        step, -np.linalg.lstsq(A, grad, rcond=None)[0], rtol=1e-10
    )


def test_matrix_penalty_keeps_the_hessian_upper_triangular(monkeypatch):
    # The damped solve and its fallback read the upper triangle of H; a
    # matrix penalty added in full would leave a lower part that the
    # fallback's symmetrisation counts twice.
    import sklearn_nullspace._lm as lm

    seen = []
    original = lm._damped_step

    def recording(H, grad, lam):
        seen.append(H.copy())
        return original(H, grad, lam)

    monkeypatch.setattr(lm, "_damped_step", recording)
    rng = np.random.default_rng(8)
    Q = Orthonormal(rng.normal(size=(60, 4))).Q
    U = rng.normal(size=(60, 2))
    B = rng.normal(size=(4, 4))
    lm.levenberg_marquardt_e1(Q, U, (Q.T @ U).T, penalty=B @ B.T, max_iter=3)
    assert seen and all(np.array_equal(H, np.triu(H)) for H in seen)
