"""Reproduce the paper's planar 3-link arm experiment: Tables III-V and Fig. 5.

Towell, Howard & Vijayakumar, "Learning nullspace policies", IROS 2010,
section IV-B. Runs ``n_trials`` independent trials (task spaces xy, x_theta,
y_theta), the two-step method (the paper's 100 RBFs, and our 36 RBFs per task
space in step 1) beside the direct baseline, with the paper's numbers printed
beside ours, the nCPE under the unseen task spaces x, y and theta, and the
Fig. 5 rollouts with the policies of the first trial. Writes
``planar_trials.csv``, ``planar_tables.md``, ``planar_fig5.csv`` and
``planar_fig5.png`` into ``--out``. The logic lives in
:mod:`sklearn_nullspace.experiments.planar` (also
``python -m sklearn_nullspace reproduce planar``).

Usage::

    python examples/reproduce_planar.py [--trials 50] [--n-jobs 2]
                                        [--out benchmarks/results] [--seed 0]
"""

import argparse
import sys

from sklearn_nullspace.experiments import planar


def main(argv=None):
    """Parse the arguments, run the reproduction and print the files written."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=50, help="trials (paper: 50)")
    parser.add_argument("--n-jobs", type=int, default=2, help="joblib workers over trials")
    parser.add_argument("--out", default="benchmarks/results", help="output directory")
    parser.add_argument("--seed", type=int, default=0, help="master seed")
    args = parser.parse_args(argv)
    paths = planar.run(args.trials, n_jobs=args.n_jobs, out=args.out, master_seed=args.seed)
    wall = paths.pop("wall_seconds")
    for path in paths.values():
        print(path)
    print(f"wall time: {wall:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
