"""The paper's 7-DOF KUKA LWR-III experiment (section IV-C): Tables VI and VII.

In each of ``n_trials`` trials per policy ``p`` (the potential
``Phi = sum |q_i|^p``, p = 2.0, 1.8, 1.5) a data set is drawn with
:func:`make_kuka_lwr` (task spaces ``xyz``, ``xy_thetax``, ``xz_thetax``,
``yz_thetax``; 250 trajectories x 40 steps in each). A random 10 % of the
trajectories of each task space is held out; on the rest we fit

- Novel (ours): the two-step learner. Step 1 per task space: 50 k-means
  RBFs and ``anchor=ANCHORS[p]`` (see below); step 2: the paper's locally
  weighted linear models (``sigma2 = 0.25``, the ``w >= 0.7`` centres) with
  each local model's ridge by GCV;
- Direct: the paper's locally weighted linear regression of ``u``
  (receptive fields ``sigma2 = 0.25``, centres by the paper's ``w >= 0.7``
  rule; paper eq. 4);

and score the held-out trajectories: Table VI E_ns per task space (for
Direct its prediction of ``u``, as in the paper), Table VII nUPE and nCPE.

Choices the paper leaves open, and why:

- **Policy gain** ``alpha = ALPHA`` (the data set's default is 0.005). The
  paper does not give it; with 0.005 the task motion is as large as the
  nullspace motion and Direct's E_ns is far above the paper's Direct
  0.26-0.47. ``ALPHA`` is the gain at which our *Direct* baseline's
  mean E_ns over the four task spaces matches the paper's Direct mean (0.40;
  measured on a development data set, ``random_state=0``, which is not one
  of the trial seeds). The baseline does not involve our method, so this
  calibrates the protocol, not our results.
- **Posture.** ``q0 = LWR_DEFAULT_POSTURE`` (a bent, well-conditioned arm
  with the flange in the target box). The paper's Direct rows cannot be
  matched together by any posture and gain we tried
  (:func:`run_protocol_check`, ``python -m paper kuka
  protocol``, ``kuka_protocol.md``; Direct alone, development data).
  Direct's nUPE falls with ``||mean pi||^2 / sum var pi``, the policy's
  squared mean against the variance nUPE divides by, and comes near the
  paper's 1.0 only at the stretched, singular zero posture (1.4 with
  ``alpha = 0.05``), where Direct's E_ns is 2-3 instead of the paper's 0.4.
  With our posture that ratio is 7-9 and Direct's nUPE 6-8, so Table VII's
  nUPE is not comparable with the paper's; Direct's, beside ours, is.
- **Step 1's anchor.** The nullspace here has 4 dimensions, and then E1 (the
  paper's objective) is zero not only at ``ns`` but at every ``P_S ns`` for
  ``S`` a subspace of the nullspace: minimised alone, E1 lets ``v`` shrink
  into such subspaces (E_ns 1.4-3.1 on the development set,
  ``kuka_anchor_sweep.md`` from ``python -m paper kuka
  sweep``). We add the penalty ``anchor * sum ||v - v_direct||^2``, which
  selects the largest consistent component (see
  ``NullspaceComponentRegressor(anchor=...)``).
- **Anchor weight** ``ANCHORS[p]``: chosen per policy by the
  ground-truth-free two-step score, ``GridSearchCV`` with ``GroupKFold`` over
  the task spaces, on a development data set of that policy
  (``random_state=0``; :func:`run_anchor_selection`, run by ``python -m
  paper kuka select``, writes
  ``kuka_anchor_selection_p<p>.md``).
  The anchor trades two kinds of step-1 error. A large one pulls ``v`` out
  of the nullspace towards the direct fit's task part; a small one lets
  ``v`` shrink inside the nullspace. E_ns counts both, but only the first
  misleads step 2: ``v = P_S ns`` is still consistent with the true policy
  (``v_hat . pi = ||v||``), whereas a component outside the nullspace asks
  the policy to match ``u``'s task part. So the anchor best for the policy
  is smaller than the one best for E_ns alone (development sets: 1e-4-0.003
  by nUPE against 0.03), and Table VI's theta_x cells pay for Table VII.
  How much the first kind costs (:func:`run_protocol_check`): fed ``N v``, the
  fit with its task-space part removed by the true ``N``, the same step 2 gets
  nCPE 0.003 instead of 0.135 at p = 2 on the development set, although that
  part is 0.4 % of ``v``'s squared norm (1.4 % at p = 1.5: 0.131 instead of
  0.488), while the shrinkage (``v`` has 60 % of ``ns``'s squared norm) costs
  next to nothing. The score picks 1e-4 for p = 2 and 0.001 for the others,
  its maximum inside grids that reach 3-10x below the pick (true nUPE 1.19x,
  1.18x and 1.97x the best in the grid for p = 2, 1.8, 1.5). Part of ``v``'s
  task-space part is each fit's own: single fits of the same data range over
  0.088-0.201 in nCPE at p = 2, and step 2 fed three fits with different seeds
  (``n_nullspace_fits=3``) lands at the good end of that range for every
  policy, while six add little: about half of each fit's task-space part is
  common to all bases (pairwise cosine 0.48-0.50; :func:`run_ensemble_check`).
  The tables use one fit, which keeps the run within its time budget
  (``paper/results/kuka_nullspace_fits3`` has them with three).
- **Models.** Step 2 uses the paper's locally linear models, as the paper
  does. Step 1 uses ``STEP1_RBFS = 50`` k-means RBFs per task space, a
  setting of our development runs, checked against the development data's
  ground truth: it is neither the paper's choice nor the score's.
  :func:`run_model_selection` (``python -m paper kuka
  models``, ``kuka_model_selection_p<p>.md``) compares 30, 50 and 80 RBFs
  and the paper's locally linear models by the same ground-truth-free score
  as the anchor. Here the score does not rank the models as the ground truth
  does: its pick is never the model with the lowest nCPE on the development
  set (50 RBFs at p = 2, 80 at p = 1.8, 30 at p = 1.5). At p = 2 it prefers
  30 RBFs (0.814 against 0.797), whose true nUPE and nCPE are 3.863 and
  0.446 against 50 RBFs' 1.001 and 0.135; at p = 1.8 the locally linear
  models, whose nUPE is the worst (2.858). The score measures each
  candidate's policy along the directions of that candidate's own step-1
  fits on the held-out task space, so the measure changes with the model.
  80 RBFs take 84 s against 39 s for both steps (p = 2), which would put
  the reproduction over its time budget; the paper's locally linear models
  take 233 s, at the anchor chosen for the RBFs. The tables keep 50.
- **Held-out data**: whole trajectories, not random points: in 7-D the
  neighbours of a point are mostly on its own trajectory, so held-out points
  would be nearly training points.

Run it with ``python -m paper reproduce kuka``.
"""

import os
import time
import warnings

import numpy as np
from sklearn.base import clone
from sklearn.exceptions import ConvergenceWarning
from sklearn.frozen import FrozenEstimator
from sklearn.model_selection import GroupShuffleSplit

from paper._common import (
    RESULTS_DIR,
    mean_sd,
    paper_cell,
    run_parallel,
    shown_path,
    trial_seeds,
    uniform_rows,
    write_csv,
    write_markdown,
)
from sklearn_nullspace import (
    ConstraintConsistentPolicy,
    LocalLinearRegressor,
    NullspaceComponentRegressor,
    RBFFeatures,
    TaskConstraintEstimator,
    TwoStepNullspaceLearner,
)
from sklearn_nullspace.datasets import LWR_DEFAULT_POSTURE, make_kuka_lwr
from sklearn_nullspace.metrics import (
    constrained_policy_error,
    nullspace_error,
    subspace_error,
    unconstrained_policy_error,
)

__all__ = [
    "ALPHA",
    "ANCHORS",
    "PAPER_TABLE_VI",
    "PAPER_TABLE_VII",
    "POLICIES",
    "TASK_SPACES",
    "direct_predictions",
    "evaluate_trial",
    "make_learner",
    "run",
    "run_anchor_selection",
    "run_model_selection",
    "compare_runs",
    "run_anchor_sweep",
    "run_ensemble_check",
    "run_protocol_check",
    "run_tables",
    "split_trajectories",
    "write_tables",
]

#: The files :func:`run` writes into its output folder.
OUTPUTS = {
    "trials_csv": "kuka_trials.csv",
    "tables_md": "kuka_tables.md",
}

#: Files written by the development runs of ``python -m paper kuka RUN``
#: (``{p:g}``: the policy's exponent).
RUN_FILES = {
    "select": "kuka_anchor_selection_p{p:g}.md",
    "models": "kuka_model_selection_p{p:g}.md",
    "sweep": "kuka_anchor_sweep.md",
    "protocol": "kuka_protocol.md",
    "ensemble": "kuka_ensemble.md",
    "compare": "comparison.md",
}

POLICIES = (2.0, 1.8, 1.5)
TASK_SPACES = ("xyz", "xy_thetax", "xz_thetax", "yz_thetax")
SPACE_NAMES = {
    "xyz": "x-y-z",
    "xy_thetax": "x-y-theta_x",
    "xz_thetax": "x-z-theta_x",
    "yz_thetax": "y-z-theta_x",
}
METHOD_NAMES = {
    "direct": "Direct",
    "novel": "Novel (ours)",
    "learnt": "Novel + learnt constraint (ours)",
    "true_projections": "Step 2 with the true N (reference)",
}
SIGMA2 = 0.25  # the paper's receptive-field variance
ALPHA = 0.015  # policy gain: see the module docstring
# Step-1 anchor weight per policy p, chosen by run_anchor_selection on the
# development data set of that policy (module docstring).
ANCHORS = {2.0: 0.0001, 1.8: 0.001, 1.5: 0.001}
STEP1_RBFS = 50
# RBFs of the learnt constraint's joint fit (TaskConstraintEstimator(basis=)):
# its per-group policy model's misfit tilts the learnt rows, and the default
# 30 RBFs misfit the p = 1.5 policy (a cusp at q = 0) enough to leave mean
# subspace errors of 1.1e-3 to 2.6e-3; 225 training trajectories per task
# space carry 100 without absorbing task motion. Its samples per task space
# (max_samples): a cost bound, as the cost grows with samples x RBFs^2.
CONSTRAINT_RBFS = 100
CONSTRAINT_SAMPLES = 2000

# Towell, Howard & Vijayakumar, IROS 2010, Table VI (E_ns; mean ± s.d. over
# 20 trials), copied from the paper.
PAPER_TABLE_VI = {
    2.0: {
        "xyz": {"novel": (0.175, 0.021), "direct": (0.400, 0.083)},
        "xy_thetax": {"novel": (0.313, 0.022), "direct": (0.457, 0.048)},
        "xz_thetax": {"novel": (0.318, 0.037), "direct": (0.467, 0.059)},
        "yz_thetax": {"novel": (0.133, 0.023), "direct": (0.263, 0.048)},
    },
    1.8: {
        "xyz": {"novel": (0.200, 0.020), "direct": (0.361, 0.069)},
        "xy_thetax": {"novel": (0.317, 0.021), "direct": (0.426, 0.040)},
        "xz_thetax": {"novel": (0.322, 0.030), "direct": (0.422, 0.049)},
        "yz_thetax": {"novel": (0.161, 0.020), "direct": (0.250, 0.040)},
    },
    1.5: {
        "xyz": {"novel": (0.294, 0.013), "direct": (0.381, 0.048)},
        "xy_thetax": {"novel": (0.393, 0.022), "direct": (0.452, 0.033)},
        "xz_thetax": {"novel": (0.422, 0.030), "direct": (0.448, 0.035)},
        "yz_thetax": {"novel": (0.318, 0.021), "direct": (0.352, 0.031)},
    },
}

# Same paper, Table VII (both steps; mean ± s.d. over 20 trials).
PAPER_TABLE_VII = {
    2.0: {
        "novel": {"nUPE": (0.732, 0.049), "nCPE": (0.097, 0.024)},
        "direct": {"nUPE": (1.008, 0.027), "nCPE": (0.090, 0.007)},
    },
    1.8: {
        "novel": {"nUPE": (0.755, 0.038), "nCPE": (0.091, 0.018)},
        "direct": {"nUPE": (1.001, 0.024), "nCPE": (0.087, 0.005)},
    },
    1.5: {
        "novel": {"nUPE": (0.870, 0.043), "nCPE": (0.097, 0.009)},
        "direct": {"nUPE": (1.006, 0.019), "nCPE": (0.093, 0.003)},
    },
}


def split_trajectories(data, seed, test_size=0.1):
    """Train and test row indices: ``test_size`` of each task space's trajectories.

    Parameters
    ----------
    data : Bunch
        Output of :func:`make_kuka_lwr` (``groups`` and ``trajectory``).
    seed : int
        Seeds the split.
    test_size : float, default=0.1
        Fraction of each task space's trajectories held out (at least one).

    Returns
    -------
    train, test : ndarray of int
    """
    test = np.zeros(len(data.groups), dtype=bool)
    for space in np.unique(data.groups):
        rows = data.groups == space
        ids = np.unique(data.trajectory[rows])
        split = GroupShuffleSplit(
            n_splits=1, test_size=max(1, round(test_size * len(ids))), random_state=seed
        )
        _, held = next(split.split(ids, groups=ids))
        test |= rows & np.isin(data.trajectory, ids[held])
    return np.flatnonzero(~test), np.flatnonzero(test)


def direct_predictions(X, U, groups, Xt, gt):
    """The Direct baseline's predictions at the test states ``Xt`` (groups ``gt``).

    One regression per task space for E_ns (as step 1 is per task space),
    one on all the data for the policy (as step 2).

    Returns
    -------
    ns_pred, pi_pred : ndarray of shape (len(Xt), 7)
    """
    ns_pred = np.zeros((len(Xt), U.shape[1]))
    for space in np.unique(gt):
        m, mt = groups == space, gt == space
        ns_pred[mt] = LocalLinearRegressor(SIGMA2).fit(X[m], U[m]).predict(Xt[mt])
    return ns_pred, LocalLinearRegressor(SIGMA2).fit(X, U).predict(Xt)


def make_learner(seed, anchor=ANCHORS[2.0], n_nullspace_fits=1):
    """The two-step learner of the KUKA experiment.

    Parameters
    ----------
    seed : int
        Seeds the estimators.
    anchor : float, default=ANCHORS[2.0]
        Step 1's anchor weight.
    n_nullspace_fits : int, default=1
        Step-1 fits given to step 2 (``TwoStepNullspaceLearner``).

    Returns
    -------
    learner : TwoStepNullspaceLearner
    """
    return TwoStepNullspaceLearner(
        NullspaceComponentRegressor(
            RBFFeatures(STEP1_RBFS), anchor=anchor, n_jobs=1, random_state=seed
        ),
        ConstraintConsistentPolicy(model="local_linear", sigma2=SIGMA2),
        n_nullspace_fits=n_nullspace_fits,
    )


def evaluate_trial(
    seed,
    p,
    *,
    n_trajectories=250,
    n_steps=40,
    anchor=None,
    alpha=ALPHA,
    n_nullspace_fits=1,
):
    """One trial: draw the data, split by trajectory, fit every method, score.

    Parameters
    ----------
    seed : int
        Seeds the data, the split and the learners.
    p : float
        Exponent of the policy's potential.
    n_trajectories, n_steps : int, default=250 and 40
        Trajectories per task space and samples per trajectory.
    anchor : float, default=None
        Step 1's anchor weight; None means ``ANCHORS[p]``.
    alpha : float, default=ALPHA
        Policy gain of the data.
    n_nullspace_fits : int, default=1
        Step-1 fits of the learner given to step 2.

    Returns
    -------
    rows : list of dict
        One row per method with ``E_ns_<space>`` (test trajectories), ``nUPE``,
        ``nCPE``, ``fit_seconds`` and, for the two-step rows, per task space
        the LM iterations (``n_iter_*``) and convergence (``converged_*``),
        and step 2's ridge.
    """
    anchor = ANCHORS[p] if anchor is None else anchor
    data = make_kuka_lwr(n_trajectories, n_steps, p=p, alpha=alpha, random_state=seed)
    train, test = split_trajectories(data, seed)
    X, U, groups = data.X[train], data.U[train], data.groups[train]
    Xt, gt = data.X[test], data.groups[test]
    ns_t, pi_t, N_t = data.ns[test], data.pi[test], data.N[test]
    base = {"seed": seed, "p": p, "alpha_policy_gain": alpha}

    def scores(row, ns_pred, pi_pred):
        for space in TASK_SPACES:
            m = gt == space
            row[f"E_ns_{space}"] = nullspace_error(ns_t[m], ns_pred[m])
        row.update(
            nUPE=unconstrained_policy_error(pi_t, pi_pred),
            nCPE=constrained_policy_error(pi_t, pi_pred, N_t),
        )
        return row

    rows = []
    start = time.perf_counter()
    ns_direct, pi_direct = direct_predictions(X, U, groups, Xt, gt)
    row = scores(dict(base, method="direct"), ns_direct, pi_direct)
    rows.append(dict(row, fit_seconds=time.perf_counter() - start))

    with warnings.catch_warnings():
        # Recorded in the converged_* columns instead.
        warnings.simplefilter("ignore", ConvergenceWarning)
        start = time.perf_counter()
        learner = make_learner(seed, anchor, n_nullspace_fits).fit(X, U, groups)
        seconds = time.perf_counter() - start
    step1 = learner.nullspace_
    row = scores(
        dict(base, method="novel", anchor=anchor, n_nullspace_fits=n_nullspace_fits),
        learner.predict_nullspace(Xt, gt),
        learner.predict(Xt),
    )
    row.update(policy_alpha=float(np.mean(learner.policy_.alpha_)), fit_seconds=seconds)
    for g, it, ok in zip(step1.groups_, step1.n_iter_, step1.converged_, strict=True):
        row.update({f"n_iter_{g}": int(it), f"converged_{g}": bool(ok)})
    rows.append(row)

    # The same step 1 (frozen: not refitted), then each task space's
    # constraint learnt with the Jacobian as candidate rows and step 2 with
    # the learnt projections. E_ns is that of what step 2 gets, N_hat u.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        start = time.perf_counter()
        constrained = TwoStepNullspaceLearner(
            FrozenEstimator(step1),
            clone(learner.policy),
            constraint=TaskConstraintEstimator(
                data.plant.jacobian,
                basis=RBFFeatures(CONSTRAINT_RBFS),
                max_samples=CONSTRAINT_SAMPLES,
                random_state=seed,
            ),
        ).fit(X, U, groups)
        extra = time.perf_counter() - start
    ns_given = constrained.decompose(Xt, data.U[test], gt)[1]
    row = scores(
        dict(base, method="learnt", anchor=anchor), ns_given, constrained.predict(Xt)
    )
    est = constrained.constraint_
    N_hat = est.predict_projection(Xt, gt)
    for g, space in enumerate(est.groups_):
        m = gt == space
        row[f"subspace_{space}"] = subspace_error(N_t[m], N_hat[m])
        row[f"n_constraints_{space}"] = int(est.n_constraints_[g])
        row[f"fallback_{space}"] = bool(constrained.constraint_fallback_[g])
    rows.append(dict(row, fit_seconds=seconds + extra))

    # Reference: the same step 2 fitted on the actions with the true N.
    start = time.perf_counter()
    oracle = clone(learner.policy).fit(X, U, projections=data.N[train])
    seconds = time.perf_counter() - start
    ns_true_given = np.einsum("nij,nj->ni", N_t, data.U[test])
    row = scores(
        dict(base, method="true_projections"), ns_true_given, oracle.predict(Xt)
    )
    rows.append(dict(row, fit_seconds=seconds))
    return rows


def run_tables(
    n_trials=20,
    *,
    n_jobs=2,
    master_seed=0,
    policies=POLICIES,
    progress=True,
    **trial_kw,
):
    """Tables VI and VII: ``n_trials`` trials per policy.

    Parameters
    ----------
    n_trials : int, default=20
        Trials per policy (the paper: 20).
    n_jobs : int, default=2
        joblib workers over trials.
    master_seed : int, default=0
        The seed all trial seeds are drawn from.
    policies : sequence of float, default=(2.0, 1.8, 1.5)
        Exponents ``p``.
    progress : bool, default=True
        Show a progress bar.
    **trial_kw
        Passed to :func:`evaluate_trial`.

    Returns
    -------
    rows : list of dict
        :func:`evaluate_trial` rows with ``trial`` added.
    """
    seeds = trial_seeds(master_seed, n_trials, stream=0)
    tasks = [dict(seed=s, p=p, **trial_kw) for p in policies for s in seeds]
    results = run_parallel(
        evaluate_trial, tasks, n_jobs=n_jobs, desc="kuka tables", progress=progress
    )
    rows = []
    for k, res in enumerate(results):
        rows += [dict(trial=k % n_trials, **row) for row in res]
    return rows


def _values(rows, p, method, key):
    return np.array(
        [r[key] for r in rows if r["p"] == p and r["method"] == method], float
    )


def _worse(ours, paper):
    """Why a novel cell misses the paper: mean and/or s.d. larger."""
    notes = []
    if ours.mean() > paper[0]:
        notes.append(f"mean {ours.mean():.3g} > {paper[0]:.3g}")
    if len(ours) > 1 and ours.std(ddof=1) > paper[1]:
        notes.append(f"s.d. {ours.std(ddof=1):.3g} > {paper[1]:.3g}")
    return "; ".join(notes)


def _fmt(method):
    """Three decimals as the paper prints; three digits for rows far below."""
    return "{:.3g}" if method in ("learnt", "true_projections") else "{:.3f}"


def _constraint_lines(rows, policies):
    """The learnt constraints' section: subspace errors, sizes, the targets."""
    lines = [
        "",
        "## Learnt constraints (Jacobian rows as candidates)",
        "",
        f"`TaskConstraintEstimator(plant.jacobian, basis=RBFFeatures("
        f"{CONSTRAINT_RBFS}), max_samples={CONSTRAINT_SAMPLES}, "
        "random_state=seed)`, defaults otherwise. "
        "Subspace error `mean ||N_hat - N||_F^2` on the test trajectories, the "
        "number of rows `n_constraints='auto'` chose (the truth: 3 everywhere) and "
        "the groups that fell back to step 1's components.",
        "",
        "| Policy | Constraint | subspace error mean | max | rows chosen | fallbacks |",
        "|---|---|---|---|---|---|",
    ]
    worst = 0.0
    for p in policies:
        learnt = [r for r in rows if r["p"] == p and r["method"] == "learnt"]
        for space in TASK_SPACES:
            sub = np.array([r[f"subspace_{space}"] for r in learnt], float)
            sizes = np.array([r[f"n_constraints_{space}"] for r in learnt], int)
            chosen, times = np.unique(sizes, return_counts=True)
            counts = ", ".join(f"{c}: {n}" for c, n in zip(chosen, times, strict=True))
            falls = sum(bool(r[f"fallback_{space}"]) for r in learnt)
            worst = max(worst, sub.max())
            lines.append(
                f"| p={p} | {SPACE_NAMES[space]} | {sub.mean():.2e} | "
                f"{sub.max():.2e} | {counts} | {falls} / {len(learnt)} |"
            )
    lines += ["", "## Targets of the learnt constraints (issue 17)", ""]

    def mark(ok):
        return "met" if ok else "**not met**"

    for p in policies:
        learnt_ncpe = _values(rows, p, "learnt", "nCPE").mean()
        learnt_nupe = _values(rows, p, "learnt", "nUPE").mean()
        paper = PAPER_TABLE_VII.get(p, {}).get("novel", {}).get("nCPE")
        if p in (2.0, 1.8) and paper:
            lines.append(
                f"- p={p}: nCPE {learnt_ncpe:.3g} at or below the paper's "
                f"{paper[0]:.3f}, nUPE {learnt_nupe:.3g} at most 0.5: "
                f"{mark(learnt_ncpe <= paper[0] and learnt_nupe <= 0.5)}"
            )
        elif "true_projections" in {r["method"] for r in rows}:
            ratios = [
                learnt_nupe / _values(rows, p, "true_projections", "nUPE").mean(),
                learnt_ncpe / _values(rows, p, "true_projections", "nCPE").mean(),
            ]
            lines.append(
                f"- p={p}: nUPE and nCPE {ratios[0]:.2f}x and {ratios[1]:.2f}x "
                "those of step 2 with the true N (at most 1.5x): "
                f"{mark(max(ratios) <= 1.5)}"
            )
    cells = [
        (p, space)
        for p in policies
        for space in TASK_SPACES
        if PAPER_TABLE_VI.get(p, {}).get(space)
    ]
    below = sum(
        _values(rows, p, "learnt", f"E_ns_{space}").mean()
        <= PAPER_TABLE_VI[p][space]["novel"][0]
        for p, space in cells
    )
    lines.append(
        f"- Table VI, the learnt row at or below the paper's Novel mean: "
        f"{below} / {len(cells)} cells: {mark(below == len(cells))}"
    )
    for p in policies:
        learnt = [r for r in rows if r["p"] == p and r["method"] == "learnt"]
        means = [np.mean([r[f"subspace_{s}"] for r in learnt]) for s in TASK_SPACES]
        lines.append(
            f"- p={p}: mean subspace error at most 1e-3 in every task space: "
            f"largest {max(means):.2e}: {mark(max(means) <= 1e-3)}"
        )
    lines.append(f"- the largest of a single trial and task space: {worst:.2e}")
    return lines


def write_tables(rows, path, *, wall_seconds=None, n_trials=None):
    """Write Tables VI and VII (ours beside the paper's) as markdown.

    Parameters
    ----------
    rows : list of dict
        Output of :func:`run_tables`.
    path : str
        Markdown file to write.
    wall_seconds : float, default=None
        Wall time of the run, reported when given.
    n_trials : int, default=None
        Trials per policy, reported when given.

    Returns
    -------
    path : str
    """
    policies = sorted({r["p"] for r in rows}, reverse=True)
    methods = [m for m in METHOD_NAMES if any(r["method"] == m for r in rows)]
    anchors = ", ".join(
        f"{r['anchor']:g} (p={r['p']:g})"
        for r in rows
        if r["method"] == "novel" and r["trial"] == 0
    )
    gain = rows[0]["alpha_policy_gain"]
    fits = max(r.get("n_nullspace_fits", 1) for r in rows)
    stacked = (
        (
            f", {fits} step-1 fits stacked for step 2 (`--nullspace-fits {fits}`; "
            "E_ns is the first fit's)"
        )
        if fits > 1
        else ""
    )
    lines = [
        "# 7-DOF KUKA LWR-III experiment (paper section IV-C): Tables VI and VII",
        "",
        f"Produced by `python -m paper reproduce kuka` ({n_trials or '?'} "
        "trials per policy; test errors on a random 10 % of the trajectories of each "
        f"task space). Policy gain alpha = {gain} (calibrated on the Direct baseline, "
        f"see `paper/kuka.py`). Ours: step 1 {STEP1_RBFS} RBFs per "
        f"task space with anchor = {anchors} (chosen by the ground-truth-free score, "
        "`kuka_anchor_selection_p*.md`), step 2 the paper's local linear models "
        f"(sigma2 = {SIGMA2}){stacked}; mean ± s.d. and median. The paper's: mean ± "
        "s.d.",
    ]
    if wall_seconds is not None:
        lines.append(f"\nWall time: {wall_seconds:.0f} s.")
    lines += [
        "",
        "## Table VI: normalised error in the nullspace component, E_ns",
        "",
        "| Policy | Constraint | Method | E_ns (ours) | E_ns median | E_ns (paper) |",
        "|---|---|---|---|---|---|",
    ]
    misses = []
    for p in policies:
        for space in TASK_SPACES:
            for method in ("novel", "learnt", "direct"):
                v = _values(rows, p, method, f"E_ns_{space}")
                if v.size == 0:
                    continue
                paper_method = "direct" if method == "direct" else "novel"
                fmt = _fmt(method)
                paper = PAPER_TABLE_VI.get(p, {}).get(space, {}).get(paper_method)
                lines.append(
                    f"| p={p} | {SPACE_NAMES[space]} | {METHOD_NAMES[method]} | "
                    f"{mean_sd(v, fmt)} | {fmt.format(np.median(v))} | "
                    f"{paper_cell(paper, '{:.3f}')} |"
                )
                if method != "direct" and paper and _worse(v, paper):
                    misses.append(
                        f"Table VI, p={p}, {SPACE_NAMES[space]}, "
                        f"{METHOD_NAMES[method]}: {_worse(v, paper)}"
                    )
    lines += [
        "",
        "## Table VII: normalised error in the policy (both steps)",
        "",
        "| Policy | Method | nUPE (ours) | nUPE median | nUPE (paper) | "
        "nCPE (ours) | nCPE median | nCPE (paper) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for p in policies:
        for method in methods:
            cells = []
            for key in ("nUPE", "nCPE"):
                v = _values(rows, p, method, key)
                paper_method = "direct" if method == "direct" else "novel"
                fmt = _fmt(method)
                paper = PAPER_TABLE_VII.get(p, {}).get(paper_method, {}).get(key)
                shown = paper if method != "true_projections" else None
                fmt = _fmt(method)
                cells.append(
                    f"{mean_sd(v, fmt)} | {fmt.format(np.median(v))} | "
                    f"{paper_cell(shown, '{:.3f}')}"
                )
                if method in ("novel", "learnt") and paper and _worse(v, paper):
                    misses.append(
                        f"Table VII, p={p}, {METHOD_NAMES[method]}, {key}: "
                        f"{_worse(v, paper)}"
                    )
            lines.append(
                f"| p={p} | {METHOD_NAMES[method]} | " + " | ".join(cells) + " |"
            )
    lines += ["", "## Cells where ours is worse than the paper (mean or s.d.)", ""]
    lines += [f"- {m}" for m in misses] or ["- none"]
    beaten = []
    for method in ("novel", "learnt"):
        if method not in methods:
            continue
        for p in policies:
            for key in [f"E_ns_{s}" for s in TASK_SPACES] + ["nUPE", "nCPE"]:
                if (
                    _values(rows, p, method, key).mean()
                    >= _values(rows, p, "direct", key).mean()
                ):
                    beaten.append(f"{METHOD_NAMES[method]}, p={p} {key}")
    lines += ["", "## Rows where Direct beats ours (mean)", ""]
    lines += [f"- {b}" for b in beaten] or ["- none"]
    fit = {
        m: np.mean([r["fit_seconds"] for r in rows if r["method"] == m])
        for m in methods
    }
    lines += ["", "## Mean fit time per trial", ""]
    lines += [f"- {METHOD_NAMES[m]}: {fit[m]:.1f} s" for m in methods]
    if "learnt" in methods:
        lines += _constraint_lines(rows, policies)
    write_markdown(path, lines)
    return path


def run(
    n_trials=20,
    *,
    n_jobs=2,
    out=RESULTS_DIR,
    master_seed=0,
    policies=POLICIES,
    progress=True,
    **trial_kw,
):
    """Run the KUKA reproduction and write its files into ``out``.

    Parameters
    ----------
    n_trials : int, default=20
        Trials per policy (the paper: 20).
    n_jobs : int, default=2
        joblib workers over trials.
    out : str, default=RESULTS_DIR
        Output directory (created).
    master_seed : int, default=0
        The one seed of the run.
    policies : sequence of float, default=(2.0, 1.8, 1.5)
        Exponents ``p``.
    progress : bool, default=True
        Show a progress bar.
    **trial_kw
        Passed to :func:`evaluate_trial` (e.g. ``n_trajectories`` for a smoke
        run).

    Returns
    -------
    paths : dict
        ``"trials_csv"``, ``"tables_md"`` and ``"wall_seconds"``.
    """
    os.makedirs(out, exist_ok=True)
    start = time.perf_counter()
    rows = run_tables(
        n_trials,
        n_jobs=n_jobs,
        master_seed=master_seed,
        policies=policies,
        progress=progress,
        **trial_kw,
    )
    paths = {key: os.path.join(out, name) for key, name in OUTPUTS.items()}
    write_csv(paths["trials_csv"], uniform_rows(rows))
    wall = time.perf_counter() - start
    write_tables(rows, paths["tables_md"], wall_seconds=wall, n_trials=n_trials)
    paths["wall_seconds"] = wall
    return paths


DEV_SEED = 0  # the development data set (not a trial seed)
# Candidates per policy, in half decades: the grids of the first selection
# (p = 2 down to 1e-4, the others 0.03 ... 0.001), kept so that the runs
# compare, and extended to reach a factor 3-10 below each pick, so that the
# pick is the score's maximum, not the grid's edge.
SELECTION_ANCHORS = {
    2.0: (0.01, 0.003, 0.001, 0.0003, 0.0001, 3e-5),
    1.8: (0.03, 0.01, 0.003, 0.001, 0.0003, 0.0001),
    1.5: (0.03, 0.01, 0.003, 0.001, 0.0003, 0.0001),
}


def run_anchor_selection(
    anchors=None, *, p=2.0, seed=DEV_SEED, n_trajectories=250, out=RESULTS_DIR, n_jobs=2
):
    """Choose step 1's anchor by the ground-truth-free score, on development data.

    ``GridSearchCV`` over ``nullspace__anchor`` with the learner's default
    score and ``GroupKFold`` over the four task spaces: each fold fits both
    steps on three task spaces, fits step 1 on the fourth and scores how
    consistent the policy is with that unseen task space's actions
    (:meth:`TwoStepNullspaceLearner.score`). Beside the score, the table shows
    what the ground truth says of each anchor on held-out trajectories of the
    same data set (E_ns per task space, nUPE, nCPE), so the choice can be
    checked; the ground truth plays no part in it.

    Parameters
    ----------
    anchors : sequence of float, default=None
        Candidate anchor weights; None means ``SELECTION_ANCHORS[p]``.
    p : float, default=2.0
        Exponent of the policy's potential.
    seed : int, default=DEV_SEED
        Data seed.
    n_trajectories : int, default=250
        Trajectories per task space.
    out : str, default=RESULTS_DIR
        Output directory of ``kuka_anchor_selection_p<p>.md``.
    n_jobs : int, default=2
        joblib workers of the grid search.

    Returns
    -------
    best_anchor : float
        The anchor with the highest mean score.
    path : str
        The markdown file written.
    """
    anchors = SELECTION_ANCHORS[p] if anchors is None else anchors
    candidates = {f"{a:g}": {"nullspace__anchor": a} for a in anchors}
    best, seconds, table = _select_by_score(
        candidates,
        make_learner(seed),
        p=p,
        seed=seed,
        n_trajectories=n_trajectories,
        n_jobs=n_jobs,
    )
    lines = [
        "# KUKA LWR: choosing step 1's anchor by the ground-truth-free score",
        "",
        "Produced by `python -m paper kuka select`: development "
        f"data make_kuka_lwr(p={p}, alpha={ALPHA}, random_state={seed}) (not a trial "
        "seed), the experiment's learner (`make_learner`). Score: `GridSearchCV` with "
        "the "
        "learner's default score, `GroupKFold` over the 4 task spaces (each fold "
        "scores "
        f"a task space unseen in its fit), {seconds:.0f} s. The ground-truth "
        "columns (held-out 10 % of the trajectories) are shown to check the choice; "
        "they are not used to make it.",
        "",
        *table,
        "",
        f"Chosen (highest score): anchor = {best}.",
    ]
    path = os.path.join(out, RUN_FILES["select"].format(p=p))
    write_markdown(path, lines)
    return candidates[best]["nullspace__anchor"], path


def step1_model_candidates():
    """Step-1 models compared by :func:`run_model_selection`, by label.

    Parametric models with 30, 50 (the experiment's) and 80 k-means RBFs per
    task space, and the paper's locally linear models (``sigma2 = 0.25``,
    centres such that every training state has weight >= 0.7 in one).
    """
    candidates = {
        f"{n} RBFs": {"nullspace__basis": RBFFeatures(n)} for n in (30, 50, 80)
    }
    candidates["locally linear, sigma2 = 0.25 (paper)"] = {
        "nullspace__model": "local_linear",
        "nullspace__sigma2": SIGMA2,
        "nullspace__basis": None,
    }
    return candidates


def run_model_selection(
    p=2.0,
    *,
    candidates=None,
    seed=DEV_SEED,
    n_trajectories=250,
    out=RESULTS_DIR,
    n_jobs=2,
):
    """Compare step-1 models by the ground-truth-free score, on development data.

    The same search as :func:`run_anchor_selection`, over the models of
    :func:`step1_model_candidates` at the policy's anchor ``ANCHORS[p]``;
    the table adds each model's fit time on the whole development set.

    Parameters
    ----------
    p : float, default=2.0
        Exponent of the policy's potential.
    candidates : dict, default=None
        Label -> parameters of the learner (``nullspace__...``); None means
        :func:`step1_model_candidates`.
    seed : int, default=DEV_SEED
        Data seed.
    n_trajectories : int, default=250
        Trajectories per task space.
    out : str, default=RESULTS_DIR
        Output directory of ``kuka_model_selection_p<p>.md``.
    n_jobs : int, default=2
        joblib workers of the grid search.

    Returns
    -------
    best : str
        Label of the model with the highest mean score.
    path : str
        The markdown file written.
    """
    candidates = step1_model_candidates() if candidates is None else candidates
    best, seconds, table = _select_by_score(
        candidates,
        make_learner(seed, ANCHORS[p]),
        p=p,
        seed=seed,
        n_trajectories=n_trajectories,
        n_jobs=n_jobs,
        column="step-1 model",
        timed=True,
    )
    lines = [
        "# KUKA LWR: step 1's model by the ground-truth-free score",
        "",
        f"Produced by `python -m paper kuka models --p {p:g}`: "
        f"development data make_kuka_lwr(p={p}, alpha={ALPHA}, random_state={seed}), "
        "the "
        f"experiment's learner with anchor {ANCHORS[p]:g} and each step-1 model. Score "
        f"as in `kuka_anchor_selection_p{p:g}.md` (folds over the 4 task spaces), "
        f"{seconds:.0f} s. The ground-truth columns (held-out 10 % of the "
        "trajectories) "
        "and the fit time of both steps on the development set (one process) are there "
        "to check the choice; they are not used to make it.",
        "",
        *table,
        "",
        f"Chosen (highest score): {best}.",
    ]
    path = os.path.join(out, RUN_FILES["models"].format(p=p))
    write_markdown(path, lines)
    return best, path


def _select_by_score(
    candidates,
    learner,
    *,
    p,
    seed,
    n_trajectories,
    n_jobs,
    column="anchor",
    timed=False,
):
    """Grid search over labelled parameter settings, with ground truth beside.

    ``column`` heads the labels' column; ``timed`` adds the fit time of each
    candidate's refit. Returns the best label, the search's duration in
    seconds and the lines of the table (one row per candidate, then the
    paper's).
    """
    import sklearn
    from sklearn.model_selection import GridSearchCV, GroupKFold

    data = make_kuka_lwr(n_trajectories, p=p, alpha=ALPHA, random_state=seed)
    train, test = split_trajectories(data, seed)
    X, U, groups = data.X[train], data.U[train], data.groups[train]
    labels = list(candidates)
    grid = [{k: [v] for k, v in candidates[label].items()} for label in labels]
    start = time.perf_counter()
    with (
        warnings.catch_warnings(),
        sklearn.config_context(enable_metadata_routing=True),
    ):
        warnings.simplefilter("ignore", ConvergenceWarning)
        search = GridSearchCV(
            learner,
            grid,
            cv=GroupKFold(n_splits=len(TASK_SPACES)),
            refit=False,
            n_jobs=n_jobs,
            error_score="raise",
        )
        search.fit(X, U, groups=groups)
    search_seconds = time.perf_counter() - start
    # One grid per candidate, so the results come in the candidates' order.
    scores = search.cv_results_["mean_test_score"]
    best = labels[int(np.argmax(scores))]

    gt, rows = data.groups[test], []
    for label in labels:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            start = time.perf_counter()
            fitted = clone(learner).set_params(**candidates[label]).fit(X, U, groups)
            seconds = time.perf_counter() - start
        ns_pred = fitted.predict_nullspace(data.X[test], gt)
        pi_pred = fitted.predict(data.X[test])
        rows.append(
            [
                nullspace_error(data.ns[test][gt == s], ns_pred[gt == s])
                for s in TASK_SPACES
            ]
            + [
                unconstrained_policy_error(data.pi[test], pi_pred),
                constrained_policy_error(data.pi[test], pi_pred, data.N[test]),
            ]
            + ([seconds] if timed else [])
        )
    lines = [
        f"| {column} | score (mean over folds) | "
        + " | ".join(f"E_ns {SPACE_NAMES[s]}" for s in TASK_SPACES)
        + " | nUPE | nCPE |"
        + (" fit time |" if timed else ""),
        "|---" * (len(TASK_SPACES) + 4 + timed) + "|",
    ]
    for label, score, row in zip(labels, scores, rows, strict=True):
        mark = " (chosen)" if label == best else ""
        cells = [f"{v:.3f}" for v in row[: len(TASK_SPACES) + 2]]
        cells += [f"{v:.0f} s" for v in row[len(TASK_SPACES) + 2 :]]
        lines.append(f"| {label}{mark} | {score:.4f} | " + " | ".join(cells) + " |")
    paper = PAPER_TABLE_VI.get(p, {})
    if paper:
        lines.append(
            "| paper (Novel) | | "
            + " | ".join(f"{paper[s]['novel'][0]:.3f}" for s in TASK_SPACES)
            + " | "
            + " | ".join(
                f"{PAPER_TABLE_VII[p]['novel'][k][0]:.3f}" for k in ("nUPE", "nCPE")
            )
            + " |"
            + (" |" if timed else "")
        )
    return best, search_seconds, lines


SWEEP_ANCHORS = (0.0, 0.3, 0.1, 0.03, 0.01, 0.003)


def run_anchor_sweep(
    anchors=SWEEP_ANCHORS,
    *,
    p=2.0,
    seed=DEV_SEED,
    n_trajectories=250,
    out=RESULTS_DIR,
    n_jobs=2,
):
    """Step 1's E_ns per task space against the anchor weight, development data.

    ``anchor=0`` is the paper's objective alone (E1 from the direct start, no
    restarts: the authors' toolbox). Test points: a random 10 % of the
    trajectories of each task space, as in :func:`evaluate_trial`.

    Parameters
    ----------
    anchors : sequence of float, default=SWEEP_ANCHORS
        Anchor weights.
    p : float, default=2.0
        Exponent of the policy's potential.
    seed : int, default=DEV_SEED
        Data seed.
    n_trajectories : int, default=250
        Trajectories per task space.
    out : str, default=RESULTS_DIR
        Output directory of ``kuka_anchor_sweep.md``.
    n_jobs : int, default=2
        joblib workers over (anchor, task space) fits.

    Returns
    -------
    path : str
    """
    from joblib import Parallel, delayed

    data = make_kuka_lwr(n_trajectories, p=p, alpha=ALPHA, random_state=seed)
    train, test = split_trajectories(data, seed)

    def fit_one(anchor, space):
        m, mt = data.groups[train] == space, data.groups[test] == space
        kw = {"anchor": anchor} if anchor > 0 else {"init": "direct", "n_restarts": 0}
        est = NullspaceComponentRegressor(
            RBFFeatures(STEP1_RBFS), n_jobs=1, random_state=seed, **kw
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            start = time.perf_counter()
            est.fit(data.X[train][m], data.U[train][m])
            seconds = time.perf_counter() - start
        pred = est.predict(data.X[test][mt])
        return nullspace_error(data.ns[test][mt], pred), seconds

    jobs = [(a, s) for a in anchors for s in TASK_SPACES]
    results = dict(
        zip(
            jobs,
            Parallel(n_jobs=n_jobs)(delayed(fit_one)(a, s) for a, s in jobs),
            strict=True,
        )
    )
    lines = [
        "# KUKA LWR: step-1 E_ns against the anchor weight (development data)",
        "",
        f"Produced by `python -m paper kuka sweep`: make_kuka_lwr(p={p}, "
        f"alpha={ALPHA}, random_state={seed}), {STEP1_RBFS} RBFs per task space, test "
        "points on 10 % of the trajectories. anchor 0 is E1 alone from the direct "
        "start "
        "(the paper's objective and the authors' toolbox). Ground truth is used here "
        "to *show* the trade-off; the reproduction's trials use other seeds.",
        "",
        "| anchor | "
        + " | ".join(SPACE_NAMES[s] for s in TASK_SPACES)
        + " | fit time (4 spaces) |",
        "|---" * (len(TASK_SPACES) + 2) + "|",
    ]
    for a in anchors:
        cells = [f"{results[(a, s)][0]:.3f}" for s in TASK_SPACES]
        seconds = sum(results[(a, s)][1] for s in TASK_SPACES)
        lines.append(f"| {a:g} | " + " | ".join(cells) + f" | {seconds:.1f} s |")
    paper = PAPER_TABLE_VI.get(p, {})
    if paper:
        lines.append(
            "| paper (Novel) | "
            + " | ".join(f"{paper[s]['novel'][0]:.3f}" for s in TASK_SPACES)
            + " | |"
        )
    path = os.path.join(out, RUN_FILES["sweep"])
    return write_markdown(path, lines)


# Postures for run_protocol_check: ours, the same arm shape with joints 1, 3, 5
# and 7 at zero, a shallower bend, and the stretched (singular) zero posture.
PROTOCOL_POSTURES = {
    "ours (LWR_DEFAULT_POSTURE)": tuple(LWR_DEFAULT_POSTURE),
    "odd joints 0, bent": (0.0, -0.8, 0.0, 1.6, 0.0, -0.8, 0.0),
    "odd joints 0, shallow": (0.0, -0.3, 0.0, 0.6, 0.0, -0.3, 0.0),
    "all joints 0 (stretched)": (0.0,) * 7,
}
PROTOCOL_GAINS = (ALPHA, 0.05)


def run_protocol_check(
    postures=None,
    gains=PROTOCOL_GAINS,
    policies=(2.0, 1.5),
    *,
    oracle_policies=POLICIES,
    seed=DEV_SEED,
    n_trajectories=250,
    out=RESULTS_DIR,
    n_jobs=2,
):
    """The Direct baseline's errors under other postures and policy gains.

    The paper's Direct rows are a fingerprint of its protocol, which leaves
    the default posture ``q0`` and the gain ``alpha`` open. This runs only the
    Direct baseline (no part of our method) on development data for each
    posture, gain and policy, and writes ``kuka_protocol.md``: Direct's mean
    E_ns over the task spaces, nUPE, nCPE, and ``||mean pi||^2 / sum var pi``,
    the ratio that decides how large nUPE's normalisation is against the
    policy itself, beside the paper's Direct values. A second table gives
    the policy error of the experiment's step 2 fed three inputs: step 1's
    fit ``v`` (the experiment's anchor), ``N v`` (that fit with its
    task-space part removed by the true ``N``), and the true ``ns`` (what is
    left when step 1 is perfect). Beside each input: the share of its
    squared norm in the task space (the row space of ``A``) and its squared
    norm against that of ``ns`` (below 1: shrunk).

    Parameters
    ----------
    postures : dict of str to tuple, default=None
        Named postures; None means ``PROTOCOL_POSTURES``.
    gains : sequence of float, default=PROTOCOL_GAINS
        Policy gains ``alpha``.
    policies : sequence of float, default=(2.0, 1.5)
        Exponents ``p`` of the Direct table.
    oracle_policies : sequence of float, default=POLICIES
        Exponents ``p`` of the step-2 table.
    seed : int, default=DEV_SEED
        Data seed.
    n_trajectories : int, default=250
        Trajectories per task space.
    out : str, default=RESULTS_DIR
        Output directory.
    n_jobs : int, default=2
        joblib workers over the configurations.

    Returns
    -------
    path : str
    """
    from joblib import Parallel, delayed

    postures = PROTOCOL_POSTURES if postures is None else postures

    def one(posture, alpha, p):
        data = make_kuka_lwr(
            n_trajectories, p=p, alpha=alpha, posture=posture, random_state=seed
        )
        train, test = split_trajectories(data, seed)
        gt, pi = data.groups[test], data.pi[test]
        ns_pred, pi_pred = direct_predictions(
            data.X[train], data.U[train], data.groups[train], data.X[test], gt
        )
        e_ns = np.mean(
            [
                nullspace_error(data.ns[test][gt == s], ns_pred[gt == s])
                for s in TASK_SPACES
            ]
        )
        ratio = float(np.sum(pi.mean(axis=0) ** 2) / np.sum(pi.var(axis=0)))
        return (
            e_ns,
            unconstrained_policy_error(pi, pi_pred),
            constrained_policy_error(pi, pi_pred, data.N[test]),
            ratio,
        )

    def step2_inputs(p):
        # The experiment's step 2 fed step 1's fit, that fit without its
        # task-space part (true N), and the true nullspace components.
        data = make_kuka_lwr(n_trajectories, p=p, alpha=ALPHA, random_state=seed)
        train, test = split_trajectories(data, seed)
        X, groups, N = data.X[train], data.groups[train], data.N[train]
        learner = make_learner(seed, ANCHORS[p])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            V = learner.nullspace.fit(X, data.U[train], groups=groups).predict(
                X, groups=groups
            )
        inputs = {
            "step 1's v": V,
            "N v": np.einsum("nij,nj->ni", N, V),
            "true ns": data.ns[train],
        }
        # How long pi's task-space part is against ns: what a tilt of v
        # towards the task space picks up in v_hat . pi.
        pi_task = data.pi[train] - data.ns[train]
        lever = np.sqrt(np.sum(pi_task**2) / np.sum(data.ns[train] ** 2))
        rows = []
        for name, Y in inputs.items():
            pi_pred = learner.policy.fit(X, Y).predict(data.X[test])
            task = Y - np.einsum("nij,nj->ni", N, Y)
            rows.append(
                (
                    name,
                    lever,
                    np.sum(task**2) / np.sum(Y**2),
                    np.sum(Y**2) / np.sum(data.ns[train] ** 2),
                    unconstrained_policy_error(data.pi[test], pi_pred),
                    constrained_policy_error(data.pi[test], pi_pred, data.N[test]),
                )
            )
        return rows

    jobs = [(name, a, p) for name in postures for a in gains for p in policies]
    start = time.perf_counter()
    results = Parallel(n_jobs=n_jobs)(
        delayed(one)(postures[n], a, p) for n, a, p in jobs
    )
    oracles = Parallel(n_jobs=n_jobs)(delayed(step2_inputs)(p) for p in oracle_policies)
    seconds = time.perf_counter() - start
    lines = [
        "# KUKA LWR: the Direct baseline under other postures and gains; what step 2 "
        "is fed",
        "",
        "Produced by `python -m paper kuka protocol`: the Direct "
        f"baseline alone (no part of our method) on make_kuka_lwr(p, alpha, posture, "
        f"random_state={seed}), test points on 10 % of the trajectories, "
        f"{seconds:.0f} s. "
        "The reproduction uses the first posture and alpha = "
        f"{ALPHA}. `mean^2/var` is `||mean pi||^2 / sum var pi` on the test points.",
        "",
        "| posture | alpha | p | Direct E_ns (mean of 4) | Direct nUPE | Direct nCPE | "
        "mean^2/var of pi |",
        "|---|---|---|---|---|---|---|",
    ]
    for (name, a, p), (e_ns, nupe, ncpe, ratio) in zip(jobs, results, strict=True):
        lines.append(
            f"| {name} | {a:g} | {p:g} | {e_ns:.3f} | {nupe:.3f} | {ncpe:.3f} | "
            f"{ratio:.2f} |"
        )
    for p in policies:
        paper_ens = np.mean([PAPER_TABLE_VI[p][s]["direct"][0] for s in TASK_SPACES])
        vii = PAPER_TABLE_VII[p]["direct"]
        lines.append(
            f"| paper | | {p:g} | {paper_ens:.3f} | {vii['nUPE'][0]:.3f} | "
            f"{vii['nCPE'][0]:.3f} | |"
        )
    lines += [
        "",
        "## Where step 2's error comes from: step 2 fed three inputs (diagnostic)",
        "",
        f"The experiment's step 2 (local linear models, sigma2 = {SIGMA2}) fitted on "
        "the "
        "training points' step-1 fit `v` (the experiment's learner and anchor), on `N "
        "v` "
        "(that fit with its task-space part removed by the true `N`), and on the true "
        "`ns`; "
        f"the reproduction's posture and alpha = {ALPHA}. `task share` is "
        "`sum ||(I - N) y||^2 / sum ||y||^2` of the input `y`, `norm` is "
        "`sum ||y||^2 / sum ||ns||^2` (below 1: shrunk), and `pi task / ns` is "
        "`sqrt(sum ||(I - N) pi||^2 / sum ||ns||^2)`, how long the part of `pi` that "
        "a tilt "
        "of `v` towards the task space picks up is against `ns`. Ground truth is used "
        "here "
        "only to diagnose; nothing is chosen with it.",
        "",
        "| p | pi task / ns | step-2 input | task share | norm | nUPE | nCPE | "
        "paper's Novel nUPE | paper's Novel nCPE |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for p, rows in zip(oracle_policies, oracles, strict=True):
        for name, lever, share, norm, nupe, ncpe in rows:
            lines.append(
                f"| {p:g} | {lever:.2f} | {name} | {share:.4f} | {norm:.3f} | "
                f"{_beside_paper(p, nupe, ncpe)} |"
            )
    path = os.path.join(out, RUN_FILES["protocol"])
    return write_markdown(path, lines)


def _beside_paper(p, nupe, ncpe):
    """Markdown cells: our nUPE and nCPE, then the paper's Novel means for ``p``."""
    vii = PAPER_TABLE_VII[p]["novel"]
    return f"{nupe:.3f} | {ncpe:.3f} | {vii['nUPE'][0]:.3f} | {vii['nCPE'][0]:.3f}"


def run_ensemble_check(
    policies=POLICIES,
    n_fits=6,
    *,
    seed=DEV_SEED,
    n_trajectories=250,
    out=RESULTS_DIR,
    n_jobs=2,
):
    """Step 2 fed one step-1 fit against several (``n_nullspace_fits``).

    On the development data of each policy, the experiment's learner with
    ``n_nullspace_fits=n_fits``: each of its step-1 fits (own basis seed) is
    given to step 2 alone, then the first ``k`` of them stacked for every
    ``k = 2 ... n_fits`` (the same as ``n_nullspace_fits=k``, whose seeds are
    the first ``k``; ``k = n_fits`` is the learner itself). Writes
    ``kuka_ensemble.md`` with nUPE and nCPE on held-out trajectories, and,
    measured with the true ``N``, how much of their task-space parts the fits
    share; ground truth only scores, it chooses nothing.

    Parameters
    ----------
    policies : sequence of float, default=POLICIES
        Exponents ``p``.
    n_fits : int, default=6
        Step-1 fits of the stacked learner.
    seed : int, default=DEV_SEED
        Data seed and the learner's seed.
    n_trajectories : int, default=250
        Trajectories per task space.
    out : str, default=RESULTS_DIR
        Output directory.
    n_jobs : int, default=2
        Workers of step 1 (over task spaces).

    Returns
    -------
    path : str
    """
    start = time.perf_counter()
    lines, shared = [], []
    for p in policies:
        data = make_kuka_lwr(n_trajectories, p=p, alpha=ALPHA, random_state=seed)
        train, test = split_trajectories(data, seed)
        X, U, groups = data.X[train], data.U[train], data.groups[train]
        learner = make_learner(seed, ANCHORS[p]).set_params(
            n_nullspace_fits=n_fits, nullspace__n_jobs=n_jobs
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            learner.fit(X, U, groups)

        def errors(pi_pred, pi=data.pi[test], N=data.N[test]):
            return (
                unconstrained_policy_error(pi, pi_pred),
                constrained_policy_error(pi, pi_pred, N),
            )

        V = [step1.predict(X, groups=groups) for step1 in learner.nullspace_fits_]
        for k, (step1, Vk) in enumerate(zip(learner.nullspace_fits_, V, strict=True)):
            single = clone(learner.policy).fit(X, Vk)
            lines.append(
                (
                    p,
                    f"fit {k + 1} alone (random_state={step1.random_state})",
                    *errors(single.predict(data.X[test])),
                )
            )
        for k in range(2, n_fits):
            stacked = clone(learner.policy).fit(
                np.concatenate([X] * k), np.concatenate(V[:k])
            )
            lines.append(
                (
                    p,
                    f"fits 1-{k} stacked (n_nullspace_fits={k})",
                    *errors(stacked.predict(data.X[test])),
                )
            )
        lines.append(
            (
                p,
                f"fits 1-{n_fits} stacked (n_nullspace_fits={n_fits})",
                *errors(learner.predict(data.X[test])),
            )
        )
        # Diagnostic (true N): how much of the fits' task-space parts they share.
        N = data.N[train]
        tasks = [Vk - np.einsum("nij,nj->ni", N, Vk) for Vk in V]
        ns2 = np.sum(data.ns[train] ** 2)
        # (0 rather than 0/0 for fits with no task-space part at all)
        cosines = [
            np.sum(a * b)
            / max(np.sqrt(np.sum(a * a) * np.sum(b * b)), np.finfo(float).tiny)
            for i, a in enumerate(tasks)
            for b in tasks[i + 1 :]
        ]
        shared.append(
            (
                p,
                [np.sum(t * t) / ns2 for t in tasks],
                np.sum(np.mean(tasks, axis=0) ** 2) / ns2,
                cosines,
            )
        )
    seconds = time.perf_counter() - start
    text = [
        "# KUKA LWR: step 2 fed one step-1 fit against several stacked",
        "",
        "Produced by `python -m paper kuka ensemble`: development data "
        f"make_kuka_lwr(p, alpha={ALPHA}, random_state={seed}), the experiment's "
        "learner "
        f"(`make_learner`, anchor `ANCHORS[p]`) with `n_nullspace_fits={n_fits}`; "
        "errors on "
        f"the held-out 10 % of the trajectories; {seconds:.0f} s. Each fit's step 1 "
        "differs "
        "only in its random_state (its k-means centres).",
        "",
        "| p | step-2 input | nUPE | nCPE | paper's Novel nUPE | paper's Novel nCPE |",
        "|---|---|---|---|---|---|",
    ]
    for p, name, nupe, ncpe in lines:
        text.append(f"| {p:g} | {name} | {_beside_paper(p, nupe, ncpe)} |")
    text += [
        "",
        "## How much of their error out of the nullspace the fits share",
        "",
        "Diagnostic with the true `N` (training samples): `T_k = v_k - N v_k` is fit "
        "k's "
        "task-space part. `task energy` is `sum ||T||^2 / sum ||ns||^2`, for each fit "
        "and "
        "for the mean of all fits; `cosine` is `sum T_i . T_j / (||T_i|| ||T_j||)` "
        "over "
        "all samples, for every pair of fits. With a common cosine `c`, the mean of k "
        "fits keeps about `c + (1 - c) / k` of one fit's energy.",
        "",
        "| p | task energy, fits: min | max | task energy, mean of the fits | "
        "cosine: min | mean | max |",
        "|---|---|---|---|---|---|---|",
    ]
    for p, energies, mean_energy, cosines in shared:
        text.append(
            f"| {p:g} | {min(energies):.2e} | {max(energies):.2e} | {mean_energy:.2e} "
            "| "
            f"{min(cosines):.2f} | {np.mean(cosines):.2f} | {max(cosines):.2f} |"
        )
    path = os.path.join(out, RUN_FILES["ensemble"])
    return write_markdown(path, text)


def compare_runs(base=None, other=None, out=None):
    """Two reproduction runs side by side on the trial seeds they share.

    Writes ``comparison.md`` into ``out``: per policy, mean ± s.d. of the
    two-step learner's nUPE and nCPE in each run (e.g. one step-1 fit against
    ``--nullspace-fits 3``), over the seeds both runs have, with Direct's
    (the same data, so the same in both) and the paper's beside them.

    Parameters
    ----------
    base, other : str, default=None
        ``kuka_trials.csv`` files of the two runs; ``None`` means those of
        ``paper/results`` and ``paper/results/kuka_nullspace_fits3``.
    out : str, default=None
        Output directory; ``None`` means ``paper/results/kuka_nullspace_fits3``.

    Returns
    -------
    path : str
    """
    import pandas as pd

    fits3 = os.path.join(RESULTS_DIR, "kuka_nullspace_fits3")
    base = os.path.join(RESULTS_DIR, "kuka_trials.csv") if base is None else base
    other = os.path.join(fits3, "kuka_trials.csv") if other is None else other
    out = fits3 if out is None else out

    runs = {"base": pd.read_csv(base), "other": pd.read_csv(other)}
    shared = np.intersect1d(runs["base"].seed, runs["other"].seed)
    lines = [
        "# KUKA LWR: two reproduction runs on their shared trial seeds",
        "",
        f"Produced by `python -m paper kuka compare`: `{shown_path(base)}` (base) "
        f"against `{shown_path(other)}` (other) on the {len(shared)} trial seeds both "
        "have.",
        "",
        "| p | trials | nUPE base | nUPE other | nCPE base | nCPE other | nCPE Direct "
        "| "
        "nCPE paper |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for p in sorted(runs["base"].p.unique(), reverse=True):
        sel = {k: d[(d.p == p) & d.seed.isin(shared)] for k, d in runs.items()}
        novel = {k: d[d.method == "novel"] for k, d in sel.items()}
        direct = sel["base"][sel["base"].method == "direct"]
        paper = PAPER_TABLE_VII[p]["novel"]["nCPE"]
        lines.append(
            f"| {p:g} | {len(novel['other'])} | "
            f"{mean_sd(novel['base'].nUPE, '{:.3f}')} | "
            f"{mean_sd(novel['other'].nUPE, '{:.3f}')} | "
            f"{mean_sd(novel['base'].nCPE, '{:.3f}')} | "
            f"{mean_sd(novel['other'].nCPE, '{:.3f}')} | {direct.nCPE.mean():.3f} | "
            f"{paper_cell(paper, '{:.3f}')} |"
        )
    return write_markdown(os.path.join(out, RUN_FILES["compare"]), lines)
