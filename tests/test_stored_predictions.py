"""Predictions stay what they were when they were stored (refactoring guard).

``tests/data/stored_predictions.npz`` holds the toy, planar-arm and KUKA
predictions of step 1, step 2 and the direct baseline, written by
``tests/data/make_stored_predictions.py`` (see its docstring for when to
regenerate it). Tolerance: 1e-9 of each array's largest entry. On the machine
that stored them they agree bit for bit; the margin allows for another
BLAS's last bits, which these well-separated optima do not amplify.
"""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture(scope="module")
def current():
    spec = importlib.util.spec_from_file_location(
        "make_stored_predictions", DATA / "make_stored_predictions.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.predictions()


STORED = dict(np.load(DATA / "stored_predictions.npz"))


@pytest.mark.parametrize("name", sorted(STORED))
def test_predictions_match_the_stored_ones(current, name):
    stored = STORED[name]
    assert current[name].shape == stored.shape
    np.testing.assert_allclose(
        current[name], stored, rtol=0, atol=1e-9 * np.abs(stored).max()
    )
