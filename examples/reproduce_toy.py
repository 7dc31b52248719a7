"""Reproduce the paper's toy experiment: Tables I and II and Fig. 4.

Towell, Howard & Vijayakumar, "Learning nullspace policies", IROS 2010,
section IV-A. Runs ``n_trials`` independent trials per nullspace policy
(linear, sinusoidal, limit cycle), the two-step method beside the direct
baseline, with the paper's numbers printed beside ours, and the Fig. 4
sweeps (limit cycle vs noise and vs the number of trajectories). Writes
``toy_trials.csv``, ``toy_tables.md``, ``toy_fig4.csv`` and ``toy_fig4.png``
into ``--out``. The logic lives in :mod:`sklearn_nullspace.experiments.toy`
(also ``python -m sklearn_nullspace reproduce toy``).

Usage::

    python examples/reproduce_toy.py [--trials 50] [--fig-trials 10] [--n-jobs 2]
                                     [--out benchmarks/results] [--seed 0]
"""

import argparse
import sys

from sklearn_nullspace.experiments import toy


def main(argv=None):
    """Parse the arguments, run the reproduction and print the files written."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=50, help="trials per policy (paper: 50)")
    parser.add_argument("--fig-trials", type=int, default=10, help="trials per Fig. 4 point")
    parser.add_argument("--n-jobs", type=int, default=2, help="joblib workers over trials")
    parser.add_argument("--out", default="benchmarks/results", help="output directory")
    parser.add_argument("--seed", type=int, default=0, help="master seed")
    args = parser.parse_args(argv)
    paths = toy.run(args.trials, n_jobs=args.n_jobs, out=args.out, master_seed=args.seed,
                    fig_trials=args.fig_trials)
    wall = paths.pop("wall_seconds")
    for path in paths.values():
        print(path)
    print(f"wall time: {wall:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
