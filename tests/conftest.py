import sys
from pathlib import Path

import pytest

# The paper's reproduction (paper/) is research code beside the package, not
# installed with it: its tests import it from the repository. Appended, so
# that sklearn_nullspace still comes from the installed package.
sys.path.append(str(Path(__file__).resolve().parents[1]))

try:  # one clear message instead of an ImportError per test module
    import sklearn_nullspace  # noqa: F401 (imports numpy, scipy, scikit-learn, pandas)
except ImportError as exc:
    raise pytest.UsageError(
        "sklearn_nullspace or one of its dependencies is not installed in this "
        f"Python ({exc}). Run the README's test command: "
        'pip install ".[test]" && python -m pytest'
    ) from exc

import numpy as np  # noqa: E402


def make_attractor_demos(seed=0, n_traj=20, n_steps=30, angles=(0.3, 1.4)):
    """Linear attractor pi = -0.1 x in R^2 under 1-D constraints, moving targets.

    Generated here, independently of sklearn_nullspace.datasets, so the
    estimator tests do not trust the package's own generators.
    """
    rng = np.random.default_rng(seed)
    X, U, NS, PI, N_all, groups = [], [], [], [], [], []
    for k, angle in enumerate(angles):
        a = np.array([np.cos(angle), np.sin(angle)])
        N = np.eye(2) - np.outer(a, a)
        x = rng.uniform(-2, 2, (n_traj, 2))
        target = rng.uniform(-2, 2, n_traj)
        for _ in range(n_steps):
            pi = -0.1 * x
            ns = pi @ N.T
            u = 0.1 * (target - x @ a)[:, None] * a + ns
            X.append(x.copy()), U.append(u), NS.append(ns), PI.append(pi)
            N_all.append(np.broadcast_to(N, (n_traj, 2, 2)))
            groups.append(np.full(n_traj, k))
            x = x + u
    return {
        name: np.concatenate(v)
        for name, v in zip(
            ["X", "U", "ns", "pi", "N", "groups"],
            [X, U, NS, PI, N_all, groups],
            strict=True,
        )
    }


@pytest.fixture(scope="session")
def attractor_demos():
    return make_attractor_demos()
