"""The paper's planar 3-link arm experiment (section IV-B): Tables III-V, Fig. 5.

In each of ``n_trials`` trials a data set is drawn with
:func:`make_planar_arm` (task spaces ``xy``, ``x_theta``, ``y_theta``; 40
trajectories x 40 steps each at 50 Hz, the policy ``pi = q0 - q``). A random
10 % of the points is held out; on the other 90 % we fit

- Novel (ours): the two-step learner with the paper's parametric model, 100
  Gaussian RBFs with k-means centres and widths from the mean distance
  between centres (the :class:`RBFFeatures` defaults), in step 1 (per task
  space) and in step 2;
- Novel (36 RBFs per task space): the same, but step 1 with
  ``RBFFeatures(36)``, our default. Our step-1 robustness benchmark
  (``benchmarks/results/step1_robustness.md``) found 36 RBFs per group
  converge faster and drift less on this plant; the row shows what that
  costs or gains here. Nothing is chosen by test ground truth;
- Direct: ridge regression of ``u`` on the same 100 RBFs (paper eq. 4).

and score the held-out points:

- Table III, per task space: E_ns (step-1 prediction vs the true nullspace
  component; for Direct its prediction of ``u``, as in the paper) and E1;
- Table IV: nUPE and nCPE of the learnt policy, and (not in the paper) on
  10 % of the trajectories held out whole, every method refitted without
  them;
- Table V: nCPE under task spaces absent from the training data (``x``,
  ``y``, ``theta``): for each, a fresh data set
  ``make_planar_arm(task_spaces=(space,), random_state=seed)`` with the same
  policy supplies states and the true projections of the unseen constraint.

Fig. 5 rolls out the policies of the first trial with
:func:`sklearn_nullspace.control.rollout`: the seen task ``xy`` to (1.5, 1)
and the unseen task ``theta`` to 45 degrees, from q = (90, 45, -20) degrees
for 200 steps, under the true policy, ours and Direct. The figure draws the
paper's settings with step 2's ridge chosen by held-out task spaces (no
ground truth); the Fig. 5 table lists every variant.

Run it with ``python -m paper reproduce planar``.
"""

import os
import time
import warnings

import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.linear_model import Ridge
from sklearn.model_selection import GroupShuffleSplit, train_test_split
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
from sklearn_nullspace.control import rollout
from sklearn_nullspace.datasets import PlanarArm, make_planar_arm
from sklearn_nullspace.metrics import (
    constrained_policy_error,
    nullspace_error,
    projection_error,
    unconstrained_policy_error,
)

__all__ = [
    "PAPER_TABLE_III",
    "PAPER_TABLE_IV",
    "PAPER_TABLE_V",
    "SEEN_TASK_SPACES",
    "UNSEEN_TASK_SPACES",
    "evaluate_trial",
    "make_cv_policy",
    "make_direct",
    "make_learner",
    "plot_fig5",
    "run",
    "run_fig5",
    "run_tables",
    "write_tables",
]

#: The files :func:`run` writes into its output folder.
OUTPUTS = {
    "trials_csv": "planar_trials.csv",
    "tables_md": "planar_tables.md",
    "fig5_csv": "planar_fig5.csv",
    "fig5_png": "planar_fig5.png",
}

SEEN_TASK_SPACES = ("xy", "x_theta", "y_theta")
UNSEEN_TASK_SPACES = ("x", "y", "theta")
SPACE_NAMES = {
    "xy": "x, y",
    "x_theta": "x, theta",
    "y_theta": "y, theta",
    "x": "x",
    "y": "y",
    "theta": "theta",
}
METHOD_NAMES = {
    "direct": "Direct",
    "novel": "Novel (ours, paper's settings)",
    "novel_cv": "Novel (paper's settings), step-2 ridge by task-space CV",
    "novel_36": "Novel (36 RBFs per task space)",
    "novel_36_cv": "Novel (36 RBFs), step-2 ridge by task-space CV",
}
NOVEL_VARIANTS = ("novel", "novel_36")
N_RBF = 100  # the paper's 100 k-means RBFs
N_RBF_36 = 36  # our step-1 default (benchmarks/results/step1_robustness.md)

# Towell, Howard & Vijayakumar, IROS 2010, Table III (step 1; mean ± s.d. over
# 50 trials for each of the 3 constraints), copied from the paper.
PAPER_TABLE_III = {
    "xy": {
        "direct": {"E_ns": (33.93435, 4.70679), "E1": (2.0504, 0.5077)},
        "novel": {"E_ns": (0.00037, 0.00136), "E1": (7.3647e-12, 1.2412e-11)},
    },
    "x_theta": {
        "direct": {"E_ns": (17.84229, 3.36997), "E1": (0.4301, 0.1635)},
        "novel": {"E_ns": (0.00010, 0.00020), "E1": (2.1258e-10, 5.7595e-10)},
    },
    "y_theta": {
        "direct": {"E_ns": (28.69063, 3.44916), "E1": (0.7642, 0.2130)},
        "novel": {"E_ns": (0.00118, 0.00133), "E1": (3.0107e-9, 3.1828e-9)},
    },
}

# Same paper, Table IV (both steps; mean ± s.d. over 50 trials).
PAPER_TABLE_IV = {
    "direct": {"nUPE": (20.85327, 4.81346), "nCPE": (0.31210, 0.06641)},
    "novel": {"nUPE": (0.36199, 0.84707), "nCPE": (0.00017, 0.00025)},
}

# Same paper, Table V (nCPE under unseen task constraints; mean ± s.d. over
# 50 trials).
PAPER_TABLE_V = {
    "x": {"direct": (12.62812, 3.55790), "novel": (0.13917, 0.39708)},
    "y": {"direct": (6.87882, 4.22021), "novel": (0.15620, 0.32314)},
    "theta": {"direct": (10.19341, 3.46767), "novel": (0.12200, 0.33360)},
}

# Fig. 5 (paper section IV-B): start posture, targets, length.
FIG5_START_DEG = (90.0, 45.0, -20.0)
FIG5_TASKS = (
    # (panels, task space, target in the task space's units, label)
    ("a/b", "xy", (1.5, 1.0), "seen task r = (x, y), r* = (1.5, 1)"),
    ("c/d", "theta", (np.deg2rad(45.0),), "unseen task r = theta, r* = 45 deg"),
)
FIG5_STEPS = 200
FIG5_METHODS = {
    "true": ("True policy", "black"),
    "novel": ("Novel (ours)", "red"),
    "direct": ("Direct", "blue"),
}
# The two-step variant drawn as ours, the first one fitted.
FIG5_OURS = ("novel_cv", "novel", "novel_36_cv", "novel_36")


def make_learner(seed, step1_rbfs=N_RBF, policy_rbfs=N_RBF):
    """The two-step learner of the planar experiment.

    Parameters
    ----------
    seed : int
        Seeds the step-1 restarts and the k-means of both bases.
    step1_rbfs : int, default=100
        RBFs per task space in step 1 (the paper: 100).
    policy_rbfs : int, default=100
        RBFs of the policy (step 2; the paper: 100).

    Returns
    -------
    learner : TwoStepNullspaceLearner
    """
    return TwoStepNullspaceLearner(
        NullspaceComponentRegressor(
            RBFFeatures(step1_rbfs), n_jobs=1, random_state=seed
        ),
        ConstraintConsistentPolicy(RBFFeatures(policy_rbfs), random_state=seed),
        # The paper's step 2: every component alike (paper/README.md).
        component_weights="uniform",
    )


def make_direct(seed, n_rbf=N_RBF):
    """The direct baseline (paper eq. 4): ridge regression of ``u`` on the RBFs.

    With the same seed and training states its k-means centres are those of
    the learner's step 2 (the paper trains "the same parametric model").
    """
    return make_pipeline(RBFFeatures(n_rbf, random_state=seed), Ridge(alpha=1e-8))


def _space_metrics(row, ns_true, U, ns_pred, groups):
    for space in SEEN_TASK_SPACES:
        m = groups == space
        if m.any():
            row[f"E_ns_{space}"] = nullspace_error(ns_true[m], ns_pred[m])
            row[f"E1_{space}"] = projection_error(U[m], ns_pred[m])


def _unseen_metrics(row, model, unseen):
    for space, data in unseen.items():
        row[f"nCPE_{space}"] = constrained_policy_error(
            data.pi, model.predict(data.X), data.N
        )


def make_cv_policy(seed, n_rbf=N_RBF):
    """Step 2 with its relative ridge chosen by holding out each task space.

    The library's default step 2, on the paper's ``n_rbf`` RBFs; the CV rows
    fit it on a variant's step-1 components.
    """
    return ConstraintConsistentPolicyCV(RBFFeatures(n_rbf), random_state=seed)


def _fit_methods(X, U, groups, seed, n_rbf, variants):
    """Fit Direct and every two-step variant with its CV twin.

    Returns
    -------
    fitted : dict
        method -> (fitted model, fit seconds); a CV row's seconds include its
        variant's step 1, whose fit it reuses.
    """
    start = time.perf_counter()
    direct = make_direct(seed, n_rbf).fit(X, U)
    fitted = {"direct": (direct, time.perf_counter() - start)}
    for variant in variants:
        step1_rbfs = {"novel": n_rbf, "novel_36": N_RBF_36}[variant]
        with warnings.catch_warnings():
            # Recorded in the converged_* columns instead.
            warnings.simplefilter("ignore", ConvergenceWarning)
            start = time.perf_counter()
            learner = make_learner(seed, step1_rbfs, n_rbf).fit(X, U, groups)
            seconds = time.perf_counter() - start
        fitted[variant] = (learner, seconds)
        start = time.perf_counter()
        V = learner.nullspace_.predict(X, groups)
        policy = make_cv_policy(seed, n_rbf).fit(X, V, groups)
        fitted[f"{variant}_cv"] = (policy, seconds + time.perf_counter() - start)
    return fitted


def evaluate_trial(
    seed,
    *,
    n_rbf=N_RBF,
    variants=NOVEL_VARIANTS,
    n_trajectories=40,
    n_steps=40,
    return_models=False,
):
    """One trial: draw the data, split, fit every method, score the test points.

    The methods are fitted twice: on the paper's split (a random 10 % of the
    points held out), which all tables score, and on a split that holds out
    10 % of the trajectories whole (``GroupShuffleSplit``), which the
    ``nUPE_traj`` and ``nCPE_traj`` columns score: the policy on motions it
    has not seen, as a user meets it.

    Parameters
    ----------
    seed : int
        Seeds the data, the splits, the unseen-task data and the learners.
    n_rbf : int, default=100
        RBFs of Direct, of step 2, and of step 1 of ``"novel"``.
    variants : sequence of {"novel", "novel_36"}, default=("novel", "novel_36")
        Two-step variants to fit: ``"novel"`` with ``n_rbf`` RBFs per task
        space in step 1, ``"novel_36"`` with 36.
    n_trajectories, n_steps : int, default=40
        Trajectories per task space and samples per trajectory.
    return_models : bool, default=False
        Also return the fitted models (for Fig. 5).

    Returns
    -------
    rows : list of dict
        One row per method (``"direct"``, the variants and their ``"_cv"``
        twins) with per task space ``E_ns_*`` and ``E1_*`` (test points),
        ``nUPE`` and ``nCPE`` (test points), ``nUPE_traj`` and ``nCPE_traj``
        (held-out trajectories), ``nCPE_x``, ``nCPE_y``, ``nCPE_theta``
        (unseen task spaces), ``fit_seconds``, and for the two-step rows per
        task space the training E1 (``train_E1_*``), LM iterations
        (``n_iter_*``) and convergence (``converged_*``), the step-2 ridge
        ``alpha`` (absolute for the GCV rows, relative for the CV rows).
    models : dict
        Only with ``return_models=True``: method -> fitted estimator (paper
        split), and ``"true"`` -> the true policy.
    """
    kw = dict(n_trajectories=n_trajectories, n_steps=n_steps, random_state=seed)
    data = make_planar_arm(**kw)
    # Same seed: the same policy; the constraint is what is new.
    unseen = {s: make_planar_arm(task_spaces=(s,), **kw) for s in UNSEEN_TASK_SPACES}
    train, test = train_test_split(
        np.arange(len(data.X)), test_size=0.1, random_state=seed
    )
    X, U, groups = data.X[train], data.U[train], data.groups[train]
    Xt, Ut, gt = data.X[test], data.U[test], data.groups[test]
    ns_t, pi_t, N_t = data.ns[test], data.pi[test], data.N[test]
    base = {"seed": seed, "n_rbf": n_rbf}
    models = {"true": data.policy}
    fitted = _fit_methods(X, U, groups, seed, n_rbf, variants)
    by_trajectory = _held_out_trajectory_scores(data, seed, n_rbf, variants)

    rows = []
    for method, (model, seconds) in fitted.items():
        models[method] = model
        two_step = method in variants
        pred = model.predict(Xt)
        row = dict(base, method=method, step1_rbfs=np.nan)
        if method != "direct":
            row["step1_rbfs"] = {"novel": n_rbf, "novel_36": N_RBF_36}[
                method.removesuffix("_cv")
            ]
        # Table III: step 1's prediction; Direct's is its prediction of u
        # (as in the paper), and a CV row shares its variant's step 1.
        step1 = fitted[method.removesuffix("_cv")][0]
        ns_pred = pred if method == "direct" else step1.predict_nullspace(Xt, gt)
        _space_metrics(row, ns_t, Ut, ns_pred, gt)
        row.update(
            nUPE=unconstrained_policy_error(pi_t, pred),
            nCPE=constrained_policy_error(pi_t, pred, N_t),
            **by_trajectory[method],
        )
        _unseen_metrics(row, model, unseen)
        if method == "direct":
            alpha = 1e-8
        elif two_step:
            alpha = float(np.mean(model.policy_.alpha_))
        else:
            alpha = model.alpha_
        row.update(alpha=alpha, fit_seconds=seconds)
        if method != "direct":
            nullspace = step1.nullspace_
            for g, e, it, ok in zip(
                nullspace.groups_,
                nullspace.training_error_,
                nullspace.n_iter_,
                nullspace.converged_,
                strict=True,
            ):
                row.update(
                    {
                        f"train_E1_{g}": float(e),
                        f"n_iter_{g}": int(it),
                        f"converged_{g}": bool(ok),
                    }
                )
        rows.append(row)
    if return_models:
        return rows, models
    return rows


def _held_out_trajectory_scores(data, seed, n_rbf, variants):
    """nUPE and nCPE of every method fitted without 10 % of the trajectories."""
    split = GroupShuffleSplit(n_splits=1, test_size=0.1, random_state=seed)
    train, test = next(split.split(data.X, groups=data.trajectory))
    fitted = _fit_methods(
        data.X[train], data.U[train], data.groups[train], seed, n_rbf, variants
    )
    pi_t, N_t = data.pi[test], data.N[test]
    scores = {}
    for method, (model, _) in fitted.items():
        pred = model.predict(data.X[test])
        scores[method] = dict(
            nUPE_traj=unconstrained_policy_error(pi_t, pred),
            nCPE_traj=constrained_policy_error(pi_t, pred, N_t),
        )
    return scores


def run_tables(
    n_trials=50,
    *,
    n_jobs=2,
    master_seed=0,
    n_rbf=N_RBF,
    variants=NOVEL_VARIANTS,
    progress=True,
):
    """Tables III-V: ``n_trials`` trials.

    Parameters
    ----------
    n_trials : int, default=50
        Trials (the paper: 50).
    n_jobs : int, default=2
        joblib workers over trials.
    master_seed : int, default=0
        The seed all trial seeds are drawn from.
    n_rbf : int, default=100
        RBFs of Direct, step 2 and step 1 of ``"novel"``.
    variants : sequence of str, default=("novel", "novel_36")
        Two-step variants, see :func:`evaluate_trial`.
    progress : bool, default=True
        Show a progress bar.

    Returns
    -------
    rows : list of dict
        :func:`evaluate_trial` rows with ``trial`` added.
    models : dict
        The fitted models of the first trial (for Fig. 5).
    """
    seeds = trial_seeds(master_seed, n_trials, stream=0)
    # Only the first trial ships its fitted models back: they drive Fig. 5.
    tasks = [
        {
            "seed": s,
            "n_rbf": n_rbf,
            "variants": tuple(variants),
            "return_models": i == 0,
        }
        for i, s in enumerate(seeds)
    ]
    results = run_parallel(
        evaluate_trial, tasks, n_jobs=n_jobs, desc="planar tables", progress=progress
    )
    rows, models = [], results[0][1]
    for k, res in enumerate(results):
        for row in res[0] if k == 0 else res:
            rows.append(dict(trial=k, **row))
    return rows, models


def run_fig5(models, *, n_steps=FIG5_STEPS):
    """Fig. 5 rollouts: seen task ``xy`` and unseen task ``theta``.

    Parameters
    ----------
    models : dict
        ``"true"`` (the true policy), ``"direct"`` and at least one two-step
        variant, fitted (from :func:`run_tables`). ``"novel"`` is drawn as
        ours, or the first other variant when it is absent.
    n_steps : int, default=200
        Steps per rollout (the paper: 200).

    Returns
    -------
    runs : dict
        ``(task_space, method) -> rollout`` Bunch, methods ``"true"``, ours
        and ``"direct"`` (plus any other variant in ``models``).
    rows : list of dict
        Per task and method: the final joint angles (degrees), the final
        task error, and the RMS and final joint-angle difference to the
        true-policy rollout (degrees).
    """
    plant = PlanarArm()  # the default arm of make_planar_arm
    q0 = np.deg2rad(FIG5_START_DEG)
    runs, rows = {}, []
    methods = ["true", "direct"] + [
        m for v in NOVEL_VARIANTS for m in (v, f"{v}_cv") if m in models
    ]
    for panels, space, target, label in FIG5_TASKS:
        for method in methods:
            run = rollout(
                models[method], plant, space, np.asarray(target), q0, n_steps=n_steps
            )
            runs[(space, method)] = run
        ref = np.rad2deg(runs[(space, "true")].X)
        for method in methods:
            run = runs[(space, method)]
            q = np.rad2deg(run.X)
            task_err = run.R[-1] - np.asarray(target)
            rows.append(
                {
                    "panels": panels,
                    "task_space": space,
                    "task": label,
                    "method": method,
                    "n_steps": n_steps,
                    "final_q1_deg": q[-1, 0],
                    "final_q2_deg": q[-1, 1],
                    "final_q3_deg": q[-1, 2],
                    "final_task_error": float(np.linalg.norm(task_err)),
                    "rms_joint_diff_to_true_deg": float(
                        np.sqrt(np.mean((q - ref) ** 2))
                    ),
                    "final_joint_diff_to_true_deg": float(
                        np.linalg.norm(q[-1] - ref[-1])
                    ),
                }
            )
    return runs, rows


def _pose_steps(n_steps):
    """Steps whose arm poses are drawn (and marked on the joint profiles)."""
    return sorted({0, n_steps // 8, n_steps // 4, n_steps // 2, n_steps})


def plot_fig5(runs, path):
    """Fig. 5: arm pictures and joint-angle trajectories of the rollouts.

    Parameters
    ----------
    runs : dict
        Output of :func:`run_fig5`.
    path : str
        PNG file to write.

    Returns
    -------
    path : str
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # Ours is the paper's settings with step 2's ridge chosen by held-out task
    # spaces (no ground truth); the default-ridge policies are in the table.
    ours = next(m for m in FIG5_OURS if any(k[1] == m for k in runs))
    methods = {
        "true": FIG5_METHODS["true"],
        ours: (METHOD_NAMES[ours], FIG5_METHODS["novel"][1]),
        "direct": FIG5_METHODS["direct"],
    }
    fig, axes = plt.subplots(
        2, 2, figsize=(11, 9), gridspec_kw={"width_ratios": [1, 1.3]}
    )
    joint_styles = ("-", "--", ":")
    for row, (panels, space, target, label) in enumerate(FIG5_TASKS):
        ax_arm, ax_q = axes[row]
        n_steps = len(runs[(space, "true")].X) - 1
        steps = _pose_steps(n_steps)
        # The joint axis covers the rollouts that stay within +-360 deg; one
        # that does not (Direct off its data can spin the joints by thousands
        # of degrees) is clipped and its final angles written out.
        shown = [np.rad2deg(runs[(space, m)].X) for m in methods]
        shown = np.concatenate(
            [q for q in shown if np.abs(q).max() <= 360] or shown[:2]
        )
        lo, hi = shown.min(), shown.max()
        lo, hi = lo - 0.15 * (hi - lo) - 5, hi + 0.15 * (hi - lo) + 5
        notes = []
        for method, (name, colour) in methods.items():
            run = runs[(space, method)]
            q = np.rad2deg(run.X)
            pts = run.plant.joint_positions(run.X[steps])
            for j, p in enumerate(pts):
                last = j == len(steps) - 1
                ax_arm.plot(
                    p[:, 0],
                    p[:, 1],
                    "-o",
                    color=colour,
                    ms=3,
                    lw=2.0 if last else 1.0,
                    alpha=1.0 if last else 0.25,
                    label=name if last else None,
                )
            # Tip path while the joints stay in range (a spinning arm's path is
            # a scribble).
            inside = np.all((q >= lo) & (q <= hi), axis=1)
            n_in = len(q) if inside.all() else int(np.argmin(inside))
            tip = run.plant.joint_positions(run.X[: max(n_in, 1)])[:, -1]
            ax_arm.plot(tip[:, 0], tip[:, 1], color=colour, lw=0.8, alpha=0.6)
            if n_in < len(q):
                notes.append(
                    f"{name} leaves the range at t = {run.time[n_in]:.2f} s; "
                    "final q = (" + ", ".join(f"{v:.0f}" for v in q[-1]) + ") deg"
                )
            for k in range(3):
                ax_q.plot(
                    run.time,
                    q[:, k],
                    joint_styles[k],
                    color=colour,
                    lw=1.2,
                    label=name if k == 0 else None,
                )
                ax_q.plot(run.time[steps], q[steps, k], "s", color=colour, ms=4)
        ax_q.set_ylim(lo, hi)
        for i, note in enumerate(notes):
            ax_q.text(
                0.02,
                0.03 + 0.06 * i,
                note,
                transform=ax_q.transAxes,
                fontsize=7,
                color="blue" if "Direct" in note else "black",
            )
        if space == "xy":
            ax_arm.plot(*target, "x", color="green", ms=10, mew=2, label="target")
        else:
            # Direction of the target orientation, drawn from the origin.
            ax_arm.plot(
                [0, 0.6 * np.cos(target[0])],
                [0, 0.6 * np.sin(target[0])],
                color="green",
                lw=2,
                label="target orientation",
            )
        ax_arm.set_aspect("equal")
        ax_arm.grid(alpha=0.3)
        ax_arm.set_xlabel("x (m)")
        ax_arm.set_ylabel("y (m)")
        ax_arm.set_title(f"({panels[0]}) {label}", fontsize=9)
        ax_arm.legend(fontsize=7, loc="lower left")
        ax_q.set_xlabel("time (s)")
        ax_q.set_ylabel("joint angle (deg)")
        ax_q.set_title(
            f"({panels[2]}) joint angles (solid q1, dashed q2, dotted q3; "
            "squares: drawn poses)",
            fontsize=9,
        )
        ax_q.grid(alpha=0.3)
        ax_q.legend(fontsize=7, loc="best")
    fig.suptitle(
        "Planar 3-link arm, policies of trial 0: true (black), ours (red), "
        "direct (blue); start q = (90, 45, -20) deg",
        fontsize=10,
    )
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
    return path


def _values(rows, method, key):
    return np.array([r[key] for r in rows if r["method"] == method], dtype=float)


def _cells(rows):
    """Every (table, what, method, key, paper pair) compared with the paper."""
    methods = [m for m in METHOD_NAMES if any(r["method"] == m for r in rows)]
    out = []
    for space in SEEN_TASK_SPACES:
        for method in methods:
            ref = "direct" if method == "direct" else "novel"
            for metric in ("E_ns", "E1"):
                out.append(
                    (
                        "III",
                        SPACE_NAMES[space],
                        method,
                        f"{metric}_{space}",
                        PAPER_TABLE_III[space][ref][metric],
                    )
                )
    for method in methods:
        ref = "direct" if method == "direct" else "novel"
        for metric in ("nUPE", "nCPE"):
            out.append(("IV", "", method, metric, PAPER_TABLE_IV[ref][metric]))
    for space in UNSEEN_TASK_SPACES:
        for method in methods:
            ref = "direct" if method == "direct" else "novel"
            out.append(
                (
                    "V",
                    SPACE_NAMES[space],
                    method,
                    f"nCPE_{space}",
                    PAPER_TABLE_V[space][ref],
                )
            )
    return out


def _worse_cells(rows):
    """Cells where our mean or s.d. exceeds the paper's, Novel with a diagnosis."""
    found = []
    for table, where, method, key, (pm, ps) in _cells(rows):
        vals = _values(rows, method, key)
        m, s = vals.mean(), vals.std(ddof=1) if len(vals) > 1 else 0.0
        what = []
        if m > pm:
            what.append(f"mean {m:.3g} > {pm:.3g}")
        if s > ps:
            what.append(f"s.d. {s:.3g} > {ps:.3g}")
        if not what:
            continue
        head = (
            f"Table {table}, {where + ', ' if where else ''}{METHOD_NAMES[method]}, "
            f"{key}: " + "; ".join(what)
        )
        if method == "direct":
            # A larger baseline error than the paper's is not a failure of ours.
            found.append(head + " (baseline)")
        else:
            found.append(head + ". " + _diagnose(rows, method, key, vals))
    return found


def _diagnose(rows, method, key, vals):
    """Numbers that locate a bad cell: median, outlier trials, convergence."""
    sel = [r for r in rows if r["method"] == method]
    med = np.median(vals)
    order = np.argsort(vals)[::-1]
    worst = ", ".join(f"trial {sel[i]['trial']}: {vals[i]:.3g}" for i in order[:3])
    n_out = int(np.sum(vals > 10 * med))
    keep = order[max(1, len(vals) // 10) :]  # without the worst 10 %
    text = (
        f"Median {med:.3g}; worst {worst}; {n_out} of {len(vals)} trials above "
        f"10x the median; mean without the worst 10 % of trials "
        f"{vals[keep].mean():.3g}."
    )
    space = next((s for s in SEEN_TASK_SPACES if key.endswith("_" + s)), None)
    if space is not None and f"converged_{space}" in sel[0]:
        conv = np.array([bool(r[f"converged_{space}"]) for r in sel])
        iters = np.array([r[f"n_iter_{space}"] for r in sel])
        text += (
            f" Step-1 LM on {space} stopped at its iteration limit in "
            f"{int((~conv).sum())} of {len(conv)} trials (median iterations "
            f"{np.median(iters):.0f})"
        )
        if conv.any() and (~conv).any():
            text += (
                f"; mean {key} {vals[conv].mean():.3g} where it converged, "
                f"{vals[~conv].mean():.3g} where it did not"
            )
        text += (
            f". Training E1 median "
            f"{np.median([r[f'train_E1_{space}'] for r in sel]):.3g}."
        )
    elif space is None:
        ens = np.array([[r[f"E_ns_{s}"] for s in SEEN_TASK_SPACES] for r in sel])
        worst_ens = ens.max(axis=1)
        # Rank correlation with the worst step-1 error of the trial: is it step 1?
        rho = _spearman(vals, worst_ens)
        text += (
            f" Spearman rank correlation with the trial's worst step-1 E_ns: "
            f"{rho:.2f}; per task space median E_ns "
            + ", ".join(
                f"{s} {np.median(ens[:, i]):.2g}"
                for i, s in enumerate(SEEN_TASK_SPACES)
            )
            + "."
        )
        if key != "nUPE":
            rho_u = _spearman(vals, np.array([r["nUPE"] for r in sel]))
            text += f" Rank correlation with nUPE: {rho_u:.2f}."
    return text


def _spearman(a, b):
    """Spearman's rank correlation (no ties expected for continuous errors)."""
    if len(a) < 3:
        return np.nan
    ra, rb = np.argsort(np.argsort(a)), np.argsort(np.argsort(b))
    return float(np.corrcoef(ra, rb)[0, 1])


def write_tables(rows, path, *, fig_rows=None, wall_seconds=None, n_trials=None):
    """Write Tables III-V (ours beside the paper's) and the Fig. 5 numbers as markdown.

    Parameters
    ----------
    rows : list of dict
        Rows of :func:`run_tables`.
    path : str
        Markdown file to write.
    fig_rows : list of dict, default=None
        Rows of :func:`run_fig5`, summarised when given.
    wall_seconds : float, default=None
        Wall time of the run, reported in the notes.
    n_trials : int, default=None
        Number of trials, reported in the heading.

    Returns
    -------
    path : str
    """
    methods = [m for m in METHOD_NAMES if any(r["method"] == m for r in rows)]
    n_trials = n_trials or len({r["seed"] for r in rows})
    n_rbf = int(rows[0]["n_rbf"])
    lines = [
        "# Planar 3-link arm (paper section IV-B): Tables III, IV, V and Fig. 5",
        "",
        f"Produced by `python -m paper reproduce planar` ({n_trials} trials; "
        "test errors on a random 10 % of the points of each trial, Table V on fresh "
        "data under the unseen constraint). Ours: mean ± s.d. and median; the paper's: "
        "mean ± s.d. The paper's Novel values are printed beside both of our two-step "
        "variants.",
        "",
        "## Table III: step 1, normalised error in the nullspace component",
        "",
        f"Mean ± s.d. over {n_trials} trials per task space (test points of that task "
        "space).",
        "",
        "| Task space | Method | E_ns (ours) | E_ns median | E_ns (paper) "
        "| E1 (ours) | E1 median | E1 (paper) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for space in SEEN_TASK_SPACES:
        for method in methods:
            ens, e1 = (
                _values(rows, method, f"E_ns_{space}"),
                _values(rows, method, f"E1_{space}"),
            )
            paper = PAPER_TABLE_III[space]["direct" if method == "direct" else "novel"]
            lines.append(
                f"| {SPACE_NAMES[space]} | {METHOD_NAMES[method]} | {mean_sd(ens)} "
                f"| {np.median(ens):.2e} | {paper_cell(paper['E_ns'])} | {mean_sd(e1)} "
                f"| {np.median(e1):.2e} | {paper_cell(paper['E1'])} |"
            )
    lines += [
        "",
        "## Table IV: both steps, normalised error in the policy",
        "",
        f"Mean ± s.d. over {n_trials} trials.",
        "",
        "| Method | nUPE (ours) | nUPE median | nUPE (paper) "
        "| nCPE (ours) | nCPE median | nCPE (paper) |",
        "|---|---|---|---|---|---|---|",
    ]
    for method in methods:
        up, cp = _values(rows, method, "nUPE"), _values(rows, method, "nCPE")
        paper = PAPER_TABLE_IV["direct" if method == "direct" else "novel"]
        lines.append(
            f"| {METHOD_NAMES[method]} | {mean_sd(up)} | {np.median(up):.2e} "
            f"| {paper_cell(paper['nUPE'])} | {mean_sd(cp)} | {np.median(cp):.2e} "
            f"| {paper_cell(paper['nCPE'])} |"
        )
    lines += [
        "",
        "## Table IV on held-out trajectories (not in the paper)",
        "",
        f"Mean ± s.d. over {n_trials} trials: every method fitted again without "
        "10 % of the trajectories (`GroupShuffleSplit` over trajectories, seeded "
        "by the trial) and scored on them; the paper's split (Table IV) tests "
        "on points of the training trajectories. Its median is repeated for "
        "comparison.",
        "",
        "| Method | nUPE | nUPE median | Table IV's median "
        "| nCPE | nCPE median | Table IV's median |",
        "|---|---|---|---|---|---|---|",
    ]
    for method in methods:
        up, cp = _values(rows, method, "nUPE_traj"), _values(rows, method, "nCPE_traj")
        up4, cp4 = _values(rows, method, "nUPE"), _values(rows, method, "nCPE")
        lines.append(
            f"| {METHOD_NAMES[method]} | {mean_sd(up)} | {np.median(up):.2e} "
            f"| {np.median(up4):.2e} | {mean_sd(cp)} | {np.median(cp):.2e} "
            f"| {np.median(cp4):.2e} |"
        )
    lines += [
        "",
        "## Table V: nCPE under unseen task constraints",
        "",
        f"Mean ± s.d. over {n_trials} trials; all points of a fresh "
        "`make_planar_arm(task_spaces=(space,), random_state=seed)` data set.",
        "",
        "| Constraint | Method | nCPE (ours) | nCPE median | nCPE (paper) |",
        "|---|---|---|---|---|",
    ]
    for space in UNSEEN_TASK_SPACES:
        for method in methods:
            v = _values(rows, method, f"nCPE_{space}")
            paper = PAPER_TABLE_V[space]["direct" if method == "direct" else "novel"]
            lines.append(
                f"| {SPACE_NAMES[space]} | {METHOD_NAMES[method]} | {mean_sd(v)} "
                f"| {np.median(v):.2e} | {paper_cell(paper)} |"
            )
    if fig_rows:
        fig_steps = fig_rows[0]["n_steps"]
        lines += [
            "",
            "## Fig. 5: rollouts with the policies of trial 0 (`planar_fig5.png`)",
            "",
            f"Start q = {FIG5_START_DEG} deg, {fig_steps} steps at 50 Hz "
            "(`control.rollout`, task gain 1). Joint-angle difference to the rollout "
            "under the true policy: RMS over steps and joints, and the norm at the "
            "end.",
            "",
            "| Panels | Task | Method | final q (deg) | final task error "
            "| RMS joint diff to true (deg) | final joint diff to true (deg) |",
            "|---|---|---|---|---|---|---|",
        ]
        names = {"true": "True policy", **METHOD_NAMES}
        for r in fig_rows:
            q = ", ".join(f"{r[f'final_q{k}_deg']:.1f}" for k in (1, 2, 3))
            lines.append(
                f"| {r['panels']} | {r['task']} | {names[r['method']]} | ({q}) "
                f"| {r['final_task_error']:.1e} | "
                f"{r['rms_joint_diff_to_true_deg']:.2f} "
                f"| {r['final_joint_diff_to_true_deg']:.2f} |"
            )
    lines += ["", "## Cells where ours is worse than the paper (mean or s.d.)", ""]
    lines += [f"- {c}" for c in _worse_cells(rows)] or ["- none"]
    lines += ["", "## Step-1 convergence (two-step rows)", ""]
    for method in methods:
        if method == "direct":
            continue
        sel = [r for r in rows if r["method"] == method]
        parts = []
        for space in SEEN_TASK_SPACES:
            stopped = sum(not bool(r[f"converged_{space}"]) for r in sel)
            iters = np.median([r[f"n_iter_{space}"] for r in sel])
            parts.append(
                f"{space}: {stopped}/{len(sel)} stopped at the iteration limit "
                f"(median {iters:.0f} iterations)"
            )
        secs = np.median([r["fit_seconds"] for r in sel])
        lines.append(
            f"- {METHOD_NAMES[method]}: "
            + "; ".join(parts)
            + f"; median fit time {secs:.1f} s."
        )
    learner = make_learner(0, n_rbf, n_rbf)
    step1, policy = learner.nullspace, learner.policy
    # the GCV rows' ridges are absolute, the CV rows' relative: not one median
    gcv_alphas = [r["alpha"] for r in rows if r["method"] in ("novel", "novel_36")]
    cv_alphas = [r["alpha"] for r in rows if str(r["method"]).endswith("_cv")]
    lines += [
        "",
        "## Notes",
        "",
        "- Data: `make_planar_arm(random_state=seed)`: unit links, pi = q0 - q with "
        "q0 = (10, -10, 10) deg, task spaces xy, x_theta, y_theta, 40 trajectories x "
        "40 "
        "steps per task space at 50 Hz, b = r* - r, targets x* ~ U[-1,1], y* ~ U[0,2], "
        "theta* ~ U[0,180] deg (reachable only), start q ~ U[(0,90,0), (10,100,10)] "
        "deg, "
        "no noise. Trial seeds from master seed via `trial_seeds`.",
        f"- {METHOD_NAMES['novel']}: `TwoStepNullspaceLearner("
        f"NullspaceComponentRegressor(RBFFeatures({n_rbf}), random_state=seed), "
        f"ConstraintConsistentPolicy(RBFFeatures({n_rbf}), random_state=seed), "
        "component_weights='uniform')` (the paper's step 2), other "
        "parameters at their defaults (step 1: init "
        f"{step1.init!r}, {step1.n_restarts} perturbed restarts, max_iter "
        f"{step1.max_iter}, smoothing {step1.smoothing!r} (the weight chosen by "
        "held-out E1), lowest training E1 kept; step 2: ridge alpha "
        f"{policy.alpha!r}, chosen values: median {np.median(gcv_alphas):.2g}; "
        "the CV rows' relative ridge (`ConstraintConsistentPolicyCV.alpha_`): "
        f"median {np.median(cv_alphas):.2g}). k-means "
        "centres on the training states (per task space in step 1), widths = mean "
        "distance between centres.",
        "- Novel (36 RBFs per task space): the same with `RBFFeatures(36)` in step 1 "
        "(our default; `benchmarks/results/step1_robustness.md`). Not in the paper: "
        "compared with the paper's Novel values.",
        f"- Direct: `make_pipeline(RBFFeatures({n_rbf}, random_state=seed), "
        "Ridge(alpha=1e-8))` fitted to u (the same centres as step 2); its prediction "
        "is scored as the nullspace component (E_ns, E1) and as the policy (nUPE, "
        "nCPE), "
        "as in the paper.",
        "- Table V: for each unseen task space a fresh data set with the trial seed "
        "(its starts are the same draws as the xy group's of the training data; "
        "targets "
        "and constraint differ); nCPE = `constrained_policy_error(pi, "
        "policy.predict(X), "
        "N)` on all its 1600 points.",
        "- Metrics (`sklearn_nullspace.metrics`): normalised by the total variance "
        "(ddof = 0) of the reference on the evaluated points (E_ns, E1 per task space; "
        "nUPE, nCPE per trial; nCPE normalised by var(pi), as in the authors' "
        "toolbox).",
        "- Nothing is tuned on test ground truth.",
    ]
    if wall_seconds is not None:
        lines.append(
            f"- Wall time of the whole reproduction (tables + Fig. 5): "
            f"{wall_seconds:.0f} s."
        )
    write_markdown(path, lines)
    return path


def run(
    n_trials=50,
    *,
    n_jobs=2,
    out=RESULTS_DIR,
    master_seed=0,
    n_rbf=N_RBF,
    variants=NOVEL_VARIANTS,
    fig_steps=FIG5_STEPS,
    progress=True,
):
    """Run the whole planar-arm reproduction and write its files into ``out``.

    Parameters
    ----------
    n_trials : int, default=50
        Trials for Tables III-V (the paper: 50).
    n_jobs : int, default=2
        joblib workers over trials.
    out : str, default=RESULTS_DIR
        Output directory (created).
    master_seed : int, default=0
        The one seed of the run.
    n_rbf : int, default=100
        RBFs of Direct, step 2, and step 1 of the paper-configured row.
    variants : sequence of str, default=("novel", "novel_36")
        Two-step variants (see :func:`evaluate_trial`).
    fig_steps : int, default=200
        Steps of the Fig. 5 rollouts.
    progress : bool, default=True
        Show progress bars.

    Returns
    -------
    paths : dict
        ``"trials_csv"``, ``"tables_md"``, ``"fig5_csv"``, ``"fig5_png"`` and
        ``"wall_seconds"``.
    """
    os.makedirs(out, exist_ok=True)
    start = time.perf_counter()
    rows, models = run_tables(
        n_trials,
        n_jobs=n_jobs,
        master_seed=master_seed,
        n_rbf=n_rbf,
        variants=variants,
        progress=progress,
    )
    runs, fig_rows = run_fig5(models, n_steps=fig_steps)
    paths = {key: os.path.join(out, name) for key, name in OUTPUTS.items()}
    write_csv(paths["trials_csv"], uniform_rows(rows))
    write_csv(paths["fig5_csv"], fig_rows)
    plot_fig5(runs, paths["fig5_png"])
    wall = time.perf_counter() - start
    write_tables(
        rows,
        paths["tables_md"],
        fig_rows=fig_rows,
        wall_seconds=wall,
        n_trials=n_trials,
    )
    paths["wall_seconds"] = wall
    return paths
