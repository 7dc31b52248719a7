"""The paired check of moved table cells flags what got worse, and only that."""

import numpy as np
import pandas as pd

from paper import cells_moved


def _planar_trials(seed_errors):
    rows = []
    for seed, (nupe, ncpe) in enumerate(seed_errors):
        rows.append(dict(seed=seed, method="novel_36_cv", nUPE=nupe, nCPE=ncpe))
    return pd.DataFrame(rows)


def test_worse_cells_are_those_beyond_the_paired_standard_error():
    rng = np.random.default_rng(0)
    base = rng.uniform(0.1, 1.0, size=(20, 2))
    old = _planar_trials(base)
    # nUPE worse by 10 % in every trial (SE ~0): flagged; nCPE moved by
    # zero-mean noise, or improved: not flagged.
    new_values = base * [1.1, 1.0] + [0.0, 1e-3] * rng.standard_normal((20, 2))
    new = _planar_trials(new_values)
    frame = cells_moved.moved_cells(old, new, "planar").set_index("cell")
    assert bool(frame.loc["nUPE", "worse"])
    np.testing.assert_allclose(
        frame.loc["nUPE", "diff"], 0.1 * base[:, 0].mean(), rtol=1e-12
    )
    assert not bool(frame.loc["nCPE", "worse"])
    better = cells_moved.moved_cells(new, old, "planar").set_index("cell")
    assert not better.worse.any()


def test_round_off_shifts_are_not_changes():
    base = np.full((10, 2), 1e-12)
    old = _planar_trials(base)
    new = _planar_trials(base * (1 + 1e-6))  # same sign in every trial, SE 0
    assert not cells_moved.moved_cells(old, new, "planar").worse.any()
