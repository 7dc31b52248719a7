"""
KUKA iiwa from its URDF: constraints, policy and a rollout on a new task
========================================================================

Any serial arm given as a URDF works as the KUKA LWR does: here the 7-DOF
KUKA LBR iiwa of ``pybullet_data``. :func:`~sklearn_nullspace.datasets.make_urdf_arm`
simulates demonstrations in four task spaces (``xyz``, ``xy_thetax``,
``xz_thetax``, ``yz_thetax``), each read in its own task frame tilted up to
45 degrees against the base, so that no task's constraint is a selection of
the Jacobian's rows. The true policy pulls every joint towards the middle of
its range (``pi = -alpha grad sum q_i^2``); the demonstrations never leave the
URDF's joint limits.

The two-step learner gets the states, the actions and the task-space labels
only, and the flange's geometric Jacobian from the URDF
(:class:`~sklearn_nullspace.kinematics.FrameJacobian`) as candidate rows of
each task space's constraint. On held-out trajectories it is scored against
the ground truth: the learnt projections ``N_hat`` against the true ``N``
(subspace error), the policy by nCPE. Then the learnt policy resolves the
redundancy of a task space that is in none of the demonstrations
(``xz_thetay``: reach a point in the x-z plane and hold the flange's pitch),
beside the true policy and the direct baseline (locally weighted regression
of the actions, the paper's eq. 4).

The figure shows the first of those rollouts, rendered with pybullet's
software renderer at five instants (rows: true policy, learnt, Direct, the
last two with the true policy's arm as a faint ghost behind), and the joint
angles of all three along it.
"""

# %%
import os
import time
import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pybullet as p  # noqa: E402
import pybullet_data  # noqa: E402
from sklearn.exceptions import ConvergenceWarning  # noqa: E402
from sklearn.model_selection import GroupShuffleSplit  # noqa: E402

from sklearn_nullspace import (  # noqa: E402
    ConstraintConsistentPolicy,
    LocalLinearRegressor,
    NullspaceComponentRegressor,
    RBFFeatures,
    TaskConstraintEstimator,
    TwoStepNullspaceLearner,
)
from sklearn_nullspace.control import rollout  # noqa: E402
from sklearn_nullspace.datasets import (  # noqa: E402
    JointLimitAvoidancePolicy,
    make_urdf_arm,
    random_task_frames,
)
from sklearn_nullspace.kinematics import FrameJacobian  # noqa: E402
from sklearn_nullspace.metrics import (  # noqa: E402
    constrained_policy_error,
    subspace_error,
)

RESULTS = Path(__file__).resolve().parent / "results"
RESULTS.mkdir(exist_ok=True)
URDF = os.path.join(pybullet_data.getDataPath(), "kuka_iiwa", "model.urdf")
FRAME = "lbr_iiwa_link_7"  # the flange
TASK_SPACES = ("xyz", "xy_thetax", "xz_thetax", "yz_thetax")
UNSEEN = "xz_thetay"
# A bent posture inside the limits; the middle of the limits, q = 0, is the
# arm stretched upwards, singular for position tasks.
POSTURE = np.array([-0.5, -0.8, 0.3, 1.6, -0.3, -0.9, -0.5])
TRUE_POLICY = JointLimitAvoidancePolicy(p=2.0, alpha=0.015)
TARGETS = {"subspace": 1e-3, "ncpe": 0.02, "rollout_deg": 2.0}

# %%
# Demonstrations: 100 trajectories of 40 steps per task space, the task
# frames drawn at random up to 45 degrees. The policy gain is
# benchmarks/bench_constraint.py's, under which the constraint is learnt
# on the 7-DOF LWR.
start = time.perf_counter()
frames = random_task_frames(TASK_SPACES, np.radians(45), random_state=0)
data = make_urdf_arm(
    URDF,
    FRAME,
    task_spaces=TASK_SPACES,
    task_frames=frames,
    policy=TRUE_POLICY,
    n_trajectories=100,
    n_steps=40,
    reference_posture=POSTURE,
    random_state=0,
)
print(data.DESCR)
split = GroupShuffleSplit(n_splits=1, test_size=0.1, random_state=0)
train, test = next(split.split(data.X, groups=data.trajectory))
assert set(data.groups[test]) == set(TASK_SPACES)
X, U, groups = data.X[train], data.U[train], data.groups[train]
Xt, Ut, gt = data.X[test], data.U[test], data.groups[test]
print(
    f"{len(X)} training samples, {len(Xt)} held-out samples "
    f"({len(np.unique(data.trajectory[test]))} whole trajectories)"
)

# %%
# The learner: step 1 as in the KUKA experiment (50 RBFs per task space, a
# small anchor), each task space's constraint learnt from the flange's
# Jacobian rows (the number of rows chosen from the data), step 2 the paper's
# local linear models fitted with the learnt projections.
learner = TwoStepNullspaceLearner(
    NullspaceComponentRegressor(RBFFeatures(50), anchor=1e-4, n_jobs=1, random_state=0),
    ConstraintConsistentPolicy(model="local_linear", sigma2=0.25),
    constraint=TaskConstraintEstimator(FrameJacobian(URDF, FRAME), random_state=0),
)
with warnings.catch_warnings():
    warnings.simplefilter("ignore", ConvergenceWarning)
    learner.fit(X, U, groups)
direct = LocalLinearRegressor(0.25).fit(X, U)
print(f"fitted in {time.perf_counter() - start:.0f} s (data included)")
constraint = learner.constraint_
chosen = dict(
    zip(constraint.groups_.tolist(), constraint.n_constraints_.tolist(), strict=True)
)
print(
    f"constraint rows chosen per task space: {chosen}; "
    f"fell back to step 1's components: {int(learner.constraint_fallback_.sum())}"
)

# %%
# Held-out trajectories.
N_hat = learner.predict_projection(Xt, gt)
errors = {
    space: subspace_error(data.N[test][gt == space], N_hat[gt == space])
    for space in TASK_SPACES
}
ncpe = constrained_policy_error(data.pi[test], learner.predict(Xt), data.N[test])
ncpe_direct = constrained_policy_error(data.pi[test], direct.predict(Xt), data.N[test])
score = learner.score(Xt, Ut, gt)

# %%
# Rollouts in the unseen task space, from five starts around the posture to
# targets near them, 100 steps each, under the true, the learnt and the
# direct policy (the true constraint of the new task in all three).
rng = np.random.RandomState(1)
x0 = POSTURE + rng.uniform(-0.3, 0.3, size=(5, 7))
r0 = data.plant.task_position(x0, UNSEEN)
target = r0 + rng.uniform(-0.1, 0.1, size=r0.shape)
runs = {
    name: rollout(policy, data.plant, UNSEEN, target, x0, n_steps=100, gain=0.05)
    for name, policy in [("true", TRUE_POLICY), ("learnt", learner), ("Direct", direct)]
}
rms = {
    name: float(np.degrees(np.sqrt(np.mean((runs[name].X - runs["true"].X) ** 2))))
    for name in ("learnt", "Direct")
}
moved = np.degrees(np.abs(runs["true"].X[:, -1] - x0).max())
assert np.all(data.plant.within_limits(runs["true"].X))


# %%
# The targets, and what this run measured.
def verdict(ok):
    return "met" if ok else "MISSED"


worst = max(errors.values())
print()
print("Held-out trajectories and an unseen task space: targets and measured values")
print(
    f"- learnt N_hat, mean subspace error in every task space <= "
    f"{TARGETS['subspace']:g}: worst {worst:.1e} ("
    + ", ".join(f"{s} {e:.1e}" for s, e in errors.items())
    + f") -> {verdict(worst <= TARGETS['subspace'])}; Direct learns no constraint"
)
print(
    f"- nCPE on held-out trajectories <= {TARGETS['ncpe']:g}: {ncpe:.1e} -> "
    f"{verdict(ncpe <= TARGETS['ncpe'])}; Direct {ncpe_direct:.2f}"
)
print(
    f"- joint RMS error of the {UNSEEN} rollouts against the true policy's "
    f"< {TARGETS['rollout_deg']:g} deg: {rms['learnt']:.2f} deg -> "
    f"{verdict(rms['learnt'] < TARGETS['rollout_deg'])}; Direct "
    f"{rms['Direct']:.1f} deg (the true policy moves the joints by up to "
    f"{moved:.0f} deg)"
)
print(f"- ground-truth-free score on held-out trajectories: {score:.4f}")

# %%
# The figure: the first rollout rendered by pybullet's software renderer
# (no display), and its joint angles.
STEPS = [0, 25, 50, 75, 100]
client = p.connect(p.DIRECT)
robot = p.loadURDF(URDF, useFixedBase=True, physicsClientId=client)
view = p.computeViewMatrixFromYawPitchRoll(
    cameraTargetPosition=[-0.25, 0.0, 0.4],
    distance=1.5,
    yaw=-30,
    pitch=-15,
    roll=0,
    upAxisIndex=2,
)
projection = p.computeProjectionMatrixFOV(fov=45, aspect=1.0, nearVal=0.1, farVal=5.0)


def render(q):
    for joint, angle in enumerate(q):
        p.resetJointState(robot, joint, angle, physicsClientId=client)
    _, _, rgb, _, _ = p.getCameraImage(
        360,
        360,
        view,
        projection,
        renderer=p.ER_TINY_RENDERER,
        physicsClientId=client,
    )
    return np.reshape(rgb, (360, 360, 4))[..., :3]


images = {name: [render(runs[name].X[0, t]) for t in STEPS] for name in runs}
p.disconnect(client)
# the true policy's arm as a faint ghost behind the others: where a policy
# resolves the redundancy differently, the frame shows two arms
for name in ("learnt", "Direct"):
    images[name] = [
        (0.7 * im + 0.3 * true).astype(np.uint8)
        for im, true in zip(images[name], images["true"], strict=True)
    ]
# crop the common white margin of all frames
ink = np.any(np.stack([im for row in images.values() for im in row]) < 250, axis=(0, 3))
rows, cols = np.flatnonzero(ink.any(axis=1)), np.flatnonzero(ink.any(axis=0))
crop = np.s_[max(rows[0] - 8, 0) : rows[-1] + 8, max(cols[0] - 8, 0) : cols[-1] + 8]

fig = plt.figure(figsize=(13, 11), constrained_layout=True)
grid = fig.add_gridspec(4, len(STEPS), height_ratios=[1, 1, 1, 1.1])
labels = {
    "true": "true policy",
    "learnt": f"learnt, true as ghost\n({rms['learnt']:.2f} deg RMS, 5 rollouts)",
    "Direct": f"Direct, true as ghost\n({rms['Direct']:.1f} deg RMS, 5 rollouts)",
}
for i, name in enumerate(runs):
    for j, t in enumerate(STEPS):
        ax = fig.add_subplot(grid[i, j])
        ax.imshow(images[name][j][crop])
        ax.set(xticks=[], yticks=[])
        if i == 0:
            ax.set_title(f"step {t}")
        if j == 0:
            ax.set_ylabel(labels[name])
ax = fig.add_subplot(grid[3, :])
styles = {"true": "-", "learnt": "--", "Direct": ":"}
for name, style in styles.items():
    for joint in range(7):
        ax.plot(
            np.degrees(runs[name].X[0, :, joint]),
            style,
            color=f"C{joint}",
            lw=1.5,
            label=f"q{joint + 1}" if name == "true" else None,
        )
for name, style in styles.items():
    ax.plot([], [], style, color="k", label=labels[name].split(",")[0])
ax.set(xlabel="step", ylabel="joint angle (deg)", title="the first rollout")
ax.legend(ncol=5, fontsize=8, loc="upper right")
fig.suptitle(
    f"KUKA iiwa URDF: task space {UNSEEN} (in no demonstration), "
    f"policy learnt from {', '.join(TASK_SPACES)}"
)
path = RESULTS / "iiwa_rollout.png"
fig.savefig(path, dpi=90)
print(f"saved {path} ({time.perf_counter() - start:.0f} s in all)")
