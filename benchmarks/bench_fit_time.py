"""Step-1 fit time on one planar-arm task space: n = 1440 samples, d = 3.

Fits ``NullspaceComponentRegressor`` with the default settings on the "xy"
task space of ``make_planar_arm(n_trajectories=36)`` (36 trajectories x 40
steps = 1440 samples) for 36 and 100 k-means RBFs, with ``n_jobs=1`` and
``n_jobs=2``, and reports the median wall time of ``--repeats`` fits, the CPU
time, the LM iterations of the kept start and E_ns against the ground truth.
Writes ``benchmarks/results/fit_time.md``, stamped with the commit of the
checkout (see ``_common.py``).

Run: ``python benchmarks/bench_fit_time.py``.
"""

import argparse
import platform
import time
import warnings
from pathlib import Path

import numpy as np
import scipy
import sklearn
from _common import commit_line, source_stamp
from sklearn.exceptions import ConvergenceWarning

from sklearn_nullspace import NullspaceComponentRegressor, RBFFeatures
from sklearn_nullspace.datasets import make_planar_arm
from sklearn_nullspace.metrics import nullspace_error


def measure(n_centers, n_jobs, repeats):
    """Median wall and CPU time of ``repeats`` fits, with the last fit's stats."""
    data = make_planar_arm(n_trajectories=36, task_spaces=("xy",), random_state=0)
    walls, cpus = [], []
    for _ in range(repeats):
        est = NullspaceComponentRegressor(
            RBFFeatures(n_centers), n_jobs=n_jobs, random_state=0
        )
        wall, cpu = time.perf_counter(), time.process_time()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            est.fit(data.X, data.U)
        walls.append(time.perf_counter() - wall)
        cpus.append(time.process_time() - cpu)
    return {
        "n_samples": len(data.X),
        "n_centers": n_centers,
        "n_jobs": n_jobs,
        "wall_s": float(np.median(walls)),
        "cpu_s": float(np.median(cpus)),
        "lm_iterations": int(est.n_iter_[0]),
        "converged": bool(est.converged_[0]),
        "E_ns": nullspace_error(data.ns, est.predict(data.X)),
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--out", default=str(Path(__file__).parent / "results" / "fit_time.md")
    )
    args = parser.parse_args(argv)
    stamp = source_stamp()
    rows = [measure(m, j, args.repeats) for m in (36, 100) for j in (1, 2)]
    lines = [
        "# Step-1 fit time, one planar task space (n = 1440, d = 3)",
        "",
        commit_line(stamp),
        "",
        f"- command: `python benchmarks/bench_fit_time.py --repeats {args.repeats}`",
        f"- machine: {platform.platform()}, {platform.machine()}; Python "
        f"{platform.python_version()}, numpy {np.__version__}, "
        f"scipy {scipy.__version__}, scikit-learn {sklearn.__version__}",
        "- default NullspaceComponentRegressor (init='auto', n_restarts=4), k-means "
        "RBFs fitted on the task space's states; CPU time is the main process's only "
        "(with n_jobs=2 the work is in the worker processes).",
        "",
        "| RBFs | n_jobs | wall time (median) | CPU time | LM iterations (kept start) "
        "| converged | E_ns (train) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['n_centers']} | {r['n_jobs']} | {r['wall_s']:.2f} s "
            f"| {r['cpu_s']:.2f} s | {r['lm_iterations']} | {r['converged']} "
            f"| {r['E_ns']:.2e} |"
        )
    text = "\n".join(lines) + "\n"
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(text)
    print(text)


if __name__ == "__main__":
    main()
