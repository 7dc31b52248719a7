"""Does step 1 warn when a group is not one constraint family?

``NullspaceComponentRegressor`` warns (``UserWarning``) when a group's
training E1 relative to the energy of its fitted component
(``relative_error_``) exceeds ``MIXED_GROUP_ERROR``: the actions of one task
space are explained by one smooth nullspace component, those of a group that
mixes constraints are not.
This script measures how often the warning fires, per plant and action
noise, for three kinds of group:

- ``one task space``: the generator's own groups (a warning is a false
  alarm);
- ``two task spaces``: the samples of two of the plant's task spaces given
  one label (a task label that lumps two tasks together);
- ``random per sample``: every sample under its own random constraint, all in
  one group (the generator's states, ``A = S J(q)`` with ``S`` random
  orthonormal rows, ``d - 1`` of them for the toy and the planar arm, 3 for
  the 7-DOF arm, the task part ``A^+ A`` of a shuffled true task motion, the
  true policy in the nullspace).

Plants (one new data set per instance seed): the 2-D toy system with three
random constraints and the linear, sinusoidal or limit-cycle policy in turn
(40 trajectories x 40 steps per task space), the paper's planar arm (40 x
40) and the 7-DOF LWR-III (30 x 40, policy ``p = 2``). Noise: the
generators' ``noise`` (Gaussian, that fraction of each column's std, on X
and U).

Usage::

    python benchmarks/bench_mixed_groups.py                  # 10 instances
    python benchmarks/bench_mixed_groups.py --n-instances 2 --out-dir /tmp/b

Writes ``mixed_groups.csv`` (one row per plant x instance x noise x group)
and ``mixed_groups.md`` to ``--out-dir`` (default ``benchmarks/results``),
stamped with the commit.
"""

import argparse
import os
import sys
import time
import warnings
from pathlib import Path

import joblib
import numpy as np
import pandas as pd
from _common import commit_line, source_stamp
from scipy.stats import special_ortho_group
from threadpoolctl import threadpool_limits

from sklearn_nullspace import NullspaceComponentRegressor
from sklearn_nullspace._nullspace import MIXED_GROUP_ERROR
from sklearn_nullspace.datasets import make_kuka_lwr, make_planar_arm, make_toy

TOY_POLICIES = ("linear", "sinusoidal", "limit_cycle")


def make_data(plant, seed, noise):
    """One data set of ``plant`` and the number of rows of its constraints."""
    if plant == "toy":
        policy = TOY_POLICIES[seed % len(TOY_POLICIES)]
        data = make_toy(n_constraints=3, policy=policy, noise=noise, random_state=seed)
        return data, 1
    if plant == "planar":
        return make_planar_arm(noise=noise, random_state=seed), 2
    return make_kuka_lwr(30, 40, noise=noise, random_state=seed), 3


def random_constraint_group(data, rows, rng):
    """Every sample of ``data`` under its own random constraint ``S J(q)``."""
    X = data.X
    d = X.shape[1]
    if hasattr(data.plant, "jacobian"):
        J = np.asarray(data.plant.jacobian(X))
    else:  # the toy: the coordinates themselves
        J = np.broadcast_to(np.eye(d), (len(X), d, d))
    S = np.stack(
        [special_ortho_group.rvs(J.shape[1], random_state=rng)[:rows] for _ in X]
    )
    A = S @ J
    pinv = np.linalg.pinv(A)
    P = pinv @ A
    N = np.eye(d) - P
    # A task motion of the data's size: the task part of a shuffled true one.
    ts = np.einsum("nij,nj->ni", P, data.ts[rng.permutation(len(X))])
    U = ts + np.einsum("nij,nj->ni", N, data.pi)
    return X, U


def step1_errors(X, U, groups, seed):
    """Relative training E1 per group (checked against step 1's warning)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        est = NullspaceComponentRegressor(random_state=seed).fit(X, U, groups)
    warned = any(
        "not explained by one nullspace component" in str(w.message) for w in caught
    )
    if warned != bool(np.any(est.relative_error_ > MIXED_GROUP_ERROR)):
        raise RuntimeError("step 1's warning does not follow relative_error_")
    return dict(zip(est.groups_.tolist(), est.relative_error_, strict=True))


def run_instance(plant, seed, noise):
    """The rows of one plant instance: its groups, a merged pair, a random group."""
    rng = np.random.default_rng(seed)
    data, rows = make_data(plant, seed, noise)
    base = dict(plant=plant, seed=seed, noise=noise)
    out = []
    errors = step1_errors(data.X, data.U, data.groups, seed)
    for group, error in errors.items():
        out.append(dict(base, kind="one task space", group=group, error=error))
    first, second = data.task_spaces[:2]
    merged = np.where(data.groups == second, first, data.groups)
    errors = step1_errors(data.X, data.U, merged, seed)
    pair = f"{first}+{second}"
    out.append(dict(base, kind="two task spaces", group=pair, error=errors[first]))
    X, U = random_constraint_group(data, rows, rng)
    errors = step1_errors(X, U, np.zeros(len(X), dtype=int), seed)
    out.append(dict(base, kind="random per sample", group="all", error=errors[0]))
    for row in out:
        row["warned"] = bool(row["error"] > MIXED_GROUP_ERROR)
    return out


def write_markdown(frame, path, *, wall, command):
    lines = [
        "# Warning for groups that are not one constraint family",
        "",
        commit_line(frame["commit"].iloc[0]),
        "",
        f"Produced by `{command}` "
        f"({frame.seed.nunique()} instances per plant and noise; {wall:.0f} s). "
        "Step 1 warns when a group's training E1 exceeds "
        f"{MIXED_GROUP_ERROR} of its fitted component's energy. Rate: the "
        "fraction of groups warned about (for `one task space` these are false "
        "alarms); relative E1: median and maximum.",
        "",
        "| plant | noise | kind | groups | warned | rel. E1 median | rel. E1 max |",
        "|---|---|---|---|---|---|---|",
    ]
    for (plant, noise, kind), part in frame.groupby(
        ["plant", "noise", "kind"], sort=False
    ):
        lines.append(
            f"| {plant} | {noise:g} | {kind} | {len(part)} | "
            f"{part.warned.mean():.0%} | {part.error.median():.2e} | "
            f"{part.error.max():.2e} |"
        )
    path.write_text("\n".join(lines) + "\n")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-instances", type=int, default=10)
    parser.add_argument("--plants", nargs="+", default=["toy", "planar", "lwr7"])
    parser.add_argument("--noise", type=float, nargs="+", default=[0.0, 0.01, 0.05])
    parser.add_argument("--n-jobs", type=int, default=2)
    parser.add_argument(
        "--out-dir", type=Path, default=Path(__file__).parent / "results"
    )
    args = parser.parse_args(argv)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()

    def one(plant, seed, noise):
        with threadpool_limits(1):
            return run_instance(plant, seed, noise)

    tasks = [
        (plant, seed, noise)
        for plant in args.plants
        for noise in args.noise
        for seed in range(args.n_instances)
    ]
    results = joblib.Parallel(n_jobs=args.n_jobs)(
        joblib.delayed(one)(*task) for task in tasks
    )
    frame = pd.DataFrame([row for rows in results for row in rows])
    frame["commit"] = source_stamp()
    frame.to_csv(args.out_dir / "mixed_groups.csv", index=False)
    wall = time.perf_counter() - start
    command = " ".join(
        ["python benchmarks/bench_mixed_groups.py", *(argv or sys.argv[1:])]
    )
    write_markdown(frame, args.out_dir / "mixed_groups.md", wall=wall, command=command)
    print((args.out_dir / "mixed_groups.md").read_text())
    return frame


if __name__ == "__main__":
    os.environ.setdefault("PYTHONHASHSEED", "0")
    main()
