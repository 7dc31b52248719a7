"""Compare two of ``bench_ridge_rules.py``'s rules over several of its runs.

Each run (``ridge_rules_<start>.csv``) holds 20 instances per family; the
rules were chosen on some runs and checked on others, so the comparison is
printed per run beside the pooled one. Two tables:

- the mean log10 ratio of ``--rule``'s held-out nUPE to ``--against``'s, per
  family and noise level, one column per run (negative: ``--rule`` is
  better);
- the regret of every rule, the mean log10 ratio of its held-out nUPE to
  ``step1_best`` (the best ridge of the grid, judged on the truth), in
  decades, per family without noise and pooled over everything.

Usage::

    python benchmarks/summarise_ridge_rules.py \\
        benchmarks/results/ridge_rules_{0,20,40}.csv

Writes ``<--name>.md`` (default ``ridge_rules_summary``) to ``--out-dir``
(default ``benchmarks/results``). Reads only the CSVs: no fit is rerun.
"""

import argparse
import shlex
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import commit_line, read_runs  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
FAMILY_NAMES = {
    "toy": "2-D toys",
    "planar2": "planar 2-link arms",
    "planar3": "planar 3-link arms",
    "planar4": "planar 4-link arms",
}


def load(paths):
    """The runs' rows, each labelled with its instance range, and the regret."""
    frame = read_runs(paths)
    instances = frame.groupby("file").instance
    frame["run"] = instances.transform(lambda x: f"{x.min()}-{x.max()}")
    frame["regret"] = np.log10(frame.nUPE_heldout / frame.best_nUPE)
    return frame


def _by_instance(frame, rule):
    keys = ["run", "family", "noise", "instance"]
    rows = frame[frame.rule == rule]
    if rows.empty:
        raise ValueError(f"no rule {rule!r} in the runs: {sorted(frame.rule.unique())}")
    return rows.set_index(keys).nUPE_heldout


def write_markdown(frame, path, *, rule, against, argv):
    log = np.log10(_by_instance(frame, rule) / _by_instance(frame, against))
    runs = list(dict.fromkeys(frame.run))
    lines = [
        "# Step 2's ridge rules over several runs",
        "",
        commit_line(frame.commit.iloc[0]),
        "",
        "Produced by `python benchmarks/summarise_ridge_rules.py "
        + shlex.join(argv)
        + "` from the CSVs of `bench_ridge_rules.py` (no fit rerun).",
        "",
        f"Mean log10 ratio of `{rule}`'s held-out nUPE to `{against}`'s "
        "(negative: the first is better), instances "
        + " / ".join(runs)
        + ", then pooled:",
        "",
        "| family | noise | " + " | ".join(runs) + " | pooled |",
        "|---|---|" + "---|" * (len(runs) + 1),
    ]
    for (family, noise), part in log.groupby(["family", "noise"], sort=False):
        cells = [f"{part.xs(run).mean():+.3f}" for run in runs]
        lines.append(
            f"| {FAMILY_NAMES.get(family, family)} | {noise:g} | "
            + " | ".join(cells)
            + f" | {part.mean():+.3f} |"
        )
    families = list(dict.fromkeys(frame.family))
    clean = frame[frame.noise == 0].groupby(["rule", "family"]).regret.mean()
    lines += [
        "",
        "Regret to `step1_best` (mean log10 ratio, decades; 0 is the grid's "
        "best ridge on the truth), without noise per family, and pooled over "
        "every family, noise level and run:",
        "",
        "| rule | "
        + " | ".join(FAMILY_NAMES.get(f, f) for f in families)
        + " | pooled |",
        "|---|" + "---|" * (len(families) + 1),
    ]
    pooled = frame.groupby("rule", sort=False).regret.mean()
    for name in pooled.index:
        cells = [f"{clean[name, family]:.3f}" for family in families]
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {pooled[name]:.3f} |")
    text = "\n".join(lines) + "\n"
    path.write_text(text)
    print(text)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("csv", type=Path, nargs="+")
    parser.add_argument("--rule", default="geometric, level margin 0.25")
    parser.add_argument("--against", default="geometric, level margin 0.5")
    parser.add_argument("--out-dir", type=Path, default=REPO / "benchmarks/results")
    parser.add_argument("--name", default="ridge_rules_summary")
    args = parser.parse_args(argv)
    argv = sys.argv[1:] if argv is None else argv
    frame = load(args.csv)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    write_markdown(
        frame,
        args.out_dir / f"{args.name}.md",
        rule=args.rule,
        against=args.against,
        argv=[str(a) for a in argv],
    )
    return frame


if __name__ == "__main__":
    main()
