"""
Surface drawing: learning the constraint from tracked positions
===============================================================

A fingertip draws circles on a surface (Lin, Howard & Vijayakumar, ICRA
2015): a tilted plane, and a sphere. A motion tracker records only noisy
positions ``X`` (with a few glitches); the velocities ``U`` are their
finite differences. With no task part (``b = 0``) every velocity lies in the
surface's tangent plane, so :class:`~sklearn_nullspace.TaskConstraintEstimator`
learns the constraint ``A(x) = n(x)^T`` -- the surface normal -- from ``X``
and ``U`` alone: a constant row for the plane, a state-dependent one (RBFs
of the position) for the sphere.

Each panel shows the recorded positions (glitches in red), the surface, and
at a subsample of states the learnt normal (blue) with the true one beside
it (orange).
"""

# %%
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sklearn_nullspace import TaskConstraintEstimator  # noqa: E402
from sklearn_nullspace.datasets import make_surface_drawing  # noqa: E402
from sklearn_nullspace.metrics import projected_observation_error  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
RESULTS.mkdir(exist_ok=True)
# nPOE of the CCL toolbox's own constraint learning on its own recordings of
# the two surfaces (Lin et al. 2015). Those are different recordings (other
# noise, speeds and glitches), so the comparison is only indicative.
TOOLBOX_NPOE = {"plane": 1.5e-2, "curve": 8.9e-2}

# %%
# Learn the constraint of each surface from the tracked data. The plane's
# normal is constant, and the number of rows is chosen from the data
# (``n_constraints="auto"``). The sphere's normal turns with the position,
# so ``Lambda(x)`` is state-dependent; there the number of rows is given: a
# surface has one normal. With nullspace motions only, a state-dependent
# model with two rows can also explain circles -- one row along the surface
# normal and one along the path's normal within the surface (towards the
# circle's centre), leaving only the drawing direction free -- and the
# automatic choice picks two rows on some recordings (random_state=2 here).
start = time.perf_counter()
results = {}
for surface, model, n_constraints in [
    ("plane", "constant", "auto"),
    ("curve", "state_dependent", 1),
]:
    data = make_surface_drawing(surface=surface, random_state=0)
    est = TaskConstraintEstimator(
        model=model, n_constraints=n_constraints, random_state=0
    ).fit(data.X, data.U)
    clean = ~data.glitch
    # Only the row space matters: the learnt row's sign is arbitrary, so
    # compare lines and flip the rows to the true normal's side for the plot.
    learnt = est.predict_constraint(data.X)[:, 0]
    cosine = np.einsum("nd,nd->n", learnt, data.normal)
    learnt *= np.where(cosine < 0, -1.0, 1.0)[:, None]
    angle = np.degrees(np.arccos(np.clip(np.abs(cosine), 0.0, 1.0)))[clean]
    npoe = projected_observation_error(
        data.U[clean], est.predict_projection(data.X[clean])
    )
    npoe_true = projected_observation_error(data.U[clean], data.N[clean])
    results[surface] = dict(data=data, learnt=learnt, angle=angle)

    print(f"--- {surface} (model={model!r}, n_constraints={n_constraints!r})")
    print(f"samples: {len(data.X)}, glitches: {int(data.glitch.sum())}")
    if n_constraints == "auto":
        print(
            f"chose n_constraints_ = {est.n_constraints_[0]}, "
            f"constraint_ratios_ = {np.round(est.constraint_ratios_[0], 2)}"
        )
    print(
        f"angle to the true normal (glitch-free): mean {angle.mean():.2f} deg, "
        f"median {np.median(angle):.2f} deg, max {angle.max():.2f} deg"
    )
    print(
        f"nPOE (glitch-free): {npoe:.2e} (true normals: {npoe_true:.2e}; "
        f"toolbox on its own recordings: {TOOLBOX_NPOE[surface]:.1e})"
    )
print(f"fitted in {time.perf_counter() - start:.1f} s")

# %%
# Plot. The arrows start at the noise-free positions of a subsample of
# glitch-free states; the true normal is drawn a few millimetres beside the
# learnt one along the surface, so that both stay visible.
ARROW = 0.04  # arrow length (m)
fig = plt.figure(figsize=(13, 6.5), constrained_layout=True)
rng = np.random.default_rng(0)
for column, (surface, result) in enumerate(results.items()):
    data, learnt, angle = result["data"], result["learnt"], result["angle"]
    plant, clean = data.plant, ~data.glitch
    axis, point = plant.axes[0], plant.points[0]
    ax = fig.add_subplot(1, 2, column + 1, projection="3d")

    # a box around the glitch-free positions; glitches far off are clipped
    low, high = data.X[clean].min(axis=0), data.X[clean].max(axis=0)
    middle, half = (low + high) / 2, (high - low).max() / 2 + 0.02

    # the surface: a disc of the plane or a cap of the sphere about ``point``
    e1 = np.cross(axis, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    reach = np.linalg.norm(data.position - point, axis=1).max() * 1.1
    radial, around = np.meshgrid(
        np.linspace(0, 1, 15), np.linspace(0, 2 * np.pi, 49), indexing="ij"
    )
    if surface == "plane":
        r = reach * radial
        patch = point + r[..., None] * (
            np.cos(around)[..., None] * e1 + np.sin(around)[..., None] * e2
        )
    else:
        R = plant.curvature_radius
        polar = min(reach / R, np.pi / 2) * radial
        patch = plant.centers[0] + R * (
            np.cos(polar)[..., None] * axis
            + np.sin(polar)[..., None]
            * (np.cos(around)[..., None] * e1 + np.sin(around)[..., None] * e2)
        )
    ax.plot_surface(*patch.transpose(2, 0, 1), color="0.65", alpha=0.2, lw=0)
    ax.plot_wireframe(
        *patch.transpose(2, 0, 1), color="0.45", lw=0.3, rstride=2, cstride=4
    )

    ax.scatter(*data.X[clean].T, s=1, color="0.25", alpha=0.5, label="recorded")
    ax.scatter(
        *data.X[data.glitch].T,
        s=14,
        marker="x",
        color="tab:red",
        axlim_clip=True,
        label=f"glitch ({int(data.glitch.sum())} samples; far ones clipped)",
    )

    # 20 states spread over the data: farthest-point sampling
    candidates = np.flatnonzero(clean)
    pick = [rng.choice(candidates)]
    distance = np.linalg.norm(
        data.position[candidates] - data.position[pick[0]], axis=1
    )
    for _ in range(19):
        pick.append(candidates[np.argmax(distance)])
        distance = np.minimum(
            distance,
            np.linalg.norm(data.position[candidates] - data.position[pick[-1]], axis=1),
        )
    base = data.position[pick]
    # beside: 4 mm along the surface, perpendicular to the arrows
    side = np.cross(data.normal[pick], e1)
    side /= np.linalg.norm(side, axis=1, keepdims=True)
    for origin, field, color, label in [
        (base, learnt[pick], "tab:blue", "learnt normal"),
        (base + 0.004 * side, data.normal[pick], "tab:orange", "true normal"),
    ]:
        ax.quiver(
            *origin.T,
            *field.T,
            length=ARROW,
            color=color,
            lw=1.4,
            arrow_length_ratio=0.25,
            label=label,
        )
    ax.set(
        xlim=(middle[0] - half, middle[0] + half),
        ylim=(middle[1] - half, middle[1] + half),
        zlim=(middle[2] - half, middle[2] + half),
        xlabel="x (m)",
        ylabel="y (m)",
        zlabel="z (m)",
    )
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=22, azim=-60)
    for name in ("x", "y", "z"):
        ax.tick_params(axis=name, labelsize=7)
    kind = "tilted plane" if surface == "plane" else "sphere (R = 0.15 m)"
    ax.set_title(
        f"{kind}: learnt vs true normal, mean {angle.mean():.1f} deg, "
        f"median {np.median(angle):.1f} deg",
        fontsize=10,
    )
    ax.legend(loc="upper left", fontsize=8, markerscale=2)
fig.suptitle(
    "TaskConstraintEstimator on make_surface_drawing: the normal learnt from "
    "tracked positions only"
)
path = RESULTS / "surface_constraint.png"
fig.savefig(path, dpi=110)
print(f"saved {path}")
