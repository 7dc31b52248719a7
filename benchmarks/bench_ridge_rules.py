"""How should the held-out task spaces choose step 2's ridge?

``ConstraintConsistentPolicyCV`` holds out one task space at a time and
scores every candidate ridge on it. How the folds' scores are combined into
one choice matters: on the instances of ``bench_generalisation.py`` the
default step 2 lands 1.3-2.8x (median) above the best ridge of its own grid
judged on the truth (``step1_best``). This bench fits the default step 1 on
each instance, then chooses the ridge by several rules on the same folds and
scores each choice on the held-out trajectories (true nUPE), beside the
best ridge of the grid (``step1_best``, ground truth allowed).

Rules (every one over ``ConstraintConsistentPolicyCV``'s default relative
grid and folds; where the library uses GCV, two task spaces whose
directions do not turn, every rule uses its GCV choice):

- ``mean score``: the arithmetic mean of the folds' unweighted scores, the
  largest ridge among exact ties (the rule before commit 768ffd7);
- ``geometric, margin t``: the folds' errors (``1 - score``, held-out
  samples weighted by ``||v||^2`` as the fit weights its own) combined by
  their geometric mean, and the largest ridge whose combined error is
  within ``(1 + t)`` of the best one's: ``ConstraintConsistentPolicyCV(
  tolerance=t)``, for ``t`` in 0, 0.25 (the default until commit e98b606)
  and 0.5;
- ``geometric, level margin t``: margin ``t`` where the best combined
  error exceeds ``LEVEL_THRESHOLD`` (0.1: the folds' errors sit on step 1's
  error floor, which a stronger ridge does not raise), else 0 (the folds
  see the ridge's effect, so the best error is trusted), for ``t`` in 0.5
  (the default from commit e98b606 to 1e533ae; found in a probe on
  instances 0-39, ``--start 40`` is its confirmation set) and 0.25 (the
  default, ``tolerance="auto"``, since commit 1e533ae: 0.5 cost the
  paper's planar arm);
- ``geometric, 1 s.e.``: the same errors, the largest ridge whose mean
  log error is within one standard error (over the folds) of the best
  one's mean, the one-standard-error rule of cross-validated lasso fits;
- ``geometric, paired 1 s.e.``: the same with the standard error of the
  per-fold differences of log errors to the best ridge, which leaves out
  how far apart the folds' error levels are (a task space predicted to
  1e-6 beside one predicted to 1e-2) and keeps how each fold's error
  changes with the ridge.

``--start`` picks the instances: ``--start 20`` gives 20-39, new plants of
the same families, disjoint from the default 0-19.

Per family and noise level: the median and 90th percentile of the held-out
nUPE, the median ratio to ``step1_best`` and the mean log10 ratio to it
(the regret, in decades), and against ``mean score`` the mean log10 ratio
and the instances more than 12 % better and worse.
``summarise_ridge_rules.py`` compares two rules over several runs.

Usage::

    python benchmarks/bench_ridge_rules.py --start 0 --n-jobs 2
    python benchmarks/bench_ridge_rules.py --start 20 --n-jobs 2
    python benchmarks/bench_ridge_rules.py --families toy --n-instances 2 \\
        --n-trajectories 10 --out-dir /tmp/rr

Writes ``ridge_rules_<start>.csv`` (one row per family x instance x noise x
rule), ``ridge_rules_<start>_path.csv`` (one row per family x instance x
noise x candidate ridge: the folds' combined error, NaN where GCV chooses,
and the held-out nUPE, from which any margin rule can be scored) and
``ridge_rules_<start>.md`` to ``--out-dir`` (default ``benchmarks/results``),
stamped with the commit.
"""

import argparse
import sys
import time
from pathlib import Path

import joblib
import numpy as np
import pandas as pd
from sklearn.model_selection import LeaveOneGroupOut

from sklearn_nullspace import (
    ConstraintConsistentPolicy,
    ConstraintConsistentPolicyCV,
    NullspaceComponentRegressor,
)
from sklearn_nullspace._policy import DEFAULT_ALPHAS
from sklearn_nullspace.metrics import unconstrained_policy_error

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_generalisation as gen  # noqa: E402
from _common import commit_line, produced_by, source_stamp  # noqa: E402

FAMILIES = ("toy", "planar2", "planar3", "planar4")
MARGINS = (0.0, 0.25, 0.5)
LEVEL_MARGINS = (0.5, 0.25)
LEVEL_THRESHOLD = 0.1
BEFORE = "mean score"
SE = "geometric, 1 s.e."
PAIRED_SE = "geometric, paired 1 s.e."
ALPHAS = np.asarray(DEFAULT_ALPHAS)


def _geometric(margin):
    return f"geometric, margin {margin:g}"


def _standard_error_choices(cv):
    """The one-standard-error rules on a fitted CV's folds (module docstring)."""
    splits = sorted(k for k in cv.cv_results_ if k.startswith("split"))
    scores = np.array([cv.cv_results_[k] for k in splits])
    logs = np.log(np.maximum(1.0 - scores, np.finfo(float).eps))
    logs = logs[~np.isnan(logs).any(axis=1)]  # folds that could not be scored
    mean = logs.mean(axis=0)
    best = int(np.argmin(mean))
    n = len(logs)
    if n < 2:  # no spread to measure: the best ridge
        return {SE: float(ALPHAS[best]), PAIRED_SE: float(ALPHAS[best])}
    spread = logs[:, best].std(ddof=1) / np.sqrt(n)
    paired = (logs - logs[:, [best]]).std(axis=0, ddof=1) / np.sqrt(n)
    return {
        SE: float(ALPHAS[mean <= mean[best] + spread].max()),
        PAIRED_SE: float(ALPHAS[mean - mean[best] <= paired].max()),
    }


def _level(high):
    return f"geometric, level margin {high:g}"


def _level_margin_choices(combined):
    """The level-dependent margins (module docstring) on a fitted CV's
    combined fold errors, one per candidate of ``ALPHAS``."""
    above = combined.min() > LEVEL_THRESHOLD
    chosen = {}
    for high in LEVEL_MARGINS:
        margin = high if above else 0.0
        admitted = ALPHAS[combined <= (1.0 + margin) * combined.min()]
        chosen[_level(high)] = float(admitted.max())
    return chosen


def _mean_score_choice(X, V, groups, seed, layout):
    """The rule before: mean of the folds' unweighted scores, largest tie."""
    scores = []
    for train, test in LeaveOneGroupOut().split(X, V, groups):
        path = ConstraintConsistentPolicy(random_state=seed)._fit_path(
            X[train], V[train], None, list(ALPHAS), relative=True, layout=layout
        )
        scores.append([est.score(X[test], V[test]) for est in path])
    mean = np.mean(scores, axis=0)
    tied = np.flatnonzero(mean == mean.max())
    return float(ALPHAS[tied].max())


def run_instance(family, instance, noise, seed, sizes):
    """The held-out nUPE of each rule's ridge on one instance."""
    drawn = gen.draw_instance(family, instance, noise, seed, sizes)
    data, train, test = drawn.data, drawn.train, drawn.test
    X, U, g = data.X[train], data.U[train], data.groups[train]
    model_seed = drawn.model_seed
    step1 = NullspaceComponentRegressor(random_state=model_seed).fit(X, U, groups=g)
    V = step1.predict(X, groups=g)
    policy = ConstraintConsistentPolicy(random_state=model_seed)
    path = policy._fit_path(X, V, None, list(ALPHAS), relative=True)
    errors = np.array(
        [unconstrained_policy_error(test.pi, p.predict(test.X)) for p in path]
    )
    base = dict(
        family=family, instance=instance, noise=noise, n_task_spaces=len(np.unique(g))
    )
    chosen = {}
    for margin in MARGINS:
        cv = ConstraintConsistentPolicyCV(tolerance=margin, random_state=model_seed)
        cv.fit(X, V, g)
        chosen[_geometric(margin)] = cv.alpha_
    uses_gcv = cv.n_splits_ == 0
    chosen[BEFORE] = (
        cv.alpha_
        if uses_gcv
        else _mean_score_choice(X, V, g, model_seed, path[0].basis_)
    )
    # the combined fold error of every candidate (NaN where GCV chooses)
    combined = np.full(len(ALPHAS), np.nan)
    if uses_gcv:
        chosen.update({SE: cv.alpha_, PAIRED_SE: cv.alpha_})
        chosen.update({_level(high): cv.alpha_ for high in LEVEL_MARGINS})
    else:
        combined = 1.0 - cv.cv_results_["mean_test_score"]
        chosen.update(_standard_error_choices(cv))
        chosen.update(_level_margin_choices(combined))
    chosen["step1_best"] = float(ALPHAS[int(np.argmin(errors))])
    index = {float(a): i for i, a in enumerate(ALPHAS)}
    rows = [
        dict(
            base,
            rule=rule,
            rel_alpha=alpha,
            uses_gcv=uses_gcv,
            nUPE_heldout=float(errors[index[alpha]]),
            best_nUPE=float(errors.min()),
        )
        for rule, alpha in chosen.items()
    ]
    # every candidate's combined fold error beside its true error, so that
    # other margin rules can be scored from the file without refitting
    path_rows = [
        dict(base, rel_alpha=float(a), combined_error=float(c), nUPE_heldout=float(e))
        for a, c, e in zip(ALPHAS, combined, errors, strict=True)
    ]
    return rows, path_rows


def write_markdown(frame, path, *, stamp, wall, argv, start):
    rules = [BEFORE] + [_geometric(m) for m in MARGINS]
    rules += [_level(m) for m in LEVEL_MARGINS] + [SE, PAIRED_SE, "step1_best"]
    lines = [
        "# Choosing step 2's ridge from the held-out task spaces",
        "",
        commit_line(stamp),
        "",
        produced_by("bench_ridge_rules.py", argv, wall) + f"; instances {start}-"
        f"{start + frame.instance.nunique() - 1} of `bench_generalisation.py` "
        "(module docstring: the rules, the metrics). Held-out-trajectory nUPE; "
        "`vs before`: against `mean score`, the mean log10 ratio and the "
        "instances more than 12 % better / worse; `regret`: the mean log10 "
        "ratio to step1_best.",
        "",
        "| family | noise | rule | median | p90 | median ratio to step1_best "
        "| regret | vs before: mean log10 | better / worse |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for (family, noise), part in frame.groupby(["family", "noise"], sort=False):
        table = part.pivot_table(
            index="instance", columns="rule", values="nUPE_heldout"
        )
        for rule in rules:
            values = table[rule]
            ratio = values / part.groupby("instance").best_nUPE.first()
            log = np.log10(values / table[BEFORE])
            better, worse = int(np.sum(log < -0.05)), int(np.sum(log > 0.05))
            lines.append(
                f"| {family} | {noise:g} | {rule} | {values.median():.3g} | "
                f"{values.quantile(0.9):.3g} | {ratio.median():.3g} | "
                f"{np.log10(ratio).mean():.3f} | {log.mean():+.3f} | "
                f"{better} / {worse} |"
            )
    text = "\n".join(lines) + "\n"
    path.write_text(text)
    print(text)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--families", nargs="+", default=list(FAMILIES))
    parser.add_argument("--n-instances", type=int, default=20)
    parser.add_argument("--start", type=int, default=0)
    parser.add_argument("--noise", type=float, nargs="+", default=[0.0, 0.01, 0.05])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-trajectories", type=int, default=None)
    parser.add_argument("--n-steps", type=int, default=None)
    parser.add_argument("--n-jobs", type=int, default=1)
    parser.add_argument("--out-dir", type=Path, default=gen.REPO / "benchmarks/results")
    args = parser.parse_args(argv)
    argv = sys.argv[1:] if argv is None else argv
    sizes = gen.instance_sizes(args.n_trajectories, args.n_steps)
    stamp = source_stamp()
    start = time.perf_counter()
    jobs = [
        (family, instance, noise)
        for family in args.families
        for instance in range(args.start, args.start + args.n_instances)
        for noise in args.noise
    ]
    results = joblib.Parallel(n_jobs=args.n_jobs)(
        joblib.delayed(gen.quietly)(run_instance, f, i, noise, args.seed, sizes)
        for f, i, noise in jobs
    )
    wall = time.perf_counter() - start
    frame = pd.DataFrame([row for rows, _ in results for row in rows])
    paths = pd.DataFrame([row for _, rows in results for row in rows])
    args.out_dir.mkdir(parents=True, exist_ok=True)
    name = f"ridge_rules_{args.start}"
    frame.insert(0, "commit", stamp)
    paths.insert(0, "commit", stamp)
    frame.to_csv(args.out_dir / f"{name}.csv", index=False)
    paths.to_csv(args.out_dir / f"{name}_path.csv", index=False)
    write_markdown(
        frame,
        args.out_dir / f"{name}.md",
        stamp=stamp,
        wall=wall,
        argv=argv,
        start=args.start,
    )
    return frame


if __name__ == "__main__":
    main()
