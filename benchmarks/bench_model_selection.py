"""Does the ground-truth-free score rank settings as the truth does?

``GridSearchCV`` can only tune the learner on real demonstrations if its
score, which needs no ground truth, orders settings as their true errors
do. On random plants of ``bench_generalisation.py`` (the same instances:
the same seeds draw the same plants), every setting of a fixed grid is

- scored by cross-validation of ``TwoStepNullspaceLearner.score`` under two
  fold designs: ``task spaces`` (``GroupKFold`` over the task-space labels,
  one task space per fold; only with three or more task spaces, since two
  folds of one each leave one to train on) and ``trajectories``
  (``GroupKFold(3)`` over the trajectories, the task-space labels routed
  to ``fit`` and ``score`` under another name, ``docs/model-selection.md``);
  each also ``, log``: the same folds ranked by
  ``scoring=neg_log_inconsistency_scorer`` (the mean over folds of
  ``-log(1 - score)``, minus the log of the folds' geometric mean error),
  computed from the same search's per-fold scores; and ``, truth``: the
  same folds ranked by the held-out rows' *true* nUPE (the policy fitted on
  the training folds against the plant's policy), combined by the
  geometric mean like ``, log``. No ground-truth-free score on these folds
  can rank better than the truth on the same folds, so ``, truth`` is the
  design's ceiling: where it fails too, the folds differ from the refit,
  not the score from the truth;
- refitted on all the training data and judged by its true nUPE on a fresh
  data set of the same plant and policy.

The grid (the defaults issue's example): step 1 with 16 or 36 RBFs per task
space, step 2 with 100 RBFs of width ``"mean_distance"``, 0.5 or 1.0, every
other setting at its default (step 2's ridge is chosen inside the fit by
``ConstraintConsistentPolicyCV``). Per instance and design: the Spearman
rank correlation between the score and minus the true nUPE, and the pick
(the best score) against the grid's best true nUPE; the pick is *good*
when its nUPE is at most ``max(1.5 x best, best + 1e-3)``.

Usage::

    python benchmarks/bench_model_selection.py --n-jobs 2
    python benchmarks/bench_model_selection.py --families toy --n-instances 1 \\
        --n-trajectories 10 --out-dir /tmp/ms

Writes ``model_selection.csv`` (one row per family x instance x design x
setting) and ``model_selection.md`` to ``--out-dir`` (default
``benchmarks/results``), stamped with the commit.
"""

import argparse
import itertools
import sys
import time
from pathlib import Path

import joblib
import numpy as np
import pandas as pd
import sklearn
from scipy.stats import spearmanr
from sklearn.base import clone
from sklearn.model_selection import GridSearchCV, GroupKFold
from sklearn.utils.metadata_routing import MetadataRequest

from sklearn_nullspace import (
    ConstraintConsistentPolicyCV,
    NullspaceComponentRegressor,
    RBFFeatures,
    TwoStepNullspaceLearner,
)
from sklearn_nullspace.metrics import _neg_log_error, unconstrained_policy_error

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_generalisation as gen  # noqa: E402
from _common import commit_line, produced_by, save_run, source_stamp  # noqa: E402

FAMILIES = ("toy", "planar2", "planar3", "planar4")
STEP1_RBFS = (16, 36)
WIDTHS = ("mean_distance", 0.5, 1.0)
DESIGNS = ("task spaces", "trajectories")
LOG = ", log"
TRUTH = ", truth"
N_TRAJECTORY_FOLDS = 3


def _grid():
    return {
        "nullspace__basis__n_centers": list(STEP1_RBFS),
        "policy__basis__width": list(WIDTHS),
    }


def _learner(seed):
    return TwoStepNullspaceLearner(
        NullspaceComponentRegressor(RBFFeatures(36), random_state=seed),
        ConstraintConsistentPolicyCV(
            RBFFeatures(100, random_state=seed), random_state=seed
        ),
    )


class _OwnScore:
    """Scorer: the estimator's own ``score``, given the task-space labels
    under the metadata name ``groups_from``."""

    def __init__(self, groups_from):
        self.groups_from = groups_from

    def __call__(self, estimator, X, y, groups=None):
        return estimator.score(X, y, groups=groups)

    def get_metadata_routing(self):
        request = MetadataRequest(owner=type(self).__name__)
        request.score.add_request(param="groups", alias=self.groups_from)
        return request


class _HeldOutTruth:
    """Scorer: ``1 -`` the held-out rows' true nUPE (``pi_true``: the plant's
    policy at those rows), on the scale of the estimator's score."""

    def __call__(self, estimator, X, y, pi_true=None):
        return 1.0 - unconstrained_policy_error(pi_true, estimator.predict(X))

    def get_metadata_routing(self):
        request = MetadataRequest(owner=type(self).__name__)
        request.score.add_request(param="pi_true", alias=True)
        return request


def _cv_scores(learner, design, X, U, groups, trajectory, pi_true):
    """Every grid setting's CV score (ParameterGrid order): plain, ``LOG`` and
    ``TRUTH``, all from the same fits."""
    with sklearn.config_context(enable_metadata_routing=True):
        if design == "task spaces":
            est, cv, groups_from = learner, GroupKFold(len(np.unique(groups))), "groups"
            metadata = dict(groups=groups)
        else:
            est = clone(learner).set_fit_request(groups="task_space")
            cv, groups_from = GroupKFold(N_TRAJECTORY_FOLDS), "task_space"
            metadata = dict(groups=trajectory, task_space=groups)
        scoring = {"score": _OwnScore(groups_from), "truth": _HeldOutTruth()}
        search = GridSearchCV(est, _grid(), cv=cv, scoring=scoring, refit=False)
        search.fit(X, U, pi_true=pi_true, **metadata)
    results = search.cv_results_

    def per_fold(metric):
        keys = [k for k in results if k.startswith("split")]
        return np.array([results[k] for k in keys if k.endswith(f"_test_{metric}")])

    return results["params"], {
        "": results["mean_test_score"],
        # what scoring=neg_log_inconsistency_scorer gives on the same folds
        LOG: _neg_log_error(per_fold("score")).mean(axis=0),
        TRUTH: _neg_log_error(per_fold("truth")).mean(axis=0),
    }


def draw_instance(family, instance, seed, sizes):
    """One instance's training data, fresh data and model seed (no noise)."""
    draw, make, _, _ = gen.FAMILY_DEFS[family]
    rng = np.random.RandomState([seed, gen.FAMILIES.index(family), instance])
    spec = draw(rng)
    data_seed, fresh_seed, model_seed = (int(s) for s in rng.randint(2**31 - 1, size=3))
    n_trajectories, n_steps = sizes[family]
    data = make(spec, n_trajectories, n_steps, 0.0, data_seed)
    fresh = make(spec, n_trajectories, n_steps, 0.0, fresh_seed)
    return data, fresh, model_seed


def run_instance(family, instance, seed, sizes):
    """Scores and true errors of every setting on one instance (no noise)."""
    data, fresh, model_seed = draw_instance(family, instance, seed, sizes)
    X, U, groups = data.X, data.U, data.groups
    learner = _learner(model_seed)
    start = time.perf_counter()
    truth = {}
    for params in itertools.product(*_grid().values()):
        setting = dict(zip(_grid(), params, strict=True))
        est = clone(learner).set_params(**setting).fit(X, U, groups)
        truth[params] = unconstrained_policy_error(fresh.pi, est.predict(fresh.X))
    rows = []
    for design in DESIGNS:
        if design == "task spaces" and len(np.unique(groups)) < 3:
            continue
        params, scores = _cv_scores(
            learner, design, X, U, groups, data.trajectory, data.pi
        )
        for suffix, values in scores.items():
            for setting, score in zip(params, values, strict=True):
                key = tuple(setting[name] for name in _grid())
                rows.append(
                    dict(
                        family=family,
                        instance=instance,
                        n_task_spaces=len(np.unique(groups)),
                        design=design + suffix,
                        step1_rbfs=setting["nullspace__basis__n_centers"],
                        policy_width=str(setting["policy__basis__width"]),
                        score=float(score),
                        nUPE_fresh=truth[key],
                    )
                )
    for row in rows:
        row["seconds"] = time.perf_counter() - start
    return rows


def summarise(frame):
    """Per family x instance x design: Spearman, the pick and the best."""
    out = []
    for (family, instance, design), sub in frame.groupby(
        ["family", "instance", "design"], sort=False
    ):
        best = sub.nUPE_fresh.min()
        pick = sub.nUPE_fresh.iloc[int(np.argmax(sub.score.to_numpy()))]
        rho = spearmanr(sub.score, -sub.nUPE_fresh).statistic
        out.append(
            dict(
                family=family,
                instance=instance,
                design=design,
                spearman=float(rho),
                pick_nUPE=pick,
                best_nUPE=best,
                pick_ratio=pick / best,
                good_pick=bool(pick <= max(1.5 * best, best + 1e-3)),
            )
        )
    return pd.DataFrame(out)


def targets_met(summary):
    """Item 4's targets on one family x design of :func:`summarise`: median
    Spearman correlation and the fraction of good picks both at least 0.8."""
    return bool(summary.spearman.median() >= 0.8 and summary.good_pick.mean() >= 0.8)


def target_label(summary, design):
    """The targets column: met or not; a ``TRUTH`` row is the ceiling."""
    met = "met" if targets_met(summary) else "NOT met"
    return f"ceiling: {met}" if design.endswith(TRUTH) else met


def write_markdown(frame, path, *, stamp, argv, wall):
    summary = summarise(frame)
    lines = [
        "# Does the ground-truth-free score rank settings as the truth does?",
        "",
        commit_line(stamp),
        "",
        produced_by("bench_model_selection.py", argv, wall)
        + "; the module docstring has the "
        "grid, the fold designs and the instances (those of "
        "`bench_generalisation.py`, no noise). Per family and design: the "
        "median (and minimum) over instances of the Spearman correlation "
        "between the CV score and minus the true nUPE on fresh data, the "
        "instances whose pick is good (true nUPE at most max(1.5x the grid's "
        "best, best + 1e-3)), the median ratio of the pick's nUPE to the "
        "best and the mean of its log10 (the pick's cost in decades, counting "
        "how bad the bad picks are). Targets: median correlation at least "
        "0.8, good picks in at least 80 % of instances. The `, truth` rows "
        "rank by the held-out rows' true error on the same folds: no score "
        "on those folds can do better (the design's ceiling, not a score).",
        "",
        "| family | design | instances | Spearman median (min) | good picks | "
        "pick / best, median (max) | mean log10 | targets |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for (family, design), sub in summary.groupby(["family", "design"], sort=False):
        rho = sub.spearman.median()
        met = target_label(sub, design)
        lines.append(
            f"| {family} | {design} | {len(sub)} | {rho:.2f} ({sub.spearman.min():.2f})"
            f" | {int(sub.good_pick.sum())} / {len(sub)} | "
            f"{sub.pick_ratio.median():.3g} ({sub.pick_ratio.max():.3g}) | "
            f"{np.log10(sub.pick_ratio).mean():.2f} | {met} |"
        )
    lines.append("")
    text = "\n".join(lines)
    path.write_text(text)
    return text


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--families", nargs="+", choices=FAMILIES, default=list(FAMILIES)
    )
    parser.add_argument("--n-instances", type=int, default=10)
    parser.add_argument("--n-jobs", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-trajectories", type=int, default=None)
    parser.add_argument("--n-steps", type=int, default=None)
    parser.add_argument(
        "--out-dir", type=Path, default=Path(__file__).parent / "results"
    )
    args = parser.parse_args(argv)
    argv = sys.argv[1:] if argv is None else argv
    sizes = gen.instance_sizes(args.n_trajectories, args.n_steps)
    stamp = source_stamp()
    start = time.perf_counter()

    def task(family, instance):
        return gen.quietly(run_instance, family, instance, args.seed, sizes)

    results = joblib.Parallel(n_jobs=args.n_jobs)(
        joblib.delayed(task)(family, i)
        for family in args.families
        for i in range(args.n_instances)
    )
    frame = pd.DataFrame([row for rows in results for row in rows])
    text = save_run(
        frame,
        args.out_dir,
        "model_selection",
        write_markdown,
        stamp=stamp,
        argv=argv,
        wall=time.perf_counter() - start,
    )
    return frame, text


if __name__ == "__main__":
    main()
