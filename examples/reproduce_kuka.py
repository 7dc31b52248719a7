"""Reproduce the paper's 7-DOF KUKA LWR-III experiment: Tables VI and VII.

Towell, Howard & Vijayakumar, "Learning nullspace policies", IROS 2010,
section IV-C: the two-step method beside the direct baseline for the
joint-limit avoidance policies p = 2.0, 1.8, 1.5 under the task spaces
(x, y, z), (x, y, theta_x), (x, z, theta_x) and (y, z, theta_x), with the
paper's numbers beside ours. Writes ``kuka_trials.csv`` and
``kuka_tables.md``. A thin wrapper of ``python -m sklearn_nullspace
reproduce kuka`` (logic in :mod:`sklearn_nullspace.experiments.kuka`).

Usage::

    python examples/reproduce_kuka.py [--trials 20] [--n-jobs 2]
                                      [--out benchmarks/results] [--seed 0]
"""

import sys

from sklearn_nullspace.__main__ import main

if __name__ == "__main__":
    sys.exit(main(["reproduce", "kuka", *sys.argv[1:]]))
