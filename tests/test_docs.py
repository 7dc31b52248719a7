"""The Python snippets of the README and the user guide run as written."""

import importlib.util
import re
import warnings
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from sklearn.exceptions import ConvergenceWarning

ROOT = Path(__file__).resolve().parents[1]
DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


_HAVE_ROBOTS = all(
    importlib.util.find_spec(name) is not None for name in ("pinocchio", "pybullet")
)


def _needs_robots(block):
    """Whether a snippet needs the robots extra (pinocchio, pybullet)."""
    return any(
        name in block
        for name in ("pybullet", "FrameJacobian", "make_urdf_arm", "URDFArm", "urdf")
    )


@cache
def _run_snippets(path):
    """Execute a document's ``python`` blocks in order, in one namespace (once)."""
    blocks = re.findall(r"```python\n(.*?)```", path.read_text(), re.S)
    namespace = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        for block in blocks:  # later snippets use names from earlier ones
            if (
                "distributed" in block
                and importlib.util.find_spec("distributed") is None
            ):
                pytest.skip("the Dask snippet needs the dask extra")
            if _needs_robots(block) and not _HAVE_ROBOTS:
                continue  # the robots extra is optional; the rest still runs
            exec(compile(block, str(path), "exec"), namespace)
    return blocks, namespace


@pytest.mark.parametrize("path", DOCUMENTS, ids=lambda p: p.name)
def test_snippets_run(path):
    _run_snippets(path)


def test_readme_quick_start_learns_the_policy():
    _, ns = _run_snippets(ROOT / "README.md")
    # Held-out trajectories of the planar arm: the constrained error is far
    # below the 1.0 of predicting the mean, and the score is near its 1.
    assert np.isfinite(ns["error"]) and ns["error"] < 0.05
    assert 0.9 < ns["score"] <= 1.0


def test_model_selection_guide_searches_over_task_spaces():
    _, ns = _run_snippets(ROOT / "docs" / "model-selection.md")
    assert set(ns["search"].best_params_) == {"policy__alpha"}
    # The second search routes task-space labels under an alias and splits
    # on trajectories: three folds, every candidate scored on each.
    assert ns["search"].n_splits_ == 3
