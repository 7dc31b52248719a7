"""
Toy data: observed, task and nullspace components
=================================================

The 2-D toy system of the paper's section IV-A: in each of two groups a
point moves towards a random target along a fixed direction
``alpha_hat`` (the task, green), while a nullspace policy acts along the
perpendicular direction (blue). The learner sees only the sum (red). The
unconstrained policy (black) is what the two-step method has to recover.

Top row: the three policies' vector fields with a few trajectories of each
group. Bottom row: the decomposition ``u = ts + ns`` on a few samples of
group 0, like the paper's Fig. 2(c).
"""

# %%
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sklearn_nullspace.datasets import make_toy  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
RESULTS.mkdir(exist_ok=True)
POLICIES = ["linear", "sinusoidal", "limit_cycle"]

# %%
# Generate one data set per policy (same seed: same constraints, starts and
# targets) and report the balance of task and nullspace motion. Seed 10 draws
# two constraint directions 48 degrees apart; as alpha ~ U[0, 1]^2, some
# seeds draw nearly parallel ones.
datasets = {}
for policy in POLICIES:
    data = make_toy(policy=policy, random_state=10)
    datasets[policy] = data
    ratio = (
        np.linalg.norm(data.ts, axis=1).mean() / np.linalg.norm(data.ns, axis=1).mean()
    )
    print(f"{policy:12s} X {data.X.shape}, mean |ts| / mean |ns| = {ratio:.2f}")
print(datasets["linear"].DESCR)

# %%
# Plot.
fig, axes = plt.subplots(2, 3, figsize=(13, 8.5), constrained_layout=True)
grid = np.linspace(-3, 3, 17)
G1, G2 = np.meshgrid(grid, grid)
grid_points = np.column_stack([G1.ravel(), G2.ravel()])
colors = ["tab:purple", "tab:orange"]
for column, policy in enumerate(POLICIES):
    data = datasets[policy]
    ax = axes[0, column]
    field = data.policy(grid_points)
    ax.quiver(*grid_points.T, *field.T, color="0.6", angles="xy", width=0.003)
    for g in (0, 1):
        for trajectory in np.unique(data.trajectory[data.groups == g])[:6]:
            points = data.X[data.trajectory == trajectory]
            ax.plot(*points.T, color=colors[g], lw=1.2)
            ax.plot(*points[0], "o", color=colors[g], ms=3)
        direction = data.constraints[g]
        ax.plot(
            *np.outer([-3, 3], direction).T,
            "--",
            color=colors[g],
            lw=0.8,
            label=f"group {g}: task direction",
        )
    ax.set(
        title=f"{policy} policy and trajectories",
        xlim=(-3, 3),
        ylim=(-3, 3),
        aspect="equal",
    )
    ax.legend(loc="lower left", fontsize=8)

    ax = axes[1, column]
    # step 4 of 25 trajectories of group 0, so the points are spread out
    pick = np.flatnonzero((data.groups == 0) & (data.step == 4))[:25]
    x = data.X[pick]
    # the longest observed arrow is drawn 0.9 units long
    scale = np.linalg.norm(data.U[pick], axis=1).max() / 0.9
    for field, color, label in [
        (data.pi, "black", "policy pi"),
        (data.U, "tab:red", "observed u"),
        (data.ts, "tab:green", "task component"),
        (data.ns, "tab:blue", "nullspace component"),
    ]:
        ax.quiver(
            *x.T,
            *field[pick].T,
            color=color,
            angles="xy",
            scale_units="xy",
            scale=scale,
            width=0.004,
            label=label,
        )
    ax.set(
        title=f"{policy}: u = ts + ns (group 0)",
        xlim=(-3, 3),
        ylim=(-3, 3),
        aspect="equal",
    )
    ax.legend(loc="lower left", fontsize=8)
for ax in axes.ravel():
    ax.set(xlabel="x1", ylabel="x2")
fig.suptitle("make_toy: 2 groups x 40 trajectories x 40 steps (paper IV-A)")
path = RESULTS / "toy_data.png"
fig.savefig(path, dpi=110)
print(f"saved {path}")
