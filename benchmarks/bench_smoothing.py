"""Step 1's curvature penalty (``smoothing``) on the bench's plant families.

``NullspaceComponentRegressor(smoothing=...)`` weighs a curvature penalty
against E1 in the refinement of the kept fit. The weight is dimensionless
(the penalty charges a ``v`` of average roughness ``smoothing`` times its own
energy), so one default should serve any plant, units and number of
samples. This script measures which: on the instances of
``bench_generalisation.py`` (every family, no noise, the same plants, splits
and seeds), it fits step 1 with each weight of a fixed grid and the
learner's default step 2 on it, and reports per family

- ``E_ns`` of step 1 on its training samples and on the held-out
  trajectories (``predict_nullspace`` of the learner), against the true
  nullspace components;
- the default learner's nUPE on the held-out trajectories and on fresh data;
- the step-1 fit time;
- with ``--cv-folds K``, a score that needs no ground truth: step 1's
  held-out E1 (as 1 - E1) on each of ``K`` contiguous parts of every task
  space's samples (mostly whole trajectories, as demonstrations are stored
  one after the other), predicted by the fit without that part (to first
  order, ``NullspaceComponentRegressor(smoothing=[...])``), averaged over
  the parts; the report then says how well picking each instance's weight
  by that score does against the fixed weights, and what the pick costs.

Usage::

    python benchmarks/bench_smoothing.py --n-instances 10 --n-jobs 2
    python benchmarks/bench_smoothing.py --families toy planar2 planar3 planar4 \\
        --smoothing 1e-5 1e-4 1e-3 1e-2 --cv-folds 5 --n-jobs 2 \\
        --out-dir benchmarks/results/smoothing_cv
    python benchmarks/bench_smoothing.py --families toy --n-instances 1 \\
        --n-trajectories 10 --smoothing 0 1e-3 --out-dir /tmp/b

Writes ``smoothing.csv`` (one row per family x instance x weight) and
``smoothing.md`` to ``--out-dir`` (default ``benchmarks/results``), stamped
with the commit.
"""

import argparse
import sys
import time
from pathlib import Path

import joblib
import numpy as np
import pandas as pd
from sklearn.frozen import FrozenEstimator

from sklearn_nullspace import NullspaceComponentRegressor, TwoStepNullspaceLearner
from sklearn_nullspace._nullspace import pick_smoothing
from sklearn_nullspace.metrics import nullspace_error, unconstrained_policy_error

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_generalisation as gen  # noqa: E402
from _common import commit_line, produced_by, source_stamp  # noqa: E402

SMOOTHINGS = (0.0, 1e-5, 1e-4, 1e-3, 1e-2)


def run_instance(family, instance, smoothings, seed, sizes, cv_folds=0):
    """Step 1 at every weight on one instance (no noise); one row per weight.

    With ``cv_folds``, each row also has ``cv_score``: step 1's mean
    held-out score on ``cv_folds`` contiguous parts of every task space,
    which needs no ground truth, from
    ``NullspaceComponentRegressor(smoothing=list(smoothings))``.
    """
    drawn = gen.draw_instance(family, instance, 0.0, seed, sizes)
    data, train, test = drawn.data, drawn.train, drawn.test
    X, U, g = data.X[train], data.U[train], data.groups[train]
    cv_scores, cv_extra = [None] * len(smoothings), {}
    if cv_folds:
        start = time.perf_counter()
        chooser = NullspaceComponentRegressor(
            smoothing=list(smoothings),
            smoothing_cv=cv_folds,
            random_state=drawn.model_seed,
        ).fit(X, U, groups=g)
        cv_extra = {"cv_seconds": time.perf_counter() - start}
        cv_scores = chooser.smoothing_scores_.mean(axis=1)
    rows = []
    for smoothing, cv_score in zip(smoothings, cv_scores, strict=True):
        extra = {} if cv_score is None else {"cv_score": float(cv_score), **cv_extra}
        start = time.perf_counter()
        step1 = NullspaceComponentRegressor(
            smoothing=smoothing, random_state=drawn.model_seed
        ).fit(X, U, groups=g)
        seconds = time.perf_counter() - start
        learner = TwoStepNullspaceLearner(FrozenEstimator(step1)).fit(X, U, g)
        rows.append(
            dict(
                family=family,
                instance=instance,
                smoothing=smoothing,
                E_ns_train=nullspace_error(data.ns[train], step1.predict(X, groups=g)),
                E_ns_heldout=nullspace_error(
                    test.ns, learner.predict_nullspace(test.X, test.groups)
                ),
                nUPE_heldout=unconstrained_policy_error(
                    test.pi, learner.predict(test.X)
                ),
                nUPE_fresh=unconstrained_policy_error(
                    drawn.fresh.pi, learner.predict(drawn.fresh.X)
                ),
                step1_seconds=seconds,
                **extra,
            )
        )
    return rows


#: The weight before it was dimensionless: this times the task space's
#: summed squared actions (commit 746d293 and earlier).
UNIT_DEPENDENT = 3e-7


def unit_dependent_weights(families, n_instances, seed, sizes):
    """The old default's effective weight on each task space of the instances.

    Before the weight was dimensionless, the penalty was ``3e-7`` times the
    task space's summed squared actions times the normalised curvature, so
    its dimensionless equivalent was ``3e-7 * sum ||u||^2``: the data alone
    give it, no fit is needed.
    """
    rows = []
    for family in families:
        for instance in range(n_instances):
            drawn = gen.draw_instance(family, instance, 0.0, seed, sizes)
            U, g = drawn.data.U[drawn.train], drawn.data.groups[drawn.train]
            for label in np.unique(g):
                weight = UNIT_DEPENDENT * float(np.sum(U[g == label] ** 2))
                rows.append(dict(family=family, instance=instance, weight=weight))
    return pd.DataFrame(rows)


def write_markdown(frame, path, *, stamp, argv, wall, old_weights=None):
    lines = [
        "# Step 1's smoothing weight on the bench's plant families",
        "",
        commit_line(stamp),
        "",
        produced_by("bench_smoothing.py", argv, wall) + "; the instances are "
        "`bench_generalisation.py`'s (no noise). Per family and weight: the "
        "median (90th percentile) over instances of step 1's E_ns on its "
        "training samples and on the held-out trajectories, of the default "
        "learner's nUPE on the held-out trajectories and on fresh data, and "
        "the median step-1 fit time; `best` counts the instances where the "
        "weight's held-out nUPE is within 1.5x of the best weight's.",
        "",
        "| family | smoothing | E_ns train | E_ns held-out | nUPE held-out | "
        "nUPE fresh | best | step 1 s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    best = frame.groupby(["family", "instance"]).nUPE_heldout.transform("min")
    frame = frame.assign(near_best=frame.nUPE_heldout <= 1.5 * best)
    for (family, smoothing), sub in frame.groupby(["family", "smoothing"], sort=False):
        cells = [
            f"{sub[c].median():.2g} ({sub[c].quantile(0.9):.2g})"
            for c in ("E_ns_train", "E_ns_heldout", "nUPE_heldout", "nUPE_fresh")
        ]
        lines.append(
            f"| {family} | {smoothing:g} | "
            + " | ".join(cells)
            + f" | {int(sub.near_best.sum())} / {len(sub)}"
            + f" | {sub.step1_seconds.median():.2g} |"
        )
    # One number per weight: how far from each instance's best weight it is.
    frame = frame.assign(log_ratio=np.log10(frame.nUPE_heldout / best))
    table = frame.pivot_table(
        index="smoothing", columns="family", values="log_ratio", aggfunc="mean"
    )
    families = [f for f in gen.FAMILIES if f in table.columns]
    lines += [
        "",
        "Mean over instances of log10(held-out nUPE / the instance's best "
        "weight's), and its mean over the families:",
        "",
        "| smoothing | " + " | ".join(families) + " | all |",
        "|---|" + "---|" * (len(families) + 1),
    ]
    for smoothing, row in table[families].iterrows():
        cells = [f"{row[f]:.2f}" for f in families] + [f"{row.mean():.2f}"]
        lines.append(f"| {smoothing:g} | " + " | ".join(cells) + " |")
    if "cv_score" in frame:
        lines += ["", *cv_pick_lines(frame)]
    if old_weights is not None:
        lines += [
            "",
            "The old default (3e-7 times the task space's summed squared "
            "actions, before the weight was dimensionless) as a dimensionless "
            "weight on these task spaces: median (min - max).",
            "",
            "| family | old weight |",
            "|---|---|",
        ]
        for family, sub in old_weights.groupby("family", sort=False):
            w = sub.weight
            lines.append(
                f"| {family} | {w.median():.2g} ({w.min():.2g} - {w.max():.2g}) |"
            )
    lines.append("")
    text = "\n".join(lines)
    path.write_text(text)
    return text


def cv_pick_lines(frame):
    """The weight each instance's held-out E1 picks, against the fixed ones."""
    picks = pd.DataFrame(
        [
            sub.iloc[pick_smoothing(sub.smoothing, sub.cv_score)]
            for _, sub in frame.groupby(["family", "instance"], sort=False)
        ]
    )
    lines = [
        "Choosing the weight per instance by step 1's held-out score (1 - E1 "
        "on contiguous folds of every task space, no ground truth; the "
        "smallest weight whose held-out error is within 3 % of the best, as "
        "`NullspaceComponentRegressor(smoothing=[...])` does): mean "
        "log10(held-out nUPE / the instance's best weight's) of the pick, "
        "instances whose pick is within 1.5x of the best, the picks, and the "
        "median step-1 fit time of the pick (all weights scored, one chosen) "
        "against that of a single weight (1e-4, or any where the grid lacks it).",
        "",
        "| family | pick | within 1.5x | picks | step 1 s, pick / one weight |",
        "|---|---|---|---|---|",
    ]
    for family in [f for f in gen.FAMILIES if f in set(picks.family)]:
        sub = picks[picks.family == family]
        counts = sub.smoothing.value_counts().sort_index()
        chosen = ", ".join(f"{w:g} ({n})" for w, n in counts.items())
        fam = frame[frame.family == family]
        one = fam[fam.smoothing == 1e-4]
        one = fam if one.empty else one
        lines.append(
            f"| {family} | {sub.log_ratio.mean():.2f} | "
            f"{int(sub.near_best.sum())} / {len(sub)} | {chosen} | "
            f"{sub.cv_seconds.median():.2g} / {one.step1_seconds.median():.2g} |"
        )
    return lines


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--families", nargs="+", choices=gen.FAMILIES, default=list(gen.FAMILIES)
    )
    parser.add_argument("--n-instances", type=int, default=10)
    parser.add_argument("--smoothing", type=float, nargs="+", default=list(SMOOTHINGS))
    parser.add_argument("--n-jobs", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-trajectories", type=int, default=None)
    parser.add_argument(
        "--cv-folds",
        type=int,
        default=0,
        help="also score every weight by step 1's held-out E1 on this many "
        "contiguous folds per task space (0: off)",
    )
    parser.add_argument(
        "--out-dir", type=Path, default=Path(__file__).parent / "results"
    )
    args = parser.parse_args(argv)
    argv = sys.argv[1:] if argv is None else argv
    sizes = gen.instance_sizes(args.n_trajectories)
    stamp = source_stamp()
    start = time.perf_counter()

    def task(family, instance):
        return gen.quietly(
            run_instance,
            family,
            instance,
            args.smoothing,
            args.seed,
            sizes,
            args.cv_folds,
        )

    # the slowest family first, so that the workers finish together
    families = sorted(args.families, key=gen.FAMILIES.index, reverse=True)
    results = joblib.Parallel(n_jobs=args.n_jobs)(
        joblib.delayed(task)(family, i)
        for family in families
        for i in range(args.n_instances)
    )
    frame = pd.DataFrame([row for rows in results for row in rows])
    frame.insert(0, "commit", stamp)
    frame["family"] = pd.Categorical(
        frame.family, categories=gen.FAMILIES, ordered=True
    )
    frame = frame.sort_values(["family", "instance", "smoothing"])
    frame["family"] = frame.family.astype(str)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    frame.to_csv(args.out_dir / "smoothing.csv", index=False)
    wall = time.perf_counter() - start
    old_weights = unit_dependent_weights(families, args.n_instances, args.seed, sizes)
    text = write_markdown(
        frame,
        args.out_dir / "smoothing.md",
        stamp=stamp,
        argv=argv,
        wall=wall,
        old_weights=old_weights,
    )
    print(text)
    return frame, text


if __name__ == "__main__":
    main()
