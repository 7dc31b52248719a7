"""Which way of learning the constraint recovers it on tilted 7-DOF arms?

Each configuration is a new 7-DOF problem: the KUKA LWR-III of
:func:`~sklearn_nullspace.datasets.make_kuka_lwr` with the paper's four task
spaces (``xyz``, ``xy_thetax``, ``xz_thetax``, ``yz_thetax``), each expressed
in its own task frame tilted against the base by a random rotation of up to
``--max-angle`` degrees (:func:`~sklearn_nullspace.datasets.random_task_frames`),
around a random posture (the default posture plus ``U[-0.2, 0.2]`` rad per
joint), policy ``p = 2``. So ``A = Lambda J`` with ``Lambda`` *not* a selection
of the Jacobian's rows. Step 1 is the KUKA experiment's (50 k-means RBFs per
task space, ``anchor=1e-4``), fitted on 90 % of the trajectories; every
alternative gets step 1's components ``v`` (and, where it says so, the actions
``u``) of those trajectories and the geometric Jacobian as candidate rows, no
other ground truth, and is scored on the held-out trajectories by the
subspace error ``mean ||N_hat - N||_F^2`` per task space.

Alternatives:

- ``closed form``: ``Lambda`` the 3 eigenvectors of ``sum (Phi v)(Phi v)^T``
  with the smallest eigenvalues (rows of ``J`` scaled to unit RMS norm);
- ``axes selection``: the 3 of the 6 (scaled) rows of ``J`` along which
  ``J v`` has least energy;
- ``v only (LM)``: ``TaskConstraintEstimator(J, n_constraints=3)`` fitted on
  ``v``: the projector's energy objective, refined by Levenberg-Marquardt;
- ``joint, c = 3``: the same with ``actions=u``: the constraint fitted jointly
  with a per-group policy model to the actions;
- ``joint, auto``: the same with ``n_constraints="auto"``.

A configuration passes when the mean subspace error is at most 1e-3 in every
task space. For ``joint, auto`` the script also fits the whole constraint-aware
two-step learner (the same step 1, frozen; step 2 the paper's local linear
models with the learnt projections) and reports its constrained policy error
nCPE on the held-out trajectories, beside the same learner without the
constraint.

Usage::

    python benchmarks/bench_constraint.py                   # 20 configurations
    python benchmarks/bench_constraint.py --n-configs 2 --out-dir /tmp/b

Writes ``constraint_alternatives.csv`` (one row per configuration x
alternative x task space) and ``constraint_alternatives.md`` to ``--out-dir``
(default ``benchmarks/results``), stamped with the commit.
"""

import argparse
import itertools
import os
import sys
import time
import warnings
from pathlib import Path

import joblib
import numpy as np
import pandas as pd
from sklearn.exceptions import ConvergenceWarning
from sklearn.frozen import FrozenEstimator
from threadpoolctl import threadpool_limits

from sklearn_nullspace import (
    ConstraintConsistentPolicy,
    NullspaceComponentRegressor,
    RBFFeatures,
    TaskConstraintEstimator,
    TwoStepNullspaceLearner,
)
from sklearn_nullspace.datasets import (
    LWR_DEFAULT_POSTURE,
    make_kuka_lwr,
    random_task_frames,
)
from sklearn_nullspace.metrics import constrained_policy_error, subspace_error

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import commit_line, source_stamp  # noqa: E402

TASK_SPACES = ("xyz", "xy_thetax", "xz_thetax", "yz_thetax")
THRESHOLD = 1e-3
ALTERNATIVES = (
    "closed form",
    "axes selection",
    "v only (LM)",
    "joint, c = 3",
    "joint, auto",
)


def _projector(A):
    pinv = np.linalg.pinv(A)
    return np.eye(A.shape[-1]) - pinv @ A


def _scaled_rows(J):
    scale = np.sqrt(np.mean(np.sum(J**2, axis=2), axis=0))
    return J / scale[None, :, None]


def closed_form(J, v, c=3):
    """``Lambda`` (c, 6) of the scaled rows: least energy of ``Phi v``."""
    w = np.einsum("nrd,nd->nr", _scaled_rows(J), v)
    return np.linalg.eigh(w.T @ w)[1][:, :c].T


def axes_selection(J, v, c=3):
    """The ``c`` scaled rows of least energy, as a selection ``Lambda``."""
    w = np.einsum("nrd,nd->nr", _scaled_rows(J), v)
    energy = np.sum(w**2, axis=0)
    best = min(
        itertools.combinations(range(J.shape[1]), c),
        key=lambda s: energy[list(s)].sum(),
    )
    return np.eye(J.shape[1])[list(best)]


def run_config(seed, max_angle, n_trajectories):
    rng = np.random.RandomState(seed)
    posture = LWR_DEFAULT_POSTURE + rng.uniform(-0.2, 0.2, size=7)
    frames = random_task_frames(TASK_SPACES, np.radians(max_angle), rng)
    data = make_kuka_lwr(
        n_trajectories,
        40,
        p=2.0,
        alpha=0.015,
        task_spaces=TASK_SPACES,
        posture=posture,
        task_frames=frames,
        random_state=rng,
    )
    trajectories = np.unique(data.trajectory)
    held = rng.permutation(trajectories)[: max(1, len(trajectories) // 10)]
    test = np.isin(data.trajectory, held)
    X, U, g = data.X[~test], data.U[~test], data.groups[~test]
    Xt, gt = data.X[test], data.groups[test]
    jac = data.plant.jacobian
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        step1 = NullspaceComponentRegressor(
            RBFFeatures(50), anchor=1e-4, n_jobs=1, random_state=seed
        ).fit(X, U, groups=g)
    V = step1.predict(X, groups=g)
    rows = []

    def record(name, N_hat, seconds, chosen, **extra):
        for space in TASK_SPACES:
            m = gt == space
            rows.append(
                dict(
                    config=seed,
                    alternative=name,
                    task_space=space,
                    subspace_error=subspace_error(data.N[test][m], N_hat[m]),
                    n_constraints=chosen.get(space, 3),
                    seconds=seconds,
                    **extra,
                )
            )

    for name, fn in (("closed form", closed_form), ("axes selection", axes_selection)):
        start = time.perf_counter()
        N_hat = np.zeros((len(Xt), 7, 7))
        for space in TASK_SPACES:
            m, mt = g == space, gt == space
            J = jac(X[m])
            scale = np.sqrt(np.mean(np.sum(J**2, axis=2), axis=0))
            lam = fn(J, V[m]) / scale[None, :]
            N_hat[mt] = _projector(np.einsum("cr,nrd->ncd", lam, jac(Xt[mt])))
        record(name, N_hat, time.perf_counter() - start, {})
    for name, kwargs in (
        ("v only (LM)", dict(n_constraints=3)),
        ("joint, c = 3", dict(n_constraints=3, actions=True)),
        ("joint, auto", dict(actions=True)),
    ):
        actions = U if kwargs.pop("actions", False) else None
        start = time.perf_counter()
        est = TaskConstraintEstimator(jac, random_state=seed, **kwargs).fit(
            X, V, groups=g, actions=actions
        )
        seconds = time.perf_counter() - start
        chosen = dict(zip(est.groups_, est.n_constraints_.tolist(), strict=True))
        extra = {}
        if name == "joint, auto":
            extra = policy_errors(step1, est, X, U, g, Xt, data.pi[test], data.N[test])
        record(name, est.predict_projection(Xt, gt), seconds, chosen, **extra)
    return rows


def policy_errors(step1, constraint, X, U, g, Xt, pi_t, N_t):
    """nCPE of the two-step learner with and without the learnt constraint."""
    out = {}
    for key, c in (("nCPE_constraint", constraint), ("nCPE_plain", None)):
        learner = TwoStepNullspaceLearner(
            FrozenEstimator(step1),
            ConstraintConsistentPolicy(model="local_linear", sigma2=0.25),
            constraint=None if c is None else FrozenEstimator(c),
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            learner.fit(X, U, g)
        out[key] = constrained_policy_error(pi_t, learner.predict(Xt), N_t)
    return out


def write_markdown(frame, path, *, max_angle, n_trajectories, wall):
    per_config = (
        frame.groupby(["alternative", "config"])
        .agg(worst=("subspace_error", "max"), seconds=("seconds", "first"))
        .reset_index()
    )
    lines = [
        "# Learning the constraint on tilted 7-DOF arms: the alternatives",
        "",
        commit_line(source_stamp()),
        "",
        "Produced by `python benchmarks/bench_constraint.py` "
        f"({frame.config.nunique()} configurations: random task frames up to "
        f"{max_angle} degrees, random "
        f"postures, {n_trajectories} trajectories x 40 steps per task space, p = 2; "
        "step 1 the KUKA experiment's). Subspace error `mean ||N_hat - N||_F^2` on "
        "held-out trajectories; a configuration passes when it is at most "
        f"{THRESHOLD:g} in every task space. Wall time {wall:.0f} s.",
        "",
        "| alternative | configurations passed | median worst-space error | "
        "90th pct worst-space error | spaces recovered | mean time (s) |",
        "|---|---|---|---|---|---|",
    ]
    for name in ALTERNATIVES:
        sub = per_config[per_config.alternative == name]
        spaces = frame[frame.alternative == name]
        lines.append(
            f"| {name} | {int((sub.worst <= THRESHOLD).sum())} / {len(sub)} | "
            f"{sub.worst.median():.1e} | {sub.worst.quantile(0.9):.1e} | "
            f"{int((spaces.subspace_error <= THRESHOLD).sum())} / {len(spaces)} | "
            f"{sub.seconds.mean():.1f} |"
        )
    lines += ["", "## Per task space (median subspace error)", ""]
    table = frame.pivot_table(
        index="alternative",
        columns="task_space",
        values="subspace_error",
        aggfunc="median",
    ).reindex(list(ALTERNATIVES))
    lines.append("| alternative | " + " | ".join(TASK_SPACES) + " |")
    lines.append("|---|" + "---|" * len(TASK_SPACES))
    for name, row in table.iterrows():
        lines.append(
            f"| {name} | " + " | ".join(f"{row[s]:.1e}" for s in TASK_SPACES) + " |"
        )
    auto = frame[frame.alternative == "joint, auto"]
    per = auto.groupby("config")[["nCPE_constraint", "nCPE_plain"]].first()
    lines += [
        "",
        f"`joint, auto` chose 3 constraints in {int((auto.n_constraints == 3).sum())} "
        f"of {len(auto)} task spaces.",
        "",
        "## The two-step learner's policy on held-out trajectories (nCPE)",
        "",
        "| learner | median | 90th pct | max |",
        "|---|---|---|---|",
    ]
    for key, label in (
        ("nCPE_constraint", "with the learnt constraint (`joint, auto`)"),
        ("nCPE_plain", "without a constraint"),
    ):
        v = per[key]
        lines.append(
            f"| {label} | {v.median():.2e} | {v.quantile(0.9):.2e} | {v.max():.2e} |"
        )
    lines.append("")
    path.write_text("\n".join(lines))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-configs", type=int, default=20)
    parser.add_argument("--max-angle", type=float, default=45.0)
    parser.add_argument("--n-trajectories", type=int, default=100)
    parser.add_argument("--n-jobs", type=int, default=2)
    parser.add_argument(
        "--out-dir", type=Path, default=Path(__file__).parent / "results"
    )
    args = parser.parse_args(argv)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()

    def one(seed):
        with threadpool_limits(1):
            return run_config(seed, args.max_angle, args.n_trajectories)

    results = joblib.Parallel(n_jobs=args.n_jobs)(
        joblib.delayed(one)(seed) for seed in range(args.n_configs)
    )
    frame = pd.DataFrame([row for rows in results for row in rows])
    frame["commit"] = source_stamp()
    wall = time.perf_counter() - start
    frame.to_csv(args.out_dir / "constraint_alternatives.csv", index=False)
    write_markdown(
        frame,
        args.out_dir / "constraint_alternatives.md",
        max_angle=args.max_angle,
        n_trajectories=args.n_trajectories,
        wall=wall,
    )
    print((args.out_dir / "constraint_alternatives.md").read_text())


if __name__ == "__main__":
    os.environ.setdefault("PYTHONHASHSEED", "0")
    main()
