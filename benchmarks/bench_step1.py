"""Step-1 speed and scale: our LM against a finite-difference LM, a per-sample
Python loop and the BLAS floor, from 1e3 to 1e6 samples (DESIGN section 6).

Problem at each grid point (n samples, M basis functions, d = 3): the planar
arm's "xy" task space, ``make_planar_arm(n_trajectories=ceil(n / 40),
task_spaces=("xy",), random_state=0)`` (40 steps per trajectory: more samples
means more demonstrations, as in a long recording), first n samples;
``RBFFeatures(M, random_state=0)`` with its k-means centres fitted on at most
20000 of the states (k-means is not what is compared here), orthonormalised
(``_lm.Orthonormal``); the start is the direct least-squares fit of ``u``
(what the authors' toolbox does). Every method minimises the same E1 from the
same start, in one process with one BLAS thread:

- ``ours``: ``_lm.levenberg_marquardt_e1`` (analytic Jacobian, ``J^T J`` by
  chunked BLAS ``syrk``), ``max_iter=--max-iter``, ``tol=1e-10``;
- ``fd_lm`` (a): ``scipy.optimize.least_squares(method="lm")``, MINPACK's
  ``lmdif`` with its default forward-difference Jacobian and tolerances, on the
  same residual function -- what the authors' C toolbox does. Iterations are
  counted as Jacobian evaluations, ``(calls - nfev) / n_params``;
- ``loop`` (b): the same LM code with the residuals, the Jacobian rows,
  ``J^T J``, ``J^T r`` and E1 computed by a Python loop over samples (what the
  authors' MATLAB code does; patched into ``_lm``), so its iterations are ours;
- ``floor`` (c): one ``dsyrk`` of an (n, d * rank) matrix, i.e. ``J^T J``
  alone, with the Jacobian already built.

Budget. A baseline (``fd_lm``, ``loop``) whose full run at a grid point would
exceed ``--budget`` seconds is run for a few iterations only (``probe``): its
time per iteration is measured there, and its fit time is extrapolated as that
times the iterations of ``ours`` (for ``fd_lm``: MINPACK took 0.8-1.3x our
iterations where both ran to their end); such cells are marked ``~``
(extrapolated) in the table. Our LM has its own ``--ours-budget`` (default
1200 s per grid point, enough for every point of the default grid to stop on
its own criteria); a run cut by it is flagged as a lower bound.
``fd_lm`` is not run where MINPACK's n x n_params Jacobian would exceed 0.5 GB
(its QR there would take minutes per iteration).
``loop`` is probed on the first 10000 samples above that size and scaled
linearly (its cost per sample is constant). At n = 1440, M = 100 (the target
point, one planar task space) ``fd_lm`` and ``loop`` always run to their end.

The default fit. ``NullspaceComponentRegressor(random_state=0)`` (defaults:
36 k-means RBFs fitted on all states, init="auto", 4 restarts, n_jobs=None)
timed as a whole for ``--default-sizes``.

Peak memory. The whole fit ``NullspaceComponentRegressor(RBFFeatures(100),
max_iter=--memory-iter, random_state=0)`` on n = 1e6 (``--memory-n``) runs in a
child process under ``/usr/bin/time -v`` (maximum resident set size; without
it, ``resource.getrusage`` of the child). The LM's memory does not depend on
the number of iterations, so ``max_iter`` is small to keep the run short.

Usage::

    python benchmarks/bench_step1.py                       # full run, ~40 min
    python benchmarks/bench_step1.py --sizes 1000 4000 --centers 10 \\
        --default-sizes 2000 --memory-n 5000 --out-dir /tmp/b  # smoke test

Writes ``step1_scale.csv`` (one row per grid point and method),
``step1_scale_default_fit.csv``, ``step1_scale.md`` (tables, target checks,
machine, command) and ``step1_scale.png`` (log-log times against n) to
``--out-dir`` (default ``benchmarks/results``), each stamped with the commit of
the checkout (see ``_common.py``): the md's ``Commit:`` line, the CSVs'
``commit`` column, the PNG's ``Source`` metadata.
"""

import argparse
import contextlib
import math
import os
import platform
import re
import shutil
import subprocess
import sys
import time
import warnings
from pathlib import Path
from unittest import mock

import numpy as np
import pandas as pd
import scipy
import sklearn
from _common import commit_line, png_metadata, source_stamp
from scipy.linalg.blas import dsyrk
from scipy.optimize import least_squares
from sklearn.exceptions import ConvergenceWarning
from threadpoolctl import threadpool_limits

from sklearn_nullspace import NullspaceComponentRegressor, RBFFeatures, _lm
from sklearn_nullspace._lm import Orthonormal, levenberg_marquardt_e1
from sklearn_nullspace.datasets import make_planar_arm

DEFAULT_OUT = Path(__file__).resolve().parent / "results"
TARGET = (1440, 100)  # one planar task space (36 trajectories x 40 steps), 100 RBFs
RCOND = 1e-10  # as the estimator (_nullspace._RCOND)
KMEANS_SAMPLES = 20000
LOOP_SAMPLES = 10000
FD_MAX_BYTES = 5e8
PROBE_ITER = 2


# --------------------------------------------------------------------------- data


def make_problem(n, n_centers):
    """Orthonormal features, actions, start and smoothing of one grid point."""
    data = make_planar_arm(
        n_trajectories=math.ceil(n / 40), task_spaces=("xy",), random_state=0
    )
    X, U = data.X[:n], np.ascontiguousarray(data.U[:n])
    rng = np.random.default_rng(0)
    fit_on = (
        X if n <= KMEANS_SAMPLES else X[rng.choice(n, KMEANS_SAMPLES, replace=False)]
    )
    rbf = RBFFeatures(n_centers, random_state=0).fit(fit_on)
    basis = Orthonormal(rbf.transform(X), rcond=RCOND, overwrite_features=True)
    Q = basis.Q
    C0 = (Q.T @ U).T  # direct start: least-squares fit of u
    eps2 = 1e-12 * float((U * U).sum(axis=1).mean())  # as the estimator
    return Q, U, C0, eps2


def residual_function(Q, U, eps2, shape):
    """E1 residuals as a function of the flat coefficients, for MINPACK."""

    def fun(c):
        V = Q @ c.reshape(shape).T
        a = np.einsum("ij,ij->i", U, V)
        cc = np.einsum("ij,ij->i", V, V)
        return (a - cc) / np.sqrt(cc + eps2)

    return fun


# ------------------------------------------------------------- per-sample loops (b)


def loop_e1_value(V, U, eps2, weights=None):
    total = 0.0
    for v, u in zip(V, U, strict=True):
        a, c = float(u @ v), float(v @ v)
        total += (a - c) ** 2 / (c + eps2)
    return total


def loop_e1_residuals(V, U, eps2):
    r, G = np.empty(len(V)), np.empty_like(V)
    for i, (v, u) in enumerate(zip(V, U, strict=True)):
        a, c = float(u @ v), float(v @ v)
        s = math.sqrt(c + eps2)
        r[i] = (a - c) / s
        G[i] = (u - 2.0 * v) / s - (r[i] / (s * s)) * v
    return r, G


def loop_gram(G, F, weights=None, *, chunk_size=None, upper_only=False):
    p = G.shape[1] * F.shape[1]
    H = np.zeros((p, p))
    for g, f in zip(G, F, strict=True):
        row = np.kron(g, f)  # the sample's Jacobian row
        H += np.outer(row, row)
    return np.triu(H) if upper_only else H


def loop_rhs(G, F, r, weights=None):
    b = np.zeros(G.shape[1] * F.shape[1])
    for g, f, ri in zip(G, F, r, strict=True):
        b += ri * np.kron(g, f)
    return b.reshape(G.shape[1], F.shape[1])


@contextlib.contextmanager
def per_sample_loops():
    """Run ``levenberg_marquardt_e1`` with the per-sample loop kernels."""
    with contextlib.ExitStack() as stack:
        for name, func in [
            ("e1_value", loop_e1_value),
            ("e1_residuals", loop_e1_residuals),
            ("khatri_rao_gram", loop_gram),
            ("khatri_rao_rhs", loop_rhs),
        ]:
            stack.enter_context(mock.patch.object(_lm, name, func))
        yield


# ------------------------------------------------------------------------ methods


def run_ours(Q, U, C0, eps2, max_iter):
    t = time.perf_counter()
    res = levenberg_marquardt_e1(Q, U, C0, eps2=eps2, max_iter=max_iter, tol=1e-10)
    return time.perf_counter() - t, res


def run_loop(Q, U, C0, eps2, max_iter):
    with per_sample_loops():
        return run_ours(Q, U, C0, eps2, max_iter)


def run_fd(Q, U, C0, eps2, max_iter=None):
    """MINPACK lmdif; ``max_iter`` Jacobians at most (None: its own stopping rules)."""
    calls = [0]
    fun = residual_function(Q, U, eps2, C0.shape)

    def counted(c):
        calls[0] += 1
        return fun(c)

    p = C0.size
    kwargs = {} if max_iter is None else {"max_nfev": max_iter * (p + 1) + 1}
    t = time.perf_counter()
    sol = least_squares(counted, C0.ravel(), method="lm", **kwargs)
    elapsed = time.perf_counter() - t
    n_iter = max(1, round((calls[0] - sol.nfev) / p)) if calls[0] > sol.nfev else 1
    e1 = float(sol.fun @ sol.fun)
    return elapsed, n_iter, e1, sol.status > 0


def floor_time(n, n_params, repeats=3):
    """Best of ``repeats`` times of one ``dsyrk`` of an (n, n_params) matrix.

    Above 1e5 rows the matrix is one 1e5-row block used n / 1e5 times (the
    same flops, 0.7 GB less memory).
    """
    block = min(n, 100_000)
    rows = np.random.default_rng(0).standard_normal((block, n_params))
    best = np.inf
    for _ in range(repeats):
        gram = np.zeros((n_params, n_params), order="F")
        t = time.perf_counter()
        for start in range(0, n, block):
            part = rows[: min(block, n - start)]
            gram = dsyrk(1.0, part.T, beta=1.0, c=gram, trans=0, lower=0, overwrite_c=1)
        best = min(best, time.perf_counter() - t)
    return best


# --------------------------------------------------------------------- grid point


def measure_point(n, n_centers, args, fd_iters):
    """Rows (dicts) of the four methods at one grid point."""
    Q, U, C0, eps2 = make_problem(n, n_centers)
    d, rank = C0.shape
    p = d * rank
    base = {"n": n, "M": n_centers, "rank": rank, "n_params": p}
    rows = []
    target = (n, n_centers) == TARGET

    # (c) floor
    t_floor = floor_time(n, p)
    rows.append(
        dict(
            base,
            method="floor",
            time_s=t_floor,
            n_iter=1,
            time_per_iter_s=t_floor,
            e1=np.nan,
            converged=True,
            extrapolated=False,
            note="one dsyrk",
        )
    )

    # ours: probe, then the full run if it fits the budget
    t_probe, res = run_ours(Q, U, C0, eps2, PROBE_ITER)
    per_iter = t_probe / max(res.n_iter, 1)
    max_iter = args.max_iter
    if per_iter * args.max_iter > args.ours_budget:
        max_iter = max(PROBE_ITER, int(args.ours_budget / per_iter))
    if max_iter > PROBE_ITER or res.converged:
        t_ours, res = run_ours(Q, U, C0, eps2, max_iter)
    else:  # the budget allows no more than the probe: keep it
        t_ours = t_probe
    budget_stop = max_iter < args.max_iter and not res.converged
    note = f"budget: max_iter={max_iter}" if budget_stop else res.message
    ours_iter = res.n_iter
    rows.append(
        dict(
            base,
            method="ours",
            time_s=t_ours,
            n_iter=ours_iter,
            time_per_iter_s=t_ours / max(ours_iter, 1),
            e1=res.e1,
            converged=res.converged,
            extrapolated=False,
            note=note,
        )
    )

    # (b) per-sample loop: same iterations as ours (the same LM, up to round-off)
    n_loop = min(n, LOOP_SAMPLES)
    t_probe, res_b = run_loop(Q[:n_loop], U[:n_loop], C0, eps2, 1)
    loop_per_iter = t_probe / max(res_b.n_iter, 1) * n / n_loop
    if target or loop_per_iter * ours_iter <= args.budget:
        t_loop, res_b = run_loop(Q, U, C0, eps2, max_iter)
        rows.append(
            dict(
                base,
                method="loop",
                time_s=t_loop,
                n_iter=res_b.n_iter,
                time_per_iter_s=t_loop / max(res_b.n_iter, 1),
                e1=res_b.e1,
                converged=res_b.converged,
                extrapolated=False,
                note=res_b.message,
            )
        )
    else:
        scaled = (
            f", probed on {n_loop} samples, scaled x{n / n_loop:g}"
            if n_loop < n
            else ""
        )
        rows.append(
            dict(
                base,
                method="loop",
                time_s=loop_per_iter * ours_iter,
                n_iter=ours_iter,
                time_per_iter_s=loop_per_iter,
                e1=np.nan,
                converged=False,
                extrapolated=True,
                note=f"1 iteration measured{scaled}; time = per iteration x ours' "
                "iterations",
            )
        )

    # (a) finite-difference LM (MINPACK)
    if n * p * 8 > FD_MAX_BYTES:
        rows.append(
            dict(
                base,
                method="fd_lm",
                time_s=np.nan,
                n_iter=0,
                time_per_iter_s=np.nan,
                e1=np.nan,
                converged=False,
                extrapolated=False,
                note="not run: MINPACK's Jacobian > 0.5 GB",
            )
        )
        return rows
    t_probe, it_probe, _, _ = run_fd(Q, U, C0, eps2, 1)
    fd_per_iter = t_probe / it_probe
    # MINPACK needed 0.8-1.3x our iterations wherever both ran to their end
    # (step1_scale.csv); ours' count is the estimate for a run that did not.
    expected_iter = ours_iter
    if target or fd_per_iter * expected_iter <= args.budget:
        t_fd, it_fd, e1_fd, ok = run_fd(Q, U, C0, eps2)
        fd_iters[n_centers] = it_fd
        rows.append(
            dict(
                base,
                method="fd_lm",
                time_s=t_fd,
                n_iter=it_fd,
                time_per_iter_s=t_fd / it_fd,
                e1=e1_fd,
                converged=ok,
                extrapolated=False,
                note="MINPACK lmdif, default tolerances",
            )
        )
    else:
        source = "ours' iterations"
        rows.append(
            dict(
                base,
                method="fd_lm",
                time_s=fd_per_iter * expected_iter,
                n_iter=expected_iter,
                time_per_iter_s=fd_per_iter,
                e1=np.nan,
                converged=False,
                extrapolated=True,
                note=f"{it_probe} iterations measured; time = per iteration x {source}",
            )
        )
    return rows


# -------------------------------------------------------------------- default fit


def default_fit(n):
    data = make_planar_arm(
        n_trajectories=math.ceil(n / 40), task_spaces=("xy",), random_state=0
    )
    X, U = data.X[:n], data.U[:n]
    est = NullspaceComponentRegressor(random_state=0)
    t = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        est.fit(X, U)
    return {
        "n": n,
        "time_s": time.perf_counter() - t,
        "n_iter": int(est.n_iter_[0]),
        "converged": bool(est.converged_[0]),
        "normalised_e1": float(est.training_error_[0]),
    }


# ------------------------------------------------------------------------- memory


def memory_child(n, n_centers, max_iter):
    """The whole fit whose peak memory the parent measures."""
    data = make_planar_arm(
        n_trajectories=math.ceil(n / 40), task_spaces=("xy",), random_state=0
    )
    X, U = data.X[:n], data.U[:n]
    del data
    est = NullspaceComponentRegressor(
        RBFFeatures(n_centers), max_iter=max_iter, random_state=0
    )
    t = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        est.fit(X, U)
    print(f"fit_seconds={time.perf_counter() - t:.1f}")


def measure_memory(n, n_centers, max_iter):
    """Peak resident memory (MB) of the whole fit, in a child process."""
    cmd = [
        sys.executable,
        __file__,
        "--memory-child",
        str(n),
        str(n_centers),
        str(max_iter),
    ]
    time_bin = shutil.which("time") or (
        "/usr/bin/time" if os.path.exists("/usr/bin/time") else None
    )
    if time_bin is not None:
        out = subprocess.run(
            [time_bin, "-v", *cmd], capture_output=True, text=True, check=True
        )
        kb = int(
            re.search(r"Maximum resident set size \(kbytes\): (\d+)", out.stderr).group(
                1
            )
        )
        how = "/usr/bin/time -v"
    else:
        import resource

        out = subprocess.run(cmd, capture_output=True, text=True, check=True)
        kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
        how = "resource.getrusage(RUSAGE_CHILDREN)"
    fit_s = float(re.search(r"fit_seconds=([\d.]+)", out.stdout).group(1))
    return {
        "n": n,
        "M": n_centers,
        "max_iter": max_iter,
        "peak_rss_mb": kb / 1024,
        "fit_s": fit_s,
        "how": how,
    }


# ------------------------------------------------------------------------ reports


def slope(ns, ts):
    ns, ts = np.asarray(ns, float), np.asarray(ts, float)
    ok = np.isfinite(ts) & (ts > 0)
    if ok.sum() < 2:
        return np.nan
    return float(np.polyfit(np.log(ns[ok]), np.log(ts[ok]), 1)[0])


def fmt_time(t, extrapolated=False):
    if not np.isfinite(t):
        return "-"
    s = f"{t:.3g} s" if t >= 1e-3 else f"{t * 1e3:.3g} ms"
    return ("~" + s) if extrapolated else s


def measured_commits(df, defaults, memory):
    """Commits recorded in the ``commit`` column of the CSVs' frames."""
    stamps = set()
    for frame in (df, defaults):
        if "commit" in frame:
            stamps.update(frame["commit"].astype(str))
    if memory is not None and "commit" in memory:
        stamps.add(str(memory["commit"]))
    return stamps


def report(df, defaults, memory, args, command, stamp):
    lines = [
        "# Step 1 at scale: our LM, a finite-difference LM, a per-sample loop, "
        "the BLAS floor",
        "",
        commit_line(stamp),
        "",
        f"- command: `{command}`",
        f"- machine: {platform.platform()}, {platform.machine()}, "
        f"{os.cpu_count()} cores (shared with other work); Python "
        f"{platform.python_version()}, numpy {np.__version__}, "
        f"scipy {scipy.__version__}, scikit-learn {sklearn.__version__}",
        "- all methods in one process with one BLAS thread, on the same data and "
        "start; see the script's docstring for what each method is",
        "- `~` marks extrapolated times (the method was run for a few iterations only; "
        "see the note column of step1_scale.csv); E1 `-` where not run to its end",
    ]
    older = sorted(measured_commits(df, defaults, memory) - {stamp})
    if older:
        lines.append(
            "- measurements from commit "
            + ", ".join(f"`{c}`" for c in older)
            + " (the `commit` column of the CSVs); this report built by the commit "
            "above"
        )
    lines += [
        "",
        "## Step-1 LM, planar arm task space 'xy', d = 3",
        "",
        "| n | M | params | ours: time | iters | per iter | floor (J^T J) "
        "| per iter / floor | (a) FD-LM: time | iters | (a) / ours "
        "| (b) loop: time | (b) / ours | E1 ours | E1 (a) | E1 (b) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (n, m), g in df.groupby(["n", "M"], sort=True):
        r = {row.method: row for row in g.itertuples()}
        o, fl, a, b = r["ours"], r["floor"], r["fd_lm"], r["loop"]

        def e1(x):
            return "-" if not np.isfinite(x) else f"{x:.3e}"

        def ratio(x, o=o):
            if not np.isfinite(x.time_s):
                return "-"
            return ("~" if x.extrapolated else "") + f"{x.time_s / o.time_s:.1f}x"

        lines.append(
            f"| {n:,} | {m} | {o.n_params} | {fmt_time(o.time_s)} | {o.n_iter} "
            f"| {fmt_time(o.time_per_iter_s)} | {fmt_time(fl.time_s)} "
            f"| {o.time_per_iter_s / fl.time_s:.2f} "
            f"| {fmt_time(a.time_s, a.extrapolated)} "
            f"| {a.n_iter if np.isfinite(a.time_s) else '-'} | {ratio(a)} "
            f"| {fmt_time(b.time_s, b.extrapolated)} | {ratio(b)} "
            f"| {e1(o.e1)} | {e1(a.e1)} | {e1(b.e1)} |"
        )
    budget_rows = df[(df.method == "ours") & df.note.str.startswith("budget")]
    if len(budget_rows):
        lines += [
            "",
            "Ours was stopped by the time budget at: "
            + ", ".join(
                f"n={r.n:.0e} M={r.M} ({r.n_iter} iterations)"
                for r in budget_rows.itertuples()
            )
            + ".",
        ]

    lines += ["", "## Targets", ""]
    checks = []
    t = df[(df.n == TARGET[0]) & (df.M == TARGET[1])]
    if len(t):
        r = {row.method: row for row in t.itertuples()}
        o = r["ours"]
        for key, name, need in [
            ("fd_lm", "(a) FD-LM", 10),
            ("loop", "(b) per-sample loop", 50),
        ]:
            x = r[key]
            speed = x.time_s / o.time_s
            same = np.isfinite(x.e1) and o.e1 <= x.e1 * (1 + 1e-6)
            checks.append(
                f"- n = {TARGET[0]}, M = {TARGET[1]}: ours {fmt_time(o.time_s)} "
                f"vs {name} {fmt_time(x.time_s)}: {speed:.1f}x (target >= {need}x); "
                f"E1 {o.e1:.4e} vs {x.e1:.4e} "
                f"({'equal or lower' if same else 'HIGHER'}): "
                f"**{'met' if speed >= need and same else 'missed'}**"
            )
    big = df[(df.method == "ours") & (df.n >= 1e4)]
    if len(big):
        fl = df[df.method == "floor"].set_index(["n", "M"]).time_s
        ratios = (
            big.time_per_iter_s.values
            / fl.loc[list(zip(big.n, big.M, strict=True))].values
        )
        checks.append(
            f"- time per LM iteration / floor for n >= 1e4: max {ratios.max():.2f} "
            f"(min {ratios.min():.2f}; target <= 3): "
            f"**{'met' if ratios.max() <= 3 else 'missed'}**"
        )
    ours_rows = df[(df.method == "ours") & (df.n >= 1e4)]
    for m, g in ours_rows.groupby("M"):
        if len(g) < 2:
            continue
        stopped = g[g.note.str.startswith("budget")]
        if len(stopped):
            checks.append(
                f"- M = {m}: the fit time at n = "
                + ", ".join(f"{n:,}" for n in stopped.n)
                + " is of a run stopped by the time budget (a lower bound)"
            )
        s_fit, s_iter = slope(g.n, g.time_s), slope(g.n, g.time_per_iter_s)
        ok = 0.8 <= s_fit <= 1.2
        checks.append(
            f"- M = {m}, n = {g.n.min():.0e} to {g.n.max():.0e}: log-log slope of "
            f"the fit time {s_fit:.2f} "
            f"(iterations {', '.join(str(i) for i in g.n_iter)}), of the "
            f"time per iteration {s_iter:.2f} (target 0.8 to 1.2 for the fit time): "
            f"**{'met' if ok else 'missed'}**"
        )
    if len(defaults):
        dd = defaults[defaults.n >= 1e4]
        if len(dd) >= 2:
            s = slope(dd.n, dd.time_s)
            checks.append(
                "- default fit (`NullspaceComponentRegressor()`), "
                f"n = {dd.n.min():.0e} to {dd.n.max():.0e}: log-log slope {s:.2f}: "
                f"**{'met' if 0.8 <= s <= 1.2 else 'missed'}**"
            )
    if memory is not None:
        ok = memory["peak_rss_mb"] < 1536
        checks.append(
            f"- peak resident memory of the whole fit at n = {memory['n']:.0e}, "
            f"M = {memory['M']}, d = 3: {memory['peak_rss_mb']:.0f} MB "
            f"({memory['how']}; "
            f"target < 1.5 GB = 1536 MB): **{'met' if ok else 'missed'}**"
        )
    lines += checks

    if len(defaults):
        lines += [
            "",
            "## The default fit, `NullspaceComponentRegressor(random_state=0)`",
            "",
            "36 k-means RBFs on all states, init='auto' (direct + local differences), "
            "4 restarts if no start fits exactly, n_jobs=None; whole fit timed.",
            "",
            "| n | fit time | LM iterations (kept start) | converged | normalised E1 |",
            "|---|---|---|---|---|",
        ]
        for r in defaults.itertuples():
            lines.append(
                f"| {r.n:.0e} | {fmt_time(r.time_s)} | {r.n_iter} | {r.converged} "
                f"| {r.normalised_e1:.3e} |"
            )
    if memory is not None:
        lines += [
            "",
            "## Peak memory",
            "",
            f"`NullspaceComponentRegressor(RBFFeatures({memory['M']}), "
            f"max_iter={memory['max_iter']}, random_state=0).fit` "
            f"on n = {memory['n']:.0e} (d = 3), in a child process: peak resident set "
            f"{memory['peak_rss_mb']:.0f} MB (Python, numpy, scipy and scikit-learn "
            f"included), fit {memory['fit_s']:.0f} s. The n x M feature matrix alone "
            f"is {memory['n'] * memory['M'] * 8 / 2**20:.0f} MB.",
        ]
    lines += [
        "",
        "## Profile (before the changes of this benchmark's commit series)",
        "",
        PROFILE,
    ]
    return "\n".join(lines) + "\n"


PROFILE = """\
cProfile of `levenberg_marquardt_e1` on the planar arm (100 RBFs, rank 87, 261
parameters), one BLAS thread:

- n = 1440, 300 iterations, 3.9 ms per iteration: `dsyrk` 2.0 ms (52 %),
  building the Jacobian rows 0.47 ms, scipy's `cho_factor`/`cho_solve` 0.5 ms
  for a 261 x 261 Cholesky (the wrapper about as costly as LAPACK), the two
  `np.triu` symmetrisations of J^T J 0.25 ms, the rest < 0.3 ms.
- n = 1e5, 10 iterations, 0.29 s per iteration: `dsyrk` 0.185 s (64 %), the
  Jacobian rows 0.055 s (a fresh (4096, 3, m) broadcast product per chunk).
- Memory: `Orthonormal` kept Q = F V / S beside F (two n x m arrays: 1.6 GB
  at n = 1e6, m = 100); `RBFFeatures.transform` made three n x m
  temporaries; `predict` (training error) one more; step 2 one more.
- The default fit ran the neighbour search and local fits of the
  local-differences start once per assumed rank (twice for d = 3).

Changed: the Jacobian rows go into one reused buffer, column block by column
block; J^T J stays an upper triangle (LAPACK `dpotrf`/`dpotrs` and `dsymv`
read only that), so no symmetrisation; `Orthonormal(overwrite_features=True)`
writes Q over F's buffer block by block; the RBF transform, predictions and
step 2's features are made in row blocks; the local-differences targets of
all ranks come from one neighbour search. The LM algorithm is unchanged:
results agree with the previous code up to round-off."""


def plot(df, path, stamp):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ms = sorted(df.M.unique())
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    styles = {"ours": "o-", "floor": "--", "fd_lm": "s-", "loop": "^-"}
    labels = {
        "ours": "ours",
        "floor": "floor: one J^T J",
        "fd_lm": "(a) FD-LM (MINPACK)",
        "loop": "(b) per-sample loop",
    }
    colours = dict(zip(ms, ["C0", "C1", "C2", "C3"], strict=False))
    for ax, col, title in [
        (axes[0], "time_per_iter_s", "time per LM iteration"),
        (axes[1], "time_s", "fit time (same start)"),
    ]:
        for m in ms:
            for method in ["ours", "floor", "fd_lm", "loop"]:
                if method == "floor" and col == "time_s":
                    continue
                g = df[(df.M == m) & (df.method == method)].sort_values("n")
                g = g[np.isfinite(g[col])]
                if not len(g):
                    continue
                ax.plot(
                    g.n,
                    g[col],
                    styles[method],
                    color=colours[m],
                    ms=4,
                    alpha=1.0 if method == "ours" else 0.6,
                    label=f"{labels[method]}, M={m}",
                )
                ext = g[g.extrapolated]
                ax.plot(ext.n, ext[col], "x", color="k", ms=6)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("samples n")
        ax.set_ylabel("seconds")
        ax.set_title(title + " (x: extrapolated)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(
        path, dpi=120, metadata=png_metadata(stamp, "benchmarks/bench_step1.py")
    )
    plt.close(fig)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--sizes", type=int, nargs="+", default=[1000, 1440, 10_000, 100_000, 1_000_000]
    )
    parser.add_argument("--centers", type=int, nargs="+", default=[36, 100, 300])
    parser.add_argument("--max-iter", type=int, default=2000)
    parser.add_argument(
        "--budget",
        type=float,
        default=60.0,
        help="seconds per baseline and grid point before extrapolating",
    )
    parser.add_argument(
        "--ours-budget",
        type=float,
        default=1200.0,
        help="seconds of our LM per grid point (a run cut by it is a lower bound)",
    )
    parser.add_argument(
        "--default-sizes", type=int, nargs="*", default=[10_000, 100_000, 1_000_000]
    )
    parser.add_argument(
        "--memory-n",
        type=int,
        default=1_000_000,
        help="samples of the peak-memory run (0: skip)",
    )
    parser.add_argument("--memory-centers", type=int, default=100)
    parser.add_argument("--memory-iter", type=int, default=3)
    parser.add_argument("--out-dir", default=str(DEFAULT_OUT))
    parser.add_argument(
        "--report-only",
        action="store_true",
        help="rebuild the md and png from the CSVs in --out-dir",
    )
    parser.add_argument(
        "--memory-only",
        action="store_true",
        help="measure the peak memory again, then rebuild the reports from "
        "the CSVs in --out-dir",
    )
    parser.add_argument("--memory-child", type=int, nargs=3, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.memory_child:
        memory_child(*args.memory_child)
        return None
    stamp = source_stamp()
    command = "python benchmarks/bench_step1.py " + " ".join(
        argv if argv is not None else sys.argv[1:]
    )
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if args.memory_only:
        memory = measure_memory(args.memory_n, args.memory_centers, args.memory_iter)
        write_csv(pd.DataFrame([memory]), out / "step1_scale_memory.csv", stamp)
    if args.report_only or args.memory_only:
        what = (
            "peak memory measured again and tables and plot rebuilt from the CSVs"
            if args.memory_only
            else "tables and plot rebuilt from its CSVs"
        )
        command = (
            "python benchmarks/bench_step1.py` (measurements); "
            f"{what} by `{command.strip()}"
        )
        return write_reports(out, *load_results(out), args, command, stamp)

    rows, fd_iters = [], {}
    with threadpool_limits(limits=1, user_api="blas"):
        for m in args.centers:
            for n in sorted(args.sizes):
                t = time.perf_counter()
                rows += measure_point(n, m, args, fd_iters)
                print(f"n={n} M={m}: {time.perf_counter() - t:.0f} s", flush=True)
    df = pd.DataFrame(rows)
    write_csv(df, out / "step1_scale.csv", stamp)

    defaults = pd.DataFrame([default_fit(n) for n in args.default_sizes])
    write_csv(defaults, out / "step1_scale_default_fit.csv", stamp)
    memory = None
    if args.memory_n:
        memory = measure_memory(args.memory_n, args.memory_centers, args.memory_iter)
        write_csv(pd.DataFrame([memory]), out / "step1_scale_memory.csv", stamp)
    return write_reports(out, df, defaults, memory, args, command.strip(), stamp)


def write_csv(frame, path, stamp):
    """``frame`` with a last column ``commit`` = ``stamp``."""
    frame.assign(commit=stamp).to_csv(path, index=False)


def load_results(out):
    """The CSVs of a previous run (for ``--report-only``), with their commits."""
    commit = {"commit": str}
    df = pd.read_csv(
        out / "step1_scale.csv", keep_default_na=False, na_values=[""], dtype=commit
    )
    df = extrapolate_fd(df)
    df.to_csv(out / "step1_scale.csv", index=False)
    defaults = pd.read_csv(out / "step1_scale_default_fit.csv", dtype=commit)
    path = out / "step1_scale_memory.csv"
    memory = (
        pd.read_csv(path, dtype=commit).iloc[0].to_dict() if path.exists() else None
    )
    return df, defaults, memory


def extrapolate_fd(df):
    """Extrapolated FD-LM rows with ours' iterations (the rule of ``measure_point``)."""
    df = df.copy()
    ours = df[df.method == "ours"].set_index(["n", "M"]).n_iter
    rows = (df.method == "fd_lm") & df.extrapolated.astype(bool)
    for i in df.index[rows]:
        it = int(ours.loc[(df.at[i, "n"], df.at[i, "M"])])
        df.at[i, "n_iter"] = it
        df.at[i, "time_s"] = df.at[i, "time_per_iter_s"] * it
        df.at[i, "note"] = re.sub(
            r"time = per iteration x .*",
            "time = per iteration x ours' iterations",
            df.at[i, "note"],
        )
    return df


def write_reports(out, df, defaults, memory, args, command, stamp):
    text = report(df, defaults, memory, args, command, stamp)
    (out / "step1_scale.md").write_text(text)
    plot(df, out / "step1_scale.png", stamp)
    print(text)
    return df, defaults, memory, text


if __name__ == "__main__":
    main()
