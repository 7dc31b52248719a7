"""Does step 1's default search find E1's best basin with few trajectories?

``bench_step1_robustness.py`` measures step 1 at the paper's 40 trajectories
per task space. Demonstrations of people are often fewer. Here every task
space of the generalisation bench's instances (the same plants and seeds,
no noise) is fitted on its own by the default
``NullspaceComponentRegressor`` four times: with the instance's own seed
(the one the learner would use) and with seeds 1, 2 and 3. Against the
best of the four, per task space:

- ``missed basin``: the own seed's relative E1 (``relative_error_``) is more
  than 100x the best seed's (and above 1e-10): the search stopped in a
  local minimum that another seed's perturbed starts escape;
- ``E_ns 10x worse``: the own seed's E_ns on its training samples is more
  than 10x the best seed's and above 1e-3, whatever its E1. Where E1 is
  as low as the best's, the components are not identified by E1 on so few
  samples (several near-zero minima, only one at ``ns``).

Usage::

    python benchmarks/bench_step1_seeds.py --n-jobs 2
    python benchmarks/bench_step1_seeds.py --families toy --n-instances 1 \\
        --trajectories 6 --out-dir /tmp/seeds

Writes ``step1_seeds.csv`` (one row per family x instance x trajectories x
task space x seed) and ``step1_seeds.md`` to ``--out-dir`` (default
``benchmarks/results``), stamped with the commit.
"""

import argparse
import sys
import time
from pathlib import Path

import joblib
import numpy as np
import pandas as pd

from sklearn_nullspace import NullspaceComponentRegressor
from sklearn_nullspace.metrics import nullspace_error

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_generalisation as gen  # noqa: E402
from _common import commit_line, produced_by, save_run, source_stamp  # noqa: E402

FAMILIES = ("toy", "planar2", "planar3")
OTHER_SEEDS = (1, 2, 3)
MISSED_E1 = 100.0  # own relative E1 over the best seed's
WORSE_ENS = 10.0  # own E_ns over the best seed's (and above 1e-3)


def run_instance(family, instance, n_trajectories, seed):
    """Every task space of one instance, fitted alone with each seed."""
    draw, make, _, _ = gen.FAMILY_DEFS[family]
    rng = np.random.RandomState([seed, gen.FAMILIES.index(family), instance])
    spec = draw(rng)
    data_seed, _, model_seed = (int(s) for s in rng.randint(2**31 - 1, size=3))
    n_steps = gen.SIZES[family][1]
    data = make(spec, n_trajectories, n_steps, 0.0, data_seed)
    rows = []
    for label in np.unique(data.groups):
        rows_of = data.groups == label
        X, U = data.X[rows_of], data.U[rows_of]
        for k, fit_seed in enumerate((model_seed, *OTHER_SEEDS)):
            step1 = NullspaceComponentRegressor(random_state=fit_seed).fit(X, U)
            rows.append(
                dict(
                    family=family,
                    instance=instance,
                    n_trajectories=n_trajectories,
                    task_space=str(label),
                    own_seed=k == 0,
                    seed=fit_seed,
                    relative_E1=float(step1.relative_error_[0]),
                    E_ns=nullspace_error(data.ns[rows_of], step1.predict(X)),
                    converged=bool(step1.converged_[0]),
                )
            )
    return rows


def summarise(frame):
    """Per task space: the own seed against the best of all seeds."""
    out = []
    keys = ["family", "n_trajectories", "instance", "task_space"]
    for key, sub in frame.groupby(keys, sort=False):
        own = sub[sub.own_seed].iloc[0]
        best_e1, best_ens = sub.relative_E1.min(), sub.E_ns.min()
        out.append(
            dict(
                zip(keys, key, strict=True),
                missed=bool(own.relative_E1 > max(MISSED_E1 * best_e1, 1e-10)),
                worse=bool(own.E_ns > max(WORSE_ENS * best_ens, 1e-3)),
                own_E_ns=own.E_ns,
                best_E_ns=best_ens,
            )
        )
    return pd.DataFrame(out)


def write_markdown(frame, path, *, stamp, argv, wall):
    summary = summarise(frame)
    lines = [
        "# Step 1 with few trajectories: the own seed against three others",
        "",
        commit_line(stamp),
        "",
        produced_by("bench_step1_seeds.py", argv, wall)
        + "; the module docstring has the "
        "criteria. Each task space of the generalisation bench's instances "
        "(no noise) fitted alone by the default step 1 with the instance's "
        f"seed and with seeds {', '.join(map(str, OTHER_SEEDS))}.",
        "",
        "| family | trajectories per task space | task spaces | missed basin | "
        "E_ns 10x worse | median E_ns, own seed | median E_ns, best seed |",
        "|---|---|---|---|---|---|---|",
    ]
    for (family, n_traj), sub in summary.groupby(
        ["family", "n_trajectories"], sort=False
    ):
        lines.append(
            f"| {family} | {n_traj} | {len(sub)} | {int(sub.missed.sum())} | "
            f"{int(sub.worse.sum())} | {sub.own_E_ns.median():.2g} | "
            f"{sub.best_E_ns.median():.2g} |"
        )
    lines.append("")
    text = "\n".join(lines)
    path.write_text(text)
    return text


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--families", nargs="+", default=list(FAMILIES))
    parser.add_argument("--n-instances", type=int, default=8)
    parser.add_argument("--trajectories", type=int, nargs="+", default=[12, 40])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-jobs", type=int, default=1)
    parser.add_argument("--out-dir", type=Path, default=gen.REPO / "benchmarks/results")
    args = parser.parse_args(argv)
    argv = sys.argv[1:] if argv is None else argv
    stamp = source_stamp()
    start = time.perf_counter()
    jobs = [
        (family, instance, n_traj)
        for n_traj in args.trajectories
        for family in args.families
        for instance in range(args.n_instances)
    ]
    results = joblib.Parallel(n_jobs=args.n_jobs)(
        joblib.delayed(gen.quietly)(run_instance, f, i, n, args.seed)
        for f, i, n in jobs
    )
    frame = pd.DataFrame([row for rows in results for row in rows])
    save_run(
        frame,
        args.out_dir,
        "step1_seeds",
        write_markdown,
        stamp=stamp,
        argv=argv,
        wall=time.perf_counter() - start,
    )
    return frame


if __name__ == "__main__":
    main()
