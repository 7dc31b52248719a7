"""How reliably does step 1 find the nullspace component? (issue item 10)

Runs step 1 (:class:`~sklearn_nullspace.NullspaceComponentRegressor`, the
parametric model) over many random problems of three kinds and reports, for
each solver configuration, how often a group's fit reaches
``nullspace_error < 1e-3`` on its own training samples (ground truth ``ns`` from
the generator), the median and maximum E_ns, the mean training E1
(``projection_error``), the mean LM iterations and the mean fit time per group.

Problem kinds (paper protocol, 40 trajectories x 40 steps per group):

- ``toy_linear`` / ``toy_sinusoidal``: ``make_toy(policy=...)``, 2-D state,
  two random 1-D constraints, 36 grid RBFs per group (as in the paper);
- ``planar_arm``: ``make_planar_arm()`` (task spaces xy, x_theta, y_theta:
  3-D state, 2-D constraints), 36 k-means RBFs per group (the estimator clones
  the basis per group; its k-means seed is fixed per problem, so every
  configuration sees the same centres).

Configurations: the estimator with several ``init`` / ``n_restarts`` / ``smoothing``
settings (``smoothing=0`` unless the name says otherwise),
plus three that call the LM core directly:

- ``raw features (direct)``: ``levenberg_marquardt_e1`` on the raw
  (non-orthonormalised) normalised-RBF features from the least-squares fit of
  ``u``: what orthonormalising buys;
- ``oracle: LM from LS fit of true ns``: LM (orthonormal features) started
  from the least-squares fit of the true ``ns``: if E_ns rises from its start,
  E1's minimum is not at ``ns`` (DESIGN section 8, misspecification);
- ``reference: LS fit of true ns (no LM)``: that start itself, the best E_ns
  the basis can represent (a floor, not a solver).

Timing: every fit runs with ``n_jobs=1`` and one BLAS thread; the whole fit
(basis included) is timed and divided by the number of groups. Problems are
spread over ``--n-jobs`` worker processes (default 2), so timings are for one
core with the other core busy.

Usage::

    python benchmarks/bench_step1_robustness.py                  # full run
    python benchmarks/bench_step1_robustness.py --n-problems 5 --out-dir /tmp/b

Writes ``step1_robustness.csv`` (one row per configuration x problem x group)
and ``step1_robustness.md`` (one table per problem kind) to ``--out-dir``
(default ``benchmarks/results``), both stamped with the commit of the checkout
when the run started (see ``_common.py``): the md's ``Commit:`` line, the CSV's
``commit`` column.
"""

import argparse
import os
import platform
import sys
import time
import warnings
from pathlib import Path

import joblib
import numpy as np
import pandas as pd
import scipy
import sklearn
from _common import commit_line, source_stamp
from joblib import Parallel, delayed
from sklearn.base import clone
from threadpoolctl import threadpool_limits

from sklearn_nullspace import NullspaceComponentRegressor, RBFFeatures
from sklearn_nullspace._e1 import E1Problem
from sklearn_nullspace._lm import Orthonormal, levenberg_marquardt_e1
from sklearn_nullspace._penalties import curvature_gram
from sklearn_nullspace.datasets import make_planar_arm, make_toy
from sklearn_nullspace.metrics import nullspace_error, projection_error

SUCCESS = 1e-3
# A fit is at the optimum when its E1 is at most this factor above the E1 that
# the same objective reaches from the truth (see `optimum_e1`). The fits we saw
# stuck in another basin are far above it (toolbox-like start: up to 1000x;
# tests/test_nullspace.py's escape cases: 30x and 150x); the default's worst,
# a nearby minimum, is 1.29x (benchmarks/results/step1_robustness.md).
AT_OPTIMUM = 1.5
MAX_ITER = 300
RCOND = 1e-10  # as the estimator (_nullspace._RCOND)
DEFAULT_OUT = Path(__file__).resolve().parent / "results"

KINDS = {
    # name: (first seed, description)
    "toy_linear": (
        1000,
        "make_toy(policy='linear'), 2 groups, RBFFeatures(36, centers='grid')",
    ),
    "toy_sinusoidal": (
        2000,
        "make_toy(policy='sinusoidal'), 2 groups, RBFFeatures(36, centers='grid')",
    ),
    "planar_arm": (
        3000,
        "make_planar_arm() (xy, x_theta, y_theta), RBFFeatures(36) k-means per group",
    ),
    "planar_arm_short": (
        4000,
        "make_planar_arm(n_trajectories=160, n_steps=10): the same plant, task spaces "
        "and 1600 samples per group, in shorter demonstrations; RBFFeatures(36) "
        "k-means per group",
    ),
}

# Estimator configurations: name -> (init, n_restarts, smoothing).
ESTIMATOR_CONFIGS = {
    "toolbox-like (direct, 0 restarts)": ("direct", 0, 0.0),
    "direct + 8 restarts": ("direct", 8, 0.0),
    "differences only": ("differences", 0, 0.0),
    "auto": ("auto", 0, 0.0),
    "auto + 4 restarts, no smoothing": ("auto", 4, 0.0),
    "auto + 8 restarts": ("auto", 8, 0.0),
    "auto + 4 restarts, smoothing=1e-5": ("auto", 4, 1e-5),
    "auto + 4 restarts, smoothing=1e-4 (default)": ("auto", 4, 1e-4),
    "auto + 4 restarts, smoothing=1e-3": ("auto", 4, 1e-3),
    "auto + 4 restarts, smoothing=1e-2": ("auto", 4, 1e-2),
}
RAW = "raw features (direct)"
ORACLE = "oracle: LM from LS fit of true ns"
REFERENCE = "reference: LS fit of true ns (no LM)"
CONFIGS = list(ESTIMATOR_CONFIGS) + [RAW, ORACLE, REFERENCE]
# Short aliases for the command line and the tests.
ALIASES = {
    "toolbox": "toolbox-like (direct, 0 restarts)",
    "direct8": "direct + 8 restarts",
    "differences": "differences only",
    "auto": "auto",
    "auto4": "auto + 4 restarts, no smoothing",
    "auto8": "auto + 8 restarts",
    "smooth1e-5": "auto + 4 restarts, smoothing=1e-5",
    "smooth1e-4": "auto + 4 restarts, smoothing=1e-4 (default)",
    "smooth1e-3": "auto + 4 restarts, smoothing=1e-3",
    "smooth1e-2": "auto + 4 restarts, smoothing=1e-2",
    "raw": RAW,
    "oracle": ORACLE,
    "reference": REFERENCE,
}


def make_problem(kind, seed):
    """Data and (unfitted) basis of one random problem."""
    if kind == "toy_linear":
        return make_toy(policy="linear", random_state=seed), RBFFeatures(
            36, centers="grid"
        )
    if kind == "toy_sinusoidal":
        return make_toy(policy="sinusoidal", random_state=seed), RBFFeatures(
            36, centers="grid"
        )
    if kind == "planar_arm":
        return make_planar_arm(random_state=seed), RBFFeatures(36, random_state=seed)
    if kind == "planar_arm_short":
        data = make_planar_arm(n_trajectories=160, n_steps=10, random_state=seed)
        return data, RBFFeatures(36, random_state=seed)
    raise ValueError(f"unknown problem kind {kind!r}; valid kinds are {list(KINDS)}.")


def _flipped(V, ns):
    """Fraction of samples whose prediction points away from the true ns."""
    big = np.linalg.norm(ns, axis=1) > 1e-6 * np.linalg.norm(ns, axis=1).max()
    return (
        float(np.mean(np.einsum("ij,ij->i", V[big], ns[big]) < 0)) if big.any() else 0.0
    )


def _error_shares(ns, V, trajectory, step):
    """Where the squared error sits: the share in the last quarter of each
    trajectory's steps, and the share of the three worst trajectories."""
    err = ((V - ns) ** 2).sum(axis=1)
    total = err.sum()
    if total <= 0:
        return np.nan, np.nan
    last = np.zeros(len(err), dtype=bool)
    per_trajectory = []
    for t in np.unique(trajectory):
        rows = trajectory == t
        last[rows] = step[rows] >= 0.75 * (step[rows].max() + 1)
        per_trajectory.append(err[rows].sum())
    top3 = np.sort(per_trajectory)[::-1][:3].sum()
    return float(err[last].sum() / total), float(top3 / total)


def _group_row(U, ns, V, n_iter, converged, trajectory, step):
    late, top3 = _error_shares(ns, V, trajectory, step)
    return dict(
        n_samples=len(U),
        e_ns=nullspace_error(ns, V),
        e1=projection_error(U, V),
        n_iter=int(n_iter),
        converged=bool(converged),
        flipped=_flipped(V, ns),
        late_error_share=late,
        top3_trajectory_error_share=top3,
    )


def _run_estimator(data, basis, seed, init, n_restarts, smoothing):
    est = NullspaceComponentRegressor(
        basis,
        init=init,
        n_restarts=n_restarts,
        smoothing=smoothing,
        max_iter=MAX_ITER,
        n_jobs=1,
        random_state=seed,
    )
    start, cpu = time.perf_counter(), time.process_time()
    est.fit(data.X, data.U, groups=data.groups)
    elapsed = (time.perf_counter() - start, time.process_time() - cpu)
    rows = []
    for g, label in enumerate(est.groups_):
        mask = data.groups == label
        V = est.predict(data.X[mask], groups=data.groups[mask])
        row = _group_row(
            data.U[mask],
            data.ns[mask],
            V,
            est.n_iter_[g],
            est.converged_[g],
            data.trajectory[mask],
            data.step[mask],
        )
        # the estimator's own training E1 is the same quantity
        row["e1"] = float(est.training_error_[g])
        rows.append((label, row))
    return rows, elapsed


def _run_direct_lm(data, basis, config):
    """The LM core called by hand, one group at a time (raw / oracle / reference)."""
    rows = []
    start, cpu = time.perf_counter(), time.process_time()
    for label in np.unique(data.groups):
        mask = data.groups == label
        X, U, ns = data.X[mask], data.U[mask], data.ns[mask]
        F = clone(basis).fit_transform(X)
        eps2 = 1e-12 * float(np.mean((U * U).sum(axis=1)))
        if config == RAW:
            Q = F
            C0 = np.linalg.lstsq(F, U, rcond=None)[0].T
        else:
            ortho = Orthonormal(F, rcond=RCOND)
            Q = ortho.Q
            C0 = (Q.T @ ns).T  # least-squares fit of the true ns
        if config == REFERENCE:
            C, n_iter, converged = C0, 0, True
        else:
            res = levenberg_marquardt_e1(Q, U, C0, eps2=eps2, max_iter=MAX_ITER)
            C, n_iter, converged = res.coef, res.n_iter, res.converged
        rows.append(
            (
                label,
                _group_row(
                    U,
                    ns,
                    Q @ C.T,
                    n_iter,
                    converged,
                    data.trajectory[mask],
                    data.step[mask],
                ),
            )
        )
    elapsed = (time.perf_counter() - start, time.process_time() - cpu)
    return rows, elapsed


def optimum_e1(data, basis, smoothing_levels):
    """E1 that each objective reaches from the least-squares fit of the true ns.

    For each smoothing level, the estimator's own pipeline after its start
    search (LM on E1, then the curvature-penalised refinement when
    ``smoothing > 0``), started from the truth instead of the searched starts.
    We cannot know the global minimum of E1; the minimum in the truth's basin
    is the one that matters, so a fit whose E1 is at most ``AT_OPTIMUM`` times
    this value has found it (or a lower one), and a fit far above it is
    stuck in a local minimum: a solver failure. Returns ``{(label,
    smoothing): e1}``.
    """
    out = {}
    for label in np.unique(data.groups):
        mask = data.groups == label
        X, U, ns = data.X[mask], data.U[mask], data.ns[mask]
        fitted = clone(basis).fit(X)
        features = fitted.transform(X)
        for smoothing in smoothing_levels:
            # A copy: the subproblem orthonormalises its features in place.
            sub = E1Problem(
                features.copy(),
                U,
                None,
                0.0,
                RCOND,
                smoothing,
                lambda ortho, f=fitted, X=X: curvature_gram(f.transform, X, ortho),
            )
            res = sub.run(sub.least_squares(ns), MAX_ITER, 1e-10)
            if sub.refine_penalty is not None:
                res = sub.run(res.coef, MAX_ITER, 1e-10, refine=True)
            out[label, smoothing] = projection_error(U, sub.basis.Q @ res.coef.T)
    return out


def _smoothing_of(config):
    """Smoothing of a configuration's objective (None: no optimum to compare)."""
    if config in ESTIMATOR_CONFIGS:
        return ESTIMATOR_CONFIGS[config][2]
    return 0.0 if config == RAW else None


def run_problem(kind, index, configs):
    """All configurations on one problem; returns a list of CSV rows."""
    seed = KINDS[kind][0] + index
    out = []
    with threadpool_limits(1), warnings.catch_warnings():
        # LM hitting max_iter is recorded in the `converged` column.
        warnings.simplefilter("ignore")
        data, basis = make_problem(kind, seed)
        n_groups = len(np.unique(data.groups))
        levels = sorted({_smoothing_of(c) for c in configs} - {None})
        optimum = optimum_e1(data, basis, levels)
        for config in configs:
            if config in ESTIMATOR_CONFIGS:
                init, n_restarts, smoothing = ESTIMATOR_CONFIGS[config]
                rows, elapsed = _run_estimator(
                    data, basis, seed, init, n_restarts, smoothing
                )
            else:
                rows, elapsed = _run_direct_lm(data, basis, config)
            for label, row in rows:
                smoothing = _smoothing_of(config)
                row["e1_optimum"] = (
                    np.nan if smoothing is None else optimum[label, smoothing]
                )
                out.append(
                    dict(
                        kind=kind,
                        problem=index,
                        seed=seed,
                        config=config,
                        group=str(label),
                        **row,
                        time_per_group=elapsed[0] / n_groups,
                        cpu_time_per_group=elapsed[1] / n_groups,
                        fit_time=elapsed[0],
                    )
                )
    return out


def summarise(df):
    """One row per (kind, configuration), in the order of ``CONFIGS``."""
    order = {c: i for i, c in enumerate(CONFIGS)}
    rows = []
    for (kind, config), g in df.groupby(["kind", "config"], sort=False):
        ok = int((g.e_ns < SUCCESS).sum())
        ratio = g.e1 / g.e1_optimum
        # time per group: fit time / groups, averaged over the fits
        fits = g.drop_duplicates(["problem"])
        rows.append(
            dict(
                kind=kind,
                config=config,
                n_ok=ok,
                n_groups=len(g),
                median_e_ns=float(g.e_ns.median()),
                max_e_ns=float(g.e_ns.max()),
                mean_e1=float(g.e1.mean()),
                mean_iter=float(g.n_iter.mean()),
                mean_time=float(fits.time_per_group.mean()),
                mean_cpu_time=float(fits.cpu_time_per_group.mean()),
                not_converged=int((~g.converged).sum()),
                mean_flipped=float(g.flipped.mean()),
                median_late_share=float(g.late_error_share.median()),
                median_top3_share=float(g.top3_trajectory_error_share.median()),
                n_at_optimum=int((ratio <= AT_OPTIMUM).sum())
                if ratio.notna().all()
                else -1,
                max_ratio=float(ratio.max()) if ratio.notna().all() else np.nan,
                _order=order.get(config, len(order)),
            )
        )
    summary = pd.DataFrame(rows)
    return summary.sort_values(["kind", "_order"], kind="stable").drop(columns="_order")


def _fmt(x):
    return f"{x:.2e}"


def markdown_table(summary, kind):
    lines = [
        "| configuration | groups at E_ns<1e-3 | median E_ns | max E_ns | mean E1 "
        "| mean iterations | mean time per group | mean CPU time per group |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for _, r in summary[summary.kind == kind].iterrows():
        lines.append(
            f"| {r.config} | {r.n_ok}/{r.n_groups} ({100 * r.n_ok / r.n_groups:.0f} %) "
            f"| {_fmt(r.median_e_ns)} | {_fmt(r.max_e_ns)} | {_fmt(r.mean_e1)} "
            f"| {r.mean_iter:.0f} | {1000 * r.mean_time:.0f} ms "
            f"| {1000 * r.mean_cpu_time:.0f} ms |"
        )
    return "\n".join(lines)


def overview_table(summary):
    """Every kind side by side: E_ns < 1e-3, at the optimum, CPU time per group."""
    kinds = [k for k in KINDS if k in set(summary.kind)]
    lines = [
        "| configuration | " + " | ".join(kinds) + " |",
        "|---|" + "---|" * len(kinds),
    ]
    configs = [c for c in CONFIGS if c in set(summary.config) and c != REFERENCE]
    for config in configs:
        cells = []
        for kind in kinds:
            r = summary[(summary.kind == kind) & (summary.config == config)]
            if r.empty:
                cells.append("")
                continue
            r = r.iloc[0]
            cell = f"{r.n_ok}/{r.n_groups}"
            if r.n_at_optimum >= 0:
                cell += f", {r.n_at_optimum}/{r.n_groups}"
            if config != ORACLE:
                cell += f", {1000 * r.mean_cpu_time:.0f} ms"
            cells.append(cell)
        lines.append(f"| {config} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def extra_table(summary, kind):
    """Supplementary columns: at the optimum, runs stopped by max_iter,
    wrong-way predictions."""
    lines = [
        f"| configuration | groups at the optimum (E1 <= {AT_OPTIMUM} x truth-started) "
        "| max E1 / truth-started E1 | LM runs stopped at max_iter "
        "| mean fraction of samples with v.ns < 0 "
        "| median share of the E_ns error in the last quarter of the steps "
        "| median share on the 3 worst trajectories |",
        "|---|---|---|---|---|---|---|",
    ]
    for _, r in summary[summary.kind == kind].iterrows():
        if r.n_at_optimum < 0:
            optimum = "n/a | n/a"
        else:
            share = 100 * r.n_at_optimum / r.n_groups
            optimum = (
                f"{r.n_at_optimum}/{r.n_groups} ({share:.0f} %) | {r.max_ratio:.3g}"
            )
        lines.append(
            f"| {r.config} | {optimum} | {r.not_converged}/{r.n_groups} "
            f"| {r.mean_flipped:.2e} | {r.median_late_share:.2f} "
            f"| {r.median_top3_share:.2f} |"
        )
    return "\n".join(lines)


def per_group_table(df, kind):
    """Success and median E_ns per task space (meaningful for the arm)."""
    sub = df[df.kind == kind]
    labels = sorted(sub.group.unique())
    head = "| configuration | " + " | ".join(labels) + " |"
    lines = [head, "|---|" + "---|" * len(labels)]
    configs = [c for c in CONFIGS if c in set(sub.config)]
    for config in configs:
        cells = []
        for label in labels:
            g = sub[(sub.config == config) & (sub.group == label)]
            cells.append(
                f"{int((g.e_ns < SUCCESS).sum())}/{len(g)}, "
                f"median {_fmt(g.e_ns.median())}"
            )
        lines.append(f"| {config} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def machine_info():
    return (
        f"{platform.platform()}, {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} CPUs; Python {platform.python_version()}, numpy "
        f"{np.__version__}, scipy {scipy.__version__}, "
        f"scikit-learn {sklearn.__version__}, "
        f"joblib {joblib.__version__}"
    )


def write_report(
    df, summary, out_dir, *, command, n_problems, n_jobs, wall_time, source
):
    parts = [
        "# Step 1 robustness benchmark",
        "",
        commit_line(source),
        "",
        f"- command: `{command}`",
        f"- machine: {machine_info()}",
        f"- {n_problems} random problems per kind; problems spread over {n_jobs} "
        "worker process(es), each fit with n_jobs=1 and one BLAS thread",
        f"- total wall time: {wall_time:.0f} s",
        "- success: nullspace_error < 1e-3 on the group's training samples (true ns "
        "from the generator); E1 is projection_error (normalised); iterations are "
        "the LM iterations of the kept start; time is the whole fit (basis "
        "included) divided by the number of groups: wall clock (perf_counter) "
        "and the worker's CPU time (process_time, one BLAS thread), which is "
        "the robust one when the machine is shared.",
        f"- `{RAW}`: levenberg_marquardt_e1 on the raw normalised-RBF features, "
        "start = lstsq fit of u, eps2 = 1e-12 mean ||u||^2, max_iter=300.",
        f"- `{ORACLE}` / `{REFERENCE}`: start = least-squares fit of the true ns "
        "on the orthonormalised features; the reference row is that start without LM "
        "(the best E_ns the basis represents), not a solver.",
        "- at the optimum: the fit's E1 is at most "
        f"{AT_OPTIMUM} x the E1 that the same objective (same smoothing) reaches when "
        "started from the least-squares fit of the true ns (the estimator's LM, then "
        "its curvature-penalised refinement if smoothing > 0). A group below 1e-3 "
        "E_ns needs both the right basin and an objective whose minimum is near ns; "
        "a group at the optimum whose E_ns is above 1e-3 is a property of the data "
        "and the basis (E1's minimum is not at ns), not a solver failure.",
        "",
    ]
    parts += [
        "## Overview",
        "",
        "Per kind: groups at E_ns < 1e-3, groups at the optimum, mean CPU time "
        "per group.",
        "",
        overview_table(summary),
        "",
    ]
    for kind in [k for k in KINDS if k in set(df.kind)]:
        parts += [
            f"## {kind}",
            "",
            KINDS[kind][1]
            + f"; seeds {KINDS[kind][0]}..{KINDS[kind][0] + n_problems - 1}.",
            "",
            markdown_table(summary, kind),
            "",
            extra_table(summary, kind),
            "",
        ]
        if kind.startswith("planar_arm"):
            parts += ["Per task space (groups at E_ns<1e-3, median E_ns):", ""]
            parts += [per_group_table(df, kind), ""]
    text = "\n".join(parts)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    df.assign(commit=source).to_csv(
        out_dir / "step1_robustness.csv", index=False, float_format="%.6e"
    )
    (out_dir / "step1_robustness.md").write_text(text)
    return text


def main(
    n_problems=20, configs=None, kinds=None, out_dir=DEFAULT_OUT, n_jobs=2, command=None
):
    """Run the benchmark and write the CSV and the markdown report.

    Parameters
    ----------
    n_problems : int
        Random problems per kind.
    configs : list of str, default=None
        Configuration names or aliases (see ``ALIASES``); ``None`` means all.
    kinds : list of str, default=None
        Problem kinds; ``None`` means all of ``KINDS``.
    out_dir : path
        Where ``step1_robustness.{csv,md}`` are written.
    n_jobs : int
        Worker processes over problems.
    command : str, default=None
        Command line recorded in the report.

    Returns
    -------
    df, summary : DataFrame
        The per-group rows and the per-configuration summary.
    """
    configs = CONFIGS if configs is None else [ALIASES.get(c, c) for c in configs]
    unknown = [c for c in configs if c not in CONFIGS]
    if unknown:
        raise ValueError(f"unknown configuration(s) {unknown}; valid: {list(ALIASES)}.")
    kinds = list(KINDS) if kinds is None else list(kinds)
    command = (
        command or f"main(n_problems={n_problems}, configs={configs}, kinds={kinds})"
    )
    source = source_stamp()  # the code that runs, as the run starts
    tasks = [(kind, i) for kind in kinds for i in range(n_problems)]
    start = time.perf_counter()
    results = Parallel(n_jobs=n_jobs)(
        delayed(run_problem)(k, i, configs) for k, i in tasks
    )
    wall_time = time.perf_counter() - start
    df = pd.DataFrame([row for rows in results for row in rows])
    summary = summarise(df)
    text = write_report(
        df,
        summary,
        out_dir,
        command=command,
        n_problems=n_problems,
        n_jobs=n_jobs,
        wall_time=wall_time,
        source=source,
    )
    return df, summary, text


def _parse(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--n-problems", type=int, default=20, help="problems per kind")
    p.add_argument(
        "--configs", nargs="*", default=None, help=f"subset of {list(ALIASES)}"
    )
    p.add_argument("--kinds", nargs="*", default=None, help=f"subset of {list(KINDS)}")
    p.add_argument("--out-dir", default=str(DEFAULT_OUT))
    p.add_argument(
        "--n-jobs", type=int, default=2, help="worker processes over problems"
    )
    return p.parse_args(argv)


if __name__ == "__main__":
    args = _parse(sys.argv[1:])
    cmd = "python " + " ".join([os.path.relpath(__file__)] + [a for a in sys.argv[1:]])
    _, _, report = main(
        args.n_problems,
        args.configs,
        args.kinds,
        args.out_dir,
        args.n_jobs,
        command=cmd,
    )
    print(report)
