"""
KUKA LWR-III data: joint trajectories
=====================================

The 7-DOF KUKA lightweight arm of the paper's section IV-C performs
reaching and orientation tasks in four task spaces -- ``(x, y, z)``,
``(x, y, theta_x)``, ``(x, z, theta_x)`` and ``(y, z, theta_x)`` -- while the
joint-limit-avoidance policy ``pi = -alpha grad sum |q_i|^p`` pulls every
joint towards zero.

Left: the seven joint angles along five trajectories of each task space.
Right: the flange paths in the horizontal plane, and the per-sample speeds
of the task and nullspace components, which are of the same size.
"""

# %%
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sklearn_nullspace.datasets import make_kuka_lwr  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
RESULTS.mkdir(exist_ok=True)

# %%
# Generate the default data set (p = 1.8, one of the paper's three).
start = time.perf_counter()
data = make_kuka_lwr(p=1.8, random_state=0)
print(f"generated {data.X.shape[0]} samples in {time.perf_counter() - start:.2f} s")
print(data.DESCR)
ts_speed = np.linalg.norm(data.ts, axis=1)
ns_speed = np.linalg.norm(data.ns, axis=1)
print(f"mean |ts| / mean |ns| = {ts_speed.mean() / ns_speed.mean():.2f}")

# %%
# Plot.
fig = plt.figure(figsize=(14, 9), constrained_layout=True)
grid = fig.add_gridspec(4, 4)
joint_axes = [fig.add_subplot(grid[i // 2, i % 2]) for i in range(7)]
colors = dict(
    zip(
        data.task_spaces,
        ["tab:blue", "tab:orange", "tab:green", "tab:red"],
        strict=True,
    )
)
for space, color in colors.items():
    for n, trajectory in enumerate(
        np.unique(data.trajectory[data.groups == space])[:5]
    ):
        rows = data.trajectory == trajectory
        for j, ax in enumerate(joint_axes):
            ax.plot(
                data.step[rows],
                data.X[rows, j],
                color=color,
                lw=1,
                label=space if n == 0 else None,
            )
for j, ax in enumerate(joint_axes):
    ax.set(ylabel=f"q{j + 1} (rad)", xlabel="step" if j >= 5 else None)
joint_axes[0].legend(fontsize=8, ncol=2, title="task space", title_fontsize=8)

ax = fig.add_subplot(grid[:2, 2:])
for space, color in colors.items():
    for n, trajectory in enumerate(
        np.unique(data.trajectory[data.groups == space])[:15]
    ):
        rows = data.trajectory == trajectory
        position = data.plant.forward_kinematics(data.X[rows])[:, :3]
        ax.plot(*position[:, :2].T, color=color, lw=1, label=space if n == 0 else None)
        ax.plot(*position[0, :2], "o", color=color, ms=2)
ax.add_patch(plt.Rectangle((0.25, -0.5), 0.5, 0.5, fill=False, ls="--", color="0.5"))
ax.text(0.27, -0.48, "x, y target range", color="0.4", fontsize=8)
ax.set(
    title="flange paths, top view (dots: starts)",
    xlabel="x (m)",
    ylabel="y (m)",
    aspect="equal",
)
ax.legend(fontsize=8)

ax = fig.add_subplot(grid[2:, 2:])
bins = np.linspace(0, np.percentile(np.r_[ts_speed, ns_speed], 99), 60)
ax.hist(ts_speed, bins=bins, alpha=0.6, label=f"task |ts| (mean {ts_speed.mean():.4f})")
ax.hist(
    ns_speed, bins=bins, alpha=0.6, label=f"nullspace |ns| (mean {ns_speed.mean():.4f})"
)
ax.set(title="joint speed per sample", xlabel="rad / step", ylabel="samples")
ax.legend(fontsize=8)
fig.suptitle(
    "make_kuka_lwr(p=1.8): 4 task spaces x 250 trajectories x 40 steps (paper IV-C)"
)
path = RESULTS / "kuka_lwr_data.png"
fig.savefig(path, dpi=110)
print(f"saved {path}")
