"""The committed results are what today's code produces: a few trials rerun.

Each trial is rerun as the reproduction runs it (one BLAS thread, the same
seed) and its metrics are compared with the committed rows of
``paper/results/*_trials.csv``. The trials are ones whose optima are well
separated (linear and limit-cycle toy policies, the planar arm, the KUKA
arm's anchored continuation), so the tolerance, 5e-3 relative, only allows
for another CPU's BLAS kernels or another library version: OpenBLAS picks its
kernels by CPU (Haswell, SkylakeX, Sandybridge, ...), and between kernel
types at one commit the planar arm's E_ns moved by up to 2.6e-4 and the
nUPE of its GCV row (a ridge of 1e-15 amplifies the last bits) by 7e-4.
On one machine the files agree exactly. A change that alters the arithmetic
must regenerate the files (``python -m paper reproduce ...``).
"""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from threadpoolctl import threadpool_limits

from paper import kuka, planar, toy

pytestmark = pytest.mark.paper

RESULTS = Path(__file__).resolve().parents[2] / "paper" / "results"
RTOL = 5e-3
# Normalised errors at rounding level (step 2 given the true N: 1e-27) have
# no relative precision.
ATOL = 1e-12


def _compare(rows, committed, keys, metrics):
    assert rows, "the trial returned no rows"
    # every mismatch is reported, not only the first: it tells a kernel's
    # last bits (a few, small) from a changed computation (many, large)
    mismatches = []
    for row in rows:
        match = committed
        for key in keys + ["method"]:
            match = match[match[key] == row[key]]
        assert len(match) == 1, f"no single committed row for {row['method']}"
        for metric in metrics:
            ours, theirs = row[metric], match.iloc[0][metric]
            if not np.isclose(ours, theirs, rtol=RTOL, atol=ATOL):
                moved = abs(ours - theirs) / max(abs(theirs), ATOL)
                mismatches.append(
                    f"{row['method']} {metric}: {ours:.6g} vs committed "
                    f"{theirs:.6g} (relative {moved:.2g})"
                )
    assert not mismatches, "\n".join(mismatches)


def _first_seed(frame, **where):
    for key, value in where.items():
        frame = frame[frame[key] == value]
    return int(frame.sort_values("trial").seed.iloc[0])


@pytest.mark.parametrize("policy", ["linear", "limit_cycle"])
def test_toy_trial_matches_the_committed_row(policy):
    committed = pd.read_csv(RESULTS / "toy_trials.csv")
    committed = committed[(committed.noise == 0) & (committed.n_trajectories == 40)]
    seed = _first_seed(committed, policy=policy)
    with threadpool_limits(1):
        rows = toy.evaluate_trial(policy, seed)
    metrics = ["E_ns", "E1", "nUPE", "nCPE", "nUPE_traj", "nCPE_traj"]
    _compare(rows, committed, ["policy", "seed"], metrics)


def test_planar_trial_matches_the_committed_row():
    committed = pd.read_csv(RESULTS / "planar_trials.csv")
    seed = _first_seed(committed)
    with threadpool_limits(1):
        rows = planar.evaluate_trial(seed)
    metrics = [f"E_ns_{s}" for s in planar.SEEN_TASK_SPACES]
    metrics += ["nUPE", "nCPE", "nUPE_traj", "nCPE_traj"]
    _compare(rows, committed, ["seed"], metrics)


def test_kuka_trial_matches_the_committed_row():
    committed = pd.read_csv(RESULTS / "kuka_trials.csv")
    seed = _first_seed(committed, p=2.0)
    with threadpool_limits(1):
        rows = kuka.evaluate_trial(seed, 2.0)
    metrics = [f"E_ns_{s}" for s in kuka.TASK_SPACES] + ["nUPE", "nCPE"]
    _compare(rows, committed[committed.p == 2.0], ["seed"], metrics)
