"""Step 2 with known nullspace projections: ``fit(X, y, projections=N)``.

The objective is ``sum_n w_n ||N_n (y_n - W f_n)||^2 + alpha ||W||^2``; these
tests check it against dense least squares built row by row, against
ordinary ridge regression (``N = I``) and against the direction-only fit
(``N = v v^T / ||v||^2``), and that ``projections`` is routed by Pipeline and
GridSearchCV.
"""

import numpy as np
import pytest
import sklearn
from numpy.testing import assert_allclose
from sklearn.base import clone
from sklearn.linear_model import Ridge
from sklearn.model_selection import GridSearchCV, KFold
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler

from sklearn_nullspace import ConstraintConsistentPolicy, LinearFeatures, RBFFeatures
from sklearn_nullspace._local import receptive_weights, with_bias
from sklearn_nullspace._policy import (
    _ConsistentFactor,
    _gcv_alpha,
    _local_factors,
    _ProjectedRows,
)

MODELS = ["parametric", "local_linear"]


def _problem(n=120, p=3, d=4, seed=0, noise=0.0):
    """States, policy, projections of ranks 3 and 2, and actions ``A^+ b + N pi``.

    The affine policy ``pi = M x + c`` is the same for every seed.
    """
    fixed = np.random.default_rng(12345)
    M, c = fixed.normal(size=(d, p)), fixed.normal(size=d)
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, size=(n, p))
    pi = X @ M.T + c
    A = rng.normal(size=(n, 2, d))
    A[: n // 2, 1] = 0.0  # one constraint in the first half, two in the second
    A_pinv = np.linalg.pinv(A)
    N = np.eye(d) - A_pinv @ A
    b = rng.normal(size=(n, 2))
    U = np.einsum("nij,nj->ni", A_pinv, b) + np.einsum("nij,nj->ni", N, pi)
    U += noise * rng.normal(size=U.shape)
    return X, pi, N, U


def _policy(model, **kw):
    basis = LinearFeatures() if model == "parametric" else None
    return ConstraintConsistentPolicy(basis, model=model, sigma2=1.0, **kw)


def _effective_weights(est, N, Y, sample_weight):
    """The per-sample weights the docstring promises for ``weighting``."""
    w = np.asarray(sample_weight, dtype=float)
    if est.weighting == "uniform":
        return w
    sq = (np.einsum("nij,nj->ni", N, Y) ** 2).sum(axis=1)
    k = np.round(np.einsum("nii->n", N))  # rank of a projector = trace
    return w * sq / (np.sum(w * k * sq) / np.sum(w * k))


def _dense_solution(F, N, Y, w, alpha):
    """``argmin sum_n w_n ||N_n (y_n - W f_n)||^2 + alpha ||W||^2`` by lstsq.

    Row ``i`` of sample ``n`` is ``kron(N_n[i], f_n)``; the ridge is ``d m``
    augmented rows ``sqrt(alpha) I``.
    """
    n, d = Y.shape
    m = F.shape[1]
    design = (N[:, :, :, None] * F[:, None, None, :]).reshape(n * d, d * m)
    target = np.einsum("nij,nj->ni", N, Y).ravel()
    sw = np.repeat(np.sqrt(w), d)
    design = np.vstack([design * sw[:, None], np.sqrt(alpha) * np.eye(d * m)])
    target = np.concatenate([target * sw, np.zeros(d * m)])
    return np.linalg.lstsq(design, target, rcond=None)[0].reshape(d, m)


# -- (1) exact recovery -------------------------------------------------------


@pytest.mark.parametrize("model", MODELS)
def test_projections_recover_the_policy_from_raw_actions(model):
    X, pi, N, U = _problem()
    est = _policy(model).fit(X, U, projections=N)
    assert_allclose(est.predict(X), pi, atol=1e-8)
    X_new, pi_new, _, _ = _problem(n=50, seed=1)  # new states, same policy
    assert_allclose(est.predict(X_new), pi_new, atol=1e-8)
    assert est.n_dropped_ == 0
    # Without projections the task part A^+ b is taken for nullspace motion.
    plain = _policy(model).fit(X, U)
    assert np.abs(plain.predict(X) - pi).max() > 0.1


# -- (2) the objective ---------------------------------------------------------


@pytest.mark.parametrize("weighting", ["uniform", "norm"])
def test_parametric_fit_is_the_dense_least_squares_solution(weighting):
    X, _, N, U = _problem(n=60, noise=0.3)
    sw = np.random.default_rng(2).uniform(0.2, 2.0, size=len(X))
    alpha = 1e-2
    est = ConstraintConsistentPolicy(
        RBFFeatures(6, random_state=0), alpha=alpha, weighting=weighting
    ).fit(X, U, projections=N, sample_weight=sw)
    w = _effective_weights(est, N, U, sw)
    expected = _dense_solution(est.basis_.transform(X), N, U, w, alpha)
    assert_allclose(est.coef_, expected, rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("weighting", ["uniform", "norm"])
def test_each_local_model_solves_its_weighted_problem(weighting):
    X, _, N, U = _problem(n=60, noise=0.3)
    sw = np.random.default_rng(2).uniform(0.2, 2.0, size=len(X))
    alpha = 1e-2
    est = ConstraintConsistentPolicy(
        model="local_linear", sigma2=0.3, alpha=alpha, weighting=weighting
    ).fit(X, U, projections=N, sample_weight=sw)
    assert len(est.centers_) > 1
    w = _effective_weights(est, N, U, sw)
    weights = receptive_weights(X, est.centers_, est.sigma2) * w[:, None]
    for m, center in enumerate(est.centers_):
        keep = weights[:, m] > 1e-6
        expected = _dense_solution(
            with_bias(X[keep] - center), N[keep], U[keep], weights[keep, m], alpha
        )
        assert_allclose(est.local_coefs_[m], expected, rtol=1e-7, atol=1e-9)


def test_each_local_model_solves_its_direction_only_problem():
    # Without projections the objective is sum w (v_hat . W f - ||v||)^2,
    # that is ||P (v - W f)||^2 with P = v_hat v_hat^T.
    X, _, N, U = _problem(n=60, noise=0.3)
    V = np.einsum("nij,nj->ni", N, U)
    sw = np.random.default_rng(2).uniform(0.2, 2.0, size=len(X))
    alpha = 1e-2
    est = ConstraintConsistentPolicy(
        model="local_linear", sigma2=0.3, alpha=alpha, weighting="uniform"
    ).fit(X, V, sample_weight=sw)
    assert len(est.centers_) > 1
    v_hat = V / np.linalg.norm(V, axis=1, keepdims=True)
    P = v_hat[:, :, None] * v_hat[:, None, :]
    weights = receptive_weights(X, est.centers_, est.sigma2) * sw[:, None]
    for m, center in enumerate(est.centers_):
        keep = weights[:, m] > 1e-6
        expected = _dense_solution(
            with_bias(X[keep] - center), P[keep], V[keep], weights[keep, m], alpha
        )
        assert_allclose(est.local_coefs_[m], expected, rtol=1e-7, atol=1e-9)


def test_local_factors_do_not_depend_on_the_chunks():
    X, _, N, U = _problem(n=60, noise=0.3)
    rows = _ProjectedRows(N, U)
    centers = X[:4]
    weights = receptive_weights(X, centers, 0.3)
    one = _local_factors(X, centers, weights, rows)
    many = _local_factors(X, centers, weights, rows, chunk_size=7)
    for a, b in zip(one, many, strict=True):
        assert_allclose(a.solve(1e-3)[0], b.solve(1e-3)[0], rtol=1e-10, atol=1e-12)


def test_gcv_counts_rank_n_observations_per_sample():
    # GCV's n is sum_n w_n rank(N_n): the alpha it picks is that of the dense
    # design's GCV with that n (and not with the number of samples).
    X, _, N, U = _problem(n=60, noise=0.3)
    sw = np.random.default_rng(3).integers(1, 4, size=len(X)).astype(float)
    est = ConstraintConsistentPolicy(
        RBFFeatures(6, random_state=0), weighting="uniform"
    ).fit(X, U, projections=N, sample_weight=sw)
    F = est.basis_.transform(X)
    n, d = U.shape
    design = (N[:, :, :, None] * F[:, None, None, :]).reshape(n * d, -1)
    sw_rows = np.repeat(np.sqrt(sw), d)
    target = np.einsum("nij,nj->ni", N, U).ravel() * sw_rows
    Q, s, _ = np.linalg.svd(design * sw_rows[:, None], full_matrices=False)
    keep = s > 1e-12 * s.max()
    proj, total = Q[:, keep].T @ target, target @ target
    n_obs = float(sw @ np.round(np.einsum("nii->n", N)))
    expected = _gcv_alpha(s[keep], proj, total, n_obs)
    assert est.alpha_ == pytest.approx(expected, rel=1e-6)
    # The test tells the two apart: GCV with n = the total sample weight
    # would choose another penalty.
    assert _gcv_alpha(s[keep], proj, total, float(sw.sum())) != pytest.approx(
        expected, rel=1e-3
    )


def test_factor_does_not_depend_on_the_row_chunks():
    # Chunks of 7 rows cut samples (3 or 2 rows each) apart.
    X, _, N, U = _problem(n=60, noise=0.3)
    F = RBFFeatures(6, random_state=0).fit_transform(X)
    rows = _ProjectedRows(N, U)
    w = np.linspace(0.5, 1.5, len(X))
    whole = _ConsistentFactor(F, U, w, rows=rows).solve(1e-3)[0]
    blocks = _ConsistentFactor(
        lambda start, stop: F[start:stop], U, w, rows=rows, chunk_size=7
    ).solve(1e-3)[0]
    assert_allclose(blocks, whole, rtol=1e-10, atol=1e-12)


def test_fit_path_with_projections_matches_separate_fits():
    X, _, N, U = _problem(noise=0.3)
    alphas = [1e-4, 1e-1, "gcv"]
    for model in MODELS:
        path = _policy(model)._fit_path(X, U, None, alphas, projections=N)
        for alpha, fitted in zip(alphas, path, strict=True):
            single = _policy(model, alpha=alpha).fit(X, U, projections=N)
            assert_allclose(fitted.predict(X), single.predict(X), rtol=1e-12)


# -- (3) N = I is ridge regression, (4) N = v v^T / |v|^2 is the direction fit --


def test_identity_projections_are_ridge_regression():
    X, _, _, U = _problem(n=80, noise=0.3)
    n, d = U.shape
    sw = np.random.default_rng(4).uniform(0.5, 2.0, size=n)
    alpha = 0.1
    est = ConstraintConsistentPolicy(
        RBFFeatures(8, random_state=0), alpha=alpha, weighting="uniform"
    ).fit(X, U, projections=np.broadcast_to(np.eye(d), (n, d, d)), sample_weight=sw)
    ridge = Ridge(alpha=alpha, fit_intercept=False, solver="svd")
    ridge.fit(est.basis_.transform(X), U, sample_weight=sw)
    assert_allclose(est.coef_, ridge.coef_, rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("weighting", ["uniform", "norm"])
@pytest.mark.parametrize("alpha", [1e-3, "gcv"])
def test_projection_onto_y_is_the_direction_only_fit(model, weighting, alpha):
    X, _, _, U = _problem(noise=0.3)
    U[::10] = 0.0  # rows without direction: dropped by both
    norms2 = (U**2).sum(axis=1)
    P = U[:, :, None] * U[:, None, :] / np.where(norms2 > 0, norms2, 1.0)[:, None, None]
    kw = dict(model=model, sigma2=0.5, alpha=alpha, weighting=weighting)
    est = ConstraintConsistentPolicy(RBFFeatures(6, random_state=0), **kw)
    projected = clone(est).fit(X, U, projections=P)
    plain = clone(est).fit(X, U)
    assert projected.n_dropped_ == plain.n_dropped_ == 12
    assert_allclose(projected.alpha_, plain.alpha_, rtol=1e-8)
    assert_allclose(projected.predict(X), plain.predict(X), rtol=1e-8, atol=1e-10)
    # and its score is the direction-only score
    assert projected.score(X, U, projections=P) == pytest.approx(
        plain.score(X, U), rel=1e-10
    )


# -- (5) bad projections --------------------------------------------------------


def test_bad_projections_raise():
    X, _, N, U = _problem(n=30)
    est = _policy("parametric")
    cases = [
        ("shape", N[:, :, :2]),
        ("shape", N[1:]),
        ("shape", N[:, 0]),
        ("symmetric", N + 1e-3 * np.triu(np.ones((4, 4)), 1)),
        ("idempotent", 2.0 * N),
    ]
    for match, bad in cases:
        with pytest.raises(ValueError, match=match):
            clone(est).fit(X, U, projections=bad)
    with pytest.raises(ValueError, match="sample 7"):
        bad = N.copy()
        bad[7] *= 0.5
        clone(est).fit(X, U, projections=bad)
    nan = N.copy()
    nan[3, 0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        clone(est).fit(X, U, projections=nan)
    with pytest.raises(ValueError, match="every projection"):
        clone(est).fit(X, U, projections=np.zeros_like(N))
    fitted = clone(est).fit(X, U, projections=N)
    with pytest.raises(ValueError, match="idempotent"):
        fitted.score(X, U, projections=2.0 * N)


def test_samples_without_nullspace_are_dropped():
    X, pi, N, U = _problem()
    N = N.copy()
    N[:5] = 0.0  # a full-rank constraint: no nullspace direction
    for weighting in ["uniform", "norm"]:
        est = _policy("parametric", weighting=weighting).fit(X, U, projections=N)
        assert est.n_dropped_ == 5
        assert_allclose(est.predict(X), pi, atol=1e-8)
    # Where N y = 0 but N != 0, "uniform" keeps the sample (it says N pi = 0).
    V = np.einsum("nij,nj->ni", N, U)
    V[5:10] = U[5:10] - np.einsum("nij,nj->ni", N[5:10], U[5:10])  # in range(A^T)
    uniform = _policy("parametric", weighting="uniform").fit(X, V, projections=N)
    norm = _policy("parametric", weighting="norm").fit(X, V, projections=N)
    assert (uniform.n_dropped_, norm.n_dropped_) == (5, 10)


# -- (6) routing ------------------------------------------------------------------


def _pipe():
    return Pipeline(
        [
            ("scale", StandardScaler()),
            ("policy", ConstraintConsistentPolicy(RBFFeatures(6, random_state=0))),
        ]
    )


def test_grid_search_routes_projections_to_fit_and_score():
    X, _, N, U = _problem(n=90, noise=0.3)
    grid = {"policy__alpha": [1e-6, 1e-2, 1.0]}
    cv = KFold(3, shuffle=True, random_state=0)
    with sklearn.config_context(enable_metadata_routing=True):
        gs = GridSearchCV(_pipe(), grid, cv=cv, error_score="raise")
        gs.fit(X, U, projections=N)
        plain = GridSearchCV(_pipe(), grid, cv=cv, error_score="raise").fit(X, U)
    for i, params in enumerate(gs.cv_results_["params"]):
        for k, (train, test) in enumerate(cv.split(X)):
            scale = StandardScaler().fit(X[train])
            est = clone(_pipe()[-1]).set_params(alpha=params["policy__alpha"])
            est.fit(scale.transform(X[train]), U[train], projections=N[train])
            expected = est.score(scale.transform(X[test]), U[test], projections=N[test])
            got = gs.cv_results_[f"split{k}_test_score"][i]
            assert got == pytest.approx(expected, rel=1e-12)
            # no projections: the direction-only fit and score
            est.fit(scale.transform(X[train]), U[train])
            expected_plain = est.score(scale.transform(X[test]), U[test])
            assert plain.cv_results_[f"split{k}_test_score"][i] == pytest.approx(
                expected_plain, rel=1e-12
            )
            assert not np.isclose(got, expected_plain)
    assert gs.best_estimator_[-1].n_dropped_ == 0


def test_pipeline_routes_projections():
    X, pi, N, U = _problem()
    manual = ConstraintConsistentPolicy(RBFFeatures(6, random_state=0)).fit(
        StandardScaler().fit_transform(X), U, projections=N
    )
    expected = manual.predict(StandardScaler().fit_transform(X))
    # Routing off: the step prefix.
    pipe = _pipe().fit(X, U, policy__projections=N)
    assert_allclose(pipe.predict(X), expected, rtol=1e-12)
    # Without routing, Pipeline.score passes no projections on (sklearn drops
    # them): the score is the direction-only one.
    Xs = pipe[0].transform(X)
    assert pipe.score(X, U, projections=N) == pipe[-1].score(Xs, U)
    assert pipe[-1].score(Xs, U) < pipe[-1].score(Xs, U, projections=N)
    with sklearn.config_context(enable_metadata_routing=True):
        pipe = _pipe().fit(X, U, projections=N)
        assert_allclose(pipe.predict(X), expected, rtol=1e-12)
        assert pipe.score(X, U, projections=N) == pytest.approx(
            manual.score(StandardScaler().fit_transform(X), U, projections=N)
        )


# -- (7) score, (8) sample weights --------------------------------------------------


def test_score_with_projections():
    X, _, N, U = _problem()
    est = _policy("parametric").fit(X, U, projections=N)
    assert est.score(X, U, projections=N) == pytest.approx(1.0, abs=1e-12)
    # The task part is not the policy's to explain: the direction-only score,
    # which tries, is far lower.
    assert est.score(X, U) < 0.9
    perturbed = clone(est).fit(X, U, projections=N)
    perturbed.coef_ = perturbed.coef_ + 0.05
    s = perturbed.score(X, U, projections=N)
    assert 0.0 < s < 1.0 - 1e-4
    # by the formula
    Z = np.einsum("nij,nj->ni", N, U)
    R = np.einsum("nij,nj->ni", N, U - perturbed.predict(X))
    w = np.random.default_rng(5).uniform(0, 1, len(X))
    total = np.average(((Z - np.average(Z, axis=0, weights=w)) ** 2).sum(1), weights=w)
    expected = 1 - np.average((R**2).sum(1), weights=w) / total
    assert perturbed.score(X, U, projections=N, sample_weight=w) == pytest.approx(
        expected, rel=1e-12
    )
    with pytest.raises(ValueError, match="zero variance"):
        est.score(X, U, projections=np.zeros_like(N))


@pytest.mark.parametrize("model", MODELS)
def test_sample_weight_is_repeating_rows(model):
    X, _, N, U = _problem(noise=0.3)
    sw = np.random.default_rng(6).integers(0, 4, size=len(X))
    est = _policy(model)
    weighted = clone(est).fit(X, U, projections=N, sample_weight=sw)
    repeated = clone(est).fit(
        X.repeat(sw, axis=0), U.repeat(sw, axis=0), projections=N.repeat(sw, axis=0)
    )
    assert_allclose(weighted.alpha_, repeated.alpha_, rtol=1e-8)
    assert_allclose(weighted.predict(X), repeated.predict(X), rtol=1e-7, atol=1e-9)
    assert weighted.n_dropped_ == int((sw == 0).sum())
