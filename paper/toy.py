"""The paper's toy experiment (section IV-A): Tables I and II and Fig. 4.

For each nullspace policy (linear attractor, sinusoidal, limit cycle),
``n_trials`` independent data sets are drawn with :func:`make_toy` (two 1-D
constraints, 40 trajectories x 40 steps each). In each trial a random 10 % of
the points is held out; the two-step learner (step 1 per group and step 2
with a 6 x 6 grid of RBFs over the data extent, widths from the mean distance
between centres, as the paper says) and the direct baseline (regression of
``u`` on the same features, paper eq. 4) are fitted on the other 90 %, and
evaluated on the held-out points:

- per group: E_ns (step-1 prediction vs the true nullspace component; for
  Direct its prediction of ``u``, as in the paper) and E1 (the projection
  error of ``u`` onto the prediction);
- per trial: nUPE and nCPE of the learnt policy against the true policy and
  the true projections;
- not in the paper: the same methods refitted without 10 % of the
  trajectories, held out whole, and their nUPE and nCPE there (the policy
  as a user meets it, on motions it has not seen).

A third row, "Novel, step-2 ridge by CV", refits step 2 with its relative
ridge chosen by trajectory-wise cross-validation of the ground-truth-free
consistency score on the training points only (step 1 unchanged;
``ConstraintConsistentPolicyCV``). It shows
how much of the policy error is the default ridge of step 2.

Fig. 4 repeats the limit-cycle trial over noise levels (a fraction of each
column's standard deviation, added to ``x`` and ``u``; the paper goes "up to
20 % of the scale of the data") and over the number of training
trajectories. With noise, the learner sees the noisy points; the test metrics
are taken at the noise-free test states against the noise-free truth (the
same seed without noise gives the same clean data), so they measure the
learnt functions, not the observation noise.

Run it with ``python -m paper reproduce toy``.
"""

import os
import time
import warnings

import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.linear_model import Ridge
from sklearn.model_selection import GroupKFold, GroupShuffleSplit, train_test_split
from sklearn.pipeline import make_pipeline

from paper._common import (
    RESULTS_DIR,
    mean_sd,
    paper_cell,
    run_parallel,
    save_figure,
    trial_seeds,
    uniform_rows,
    write_csv,
    write_markdown,
)
from sklearn_nullspace import (
    ConstraintConsistentPolicy,
    ConstraintConsistentPolicyCV,
    NullspaceComponentRegressor,
    RBFFeatures,
    TwoStepNullspaceLearner,
)
from sklearn_nullspace.datasets import make_toy
from sklearn_nullspace.metrics import (
    constrained_policy_error,
    nullspace_error,
    projection_error,
    unconstrained_policy_error,
)

__all__ = [
    "PAPER_TABLE_I",
    "PAPER_TABLE_II",
    "POLICIES",
    "evaluate_trial",
    "plot_fig4",
    "run",
    "run_fig4",
    "run_tables",
    "write_tables",
]

#: The files :func:`run` writes into its output folder.
OUTPUTS = {
    "trials_csv": "toy_trials.csv",
    "tables_md": "toy_tables.md",
    "fig4_csv": "toy_fig4.csv",
    "fig4_png": "toy_fig4.png",
}

POLICIES = ("linear", "sinusoidal", "limit_cycle")
POLICY_NAMES = {
    "linear": "Linear",
    "sinusoidal": "Sinusoidal",
    "limit_cycle": "Limit cycle",
}
METHOD_NAMES = {
    "direct": "Direct",
    "novel": "Novel (ours)",
    "novel_cv": "Novel, step-2 ridge by CV",
}

# Towell, Howard & Vijayakumar, IROS 2010, Table I (step 1; mean ± s.d. over
# 100 = 50 trials x 2 constraints), copied from the paper.
PAPER_TABLE_I = {
    "linear": {
        "direct": {"E_ns": (0.40617, 0.28809), "E1": (0.43799, 0.26530)},
        "novel": {"E_ns": (0.00042, 0.00188), "E1": (0.00031, 0.00233)},
    },
    "sinusoidal": {
        "direct": {"E_ns": (0.60510, 0.82434), "E1": (0.72154, 0.40734)},
        "novel": {"E_ns": (0.00822, 0.02430), "E1": (0.00343, 0.01839)},
    },
    "limit_cycle": {
        "direct": {"E_ns": (1.31894, 1.02806), "E1": (3.85736, 1.76578)},
        "novel": {"E_ns": (0.01590, 0.04186), "E1": (0.01290, 0.05013)},
    },
}

# Same paper, Table II (both steps; mean ± s.d. over 50 trials).
PAPER_TABLE_II = {
    "linear": {
        "direct": {"nUPE": (0.82792, 0.05979), "nCPE": (0.02212, 0.01746)},
        "novel": {"nUPE": (0.00384, 0.01499), "nCPE": (0.00003, 0.00006)},
    },
    "sinusoidal": {
        "direct": {"nUPE": (0.84798, 0.16709), "nCPE": (0.04465, 0.04334)},
        "novel": {"nUPE": (0.13302, 0.15719), "nCPE": (0.00287, 0.00266)},
    },
    "limit_cycle": {
        "direct": {"nUPE": (0.78840, 0.25528), "nCPE": (0.04080, 0.04512)},
        "novel": {"nUPE": (0.14135, 0.23641), "nCPE": (0.00386, 0.00606)},
    },
}

# 0.01 and 0.02 added to the paper's range: the errors jump between 0 and 0.05.
NOISE_LEVELS = (0.0, 0.01, 0.02, 0.05, 0.1, 0.15, 0.2)
TRAJECTORY_COUNTS = (5, 10, 20, 40, 80)
N_RBF = 36  # the paper's 6 x 6 grid


def _basis():
    return RBFFeatures(N_RBF, centers="grid")


def make_learner(seed):
    """The two-step learner of the toy experiment (paper settings).

    Parameters
    ----------
    seed : int
        Seeds the step-1 restarts.

    Returns
    -------
    learner : TwoStepNullspaceLearner
    """
    # The paper's step 2: every component weighted alike (the library's
    # default weights them by their held-out moves; with this GCV step 2
    # they cost the toy tables: paper/README.md).
    return TwoStepNullspaceLearner(
        NullspaceComponentRegressor(_basis(), n_jobs=1, random_state=seed),
        ConstraintConsistentPolicy(_basis()),
        component_weights="uniform",
    )


def make_direct():
    """The direct baseline (paper eq. 4): ridge regression of ``u`` on the RBFs."""
    return make_pipeline(_basis(), Ridge(alpha=1e-8))


def make_cv_policy(n_splits=5):
    """Step 2 of the CV row: its relative ridge chosen by trajectory folds.

    :class:`ConstraintConsistentPolicyCV` (default candidates) with
    :class:`GroupKFold` over the trajectories given as ``groups``, scored
    by the ground-truth-free :meth:`ConstraintConsistentPolicy.score` of the
    held-out step-1 outputs, on training rows only. Trajectory folds, not
    task-space folds: with the toy's two constraints, holding one out
    leaves the other alone (``docs/model-selection.md``).
    """
    return ConstraintConsistentPolicyCV(_basis(), cv=GroupKFold(n_splits))


def _group_metrics(row, truth_ns, U, pred_ns, groups):
    for g in np.unique(groups):
        m = groups == g
        row[f"E_ns_g{g}"] = nullspace_error(truth_ns[m], pred_ns[m])
        row[f"E1_g{g}"] = projection_error(U[m], pred_ns[m])
    row["E_ns"] = nullspace_error(truth_ns, pred_ns)
    row["E1"] = projection_error(U, pred_ns)


def _fit_methods(X, U, groups, trajectory, seed, cv_alpha):
    """Fit Direct, the two-step learner and (``cv_alpha``) its CV twin.

    Returns
    -------
    fitted : dict
        method -> (fitted model, fit seconds); the CV row's seconds include
        the learner's step 1, whose fit it reuses.
    """
    start = time.perf_counter()
    direct = make_direct().fit(X, U)
    fitted = {"direct": (direct, time.perf_counter() - start)}
    with warnings.catch_warnings():
        # Recorded in the "converged" column instead.
        warnings.simplefilter("ignore", ConvergenceWarning)
        start = time.perf_counter()
        learner = make_learner(seed).fit(X, U, groups)
        seconds = time.perf_counter() - start
    fitted["novel"] = (learner, seconds)
    if cv_alpha:
        start = time.perf_counter()
        V = learner.nullspace_.predict(X, groups)
        policy_cv = make_cv_policy().fit(X, V, groups=trajectory)
        fitted["novel_cv"] = (policy_cv, seconds + time.perf_counter() - start)
    return fitted


def evaluate_trial(
    policy,
    seed,
    *,
    n_trajectories=40,
    noise=0.0,
    cv_alpha=True,
    held_out_trajectories=True,
):
    """One trial: draw a data set, split, fit both methods, score the test points.

    Parameters
    ----------
    policy : {"linear", "sinusoidal", "limit_cycle"}
        Nullspace policy of :func:`make_toy`.
    seed : int
        Seeds the data, the splits and the learner.
    n_trajectories : int, default=40
        Trajectories per group.
    noise : float, default=0.0
        Noise on ``x`` and ``u``, a fraction of each column's s.d.
    cv_alpha : bool, default=True
        Also evaluate the "step-2 ridge by CV" variant.
    held_out_trajectories : bool, default=True
        Also fit every method without 10 % of the trajectories
        (``GroupShuffleSplit``) and score it on them (``nUPE_traj``,
        ``nCPE_traj``): the policy on motions it has not seen, as a user
        meets it. The paper's split tests on points of the training
        trajectories.

    Returns
    -------
    rows : list of dict
        One row per method (``"direct"``, ``"novel"``, ``"novel_cv"``) with
        the angle between the two constraint directions,
        per-group ``E_ns_g*`` and ``E1_g*``, pooled ``E_ns`` and ``E1``,
        ``nUPE``, ``nCPE`` (and ``nUPE_traj``, ``nCPE_traj``), the step-2
        ``alpha`` (absolute for GCV, relative for the CV row),
        ``fit_seconds``, and for the two-step rows the training E1 of each
        group (``train_E1_g*``) and whether every step-1 fit converged.
    """
    data = make_toy(
        policy=policy, n_trajectories=n_trajectories, noise=noise, random_state=seed
    )
    # Same seed without noise: the same constraints, starts and targets, so
    # the same clean trajectories (make_toy draws the noise last).
    clean = (
        data
        if noise == 0
        else make_toy(policy=policy, n_trajectories=n_trajectories, random_state=seed)
    )
    train, test = train_test_split(
        np.arange(len(data.X)), test_size=0.1, random_state=seed
    )
    X, U, groups = data.X[train], data.U[train], data.groups[train]
    Xt, Ut, gt = clean.X[test], clean.U[test], clean.groups[test]
    ns_t, pi_t, N_t = clean.ns[test], clean.pi[test], clean.N[test]
    c = data.constraints
    # Nearly parallel constraints leave the policy unidentified along them.
    angle = (
        float(np.degrees(np.arccos(min(1.0, abs(c[0] @ c[1])))))
        if len(c) == 2
        else np.nan
    )
    base = {
        "policy": policy,
        "seed": seed,
        "n_trajectories": n_trajectories,
        "noise": noise,
        "constraint_angle_deg": angle,
    }
    fitted = _fit_methods(X, U, groups, data.trajectory[train], seed, cv_alpha)
    by_trajectory = {}
    if held_out_trajectories:
        split = GroupShuffleSplit(n_splits=1, test_size=0.1, random_state=seed)
        tr, te = next(split.split(data.X, groups=data.trajectory))
        refits = _fit_methods(
            data.X[tr], data.U[tr], data.groups[tr], data.trajectory[tr], seed, cv_alpha
        )
        for method, (model, _) in refits.items():
            pred = model.predict(clean.X[te])
            by_trajectory[method] = dict(
                nUPE_traj=unconstrained_policy_error(clean.pi[te], pred),
                nCPE_traj=constrained_policy_error(clean.pi[te], pred, clean.N[te]),
            )

    learner = fitted["novel"][0]
    step1 = learner.nullspace_
    rows = []
    for method, (model, seconds) in fitted.items():
        pred = model.predict(Xt)
        row = dict(base, method=method)
        # Direct's prediction of u is scored as the nullspace component (as
        # in the paper); the CV row shares the learner's step 1.
        ns_pred = pred if method == "direct" else learner.predict_nullspace(Xt, gt)
        _group_metrics(row, ns_t, Ut, ns_pred, gt)
        row.update(
            nUPE=unconstrained_policy_error(pi_t, pred),
            nCPE=constrained_policy_error(pi_t, pred, N_t),
            alpha=1e-8 if method == "direct" else None,
            fit_seconds=seconds,
            **by_trajectory.get(method, {}),
        )
        if method != "direct":
            row["alpha"] = model.policy_.alpha_ if method == "novel" else model.alpha_
            row.update(
                {
                    f"train_E1_g{g}": e
                    for g, e in zip(step1.groups_, step1.training_error_, strict=True)
                },
                converged=bool(step1.converged_.all()),
            )
        rows.append(row)
    return rows


def run_tables(
    n_trials=50, *, n_jobs=2, master_seed=0, policies=POLICIES, progress=True
):
    """Tables I and II: ``n_trials`` trials of each policy.

    Trial ``i`` uses the same seed for every policy (paired data sets:
    same constraints, starts, targets and split).

    Parameters
    ----------
    n_trials : int, default=50
        Trials per policy (the paper: 50).
    n_jobs : int, default=2
        joblib workers over trials.
    master_seed : int, default=0
        The seed all trial seeds are drawn from.
    policies : sequence of str
        Policies to run.
    progress : bool, default=True
        Show a progress bar.

    Returns
    -------
    rows : list of dict
        :func:`evaluate_trial` rows with ``trial`` added.
    """
    seeds = trial_seeds(master_seed, n_trials, stream=0)
    tasks = [{"policy": p, "seed": s} for p in policies for s in seeds]
    results = run_parallel(
        evaluate_trial, tasks, n_jobs=n_jobs, desc="toy tables", progress=progress
    )
    rows = []
    for k, res in enumerate(results):
        for row in res:
            rows.append(dict(trial=k % n_trials, **row))
    return rows


def run_fig4(
    n_trials=10,
    *,
    n_jobs=2,
    master_seed=0,
    noise_levels=NOISE_LEVELS,
    trajectory_counts=TRAJECTORY_COUNTS,
    progress=True,
):
    """Fig. 4: limit-cycle errors vs noise and vs the number of trajectories.

    The noise sweep uses 40 trajectories per group; the data-size sweep no
    noise. Each point has ``n_trials`` trials (seeds of their own stream).

    Parameters
    ----------
    n_trials : int, default=10
        Trials per point.
    n_jobs : int, default=2
        joblib workers.
    master_seed : int, default=0
        Master seed.
    noise_levels : sequence of float
        Noise as a fraction of each column's s.d.
    trajectory_counts : sequence of int
        Trajectories per group.
    progress : bool, default=True
        Show a progress bar.

    Returns
    -------
    rows : list of dict
        :func:`evaluate_trial` rows with ``sweep`` (``"noise"`` or
        ``"trajectories"``), ``value`` and ``trial`` added.
    """
    seeds = trial_seeds(master_seed, n_trials, stream=1)
    tasks, tags = [], []
    for noise in noise_levels:
        for i, s in enumerate(seeds):
            tasks.append(
                {
                    "policy": "limit_cycle",
                    "seed": s,
                    "noise": float(noise),
                    "cv_alpha": False,
                    "held_out_trajectories": False,
                }
            )
            tags.append({"sweep": "noise", "value": float(noise), "trial": i})
    for count in trajectory_counts:
        for i, s in enumerate(seeds):
            tasks.append(
                {
                    "policy": "limit_cycle",
                    "seed": s,
                    "n_trajectories": int(count),
                    "cv_alpha": False,
                    "held_out_trajectories": False,
                }
            )
            tags.append({"sweep": "trajectories", "value": int(count), "trial": i})
    results = run_parallel(
        evaluate_trial, tasks, n_jobs=n_jobs, desc="toy fig. 4", progress=progress
    )
    return [
        dict(tag, **row) for tag, res in zip(tags, results, strict=True) for row in res
    ]


def _group_values(rows, metric):
    """Per-group values of ``metric`` pooled over rows (trials x groups)."""
    out = []
    for row in rows:
        keys = sorted(k for k in row if k.startswith(metric + "_g"))
        out += [row[k] for k in keys]
    return out


def _worse_cells(rows, policies):
    """Cells where our mean or s.d. exceeds the paper's."""
    found = []
    for policy in policies:
        for method in ("direct", "novel"):
            sel = [r for r in rows if r["policy"] == policy and r["method"] == method]
            for metric, paper, per_group in (
                ("E_ns", PAPER_TABLE_I, True),
                ("E1", PAPER_TABLE_I, True),
                ("nUPE", PAPER_TABLE_II, False),
                ("nCPE", PAPER_TABLE_II, False),
            ):
                vals = np.asarray(
                    _group_values(sel, metric)
                    if per_group
                    else [r[metric] for r in sel]
                )
                pm, ps = paper[policy][method][metric]
                m, s = vals.mean(), vals.std(ddof=1) if len(vals) > 1 else 0.0
                what = []
                if m > pm:
                    what.append(f"mean {m:.3g} > {pm:.3g}")
                if s > ps:
                    what.append(f"s.d. {s:.3g} > {ps:.3g}")
                if what and method == "novel":
                    found.append(
                        f"{POLICY_NAMES[policy]}, {METHOD_NAMES[method]}, "
                        f"{metric}: "
                        + "; ".join(what)
                        + ". "
                        + _diagnose(rows, policy, metric, per_group)
                    )
                elif what:
                    # For Direct a larger error than the paper's is not a failure
                    # of ours; list it for completeness.
                    found.append(
                        f"{POLICY_NAMES[policy]}, Direct, {metric}: "
                        + "; ".join(what)
                        + " (baseline)"
                    )
    return found


def _diagnose(rows, policy, metric, per_group, min_angle=5.0):
    """Numbers that locate a bad cell: median, near-parallel constraints, CV ridge."""
    sel = [r for r in rows if r["policy"] == policy and r["method"] == "novel"]
    cv = {
        r["seed"]: r
        for r in rows
        if r["policy"] == policy and r["method"] == "novel_cv"
    }
    if per_group:
        return f"Median {np.median(_group_values(sel, metric)):.3g}."
    vals = np.array([r[metric] for r in sel])
    angles = np.array([r["constraint_angle_deg"] for r in sel])
    wide = angles >= min_angle
    text = (
        f"Median {np.median(vals):.3g}; the {len(vals) - wide.sum()} trials whose two "
        f"constraints are less than {min_angle:g} deg apart have mean "
        f"{vals[~wide].mean() if (~wide).any() else np.nan:.3g}, the others "
        f"{vals[wide].mean():.3g} (median {np.median(vals[wide]):.3g}). Step 1 is "
        f"accurate there (median E_ns {np.median(_group_values(sel, 'E_ns')):.2g})."
    )
    if cv:
        cv_vals = np.array([cv[r["seed"]][metric] for r in sel])
        text += (
            f" With the step-2 ridge by CV: mean {cv_vals.mean():.3g}, median "
            f"{np.median(cv_vals):.3g}, constraints >= {min_angle:g} deg apart "
            f"{cv_vals[wide].mean():.3g}."
        )
    return text


def write_tables(rows, path, *, wall_seconds=None, n_trials=None, fig_rows=None):
    """Write Tables I and II (ours beside the paper's) as markdown.

    Parameters
    ----------
    rows : list of dict
        Output of :func:`run_tables`.
    path : str
        Markdown file to write.
    wall_seconds : float, default=None
        Wall time of the run, reported in the notes.
    n_trials : int, default=None
        Trials per policy, reported in the heading.
    fig_rows : list of dict, default=None
        Output of :func:`run_fig4`, summarised in a table when given.

    Returns
    -------
    path : str
    """
    policies = [p for p in POLICIES if any(r["policy"] == p for r in rows)]
    n_trials = n_trials or len({r["seed"] for r in rows})
    lines = [
        "# Toy experiment (paper section IV-A): Tables I and II",
        "",
        f"Produced by `python -m paper reproduce toy` ({n_trials} trials per "
        "policy; test errors on a random 10 % of the points of each trial). "
        "Ours: mean ± s.d. and median; the paper's: mean ± s.d.",
        "",
        "## Table I: step 1, normalised error in the nullspace component",
        "",
        f"Mean ± s.d. over trials x groups ({n_trials} x 2 values per cell, as the "
        "paper's "
        "50 x 2).",
        "",
        "| Policy | Method | E_ns (ours) | E_ns median | E_ns (paper) "
        "| E1 (ours) | E1 median | E1 (paper) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for policy in policies:
        for method in ("direct", "novel"):
            sel = [r for r in rows if r["policy"] == policy and r["method"] == method]
            ens, e1 = _group_values(sel, "E_ns"), _group_values(sel, "E1")
            paper = PAPER_TABLE_I[policy][method]
            lines.append(
                f"| {POLICY_NAMES[policy]} | {METHOD_NAMES[method]} | {mean_sd(ens)} "
                f"| {np.median(ens):.2e} | {paper_cell(paper['E_ns'])} | {mean_sd(e1)} "
                f"| {np.median(e1):.2e} | {paper_cell(paper['E1'])} |"
            )
    lines += [
        "",
        "## Table II: both steps, normalised error in the policy",
        "",
        f"Mean ± s.d. over {n_trials} trials.",
        "",
        "| Policy | Method | nUPE (ours) | nUPE median | nUPE (paper) "
        "| nCPE (ours) | nCPE median | nCPE (paper) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    methods = [m for m in METHOD_NAMES if any(r["method"] == m for r in rows)]
    for policy in policies:
        for method in methods:
            sel = [r for r in rows if r["policy"] == policy and r["method"] == method]
            up, cp = [r["nUPE"] for r in sel], [r["nCPE"] for r in sel]
            paper = PAPER_TABLE_II[policy].get(method, {})
            lines.append(
                f"| {POLICY_NAMES[policy]} | {METHOD_NAMES[method]} | {mean_sd(up)} "
                f"| {np.median(up):.2e} | {paper_cell(paper.get('nUPE'))} | "
                f"{mean_sd(cp)} "
                f"| {np.median(cp):.2e} | {paper_cell(paper.get('nCPE'))} |"
            )
    if all("nUPE_traj" in r for r in rows):
        lines += [
            "",
            "## Table II on held-out trajectories (not in the paper)",
            "",
            f"Mean ± s.d. over {n_trials} trials: every method fitted again "
            "without 10 % of the trajectories (`GroupShuffleSplit` over "
            "trajectories, seeded by the trial) and scored on them; the paper's "
            "split (Table II) tests on points of the training trajectories. Its "
            "median is repeated for comparison.",
            "",
            "| Policy | Method | nUPE | nUPE median | Table II's median "
            "| nCPE | nCPE median | Table II's median |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for policy in policies:
            for method in methods:
                sel = [
                    r for r in rows if r["policy"] == policy and r["method"] == method
                ]
                up = [r["nUPE_traj"] for r in sel]
                cp = [r["nCPE_traj"] for r in sel]
                lines.append(
                    f"| {POLICY_NAMES[policy]} | {METHOD_NAMES[method]} "
                    f"| {mean_sd(up)} | {np.median(up):.2e} "
                    f"| {np.median([r['nUPE'] for r in sel]):.2e} | {mean_sd(cp)} "
                    f"| {np.median(cp):.2e} "
                    f"| {np.median([r['nCPE'] for r in sel]):.2e} |"
                )
    lines += ["", "## Cells where ours is worse than the paper (mean or s.d.)", ""]
    lines += [f"- {c}" for c in _worse_cells(rows, policies)] or ["- none"]
    lines += ["", "## Step-2 ridge chosen by CV (Novel, step-2 ridge by CV)", ""]
    for policy in policies:
        sel = [
            r["alpha"]
            for r in rows
            if r["policy"] == policy and r["method"] == "novel_cv"
        ]
        if sel:
            vals, counts = np.unique(sel, return_counts=True)
            lines.append(
                f"- {POLICY_NAMES[policy]}: "
                + ", ".join(
                    f"alpha={v:g} in {c} trials"
                    for v, c in zip(vals, counts, strict=True)
                )
            )
    if fig_rows:
        lines += [
            "",
            "## Fig. 4 (limit cycle, two-step method): mean (median) per point",
            "",
            "| sweep | value | nUPE | nCPE | E_ns (groups) |",
            "|---|---|---|---|---|",
        ]
        for sweep in ("noise", "trajectories"):
            sel = [
                r for r in fig_rows if r["sweep"] == sweep and r["method"] == "novel"
            ]
            for v in sorted({r["value"] for r in sel}):
                at = [r for r in sel if r["value"] == v]
                cells = []
                for vals in (
                    [r["nUPE"] for r in at],
                    [r["nCPE"] for r in at],
                    _group_values(at, "E_ns"),
                ):
                    cells.append(f"{np.mean(vals):.2e} ({np.median(vals):.2e})")
                lines.append(f"| {sweep} | {v:g} | " + " | ".join(cells) + " |")
        lines += [
            "",
            "Noise is added to the observed x and u (a fraction of each column's "
            "s.d.); errors are measured at the noise-free test states against the "
            "noise-free truth. The noise sweep uses 40 trajectories per group, the "
            "data-size sweep no noise.",
        ]
    step1 = make_learner(0).nullspace
    fits = [r for r in rows if r["method"] == "novel"]
    not_conv = sum(not r["converged"] for r in fits)
    lines += [
        "",
        "## Notes",
        "",
        "- Data: `make_toy(policy=..., random_state=seed)`: K = 2 constraints "
        "A = alpha_hat^T (alpha ~ U[0,1]^2, one per group), 40 trajectories x 40 "
        "steps per group, x0 ~ U[-2,2]^2, r* ~ U[-2,2], dt = 1, no noise; the "
        "limit cycle is rescaled to lie inside the data (see `LimitCyclePolicy`). "
        "Trial i uses the same seed for all three policies.",
        "- Novel (ours): `TwoStepNullspaceLearner(NullspaceComponentRegressor("
        "RBFFeatures(36, centers='grid')), ConstraintConsistentPolicy(RBFFeatures(36, "
        "centers='grid')), component_weights='uniform')` (the paper's step 2), all "
        "other parameters at their defaults (step 1: "
        f"direct and local-differences starts plus {step1.n_restarts} perturbed "
        "restarts, lowest training E1 kept; step 2: ridge alpha = "
        f"{make_learner(0).policy.alpha!s}). Grid over the extent of "
        "the training states (per group in step 1), widths = mean distance "
        "between centres. Nothing is tuned on test ground truth.",
        "- Novel, step-2 ridge by CV: the same step 1; step 2 is "
        "`ConstraintConsistentPolicyCV(RBFFeatures(36, centers='grid'), "
        "cv=GroupKFold(5))`, its relative ridge chosen from "
        "1e-16 ... 1e-1 (decades) by 5-fold trajectory-wise CV of the "
        "ground-truth-free `ConstraintConsistentPolicy.score` on the training "
        "points' step-1 outputs. Not in the paper (hence no paper column).",
        "- Direct: `make_pipeline(RBFFeatures(36, centers='grid'), Ridge(alpha=1e-8))` "
        "fitted to u; its prediction is scored as the nullspace component (E_ns, E1) "
        "and as the policy (nUPE, nCPE), as in the paper.",
        "- Metrics (`sklearn_nullspace.metrics`): normalised by the total variance "
        "(ddof = 0) of the reference on the test points of the group (E_ns, E1) or "
        "of the trial (nUPE, nCPE; nCPE normalised by var(pi), as in the authors' "
        "toolbox).",
        f"- Step-1 fits that stopped on the LM iteration limit: {not_conv} of "
        f"{len(fits)}.",
    ]
    if wall_seconds is not None:
        lines.append(
            f"- Wall time of the whole reproduction (tables + Fig. 4): "
            f"{wall_seconds:.0f} s."
        )
    write_markdown(path, lines)
    return path


def plot_fig4(rows, path):
    """Fig. 4: nUPE, nCPE and E_ns of the two-step method vs noise and data size.

    Parameters
    ----------
    rows : list of dict
        Output of :func:`run_fig4`.
    path : str
        PNG file to write.

    Returns
    -------
    path : str
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(6, 7))
    labels = {
        "noise": "noise (fraction of the data's s.d.)",
        "trajectories": "training trajectories per group",
    }
    for ax, sweep in zip(axes, ("noise", "trajectories"), strict=True):
        sel = [r for r in rows if r["sweep"] == sweep and r["method"] == "novel"]
        values = sorted({r["value"] for r in sel})
        for metric, style in (("nUPE", "o-"), ("nCPE", "s-"), ("E_ns", "^-")):
            means, lo, hi = [], [], []
            for v in values:
                vals = np.array([r[metric] for r in sel if r["value"] == v])
                means.append(vals.mean())
                lo.append(np.percentile(vals, 25))
                hi.append(np.percentile(vals, 75))
            (line,) = ax.plot(values, means, style, label=metric)
            ax.fill_between(values, lo, hi, color=line.get_color(), alpha=0.15, lw=0)
        ax.set_yscale("log")
        ax.set_xlabel(labels[sweep])
        ax.set_ylabel("normalised error")
        if sweep == "trajectories":
            ax.set_xscale("log", base=2)
            ax.set_xticks(values, [str(v) for v in values])
        ax.grid(True, which="major", alpha=0.3)
        ax.legend()
    n = len({r["trial"] for r in rows})
    axes[0].set_title(
        f"Limit-cycle policy, two-step method: mean of {n} trials (band: quartiles)",
        fontsize=10,
    )
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
    return path


def run(
    n_trials=50,
    *,
    n_jobs=2,
    out=RESULTS_DIR,
    master_seed=0,
    fig_trials=10,
    noise_levels=NOISE_LEVELS,
    trajectory_counts=TRAJECTORY_COUNTS,
    policies=POLICIES,
    progress=True,
):
    """Run the whole toy reproduction and write its files into ``out``.

    Parameters
    ----------
    n_trials : int, default=50
        Trials per policy for Tables I and II (the paper: 50).
    n_jobs : int, default=2
        joblib workers over trials.
    out : str, default=RESULTS_DIR
        Output directory (created).
    master_seed : int, default=0
        The one seed of the run.
    fig_trials : int, default=10
        Trials per point of Fig. 4.
    noise_levels, trajectory_counts : sequence
        Points of the two Fig. 4 sweeps.
    policies : sequence of str
        Policies of the tables.
    progress : bool, default=True
        Show progress bars.

    Returns
    -------
    paths : dict
        ``"trials_csv"``, ``"tables_md"``, ``"fig4_csv"``, ``"fig4_png"`` and
        ``"wall_seconds"``.
    """
    os.makedirs(out, exist_ok=True)
    start = time.perf_counter()
    rows = run_tables(
        n_trials,
        n_jobs=n_jobs,
        master_seed=master_seed,
        policies=policies,
        progress=progress,
    )
    fig_rows = run_fig4(
        fig_trials,
        n_jobs=n_jobs,
        master_seed=master_seed,
        noise_levels=noise_levels,
        trajectory_counts=trajectory_counts,
        progress=progress,
    )
    paths = {key: os.path.join(out, name) for key, name in OUTPUTS.items()}
    write_csv(paths["trials_csv"], uniform_rows(rows))
    write_csv(paths["fig4_csv"], uniform_rows(fig_rows))
    plot_fig4(fig_rows, paths["fig4_png"])
    wall = time.perf_counter() - start
    write_tables(
        rows,
        paths["tables_md"],
        wall_seconds=wall,
        n_trials=n_trials,
        fig_rows=fig_rows,
    )
    paths["wall_seconds"] = wall
    return paths
