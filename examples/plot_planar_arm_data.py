"""
Planar three-link arm data and rollouts
=======================================

The planar arm of the paper's section IV-B tracks random targets in three
task spaces -- ``(x, y)``, ``(x, theta)`` and ``(y, theta)`` -- while the
nullspace policy ``pi = q0 - q`` pulls the joints towards the rest posture
``q0 = (10, -10, 10)`` degrees.

Top row: arm poses along three trajectories of each task space (faint at
the start, solid at the end; crosses mark x / y targets, rays theta targets).
Bottom row: rollouts of the paper's Fig. 5 under the true policy with
:func:`sklearn_nullspace.control.rollout` -- the target (1.5, 1) in the seen
task space ``"xy"`` and 45 degrees in the unseen task space ``"theta"`` --
and their joint trajectories.
"""

# %%
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sklearn_nullspace.control import rollout  # noqa: E402
from sklearn_nullspace.datasets import make_planar_arm  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
RESULTS.mkdir(exist_ok=True)

# %%
# Generate the default data set.
data = make_planar_arm(random_state=0)
arm = data.plant
print(data.DESCR)
ratio = np.linalg.norm(data.ts, axis=1).mean() / np.linalg.norm(data.ns, axis=1).mean()
print(f"mean |ts| / mean |ns| = {ratio:.2f}")


def draw_arm(ax, q, color, alpha):
    points = arm.joint_positions(q)
    ax.plot(*points.T, "-o", color=color, alpha=alpha, lw=2, ms=3)


# %%
# Plot.
fig, axes = plt.subplots(2, 3, figsize=(13, 8.5), constrained_layout=True)
colors = ["tab:blue", "tab:orange", "tab:green"]
for ax, space in zip(axes[0], data.task_spaces, strict=True):
    trajectories = np.unique(data.trajectory[data.groups == space])[:3]
    for color, trajectory in zip(colors, trajectories, strict=True):
        rows = data.trajectory == trajectory
        q = data.X[rows]
        for step, alpha in zip([0, 13, 26, 39], [0.2, 0.4, 0.65, 1.0], strict=True):
            draw_arm(ax, q[step], color, alpha)
        target = dict(
            zip(arm.task_coordinates(space), data.target[rows][0], strict=False)
        )
        if "theta" in target:
            direction = np.array([np.cos(target["theta"]), np.sin(target["theta"])])
            origin = np.array([target.get("x", 0.0), target.get("y", 0.0)])
            if "x" in target:
                ax.axvline(target["x"], color=color, ls=":", lw=1)
            if "y" in target:
                ax.axhline(target["y"], color=color, ls=":", lw=1)
            ax.annotate(
                "",
                xy=origin + 0.5 * direction,
                xytext=origin,
                arrowprops=dict(arrowstyle="->", color=color, lw=1.5),
            )
        else:
            ax.plot(target["x"], target["y"], "x", color=color, ms=10, mew=2)
    ax.set(
        title=f'task space "{space}"',
        xlim=(-2, 3),
        ylim=(-0.5, 3.2),
        aspect="equal",
        xlabel="x (m)",
        ylabel="y (m)",
    )

q_start = np.deg2rad([90.0, 45.0, -20.0])
runs = {
    '"xy" (seen): r* = (1.5, 1)': rollout(
        data.policy, arm, "xy", [1.5, 1.0], q_start, 200
    ),
    '"theta" (unseen): r* = 45 deg': rollout(
        data.policy, arm, "theta", np.deg2rad(45.0), q_start, 200
    ),
}
ax = axes[1, 0]
for color, (label, run) in zip(["tab:red", "tab:purple"], runs.items(), strict=True):
    for step, alpha in zip([0, 50, 100, 200], [0.2, 0.4, 0.65, 1.0], strict=True):
        draw_arm(ax, run.X[step], color, alpha)
    ax.plot(*arm.forward_kinematics(run.X)[:, :2].T, color=color, lw=1, label=label)
ax.plot(1.5, 1.0, "x", color="tab:red", ms=10, mew=2)
ax.set(
    title="rollouts under the true policy (Fig. 5)",
    xlim=(-2, 3),
    ylim=(-0.5, 3.2),
    aspect="equal",
    xlabel="x (m)",
    ylabel="y (m)",
)
ax.legend(loc="upper right", fontsize=8)
for ax, (label, run) in zip(axes[1, 1:], runs.items(), strict=True):
    for j in range(3):
        ax.plot(run.time, np.rad2deg(run.X[:, j]), label=f"q{j + 1}")
    ax.axhline(0, color="0.8", lw=0.5)
    ax.set(title=f"joint angles, {label}", xlabel="time (s)", ylabel="angle (deg)")
    ax.legend(fontsize=8)
    final = run.R[-1]
    if run.task_space == "theta":
        final = np.rad2deg(final)
    print(
        f"{label}: after {run.time[-1]:g} s the task position is {np.round(final, 3)}"
    )
fig.suptitle(
    "make_planar_arm: 3 task spaces x 40 trajectories x 40 steps at 50 Hz (paper IV-B)"
)
path = RESULTS / "planar_arm_data.png"
fig.savefig(path, dpi=110)
print(f"saved {path}")
