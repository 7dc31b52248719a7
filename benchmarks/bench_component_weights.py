"""Does weighting step 2 by step 1's held-out moves help, and where?

``TwoStepNullspaceLearner(component_weights="held-out")`` (the default)
weights each of step 1's components by ``1 / (1 + c / median(c))``, ``c``
the squared move of the component when its part of the data is held out
(``NullspaceComponentRegressor.held_out_components_``), but only where the
task spaces' *visible share* (how much of the move E1 sees at the sample,
``sklearn_nullspace._weights.visible_share``) is below 0.3. This bench
fits the default step 1 once per instance of ``bench_generalisation.py``
and step 2 (the default ``ConstraintConsistentPolicyCV``) three ways on its
components:

- ``uniform``: every sample alike (the default before this bench);
- ``always``: the weights whatever the visible share;
- ``default``: the library's rule, the weights where the share is below 0.3.

Per instance it records the visible share, the Spearman correlation of the
moves ``c`` with the components' true squared errors (ground truth: does
``c`` find step 1's bad samples?), and each way's nUPE on the held-out
trajectories and the fresh data.

Usage::

    python benchmarks/bench_component_weights.py --n-jobs 2
    python benchmarks/bench_component_weights.py --families toy --n-instances 2 \\
        --noise 0 --out-dir /tmp/w
"""

import argparse
import sys
import time
from pathlib import Path

import bench_generalisation as gen
import joblib
import numpy as np
import pandas as pd
from _common import commit_line, produced_by, save_run, source_stamp
from scipy.stats import spearmanr

from sklearn_nullspace import ConstraintConsistentPolicyCV, NullspaceComponentRegressor
from sklearn_nullspace._weights import held_out_weights, move_weights, visible_share
from sklearn_nullspace.metrics import unconstrained_policy_error

FAMILIES = ("toy", "planar2", "planar3", "planar4")
WAYS = ("uniform", "always", "default")


def run_instance(family, instance, noise, seed, sizes):
    """One row: the visible share, the moves' correlation, each way's errors."""
    drawn = gen.draw_instance(family, instance, noise, seed, sizes)
    data, train, test, fresh = drawn.data, drawn.train, drawn.test, drawn.fresh
    X, U, g = data.X[train], data.U[train], data.groups[train]
    step1 = NullspaceComponentRegressor(random_state=drawn.model_seed).fit(
        X, U, groups=g
    )
    row = dict(family=family, instance=instance, noise=noise)
    held = getattr(step1, "held_out_components_", None)
    if held is None:  # groups too small to hold parts out: no weights
        return row
    V = step1.predict(X, groups=g)
    moved = np.sum((held - V) ** 2, axis=1)
    share = visible_share(U, V, held, g)  # recorded; the library's rule uses it
    row.update(
        visible_share=share,
        moves_vs_truth=spearmanr(moved, np.sum((V - data.ns[train]) ** 2, axis=1))[0],
    )
    for way, w in (
        ("uniform", None),
        ("always", move_weights(moved)),
        ("default", held_out_weights(U, V, held, g)),
    ):
        policy = ConstraintConsistentPolicyCV(random_state=drawn.model_seed)
        policy.fit(X, V, groups=g, sample_weight=w)
        row[f"{way}_heldout"] = unconstrained_policy_error(
            test.pi, policy.predict(test.X)
        )
        row[f"{way}_fresh"] = unconstrained_policy_error(
            fresh.pi, policy.predict(fresh.X)
        )
    return row


def write_markdown(frame, path, *, stamp, argv, wall):
    lines = [
        "# Step 2 weighted by step 1's held-out moves",
        "",
        commit_line(stamp),
        "",
        f"{produced_by('bench_component_weights.py', argv, wall)}; the module "
        "docstring has the ways. Per family and noise: the instances, the "
        "median visible share (and its 10th / 90th percentiles), the median "
        "Spearman correlation of the moves with the true errors, each way's "
        "median held-out nUPE, and its mean log10 ratio to `uniform` on the "
        "held-out trajectories and on the fresh data (negative: better), with "
        "the instances where it is worse than `uniform` by more than 2x.",
        "",
        "| family | noise | instances | visible share: median (p10, p90) "
        "| moves vs truth | way | nUPE held-out | mean log10 vs uniform: "
        "held-out / fresh | worse than uniform by > 2x |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    scored = frame.dropna(subset=["uniform_heldout"])
    for (family, noise), sub in scored.groupby(["family", "noise"], sort=False):
        share = sub.visible_share
        head = (
            f"| {family} | {noise:g} | {len(sub)} | {share.median():.2g} "
            f"({share.quantile(0.1):.2g}, {share.quantile(0.9):.2g}) "
            f"| {sub.moves_vs_truth.median():.2f} "
        )
        for way in WAYS:
            held, fresh = sub[f"{way}_heldout"], sub[f"{way}_fresh"]
            gain = np.log10(held / sub.uniform_heldout).mean()
            gain_fresh = np.log10(fresh / sub.uniform_fresh).mean()
            worse = int((held > 2 * sub.uniform_heldout).sum())
            first = head if way == WAYS[0] else "| | | | | "
            lines.append(
                f"{first}| {way} | {held.median():.2g} "
                f"| {gain:+.2f} / {gain_fresh:+.2f} | {worse} |"
            )
    skipped = len(frame) - len(scored)
    if skipped:
        lines += [
            "",
            f"{skipped} instance(s) had no held-out components (small groups).",
        ]
    text = "\n".join(lines) + "\n"
    path.write_text(text)
    return text


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--families", nargs="+", default=list(FAMILIES))
    parser.add_argument("--n-instances", type=int, default=10)
    parser.add_argument("--noise", type=float, nargs="+", default=[0.0, 0.01, 0.05])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-jobs", type=int, default=1)
    parser.add_argument("--out-dir", type=Path, default=gen.REPO / "benchmarks/results")
    args = parser.parse_args(argv)
    argv = sys.argv[1:] if argv is None else argv
    sizes = gen.instance_sizes()
    stamp = source_stamp()
    start = time.perf_counter()
    rows = joblib.Parallel(n_jobs=args.n_jobs)(
        joblib.delayed(gen.quietly)(run_instance, f, i, noise, args.seed, sizes)
        for f in args.families
        for noise in args.noise
        for i in range(args.n_instances)
    )
    wall = time.perf_counter() - start
    return save_run(
        pd.DataFrame(rows),
        args.out_dir,
        "component_weights",
        write_markdown,
        stamp=stamp,
        argv=argv,
        wall=wall,
    )


if __name__ == "__main__":
    main()
