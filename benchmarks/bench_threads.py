"""Determinism across backends, n_jobs and BLAS threads; the cost of one thread.

Every public fit, predict, score and transform of the package runs with one
BLAS and one OpenMP thread (``sklearn_nullspace/_threads.py``). This script
measures what that buys and what it costs, and writes
``benchmarks/results/threads.md``:

1. *Determinism*: the two-step learner (step 1 with ``n_jobs``, k-means RBFs,
   restarts) fitted on a planar arm under every joblib backend (sequential,
   loky, threading, and Dask when ``distributed`` is installed), ``n_jobs`` 1
   and 2, and the process's BLAS at its default, 1 and 2 threads: the largest
   absolute difference of its nullspace components and policy from the
   sequential one-thread fit.
2. *Cost*: the same fits' wall time with the one-thread limit against the
   limit lifted outside the LM runs (what the package did before: LM runs on
   one BLAS thread, k-means, orthonormalisation, step 2 and predictions on
   the process's default threads), median of ``--repeats`` runs, on the
   planar arm and on one planar task space of 1e5 samples.

Usage::

    python benchmarks/bench_threads.py [--repeats 3] [--out DIR] [--quick]
"""

import argparse
import contextlib
import platform
import statistics
import time
import warnings
from pathlib import Path

import joblib
import numpy as np
from _common import commit_line, source_stamp
from sklearn.exceptions import ConvergenceWarning
from threadpoolctl import threadpool_limits

import sklearn_nullspace._basis as basis_module
import sklearn_nullspace._local as local_module
import sklearn_nullspace._nullspace as nullspace_module
import sklearn_nullspace._policy as policy_module
import sklearn_nullspace._two_step as two_step_module
from sklearn_nullspace import (
    ConstraintConsistentPolicy,
    NullspaceComponentRegressor,
    RBFFeatures,
    TwoStepNullspaceLearner,
)
from sklearn_nullspace.datasets import make_planar_arm

OUT = Path(__file__).resolve().parent / "results"


def _learner(n_jobs):
    return TwoStepNullspaceLearner(
        NullspaceComponentRegressor(RBFFeatures(36), n_jobs=n_jobs, random_state=0),
        ConstraintConsistentPolicy(RBFFeatures(100, random_state=0)),
    )


def _fit(data, n_jobs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        learner = _learner(n_jobs).fit(data.X, data.U, data.groups)
    return learner.predict_nullspace(data.X, data.groups), learner.predict(data.X)


def _backends():
    names = ["sequential", "loky", "threading"]
    try:
        import distributed  # noqa: F401
    except ImportError:
        return names
    return names + ["dask"]


@contextlib.contextmanager
def _backend(name):
    if name != "dask":
        with joblib.parallel_config(backend=name):
            yield
        return
    from distributed import Client, LocalCluster

    with (
        LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cl,
        Client(cl),
        joblib.parallel_config(backend="dask"),
    ):
        yield


@contextlib.contextmanager
def _unpinned():
    """The package as before the one-thread policy: only the LM runs pinned.

    The public methods carry ``single_threaded_method``; their originals
    (``__wrapped__``) run on the process's default threads.
    """
    modules = [basis_module, local_module, nullspace_module, policy_module]
    saved = {}
    for module in [*modules, two_step_module]:
        for cls in vars(module).values():
            if not isinstance(cls, type) or cls.__module__ != module.__name__:
                continue
            for attr, fn in list(vars(cls).items()):
                if callable(fn) and hasattr(fn, "__wrapped__"):
                    saved[(cls, attr)] = fn
                    setattr(cls, attr, fn.__wrapped__)
    try:
        yield
    finally:
        for (cls, attr), fn in saved.items():
            setattr(cls, attr, fn)


def determinism(data):
    with joblib.parallel_config(backend="sequential"), threadpool_limits(1):
        reference = _fit(data, 1)
    rows = []
    for backend in _backends():
        for n_jobs in (1, 2):
            for blas in (None, 1, 2):
                with _backend(backend), threadpool_limits(blas):
                    ns, pi = _fit(data, n_jobs)
                diff = max(
                    float(np.abs(ns - reference[0]).max()),
                    float(np.abs(pi - reference[1]).max()),
                )
                rows.append(
                    (backend, n_jobs, "default" if blas is None else blas, diff)
                )
                print(rows[-1], flush=True)
    return rows


def _median_seconds(fn, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def cost(repeats, quick=False):
    arm = make_planar_arm(n_trajectories=5 if quick else 40, random_state=0)
    n_big = 2_000 if quick else 100_000
    big = make_planar_arm(
        n_trajectories=n_big // 40, task_spaces=("xy",), random_state=0
    )
    cases = [
        (f"two-step, planar arm (n = {len(arm.X)}), n_jobs=1", lambda: _fit(arm, 1)),
        (f"two-step, planar arm (n = {len(arm.X)}), n_jobs=2", lambda: _fit(arm, 2)),
        (
            f"step 1, one task space (n = {n_big}), 36 RBFs",
            lambda: NullspaceComponentRegressor(random_state=0).fit(big.X, big.U),
        ),
    ]
    rows = []
    for name, fn in cases:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            pinned = _median_seconds(fn, repeats)
            with _unpinned():
                free = _median_seconds(fn, repeats)
        rows.append((name, pinned, free))
        print(rows[-1], flush=True)
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", default=str(OUT))
    parser.add_argument("--quick", action="store_true", help="tiny sizes (smoke test)")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    data = make_planar_arm(n_trajectories=3 if args.quick else 20, random_state=0)
    det = determinism(data)
    costs = cost(args.repeats, quick=args.quick)
    lines = [
        "# Threads: bit-identical results, and what one thread costs",
        "",
        commit_line(source_stamp()),
        "",
        f"- command: `python benchmarks/bench_threads.py --repeats {args.repeats}`",
        f"- machine: {platform.platform()}, {joblib.cpu_count()} CPUs",
        f"- wall time: {time.perf_counter() - start:.0f} s",
        "",
        "## Determinism",
        "",
        "Two-step learner (36 k-means RBFs per task space, 4 restarts, 100-RBF "
        "policy) on `make_planar_arm(n_trajectories=20, random_state=0)`: the "
        "largest absolute difference of its nullspace components and policy "
        "from the sequential fit with one BLAS thread.",
        "",
        "| backend | n_jobs | process BLAS threads | max abs difference |",
        "|---|---|---|---|",
    ]
    lines += [f"| {b} | {j} | {t} | {d:.1e} |" for b, j, t, d in det]
    lines += [
        "",
        "## Cost of one thread",
        "",
        "Wall time, median of the repeats: the package's one-thread policy "
        "against the limit lifted outside the LM runs (the LM runs always use "
        "one BLAS thread).",
        "",
        "| fit | one thread | default threads | ratio |",
        "|---|---|---|---|",
    ]
    lines += [f"| {n} | {p:.2f} s | {f:.2f} s | {p / f:.2f} |" for n, p, f in costs]
    path = Path(args.out) / "threads.md"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    print(path)
    return det, costs


if __name__ == "__main__":
    main()
