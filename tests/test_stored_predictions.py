"""Predictions stay what they were when they were stored (refactoring guard).

``tests/data/stored_predictions.npz`` holds the toy, planar-arm and KUKA
predictions of step 1, step 2 and the direct baseline, written by
``tests/data/make_stored_predictions.py`` (see its docstring for when to
regenerate it). On the machine that stored them they agree bit for bit. The
tolerance, relative to each array's largest entry, allows for another CPU's
BLAS kernels (OpenBLAS picks them by CPU: ``OPENBLAS_CORETYPE`` Haswell,
SkylakeX and Sandybridge were tried): the toy and planar optima are well
separated and move by at most 6e-8 of their largest entry, so 1e-6; the
7-DOF arm's step 1 stops in a flat valley (LM's relative ``tol``), where the
last bits move it by up to 1.2e-3, so 1e-2 there. A changed default or a
broken refactoring moves them by far more.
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


def _tolerance(name):
    return 1e-2 if name.startswith("kuka_") and name != "kuka_direct" else 1e-6


@pytest.mark.parametrize("name", sorted(STORED))
def test_predictions_match_the_stored_ones(current, name):
    stored = STORED[name]
    assert current[name].shape == stored.shape
    np.testing.assert_allclose(
        current[name], stored, rtol=0, atol=_tolerance(name) * np.abs(stored).max()
    )
