"""What moved between two runs of ``bench_generalisation.py``, instance by instance.

The runs share their instances (same seeds), so each method's held-out
nUPE can be compared per instance: per family, noise level and method, the
medians of both runs, the mean log10 ratio new / old (negative is better)
and the instances more than 10 % better and worse. ``--detail FAMILY
NOISE`` adds one line per instance of that cell, with the chosen relative
ridges.

Usage::

    python benchmarks/compare_generalisation.py git:c9c9580 \\
        benchmarks/results/generalisation.csv --detail toy 0.05

A source is a CSV path or ``git:<commit>`` for the committed
``benchmarks/results/generalisation.csv`` of that commit.
"""

import argparse
import io
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd

REPO = Path(__file__).resolve().parents[1]
KEYS = ["family", "instance", "noise", "method"]
MOVED = np.log10(1.1)  # "better" / "worse": by more than 10 %


def read_run(source):
    """One run's rows, from a CSV path or ``git:<commit>``."""
    if str(source).startswith("git:"):
        text = subprocess.run(
            ["git", "show", f"{source[4:]}:benchmarks/results/generalisation.csv"],
            cwd=REPO,
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        return pd.read_csv(io.StringIO(text))
    return pd.read_csv(source)


def paired(old, new):
    """Rows of both runs joined on the instance, with the log10 ratio."""
    columns = KEYS + ["nUPE_heldout", "rel_alpha"]
    both = old[columns].merge(new[columns], on=KEYS, suffixes=("_old", "_new"))
    both["log10_ratio"] = np.log10(both.nUPE_heldout_new / both.nUPE_heldout_old)
    return both


def summary(both, methods):
    """Per family, noise and method: medians, mean log10 ratio, moved instances."""
    part = both[both.method.isin(methods)]
    return (
        part.groupby(["family", "noise", "method"], sort=False)
        .agg(
            old_median=("nUPE_heldout_old", "median"),
            new_median=("nUPE_heldout_new", "median"),
            mean_log10=("log10_ratio", "mean"),
            better=("log10_ratio", lambda x: int(np.sum(x < -MOVED))),
            worse=("log10_ratio", lambda x: int(np.sum(x > MOVED))),
        )
        .reset_index()
    )


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old", help="CSV path or git:<commit>")
    parser.add_argument("new", help="CSV path or git:<commit>")
    parser.add_argument("--methods", nargs="+", default=["default", "constraint"])
    parser.add_argument("--detail", nargs=2, metavar=("FAMILY", "NOISE"))
    args = parser.parse_args(argv)
    both = paired(read_run(args.old), read_run(args.new))
    table = summary(both, args.methods)
    text = table.to_string(index=False, float_format="{:.3g}".format)
    if args.detail:
        family, noise = args.detail[0], float(args.detail[1])
        cell = both[
            (both.family == family)
            & (both.noise == noise)
            & both.method.isin(args.methods)
        ]
        text += "\n\n" + cell.drop(columns=["family", "noise"]).to_string(
            index=False, float_format="{:.3g}".format
        )
    print(text)
    return table, both


if __name__ == "__main__":
    main()
