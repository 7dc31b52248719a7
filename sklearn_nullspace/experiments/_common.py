"""Helpers shared by the experiment modules: seeds, parallel trials, tables."""

import csv
import os

import numpy as np
from joblib import Parallel, delayed
from tqdm.auto import tqdm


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
    return i, func(**task)


def write_csv(path, rows):
    """Write a list of dicts (same keys, in order of the first row) as CSV."""
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fields = list(rows[0])
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)


def write_markdown(path, lines):
    """Write ``lines`` as a text file, creating its folder; returns ``path``."""
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")
    return path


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
