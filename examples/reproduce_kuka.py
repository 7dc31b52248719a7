"""Reproduce the paper's 7-DOF KUKA LWR-III experiment: Tables VI and VII.

Towell, Howard & Vijayakumar, "Learning nullspace policies", IROS 2010,
section IV-C. Runs ``n_trials`` independent trials for each joint-limit
avoidance policy (p = 2.0, 1.8, 1.5) under the task spaces (x, y, z),
(x, y, theta_x), (x, z, theta_x) and (y, z, theta_x): the two-step method
beside the direct baseline, with the paper's numbers printed beside ours.
Writes ``kuka_trials.csv`` and ``kuka_tables.md`` into ``--out``. The logic
lives in :mod:`sklearn_nullspace.experiments.kuka` (also
``python -m sklearn_nullspace reproduce kuka``).

Usage::

    python examples/reproduce_kuka.py [--trials 20] [--n-jobs 2]
                                      [--out benchmarks/results] [--seed 0]
"""

import argparse
import sys

from sklearn_nullspace.experiments import kuka


def main(argv=None):
    """Parse the arguments, run the reproduction and print the files written."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=20, help="trials per policy (paper: 20)")
    parser.add_argument("--n-jobs", type=int, default=2, help="joblib workers over trials")
    parser.add_argument("--out", default="benchmarks/results", help="output directory")
    parser.add_argument("--seed", type=int, default=0, help="master seed")
    args = parser.parse_args(argv)
    paths = kuka.run(args.trials, n_jobs=args.n_jobs, out=args.out, master_seed=args.seed)
    wall = paths.pop("wall_seconds")
    for path in paths.values():
        print(path)
    print(f"wall time: {wall:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
