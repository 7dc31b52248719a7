"""What the benchmark scripts share: the stamp of the code that produced a result.

Every file a benchmark writes into ``benchmarks/results/`` records the commit
of the checkout it ran from: markdown as a line ``Commit: `<stamp>`.`` right
after the title (:func:`commit_line`), CSV as a ``commit`` column, PNG as a
``Source`` metadata entry (:func:`png_metadata`). The stamp is
``git describe --always --dirty --abbrev=12`` run in the repository that holds
the scripts (a ``-dirty`` suffix means tracked files had uncommitted changes),
or ``"unknown"`` outside a git checkout.

The scripts run as ``python benchmarks/<script>.py``, which puts
``benchmarks/`` on ``sys.path``, so they import this module as ``_common``.
"""

import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def source_stamp(repo=REPO):
    """``git describe --always --dirty --abbrev=12`` of ``repo``, or ``"unknown"``.

    Parameters
    ----------
    repo : path, default=the repository holding ``benchmarks/``
        Directory inside the git checkout to describe.

    Returns
    -------
    stamp : str
        For example ``"f5bb8d0436f6"`` or ``"f5bb8d0436f6-dirty"``.
    """
    try:
        out = subprocess.run(
            ["git", "describe", "--always", "--dirty", "--abbrev=12"],
            cwd=repo,
            capture_output=True,
            text=True,
            check=True,
            timeout=60,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() or "unknown"


def commit_line(stamp):
    """The markdown line that follows a results file's title."""
    return f"Commit: `{stamp}`."


def png_metadata(stamp, script):
    """``metadata`` for ``Figure.savefig`` of a PNG written by ``script``."""
    return {"Source": f"sklearn_nullspace {script} at commit {stamp}"}
