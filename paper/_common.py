"""Helpers shared by the experiment modules: seeds, trials, result files.

Every results file records the commit that produced it (:func:`commit_stamp`):
markdown files in a first line, CSV files in a ``commit`` column, PNG files in
their ``Source`` metadata.
"""

import csv
import os
import subprocess
import tempfile
from functools import cache

import numpy as np
from joblib import Parallel, delayed
from threadpoolctl import threadpool_limits
from tqdm.auto import tqdm

import sklearn_nullspace

#: Where the runs write by default: ``paper/results`` beside this file.
RESULTS_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results")


def shown_path(path):
    """``path`` relative to the repository's root, for the text of a results file."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    path = os.path.abspath(path)
    return os.path.relpath(path, root) if path.startswith(root + os.sep) else path


@cache
def commit_stamp():
    """The repository's commit, ``-dirty`` if code has uncommitted changes.

    Files under ``paper/results`` and ``benchmarks/results`` do not count:
    they are what the runs write, so a run after another would otherwise
    stamp its files dirty. ``"unknown"`` outside a git checkout. Raises
    ``RuntimeError`` if ``sklearn_nullspace`` is imported from another git
    checkout (an editable install of another worktree): that one's code,
    not this checkout's, would have produced the results.
    """
    here = os.path.dirname(os.path.abspath(__file__))
    root = os.path.dirname(here)
    package_root = os.path.dirname(os.path.dirname(sklearn_nullspace.__file__))
    if os.path.exists(os.path.join(package_root, ".git")) and not os.path.samefile(
        package_root, root
    ):
        raise RuntimeError(
            f"sklearn_nullspace is imported from {package_root}, not from the "
            f"checkout {root}; run with PYTHONPATH={root}."
        )

    def git(*args):
        return subprocess.run(
            ["git", *args], cwd=here, capture_output=True, text=True, check=True
        ).stdout.strip()

    try:
        commit = git("rev-parse", "--short=12", "HEAD")
        changed = git(
            "status",
            "--porcelain",
            "--untracked-files=no",
            "--",
            ":/",
            ":(exclude,top)paper/results",
            ":(exclude,top)benchmarks/results",
        )
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return f"{commit}-dirty" if changed else commit


def trial_seeds(master_seed, n, stream=0):
    """``n`` independent integer seeds drawn from one master seed.

    Parameters
    ----------
    master_seed : int
        The one seed of an experiment.
    n : int
        Number of seeds.
    stream : int, default=0
        Independent streams from the same master seed (e.g. tables vs sweeps).

    Returns
    -------
    seeds : list of int
    """
    seq = np.random.SeedSequence([master_seed, stream])
    return [int(s) for s in seq.generate_state(n, dtype=np.uint32) % (2**31 - 1)]


def run_parallel(func, tasks, *, n_jobs, desc, progress=True):
    """``[func(**task) for task in tasks]`` over joblib workers, with a progress bar.

    Results come back in the order of ``tasks`` whatever the completion order.
    Every call runs with one BLAS thread, as a worker of a process pool gets
    on a 2-core machine, so that a trial's result does not depend on
    ``n_jobs`` or on the machine's core count (step 1 is non-convex, and
    last-bit differences can change the minimum it ends in).

    Parameters
    ----------
    func : callable
        Picklable function (module level).
    tasks : list of dict
        Keyword arguments of each call.
    n_jobs : int
        joblib's ``n_jobs``.
    desc : str
        Progress-bar label.
    progress : bool, default=True
        Show the tqdm bar (on stderr).

    Returns
    -------
    results : list
    """
    indexed = [dict(task, _index=i) for i, task in enumerate(tasks)]
    gen = Parallel(n_jobs=n_jobs, return_as="generator_unordered")(
        delayed(_call_indexed)(func, task) for task in indexed
    )
    results = [None] * len(tasks)
    for i, res in tqdm(gen, total=len(tasks), desc=desc, disable=not progress):
        results[i] = res
    return results


def _call_indexed(func, task):
    task = dict(task)
    i = task.pop("_index")
    with threadpool_limits(1):
        return i, func(**task)


def _atomic(path, write, mode="w"):
    """``write(file)`` into a temporary file beside ``path``, then rename it.

    A run that fails or is interrupted leaves the previous file in place.
    """
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(
        dir=folder, prefix=".tmp-", suffix=os.path.basename(path)
    )
    try:
        with os.fdopen(fd, mode, **({"newline": ""} if "b" not in mode else {})) as f:
            write(f)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise
    return path


def write_csv(path, rows):
    """Write a list of dicts (same keys, in order of the first row) as CSV.

    A ``commit`` column records :func:`commit_stamp`.
    """
    fields = list(rows[0]) + ["commit"]

    def write(f):
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(dict(row, commit=commit_stamp()) for row in rows)

    return _atomic(path, write)


def write_markdown(path, lines):
    """Write ``lines`` as a text file, creating its folder; returns ``path``.

    The first line after the title records :func:`commit_stamp`.
    """
    lines = list(lines)
    at = 1 if lines and lines[0].startswith("#") else 0
    lines[at:at] = ["", f"Commit: `{commit_stamp()}`."]
    return _atomic(path, lambda f: f.write("\n".join(lines) + "\n"))


def save_figure(fig, path):
    """Save a matplotlib figure as PNG with the commit in its metadata."""
    metadata = {"Source": f"sklearn-nullspace {commit_stamp()}"}
    return _atomic(
        path, lambda f: fig.savefig(f, format="png", dpi=120, metadata=metadata), "wb"
    )


def mean_sd(values, fmt="{:.2e}"):
    """``"mean ± s.d."`` of finite values (s.d. with ddof=1, n=1 gives 0)."""
    v = np.asarray(values, dtype=float)
    sd = v.std(ddof=1) if len(v) > 1 else 0.0
    return f"{fmt.format(v.mean())} ± {fmt.format(sd)}"


def paper_cell(pair, fmt="{:.2e}"):
    """Format a paper's ``(mean, sd)`` pair, or ``-`` when absent."""
    if pair is None:
        return "-"
    return f"{fmt.format(pair[0])} ± {fmt.format(pair[1])}"


def uniform_rows(rows):
    """Rows with the union of all keys (missing ones empty), in first-seen order.

    For :func:`write_csv` when methods record different columns.
    """
    keys = []
    for row in rows:
        keys += [k for k in row if k not in keys]
    return [{k: row.get(k, "") for k in keys} for row in rows]
