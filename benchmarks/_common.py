"""What the benchmark scripts share: the stamp of the code that produced a result.

Every file a benchmark writes into ``benchmarks/results/`` records the commit
of the checkout it ran from: markdown as a line ``Commit: `<stamp>`.`` right
after the title (:func:`commit_line`), CSV as a ``commit`` column, PNG as a
``Source`` metadata entry (:func:`png_metadata`). The stamp is
the commit of the repository that holds the scripts, with ``-dirty`` when
tracked files other than results had uncommitted changes (:func:`source_stamp`).

The scripts run as ``python benchmarks/<script>.py``, which puts
``benchmarks/`` on ``sys.path``, so they import this module as ``_common``.
"""

import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def source_stamp(repo=REPO):
    """The checkout's commit, ``-dirty`` if code has uncommitted changes.

    Files under ``benchmarks/results`` and ``paper/results`` do not count:
    they are what the runs write, so a run after another would otherwise
    stamp its files dirty.

    Parameters
    ----------
    repo : path, default=the repository holding ``benchmarks/``
        Directory inside the git checkout to describe.

    Returns
    -------
    stamp : str
        For example ``"f5bb8d0436f6"`` or ``"f5bb8d0436f6-dirty"``, or
        ``"unknown"`` outside a git checkout.
    """

    def git(*args):
        return subprocess.run(
            ["git", *args],
            cwd=repo,
            capture_output=True,
            text=True,
            check=True,
            timeout=60,
        ).stdout.strip()

    try:
        commit = git("rev-parse", "--short=12", "HEAD")
        changed = git(
            "status",
            "--porcelain",
            "--untracked-files=no",
            "--",
            ":/",
            ":(exclude,top)benchmarks/results",
            ":(exclude,top)paper/results",
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return f"{commit}-dirty" if changed else commit


def commit_line(stamp):
    """The markdown line that follows a results file's title."""
    return f"Commit: `{stamp}`."


def png_metadata(stamp, script):
    """``metadata`` for ``Figure.savefig`` of a PNG written by ``script``."""
    return {"Source": f"sklearn_nullspace {script} at commit {stamp}"}


def save_run(frame, out_dir, name, write_markdown, *, stamp, argv, wall):
    """Write a run's ``<name>.csv`` (stamped) and ``<name>.md``; print the md.

    ``write_markdown(frame, path, stamp=, argv=, wall=)`` renders the md and
    returns its text, which is returned here too.
    """
    frame.insert(0, "commit", stamp)
    out_dir.mkdir(parents=True, exist_ok=True)
    frame.to_csv(out_dir / f"{name}.csv", index=False)
    text = write_markdown(
        frame, out_dir / f"{name}.md", stamp=stamp, argv=argv, wall=wall
    )
    print(text)
    return text
