"""What the benchmark scripts share: the stamp of the code that produced a result.

Every file a benchmark writes into ``benchmarks/results/`` records the commit
of the checkout it ran from: markdown as a line ``Commit: `<stamp>`.`` right
after the title (:func:`commit_line`), CSV as a ``commit`` column, PNG as a
``Source`` metadata entry (:func:`png_metadata`). The stamp is
the commit of the repository that holds the scripts, with ``-dirty`` when
tracked files other than results had uncommitted changes (:func:`source_stamp`).

The scripts run as ``python benchmarks/<script>.py``, which puts
``benchmarks/`` on ``sys.path``, so they import this module as ``_common``.
The stamp is only true if the package they import is this checkout's: an
editable install of another checkout (a second git worktree, say) would
run that one's code, so :func:`source_stamp` refuses to stamp then (run
with ``PYTHONPATH=<this checkout>``, or install it).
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

    Raises
    ------
    RuntimeError
        If the imported ``sklearn_nullspace`` lies in another git checkout
        than ``repo`` (an editable install of another worktree): the stamp
        would name code that did not run. A package installed into
        site-packages (not a checkout) cannot be told apart and is trusted.
    """
    _check_package_is_from(Path(repo).resolve())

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


def _check_package_is_from(repo):
    import sklearn_nullspace

    package_root = Path(sklearn_nullspace.__file__).resolve().parents[1]
    if (package_root / ".git").exists() and package_root != repo:
        raise RuntimeError(
            f"sklearn_nullspace is imported from {package_root}, not from the "
            f"checkout {repo} whose commit would stamp the results; run with "
            f"PYTHONPATH={repo} or install this checkout."
        )


def commit_line(stamp):
    """The markdown line that follows a results file's title."""
    return f"Commit: `{stamp}`."


def read_runs(paths):
    """The CSVs of several runs as one frame; they must share one commit.

    Results from different commits would compare different code, so the
    summary scripts refuse them (rerun at one commit). Column ``file``: the
    position of each row's CSV in ``paths``.
    """
    import pandas as pd

    frame = pd.concat(
        [pd.read_csv(p).assign(file=i) for i, p in enumerate(paths)],
        ignore_index=True,
    )
    if frame.commit.nunique() != 1:
        raise ValueError(
            f"the runs come from different commits {sorted(frame.commit.unique())}; "
            "rerun them at one commit"
        )
    return frame


def produced_by(script, argv, wall):
    """The start of a report's first paragraph: the command and its wall time.

    ``script`` is the file name under ``benchmarks/``, ``argv`` the run's
    arguments, ``wall`` its wall time in seconds.
    """
    command = f"python benchmarks/{script}" + "".join(f" {a}" for a in argv)
    return f"Produced by `{command}` (wall time {wall / 60:.1f} min)"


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
