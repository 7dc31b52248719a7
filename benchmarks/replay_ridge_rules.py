"""Score step 2's ridge-selection rules on recorded folds, without refitting.

``bench_ridge_rules.py`` writes ``ridge_rules_<start>_path.csv``: for every
instance and noise level, each candidate relative ridge's combined fold
error (the geometric mean of the held-out task spaces' errors, NaN where
GCV chooses) beside its true held-out nUPE. Any rule that maps the combined
errors to a ridge can be scored on those rows. Rules (``LEVEL`` = 0.1, the
library's threshold; ``margin`` as in ``ConstraintConsistentPolicyCV``):

- ``level 0.25``: margin 0.25 above the level, 0 below (the library's
  ``tolerance="auto"``); ``level 0.5``: 0.5 above (the rule of e98b606);
- ``0.5 above t``: 0 below the level, 0.25 up to ``t``, 0.5 above it;
- ``floor f``: ``level 0.25`` among the candidates of at least ``f``;
- ``smoothed w``: ``level 0.25`` on the combined log error averaged over
  ``w`` neighbouring candidates on each side.

Instances chosen by GCV are left out (no fold errors). Per rule: the regret
(mean log10 ratio of the chosen ridge's held-out nUPE to the best
candidate's) per family and noise level, and pooled; then the noise-free
instances of ``--family`` where ``level 0.25`` and ``level 0.5`` choose
differently, with their best combined error.

Usage::

    python benchmarks/replay_ridge_rules.py \\
        benchmarks/results/ridge_rules_{0,20,40}_path.csv

Writes ``<--name>.md`` (default ``ridge_rules_replay``) to ``--out-dir``
(default ``benchmarks/results``).
"""

import argparse
import shlex
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import commit_line, read_runs  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
LEVEL = 0.1
KEYS = ["family", "instance", "noise"]


def _choose(log_error, alphas, margin):
    """The largest ridge whose error is within ``(1 + margin)`` of the best."""
    best = log_error.min()
    admitted = np.flatnonzero(log_error <= best + np.log1p(margin))
    return admitted[np.argmax(alphas[admitted])]


def _level_margin(best, high, switch=np.inf):
    if best <= LEVEL:
        return 0.0
    return 0.5 if best > switch else high


def rules():
    """Name -> function of (combined errors, ridges) giving the chosen index."""

    def level(high, switch=np.inf):
        def rule(errors, alphas):
            margin = _level_margin(errors.min(), high, switch)
            return _choose(np.log(errors), alphas, margin)

        return rule

    def floor(value):
        def rule(errors, alphas):
            kept = np.flatnonzero(alphas >= value * (1 - 1e-9))
            margin = _level_margin(errors[kept].min(), 0.25)
            return kept[_choose(np.log(errors[kept]), alphas[kept], margin)]

        return rule

    def smoothed(width):
        def rule(errors, alphas):
            logs = np.log(errors)
            means = np.array(
                [
                    logs[max(0, i - width) : i + width + 1].mean()
                    for i in range(len(logs))
                ]
            )
            return _choose(means, alphas, _level_margin(errors.min(), 0.25))

        return rule

    table = {"level 0.25": level(0.25), "level 0.5": level(0.5)}
    table.update({f"0.5 above {t:g}": level(0.25, t) for t in (0.4, 0.5, 1.0)})
    table.update({f"floor {f:g}": floor(f) for f in (1e-15, 1e-13, 1e-11)})
    table.update({f"smoothed {w}": smoothed(w) for w in (1, 2)})
    return table


def replay(paths):
    """One row per instance x noise x rule: the chosen ridge and its regret."""
    table = rules()
    rows = []
    for key, part in paths.groupby(KEYS, sort=False):
        errors = part.combined_error.to_numpy()
        if np.isnan(errors).all():  # GCV chose: no folds to replay
            continue
        alphas = part.rel_alpha.to_numpy()
        truth = part.nUPE_heldout.to_numpy()
        errors = np.maximum(errors, np.finfo(float).tiny)
        for name, rule in table.items():
            index = rule(errors, alphas)
            rows.append(
                dict(
                    zip(KEYS, key, strict=True),
                    rule=name,
                    rel_alpha=float(alphas[index]),
                    best_error=float(errors.min()),
                    nUPE_heldout=float(truth[index]),
                    regret=float(np.log10(truth[index] / truth.min())),
                )
            )
    return pd.DataFrame(rows)


def write_markdown(frame, path, *, stamp, argv, family):
    names = list(dict.fromkeys(frame.rule))
    table = frame.pivot_table(
        index=["family", "noise"], columns="rule", values="regret", sort=False
    )
    lines = [
        "# Step 2's ridge rules replayed on recorded folds",
        "",
        commit_line(stamp),
        "",
        "Produced by `python benchmarks/replay_ridge_rules.py "
        + shlex.join(argv)
        + "` from `bench_ridge_rules.py`'s path files (no fit rerun; module "
        "docstring: the rules). Regret: mean log10 ratio of the chosen "
        "ridge's held-out nUPE to the best candidate's, over the instances "
        "whose ridge is chosen by folds.",
        "",
        "| family | noise | " + " | ".join(names) + " |",
        "|---|---|" + "---|" * len(names),
    ]
    for (fam, noise), row in table.iterrows():
        cells = " | ".join(f"{row[n]:.3f}" for n in names)
        lines.append(f"| {fam} | {noise:g} | {cells} |")
    pooled = frame.groupby("rule", sort=False).regret.mean()
    lines.append("| pooled | | " + " | ".join(f"{pooled[n]:.3f}" for n in names) + " |")
    picks = frame[(frame.family == family) & (frame.noise == 0)].pivot_table(
        index="instance", columns="rule", values=["nUPE_heldout", "best_error"]
    )
    ratio = np.log10(
        picks["nUPE_heldout"]["level 0.25"] / picks["nUPE_heldout"]["level 0.5"]
    )
    moved = ratio[ratio.abs() > 1e-12]
    lines += [
        "",
        f"`{family}` without noise, where `level 0.25` and `level 0.5` choose "
        "differently: the best combined fold error and the log10 ratio of "
        "their held-out nUPE (positive: 0.5 is better).",
        "",
        "| instance | best combined error | log10 (0.25 / 0.5) |",
        "|---|---|---|",
    ]
    order = picks["best_error"]["level 0.25"][moved.index].sort_values().index
    for instance in order:
        level = picks["best_error"]["level 0.25"][instance]
        lines.append(f"| {instance} | {level:.3g} | {moved[instance]:+.3f} |")
    text = "\n".join(lines) + "\n"
    path.write_text(text)
    print(text)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("csv", type=Path, nargs="+")
    parser.add_argument("--family", default="planar3")
    parser.add_argument("--out-dir", type=Path, default=REPO / "benchmarks/results")
    parser.add_argument("--name", default="ridge_rules_replay")
    args = parser.parse_args(argv)
    argv = sys.argv[1:] if argv is None else argv
    paths = read_runs(args.csv)
    frame = replay(paths)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    write_markdown(
        frame,
        args.out_dir / f"{args.name}.md",
        stamp=paths.commit.iloc[0],
        argv=[str(a) for a in argv],
        family=args.family,
    )
    return frame


if __name__ == "__main__":
    main()
