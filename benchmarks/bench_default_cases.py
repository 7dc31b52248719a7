"""The defaults on the cases that showed them failing, before and after.

The defaults issue opened with a new user's first fits: the library's
default learner on the paper's planar arm (``make_planar_arm``, seeded) and
on planar arms with other links, targets and task spaces. This script fits
them as that user would and scores them as users meet them:

- the paper's arm, ``make_planar_arm(random_state=0)``: on a random 10 % of
  the samples (``train_test_split``, the paper's protocol), on 20 % of the
  trajectories held out whole (``GroupShuffleSplit``), each for split seeds
  0, 1 and 2, and on a fresh data set (``random_state=1``) for the model
  fitted on all of ``random_state=0``;
- a 2-link arm with three task spaces, the rows ``[1 0]``, ``[0 1]`` and
  ``[1 1] / sqrt(2)`` of its ``(x, y)`` Jacobian (links 1 and 0.8 m,
  attractor (20, -30) degrees);
- 3-link arms with links (0.8, 1.2, 0.6) m and the attractor (20, -15, 25)
  degrees, under the task spaces xy / x-theta / y-theta and
  xy / x / y-theta;

each on held-out trajectories (20 %, seed 0) and on fresh data. Methods:

- ``before``: ``TwoStepNullspaceLearner(NullspaceComponentRegressor(
  smoothing=1e-4, random_state=0), ConstraintConsistentPolicy(
  random_state=0))``, step 2's ridge by GCV: the default before
  ``ConstraintConsistentPolicyCV`` and ``smoothing="auto"``;
- ``fixed smoothing``: ``TwoStepNullspaceLearner(NullspaceComponentRegressor(
  smoothing=1e-4, random_state=0))``: the default before step 1's
  smoothing weight was chosen by held-out E1 (``smoothing="auto"``);
- ``default``: ``TwoStepNullspaceLearner(NullspaceComponentRegressor(
  random_state=0))``, every setting at its default;
- ``jacobian``: the default with ``constraint=TaskConstraintEstimator(
  arm.plant.jacobian, random_state=0)``;
- ``direct``: the paper's direct regression (``paper.planar.make_direct``);
- ``true ns``: the default step 2 (``ConstraintConsistentPolicyCV``) fitted
  on the true nullspace components: what step 2 reaches once step 1 is
  exact.

Usage::

    python benchmarks/bench_default_cases.py [--out-dir DIR]

Writes ``default_cases.csv`` and ``default_cases.md`` to ``--out-dir``
(default ``benchmarks/results``), stamped with the commit.
"""

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
from sklearn.exceptions import ConvergenceWarning
from sklearn.model_selection import GroupShuffleSplit, train_test_split

from sklearn_nullspace import (
    ConstraintConsistentPolicy,
    ConstraintConsistentPolicyCV,
    NullspaceComponentRegressor,
    TaskConstraintEstimator,
    TwoStepNullspaceLearner,
)
from sklearn_nullspace.datasets import make_planar_arm
from sklearn_nullspace.metrics import (
    constrained_policy_error,
    unconstrained_policy_error,
)

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import REPO, commit_line, source_stamp  # noqa: E402

sys.path.insert(0, str(REPO))
from paper import planar as paper_planar  # noqa: E402

METHODS = ("before", "fixed smoothing", "default", "jacobian", "direct", "true ns")
ARMS = {
    "paper's arm": {},
    "2-link, rows [1 0] / [0 1] / [1 1]/sqrt2": dict(
        link_lengths=(1.0, 0.8),
        attractor_deg=(20.0, -30.0),
        task_spaces=[
            np.array([[1.0, 0.0, 0.0]]),
            np.array([[0.0, 1.0, 0.0]]),
            np.array([[1.0, 1.0, 0.0]]) / np.sqrt(2.0),
        ],
    ),
    "3-link, xy / x-theta / y-theta": dict(
        link_lengths=(0.8, 1.2, 0.6),
        attractor_deg=(20.0, -15.0, 25.0),
        task_spaces=("xy", "x_theta", "y_theta"),
    ),
    "3-link, xy / x / y-theta": dict(
        link_lengths=(0.8, 1.2, 0.6),
        attractor_deg=(20.0, -15.0, 25.0),
        task_spaces=("xy", "x", "y_theta"),
    ),
}


def fit(method, data, train):
    """The fitted model of ``method`` on the rows ``train`` of ``data``."""
    X, U, g = data.X[train], data.U[train], data.groups[train]
    step1 = NullspaceComponentRegressor(random_state=0)
    if method == "before":
        policy = ConstraintConsistentPolicy(random_state=0)
        step1.set_params(smoothing=1e-4)
        return TwoStepNullspaceLearner(step1, policy).fit(X, U, g)
    if method == "fixed smoothing":
        step1.set_params(smoothing=1e-4)
    if method in ("default", "fixed smoothing"):
        return TwoStepNullspaceLearner(step1).fit(X, U, g)
    if method == "jacobian":
        constraint = TaskConstraintEstimator(data.plant.jacobian, random_state=0)
        return TwoStepNullspaceLearner(step1, constraint=constraint).fit(X, U, g)
    if method == "direct":
        return paper_planar.make_direct(0).fit(X, U)
    return ConstraintConsistentPolicyCV(random_state=0).fit(X, data.ns[train], g)


def scores(model, data, rows):
    """nUPE and nCPE of ``model`` at the rows ``rows`` of ``data``."""
    pi = model.predict(data.X[rows])
    return (
        unconstrained_policy_error(data.pi[rows], pi),
        constrained_policy_error(data.pi[rows], pi, data.N[rows]),
    )


def run(arms=tuple(ARMS), n_trajectories=40):
    """One row per arm x protocol x split seed x method."""
    records = []
    for arm in arms:
        params = dict(ARMS[arm], n_trajectories=n_trajectories)
        data = make_planar_arm(random_state=0, **params)
        fresh = make_planar_arm(random_state=1, **params)
        everything = np.arange(len(data.X))
        protocols = [("held-out trajectories", 0)]
        if arm == "paper's arm":
            protocols = [("random 10 %", s) for s in range(3)] + [
                ("held-out trajectories", s) for s in range(3)
            ]
        for protocol, seed in protocols:
            if protocol == "random 10 %":
                train, test = train_test_split(
                    everything, test_size=0.1, random_state=seed
                )
            else:
                split = GroupShuffleSplit(1, test_size=0.2, random_state=seed)
                train, test = next(split.split(data.X, groups=data.trajectory))
            for method in METHODS:
                model = fit(method, data, train)
                nupe, ncpe = scores(model, data, test)
                fresh_nupe, fresh_ncpe = scores(model, fresh, np.arange(len(fresh.X)))
                records.append(
                    dict(
                        arm=arm,
                        protocol=protocol,
                        split_seed=seed,
                        method=method,
                        nUPE=nupe,
                        nCPE=ncpe,
                        nUPE_fresh=fresh_nupe,
                        nCPE_fresh=fresh_ncpe,
                    )
                )
    return pd.DataFrame(records)


def write_markdown(frame, path, stamp):
    """nUPE per case and method (split seeds side by side), then fresh data."""
    lines = [
        "# The defaults on the cases that showed them failing",
        "",
        commit_line(stamp),
        "",
        "Produced by `python benchmarks/bench_default_cases.py` (module "
        "docstring: the arms, methods and splits). nUPE on the test rows; "
        "several split seeds are separated by ` / `; `fresh`: the model of "
        "the held-out-trajectory split (seed 0) scored on a fresh data set "
        "of the same arm (`random_state=1`).",
        "",
        "| arm | protocol | " + " | ".join(METHODS) + " |",
        "|---|---|" + "---|" * len(METHODS),
    ]
    for (arm, protocol), sub in frame.groupby(["arm", "protocol"], sort=False):
        cells = [
            " / ".join(f"{v:.2g}" for v in sub[sub.method == m].nUPE) for m in METHODS
        ]
        lines.append(f"| {arm} | {protocol} | " + " | ".join(cells) + " |")
    held = frame[(frame.protocol == "held-out trajectories") & (frame.split_seed == 0)]
    for arm, sub in held.groupby("arm", sort=False):
        cells = [f"{sub[sub.method == m].nUPE_fresh.iloc[0]:.2g}" for m in METHODS]
        lines.append(f"| {arm} | fresh | " + " | ".join(cells) + " |")
    lines += [
        "",
        "nCPE on held-out trajectories (split seed 0):",
        "",
        "| arm | " + " | ".join(METHODS) + " |",
        "|---|" + "---|" * len(METHODS),
    ]
    for arm, sub in held.groupby("arm", sort=False):
        cells = [f"{sub[sub.method == m].nCPE.iloc[0]:.2g}" for m in METHODS]
        lines.append(f"| {arm} | " + " | ".join(cells) + " |")
    lines.append("")
    text = "\n".join(lines)
    path.write_text(text)
    return text


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out-dir", type=Path, default=Path(__file__).parent / "results"
    )
    parser.add_argument(
        "--arms",
        type=int,
        nargs="+",
        default=list(range(len(ARMS))),
        help="indices of the arms to run (default: all)",
    )
    parser.add_argument(
        "--n-trajectories",
        type=int,
        default=40,
        help="trajectories per task space (default: the generator's 40)",
    )
    args = parser.parse_args(argv)
    stamp = source_stamp()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        frame = run([list(ARMS)[i] for i in args.arms], args.n_trajectories)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    frame.insert(0, "commit", stamp)
    frame.to_csv(args.out_dir / "default_cases.csv", index=False)
    text = write_markdown(frame, args.out_dir / "default_cases.md", stamp)
    print(text)
    return frame, text


if __name__ == "__main__":
    main()
