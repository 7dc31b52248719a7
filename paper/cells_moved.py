"""Which table cells did a change move? Two runs of the toy and planar tables.

``python -m paper.cells_moved OLD NEW [--out FILE]`` reads ``toy_trials.csv``
and ``planar_trials.csv`` of two runs (``OLD`` and ``NEW`` are folders, or
``git:<commit>`` for the committed ``paper/results`` of a commit) and, for
every cell of Tables I-V (method x metric, per policy or task space), pairs
the trials by seed and reports the two means, the mean of the per-seed
difference ``new - old`` and its standard error. A cell is *worse* when the
mean difference exceeds its standard error (the check of the defaults issue:
"no paper-table cell worse by more than the standard error of the paired
per-seed difference") and 0.1 % of the old mean: a shift at round-off level
(the exact fits' 1e-12 errors) is not a change. Errors are all "lower is
better".

The toy's Table I cells pool the two groups (``E_ns_g0``, ``E_ns_g1``) as
its table does; only the tables' rows (noise 0, 40 trajectories) count.
"""

import argparse
import io
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from paper._common import commit_stamp

REPO = Path(__file__).resolve().parents[1]
# Mean shifts below this fraction of the old mean are round-off, not change.
RELATIVE = 1e-3

#: experiment -> (pairing keys besides the seed, the cells' metric columns)
TABLES = {
    "toy": (
        ["policy"],
        {
            "E_ns": ["E_ns_g0", "E_ns_g1"],
            "E1": ["E1_g0", "E1_g1"],
            "nUPE": ["nUPE"],
            "nCPE": ["nCPE"],
            "nUPE_traj": ["nUPE_traj"],
            "nCPE_traj": ["nCPE_traj"],
        },
    ),
    "planar": (
        [],
        {
            **{f"E_ns_{s}": [f"E_ns_{s}"] for s in ("xy", "x_theta", "y_theta")},
            **{f"E1_{s}": [f"E1_{s}"] for s in ("xy", "x_theta", "y_theta")},
            "nUPE": ["nUPE"],
            "nCPE": ["nCPE"],
            "nUPE_traj": ["nUPE_traj"],
            "nCPE_traj": ["nCPE_traj"],
            **{f"nCPE_{s}": [f"nCPE_{s}"] for s in ("x", "y", "theta")},
        },
    ),
}


def read_trials(source, experiment):
    """The trials CSV of ``experiment`` from a folder or ``git:<commit>``."""
    name = f"{experiment}_trials.csv"
    if str(source).startswith("git:"):
        commit = str(source)[4:]
        text = subprocess.run(
            ["git", "show", f"{commit}:paper/results/{name}"],
            cwd=REPO,
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        frame = pd.read_csv(io.StringIO(text))
    else:
        frame = pd.read_csv(Path(source) / name)
    if experiment == "toy":
        frame = frame[(frame.noise == 0) & (frame.n_trajectories == 40)]
    return frame


def moved_cells(old, new, experiment):
    """One row per cell: means, paired difference, its standard error."""
    keys, cells = TABLES[experiment]
    rows = []
    for (method, *key), new_sel in new.groupby(["method", *keys], sort=False):
        old_sel = old[old.method == method]
        for k, v in zip(keys, key, strict=True):
            old_sel = old_sel[old_sel[k] == v]
        for cell, columns in cells.items():
            if not all(c in old_sel and c in new_sel for c in columns):
                continue  # a column one of the runs does not have
            pairs = old_sel.merge(new_sel, on="seed", suffixes=("_old", "_new"))
            a = pairs[[f"{c}_old" for c in columns]].to_numpy(float).ravel()
            b = pairs[[f"{c}_new" for c in columns]].to_numpy(float).ravel()
            if len(a) < 2:
                continue
            diff = b - a
            se = diff.std(ddof=1) / np.sqrt(len(diff))
            rows.append(
                dict(
                    experiment=experiment,
                    row=" ".join([*map(str, key), method]),
                    cell=cell,
                    n=len(diff),
                    old=a.mean(),
                    new=b.mean(),
                    diff=diff.mean(),
                    se=se,
                    worse=bool(diff.mean() > max(se, RELATIVE * abs(a.mean()))),
                )
            )
    return pd.DataFrame(rows)


def report(old_source, new_source):
    """Markdown of every moved cell of both experiments."""
    lines = [
        "# Table cells moved between two runs",
        "",
        f"Commit: `{commit_stamp()}`.",
        "",
        f"Old: `{old_source}`; new: `{new_source}` "
        "(`python -m paper.cells_moved`). Mean over the paired trials; diff = "
        "mean of new - old per seed, ± its standard error; worse: diff > SE "
        f"and > {RELATIVE:g} x old.",
        "",
        "| experiment | row | cell | trials | old | new | diff ± SE | worse |",
        "|---|---|---|---|---|---|---|---|",
    ]
    frames = []
    for experiment in TABLES:
        frame = moved_cells(
            read_trials(old_source, experiment),
            read_trials(new_source, experiment),
            experiment,
        )
        frames.append(frame)
        for r in frame.itertuples():
            lines.append(
                f"| {r.experiment} | {r.row} | {r.cell} | {r.n} | {r.old:.3g} "
                f"| {r.new:.3g} | {r.diff:+.2g} ± {r.se:.2g} "
                f"| {'**worse**' if r.worse else ''} |"
            )
    frame = pd.concat(frames, ignore_index=True)
    lines += ["", f"{int(frame.worse.sum())} of {len(frame)} cells worse.", ""]
    return "\n".join(lines), frame


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old", help="folder of trials CSVs, or git:<commit>")
    parser.add_argument("new", help="folder of trials CSVs, or git:<commit>")
    parser.add_argument("--out", type=Path, default=None, help="markdown file")
    args = parser.parse_args(argv)
    text, _ = report(args.old, args.new)
    if args.out is not None:
        args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    sys.exit(main())
