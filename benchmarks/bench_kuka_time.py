"""The KUKA reproduction's time before and after a change, back to back.

Checks out two commits of this repository in temporary worktrees and runs
``python -m paper reproduce kuka --trials N`` in each, one after the other on
the same machine (two workers, as the reproduction's default), each with its
own code on ``sys.path``. Reports the wall times, their ratio and each run's
mean fit time per method (from its tables file). A few trials per policy keep
it short; the ratio is what it measures, not the absolute times.

Usage::

    python benchmarks/bench_kuka_time.py --before 5600cd6 --after HEAD
    python benchmarks/bench_kuka_time.py --trials 1 --out-dir /tmp/b

Writes ``kuka_reproduction_time.md`` to ``--out-dir`` (default
``benchmarks/results``), stamped with the commit.
"""

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import REPO, commit_line, source_stamp


def _git(*args):
    return subprocess.run(
        ["git", *args], cwd=REPO, capture_output=True, text=True, check=True
    ).stdout.strip()


def run_reproduction(commit, trials, workdir):
    """Wall time and the tables file of the reproduction at ``commit``."""
    tree = Path(workdir) / f"tree-{commit}"
    _git("worktree", "add", "--detach", "-f", str(tree), commit)
    out = Path(workdir) / f"out-{commit}"
    code = (
        "import sys; sys.path.insert(0, sys.argv[1]);"
        "import sklearn_nullspace;"
        "assert sklearn_nullspace.__file__.startswith(sys.argv[1]);"
        "from paper.__main__ import main;"
        "sys.exit(main(['reproduce', 'kuka', '--trials', sys.argv[2], "
        "'--out', sys.argv[3]]))"
    )
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=str(tree))
    try:
        start = time.perf_counter()
        subprocess.run(
            [sys.executable, "-c", code, str(tree), str(trials), str(out)],
            cwd=tree,
            env=env,
            check=True,
            capture_output=True,
        )
        wall = time.perf_counter() - start
        tables = (out / "kuka_tables.md").read_text()
    finally:
        _git("worktree", "remove", "--force", str(tree))
    return wall, tables


def fit_times(tables):
    """``{method: mean fit seconds}`` from a tables file's last section."""
    section = tables.split("## Mean fit time per trial", 1)[1].split("\n## ", 1)[0]
    return dict(re.findall(r"^- (.+): ([0-9.]+) s$", section, flags=re.M))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", default="5600cd6")
    parser.add_argument("--after", default="HEAD")
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument(
        "--out-dir", type=Path, default=Path(__file__).parent / "results"
    )
    args = parser.parse_args(argv)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    commits = [_git("rev-parse", "--short=12", c) for c in (args.before, args.after)]
    with tempfile.TemporaryDirectory() as workdir:
        runs = [run_reproduction(c, args.trials, workdir) for c in commits]
    (wall_before, tables_before), (wall_after, tables_after) = runs
    lines = [
        "# The KUKA reproduction's time, before and after",
        "",
        commit_line(source_stamp()),
        "",
        "Produced by `python benchmarks/bench_kuka_time.py --before "
        f"{args.before} --after {args.after} --trials {args.trials}`: "
        f"`python -m paper reproduce kuka --trials {args.trials}` (3 policies, "
        "two workers) at each commit, back to back on the same machine.",
        "",
        "| commit | wall time | methods: mean fit time per trial |",
        "|---|---|---|",
    ]
    for commit, wall, tables in zip(
        commits,
        (wall_before, wall_after),
        (tables_before, tables_after),
        strict=True,
    ):
        times = ", ".join(f"{m} {s} s" for m, s in fit_times(tables).items())
        lines.append(f"| `{commit}` | {wall:.0f} s | {times} |")
    lines += ["", f"Ratio after / before: {wall_after / wall_before:.2f}."]
    path = args.out_dir / "kuka_reproduction_time.md"
    path.write_text("\n".join(lines) + "\n")
    print(path.read_text())


if __name__ == "__main__":
    main()
