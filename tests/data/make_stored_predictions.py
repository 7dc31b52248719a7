"""Write ``stored_predictions.npz``: predictions the refactored code must keep.

Run from the repository's root, ``python tests/data/make_stored_predictions.py``.
The stored file was written at commit 5888fe1, before step 1 was split into
modules, and rewritten when step 1's default ``smoothing`` became
``"auto"`` (a weight chosen by held-out E1, not a fixed 1e-4) and when
step 2 came to weight step 1's components by their held-out moves
(``component_weights="held-out"``: the planar arm's policy);
``tests/test_stored_predictions.py`` compares today's predictions with it.
Rerun this script only when a change is meant to alter the arithmetic, and
say so in the commit.

Each case has a well-separated optimum (training E1 1e-16 to 2e-3), so that
round-off cannot move the fit to another minimum; every fit runs with one
BLAS thread.
"""

import sys
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from sklearn_nullspace import (
    ConstraintConsistentPolicy,
    LocalLinearRegressor,
    NullspaceComponentRegressor,
    RBFFeatures,
    TwoStepNullspaceLearner,
)
from sklearn_nullspace.datasets import make_kuka_lwr, make_planar_arm, make_toy

PATH = Path(__file__).with_name("stored_predictions.npz")


def _two_step(data, step1, step2, prefix):
    model = TwoStepNullspaceLearner(step1, step2).fit(data.X, data.U, data.groups)
    return {
        f"{prefix}_ns": model.predict_nullspace(data.X, data.groups),
        f"{prefix}_pi": model.predict(data.X),
    }


def predictions():
    """Today's predictions of every stored case, with one BLAS thread."""
    out = {}
    with threadpool_limits(1):
        toy = make_toy(policy="linear", n_trajectories=20, random_state=0)
        out |= _two_step(
            toy,
            NullspaceComponentRegressor(
                RBFFeatures(36, centers="grid"), random_state=0
            ),
            ConstraintConsistentPolicy(RBFFeatures(36, centers="grid")),
            "toy",
        )
        arm = make_planar_arm(n_trajectories=15, random_state=0)
        out |= _two_step(
            arm,
            NullspaceComponentRegressor(RBFFeatures(16), random_state=0),
            ConstraintConsistentPolicy(RBFFeatures(30, random_state=0), alpha=1e-6),
            "planar",
        )
        local = NullspaceComponentRegressor(
            model="local_linear", sigma2=0.5, random_state=0
        )
        out["planar_local_ns"] = local.fit(arm.X, arm.U, arm.groups).predict(
            arm.X, arm.groups
        )
        lwr = make_kuka_lwr(12, 40, p=2.0, alpha=0.015, random_state=0)
        out |= _two_step(
            lwr,
            NullspaceComponentRegressor(RBFFeatures(12), anchor=1e-3, random_state=0),
            ConstraintConsistentPolicy(model="local_linear", sigma2=0.25),
            "kuka",
        )
        out["kuka_direct"] = LocalLinearRegressor().fit(lwr.X, lwr.U).predict(lwr.X)
    return out


if __name__ == "__main__":
    np.savez_compressed(sys.argv[1] if len(sys.argv) > 1 else PATH, **predictions())
