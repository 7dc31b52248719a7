"""Two task spaces: when should step 2 hold one out to choose its ridge?

With two task spaces and no projections, a fold trained on one task space
alone sees only that task space's directions. Where its constraint turns
with the state (a robot arm's Cartesian task) the fold sees the policy
along every direction and its held-out score measures the prior; where the
constraint is constant (the toy's, or a task on a fixed combination of
joints such as a planar arm's orientation) the fold sees one direction and
rewards a ridge that crushes the rest. ``ConstraintConsistentPolicyCV(cv=
None)`` decides from the spread of step 1's directions in each task space
(``direction_spread``; its docstring has the rule). This bench takes every
instance with exactly two task spaces among ``--n-instances`` of each
family of ``bench_generalisation.py`` (the same plants and seeds), fits the
default step 1 on the training trajectories, and chooses step 2's ridge by

- ``default``: ``ConstraintConsistentPolicyCV()`` as the library does;
- ``both turn``: the rule before commit a41ab3c: hold out each task space
  if both spread by more than 1e-3, else GCV;
- ``hold out both``: ``cv=LeaveOneGroupOut()`` whatever the spreads;
- ``gcv``: generalised cross-validation over the same relative grid;
- ``step1_best``: the grid's best ridge judged on the held-out truth.

Per family and noise level: the instances, the median held-out nUPE per
rule, the mean log10 ratio to ``step1_best`` (the regret, in decades) and
the instances where ``default`` and ``both turn`` differ.

Usage::

    python benchmarks/bench_two_task_spaces.py --n-jobs 2
    python benchmarks/bench_two_task_spaces.py --families planar2 \\
        --n-instances 10 --noise 0 --n-trajectories 8 --out-dir /tmp/two

Writes ``two_task_spaces.csv`` (one row per family x instance x noise x
rule) and ``two_task_spaces.md`` to ``--out-dir`` (default
``benchmarks/results``), stamped with the commit.
"""

import argparse
import sys
import time
from pathlib import Path

import joblib
import numpy as np
import pandas as pd
from sklearn.model_selection import LeaveOneGroupOut

from sklearn_nullspace import ConstraintConsistentPolicyCV, NullspaceComponentRegressor
from sklearn_nullspace._policy import _TURNING_SPREAD, direction_spread
from sklearn_nullspace.metrics import unconstrained_policy_error

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_generalisation as gen  # noqa: E402
from _common import commit_line, produced_by, save_run, source_stamp  # noqa: E402

FAMILIES = ("toy", "planar2", "planar3", "planar4")
RULES = ("default", "both turn", "hold out both", "gcv", "step1_best")


def n_task_spaces(family, instance, seed):
    """The task spaces of an instance's plant, without making its data."""
    draw = gen.FAMILY_DEFS[family][0]
    spec = draw(np.random.RandomState([seed, gen.FAMILIES.index(family), instance]))
    return len(spec["constraints"] if family == "toy" else spec["task_spaces"])


def run_instance(family, instance, noise, seed, sizes):
    """The held-out nUPE of each rule's ridge on one two-task-space instance."""
    drawn = gen.draw_instance(family, instance, noise, seed, sizes)
    data, test = drawn.data, drawn.test
    X, U = data.X[drawn.train], data.U[drawn.train]
    g = data.groups[drawn.train]
    model_seed = drawn.model_seed
    V = NullspaceComponentRegressor(random_state=model_seed).fit(X, U, groups=g)
    V = V.predict(X, groups=g)
    spreads = [direction_spread(V[g == label]) for label in np.unique(g)]

    def policy(**params):
        return ConstraintConsistentPolicyCV(random_state=model_seed, **params)

    fitted = {
        "default": policy().fit(X, V, g),
        "hold out both": policy(cv=LeaveOneGroupOut()).fit(X, V, g),
        # one label: no folds, so the grid's ridge is chosen by GCV
        "gcv": policy().fit(X, V, np.zeros(len(X))),
    }
    both_turn = min(spreads) > _TURNING_SPREAD
    fitted["both turn"] = fitted["hold out both" if both_turn else "gcv"]
    alphas = fitted["default"].alphas
    path = policy()._fit_path(X, V, None, list(alphas), relative=True)
    errors = [unconstrained_policy_error(test.pi, p.predict(test.X)) for p in path]
    best = int(np.argmin(errors))
    base = dict(
        family=family,
        instance=instance,
        noise=noise,
        task_spaces=" / ".join(str(s) for s in data.task_spaces),
        spread_min=min(spreads),
        spread_max=max(spreads),
    )
    rows = [
        dict(
            base,
            rule=rule,
            n_splits=est.n_splits_,
            rel_alpha=est.alpha_,
            nUPE_heldout=unconstrained_policy_error(test.pi, est.predict(test.X)),
        )
        for rule, est in fitted.items()
    ]
    rows.append(
        dict(
            base,
            rule="step1_best",
            n_splits=np.nan,
            rel_alpha=float(alphas[best]),
            nUPE_heldout=errors[best],
        )
    )
    return rows


def write_markdown(frame, path, *, stamp, argv, wall):
    lines = [
        "# Two task spaces: holding one out to choose step 2's ridge",
        "",
        commit_line(stamp),
        "",
        produced_by("bench_two_task_spaces.py", argv, wall)
        + "; the module docstring has the "
        "rules and the instances (every one with two task spaces, of "
        "`bench_generalisation.py`). Held-out-trajectory nUPE: the median per "
        "rule and, in brackets, the mean log10 ratio to `step1_best` (the "
        "regret in decades; 0 is the best ridge of the grid). `changed`: "
        "instances where `default` and `both turn` differ.",
        "",
        "| family | noise | instances | " + " | ".join(RULES) + " | changed |",
        "|---|---|---|" + "---|" * (len(RULES) + 1),
    ]
    for (family, noise), part in frame.groupby(["family", "noise"], sort=False):
        table = part.pivot_table(
            index="instance", columns="rule", values="nUPE_heldout"
        )
        regret = np.log10(table.div(table["step1_best"], axis=0))
        changed = int((table["default"] != table["both turn"]).sum())
        cells = [f"{table[r].median():.2g} ({regret[r].mean():+.2f})" for r in RULES]
        lines.append(
            f"| {family} | {noise:g} | {len(table)} | "
            + " | ".join(cells)
            + f" | {changed} |"
        )
    moved = frame.pivot_table(
        index=["family", "instance", "noise", "task_spaces"],
        columns="rule",
        values="nUPE_heldout",
    )
    moved = moved[moved["default"] != moved["both turn"]]
    if len(moved):
        lines += [
            "",
            "Instances where the rule moved, held-out nUPE:",
            "",
            "| family | instance | noise | task spaces | both turn | default "
            "| step1_best |",
            "|---|---|---|---|---|---|---|",
        ]
        for (family, instance, noise, spaces), row in moved.iterrows():
            lines.append(
                f"| {family} | {instance} | {noise:g} | {spaces} | "
                f"{row['both turn']:.3g} | {row['default']:.3g} | "
                f"{row['step1_best']:.3g} |"
            )
    lines.append("")
    text = "\n".join(lines)
    path.write_text(text)
    return text


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--families", nargs="+", choices=FAMILIES, default=["toy", "planar2"]
    )
    parser.add_argument("--n-instances", type=int, default=60)
    parser.add_argument("--noise", type=float, nargs="+", default=[0.0, 0.01, 0.05])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-trajectories", type=int, default=None)
    parser.add_argument("--n-steps", type=int, default=None)
    parser.add_argument("--n-jobs", type=int, default=1)
    parser.add_argument(
        "--out-dir", type=Path, default=Path(__file__).parent / "results"
    )
    args = parser.parse_args(argv)
    argv = sys.argv[1:] if argv is None else argv
    sizes = gen.instance_sizes(args.n_trajectories, args.n_steps)
    stamp = source_stamp()
    start = time.perf_counter()
    jobs = [
        (family, instance, noise)
        for family in args.families
        for instance in range(args.n_instances)
        if n_task_spaces(family, instance, args.seed) == 2
        for noise in args.noise
    ]
    results = joblib.Parallel(n_jobs=args.n_jobs)(
        joblib.delayed(gen.quietly)(run_instance, f, i, noise, args.seed, sizes)
        for f, i, noise in jobs
    )
    frame = pd.DataFrame([row for rows in results for row in rows])
    return save_run(
        frame,
        args.out_dir,
        "two_task_spaces",
        write_markdown,
        stamp=stamp,
        argv=argv,
        wall=time.perf_counter() - start,
    )


if __name__ == "__main__":
    main()
