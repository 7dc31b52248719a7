"""How do today's defaults do on plants nobody tuned them on?

The library's defaults were chosen on the paper's protocols, which test on
random samples of the training trajectories. Here every instance is a new,
randomly drawn plant and policy, fitted with the defaults only (seeded), and
scored as users meet it: on 20 % of the trajectories held out whole
(``GroupShuffleSplit`` over trajectories, each of which lies in one task
space) and on a fresh data set of the same plant and policy drawn with
another seed. Each instance is fitted at every noise level (``noise=`` of
the generators: Gaussian noise of that fraction of each column's standard
deviation on the observed states and actions); the plant and the
noise-free trajectories are the same at every level.

Families (every parameter drawn per instance from a seeded generator and
recorded in the CSV's ``plant`` column):

- ``toy``: the 2-D toy system (:func:`~sklearn_nullspace.datasets.make_toy`)
  under 2-5 constraints, each a random unit row (angle ``U[0, pi)``), and a
  policy drawn among the linear attractor (attractor ``U[-1, 1]^2``, gain
  ``U[0.05, 0.2]``), the sinusoid (gain ``U[0.05, 0.2]``, centred at
  ``U[-pi, pi]^2``) and the limit cycle (gain ``U[0.05, 0.15]``,
  ``rho2 ~ U[1, 3]``, ``|omega| ~ U[1, 3]`` of random sign, centred at
  ``U[-0.5, 0.5]^2``): the paper's three policies, moved and rescaled. 40
  trajectories x 40 steps per constraint (the paper's protocol).
- ``planar2``, ``planar3``, ``planar4``: planar arms with 2, 3, 4 links
  (:func:`~sklearn_nullspace.datasets.make_planar_arm`), link lengths
  ``U[0.5, 1.5]`` m, the attractor posture ``U[-30, 30]`` degrees per joint
  (around the paper's (10, -10, 10)), and 2-4 task spaces, each with even
  odds a named one (rows of the ``(x, y, theta)`` Jacobian, drawn without
  repeats) or a tilted one (``k`` orthonormal random combinations of the
  rows, ``A = S J``). ``k = d - 1`` rows on 2 and 3 links; on 4 links
  ``k = 2``, because any 3 independent combinations of the 3 rows span the
  same row space, so every task space would share one constraint and the
  policy off it could not be learnt at all. Starts, targets and gains are
  the generator's defaults. 30 trajectories x 40 steps per task space (the
  paper's 3-link protocol has 40 x 40; 30 keep the whole bench within the
  hour).
- ``lwr7``: the 7-DOF KUKA LWR
  (:func:`~sklearn_nullspace.datasets.make_kuka_lwr`) around a random posture
  (the default posture plus ``U[-0.2, 0.2]`` rad per joint, as in
  ``bench_constraint.py``), 3-5 task spaces drawn among its 20 task spaces of
  3 coordinates, each in a task frame tilted by up to 45 degrees
  (:func:`~sklearn_nullspace.datasets.random_task_frames`), policy ``p = 2``
  with the paper reproduction's gain (``paper.kuka.ALPHA``). 30 trajectories
  x 40 steps per task space (the paper has 250): step 1 on 7 joints takes
  most of the bench's time, and this size keeps the whole bench within the
  hour on two cores.

Methods, per instance:

- ``default``: ``TwoStepNullspaceLearner(NullspaceComponentRegressor(
  random_state=seed), ConstraintConsistentPolicyCV(random_state=seed))``,
  every setting at its default (the learner's own default step 2, which it
  seeds with step 1's ``random_state``): step 1's smoothing weight chosen by
  held-out E1 (``smoothing="auto"``), step 2's relative ridge by holding out
  one task space at a time, step 2's samples weighted by step 1's held-out
  moves (``component_weights="held-out"``, since commit 36def8b; ``gcv`` and
  ``loto`` carry them too, ``fixed smoothing`` has no held-out components);
- ``fixed smoothing``: the same with ``NullspaceComponentRegressor(
  smoothing=1e-4)``, the default before ``"auto"``: its "before", fitted in
  the same run (its fit time is the yardstick of the time target);
- ``gcv``: the same with ``ConstraintConsistentPolicy(random_state=seed)``,
  the default before ``ConstraintConsistentPolicyCV`` (GCV's ridge): the
  "before" of the default, in the same run;
- ``loto``: the same with ``ConstraintConsistentPolicyCV(cv=LeaveOneGroupOut(),
  random_state=seed)``: task spaces held out whatever their number (with
  two task spaces and no projections the default holds one out only where
  step 1's directions turn in both, and uses GCV otherwise; the table by
  number of task spaces shows why);
- ``constraint``: the same with ``constraint=TaskConstraintEstimator(rows,
  random_state=seed)``, ``rows`` the plant's candidate rows: ``None`` (the
  identity) for the toy, the ``(x, y, theta)`` Jacobian for the planar arms,
  the geometric Jacobian for the LWR. It reuses ``default``'s step 1
  (``FrozenEstimator``; the same fit, made once) and its time counts step 1;
- ``direct``: the paper's direct regression of ``u`` on ``x``, as the
  reproduction in ``paper/`` defines it per plant (``paper.toy.make_direct``,
  ``paper.planar.make_direct``, the KUKA's ``LocalLinearRegressor`` with
  ``paper.kuka.SIGMA2``);
- ``ccl``: ``ConstraintConsistentPolicy(random_state=seed)`` fitted on the raw
  actions (the paper's eq. 5 baseline, valid only without task motion);
- ``step1_best``: ``ConstraintConsistentPolicy`` fitted on step 1's own
  components with the best ridge of the oracle's grid (below), judged on
  the held-out truth: the best any ridge selection can do with step 1's
  components, the yardstick of the defaults issue's first target;
- ``oracle``: the default step 2 fitted on the true nullspace components of
  the training samples (at their observed states), with the ridge
  ``alpha = rel * trace(Phi^T Phi) / (d m)`` (the mean eigenvalue of the
  normal matrix for ``m`` RBFs ``Phi`` of the training states and ``d``
  outputs) for the ``rel`` in ``10**arange(-16, -1)`` (the smallest at the
  normal matrix's round-off: noise-free toy data want no ridge at all) with
  the lowest nUPE on the held-out trajectories. Ground truth is allowed: it
  shows what the default step 2 reaches once step 1's error is gone and its
  ridge is right.

Metrics (``sklearn_nullspace.metrics``): nUPE and nCPE on the held-out
trajectories and on the fresh data, at the noise-free states (the learnt
policy is compared with the true one as a function; the fresh data are
noise-free), E_ns of the two-step methods on the held-out trajectories (their
``predict_nullspace``), the fit time, and for ``constraint`` the number of
groups that fell back to step 1's components.

Usage::

    python benchmarks/bench_generalisation.py --n-jobs 2          # the full bench
    python benchmarks/bench_generalisation.py --families toy planar2 \\
        --n-instances 2 --noise 0 --n-trajectories 10 --n-steps 10 --out-dir /tmp/b

(``--n-trajectories`` and ``--n-steps`` override every family's size, for
smoke runs.) The score's targets (the issue's item 4) come from
``bench_model_selection.py``'s CSV (``--model-selection``, default its file
in ``benchmarks/results``): that bench's grid costs some 20 fits per
instance, too many to repeat at this bench's sizes.

Writes ``generalisation.csv`` (one row per family x instance x noise x
method), ``generalisation.md`` (a table per family, also printed) and
``generalisation.png`` (held-out nUPE by method, per family) to ``--out-dir``
(default ``benchmarks/results``), stamped with the commit.
"""

import argparse
import json
import os
import sys
import time
import warnings
from pathlib import Path

import joblib
import numpy as np
import pandas as pd
from sklearn.base import clone
from sklearn.exceptions import ConvergenceWarning
from sklearn.frozen import FrozenEstimator
from sklearn.model_selection import GroupShuffleSplit, LeaveOneGroupOut
from sklearn.utils import Bunch
from threadpoolctl import threadpool_limits

from sklearn_nullspace import (
    ConstraintConsistentPolicy,
    ConstraintConsistentPolicyCV,
    LocalLinearRegressor,
    NullspaceComponentRegressor,
    RBFFeatures,
    TaskConstraintEstimator,
    TwoStepNullspaceLearner,
)
from sklearn_nullspace.datasets import (
    LWR_DEFAULT_POSTURE,
    KukaLWR,
    LimitCyclePolicy,
    SinusoidalPolicy,
    make_kuka_lwr,
    make_planar_arm,
    make_toy,
    random_task_frames,
)
from sklearn_nullspace.metrics import (
    constrained_policy_error,
    nullspace_error,
    unconstrained_policy_error,
)

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import REPO, commit_line, png_metadata, produced_by, source_stamp  # noqa: E402

# The direct baselines are the paper reproduction's (paper/ is not installed).
sys.path.insert(0, str(REPO))
from paper import kuka as paper_kuka  # noqa: E402
from paper import planar as paper_planar  # noqa: E402
from paper import toy as paper_toy  # noqa: E402

FAMILIES = ("toy", "planar2", "planar3", "planar4", "lwr7")
METHODS = (
    "default",
    "fixed smoothing",
    "constraint",
    "gcv",
    "loto",
    "direct",
    "ccl",
    "step1_best",
    "oracle",
)
TWO_STEP = ("default", "fixed smoothing", "constraint", "gcv", "loto")
#: trajectories x steps per task space (constraint for the toy)
SIZES = {
    "toy": (40, 40),
    "planar2": (30, 40),
    "planar3": (30, 40),
    "planar4": (30, 40),
    "lwr7": (30, 40),
}
ORACLE_GRID = 10.0 ** np.arange(-16, -1)
TEST_SIZE = 0.2
LWR_MAX_TILT = np.radians(45.0)
LWR_SPACES = tuple(s for s in KukaLWR().task_spaces if len(KukaLWR().task_rows(s)) == 3)
PLANAR_NAMED = {1: ("x", "y", "theta"), 2: ("xy", "x_theta", "y_theta")}


class CentredPolicy:
    """``pi(x) = policy(x - centre)``: one of the toy's policies, moved.

    Parameters
    ----------
    policy : callable
        A policy of the plane, e.g. :class:`SinusoidalPolicy`.
    centre : array-like of shape (2,)
    """

    def __init__(self, policy, centre):
        self.policy = policy
        self.centre = np.asarray(centre, dtype=np.float64)

    def __call__(self, X):
        return self.policy(np.asarray(X, dtype=np.float64) - self.centre)

    def predict(self, X):
        """The same as calling the policy."""
        return self(X)


# ------------------------------------------------------------------ plants
# Each family: draw(rng) -> spec (JSON-able), make(spec, n_trajectories,
# n_steps, noise, seed) -> Bunch, the candidate rows of the constraint, and
# the direct baseline.
def draw_toy(rng):
    """Constraints and policy of a random toy instance (module notes)."""
    n_constraints = int(rng.randint(2, 6))
    angles = rng.uniform(0.0, np.pi, size=n_constraints)
    spec = dict(
        constraints=np.column_stack([np.cos(angles), np.sin(angles)]).tolist(),
        policy=("linear", "sinusoidal", "limit_cycle")[rng.randint(3)],
    )
    if spec["policy"] == "linear":
        spec.update(
            attractor=rng.uniform(-1, 1, 2).tolist(), beta=rng.uniform(0.05, 0.2)
        )
    elif spec["policy"] == "sinusoidal":
        spec.update(
            beta=rng.uniform(0.05, 0.2), centre=rng.uniform(-np.pi, np.pi, 2).tolist()
        )
    else:
        spec.update(
            beta=rng.uniform(0.05, 0.15),
            rho2=rng.uniform(1.0, 3.0),
            omega=float(rng.choice([-1.0, 1.0]) * rng.uniform(1.0, 3.0)),
            centre=rng.uniform(-0.5, 0.5, 2).tolist(),
        )
    return spec


def make_toy_data(spec, n_trajectories, n_steps, noise, seed):
    """The toy data of ``spec``."""
    if spec["policy"] == "linear":
        policy = dict(policy="linear", attractor=spec["attractor"], beta=spec["beta"])
    elif spec["policy"] == "sinusoidal":
        policy = dict(
            policy=CentredPolicy(SinusoidalPolicy(spec["beta"]), spec["centre"])
        )
    else:
        cycle = LimitCyclePolicy(
            rho2=spec["rho2"], omega=spec["omega"], beta=spec["beta"]
        )
        policy = dict(policy=CentredPolicy(cycle, spec["centre"]))
    return make_toy(
        n_trajectories,
        n_steps,
        n_constraints=len(spec["constraints"]),
        constraints=spec["constraints"],
        noise=noise,
        random_state=seed,
        **policy,
    )


def _random_rows(rng, k):
    """``k`` orthonormal random combinations of the ``(x, y, theta)`` rows."""
    Q, R = np.linalg.qr(rng.standard_normal((3, 3)))
    return (Q * np.sign(np.diag(R)))[:, :k].T


def draw_planar(rng, n_links):
    """Links, attractor and task spaces of a random planar arm (module notes)."""
    k = min(n_links - 1, 2)
    named = list(PLANAR_NAMED[k])
    spaces = []
    for _ in range(rng.randint(2, 5)):
        if rng.uniform() < 0.5 and named:
            spaces.append(named.pop(rng.randint(len(named))))
        else:
            spaces.append(_random_rows(rng, k).tolist())
    return dict(
        link_lengths=rng.uniform(0.5, 1.5, n_links).tolist(),
        attractor_deg=rng.uniform(-30.0, 30.0, n_links).tolist(),
        task_spaces=spaces,
    )


def make_planar_data(spec, n_trajectories, n_steps, noise, seed):
    """The planar-arm data of ``spec``; tilted task spaces are ``rows<i>``."""
    return make_planar_arm(
        n_trajectories,
        n_steps,
        task_spaces=[
            s if isinstance(s, str) else np.asarray(s) for s in spec["task_spaces"]
        ],
        link_lengths=spec["link_lengths"],
        attractor_deg=spec["attractor_deg"],
        noise=noise,
        random_state=seed,
    )


def draw_lwr(rng):
    """Posture, task spaces and task frames of a random LWR (module notes)."""
    posture = LWR_DEFAULT_POSTURE + rng.uniform(-0.2, 0.2, size=7)
    spaces = [
        LWR_SPACES[i] for i in rng.permutation(len(LWR_SPACES))[: rng.randint(3, 6)]
    ]
    frames = random_task_frames(spaces, LWR_MAX_TILT, rng)
    return dict(
        posture=posture.tolist(),
        task_spaces=spaces,
        task_frames={space: R.tolist() for space, R in frames.items()},
    )


def make_lwr_data(spec, n_trajectories, n_steps, noise, seed):
    """The LWR data of ``spec`` (policy p = 2, the reproduction's gain)."""
    return make_kuka_lwr(
        n_trajectories,
        n_steps,
        p=2.0,
        alpha=paper_kuka.ALPHA,
        task_spaces=spec["task_spaces"],
        posture=spec["posture"],
        task_frames=spec["task_frames"],
        noise=noise,
        random_state=seed,
    )


def _jacobian(data):
    return data.plant.jacobian


FAMILY_DEFS = {
    "toy": (
        draw_toy,
        make_toy_data,
        lambda data: None,
        lambda seed: paper_toy.make_direct(),
    ),
    "planar2": (
        lambda rng: draw_planar(rng, 2),
        make_planar_data,
        _jacobian,
        paper_planar.make_direct,
    ),
    "planar3": (
        lambda rng: draw_planar(rng, 3),
        make_planar_data,
        _jacobian,
        paper_planar.make_direct,
    ),
    "planar4": (
        lambda rng: draw_planar(rng, 4),
        make_planar_data,
        _jacobian,
        paper_planar.make_direct,
    ),
    "lwr7": (
        draw_lwr,
        make_lwr_data,
        _jacobian,
        lambda seed: LocalLinearRegressor(paper_kuka.SIGMA2),
    ),
}


# --------------------------------------------------------------- one instance
def _scores(pi_hat_test, pi_hat_fresh, test, fresh):
    return dict(
        nUPE_heldout=unconstrained_policy_error(test.pi, pi_hat_test),
        nCPE_heldout=constrained_policy_error(test.pi, pi_hat_test, test.N),
        nUPE_fresh=unconstrained_policy_error(fresh.pi, pi_hat_fresh),
        nCPE_fresh=constrained_policy_error(fresh.pi, pi_hat_fresh, fresh.N),
    )


def _timed(fit):
    start = time.perf_counter()
    result = fit()
    return result, time.perf_counter() - start


def _best_ridge(X, ns, seed, test):
    """Step 2 on the components ``ns``, the best ridge of the relative grid.

    Returns the fitted policy, its relative ridge and the time of the
    whole grid.
    """
    start = time.perf_counter()
    phi = RBFFeatures(100, random_state=seed).fit(X).transform(X)
    scale = np.sum(phi**2) / (ns.shape[1] * phi.shape[1])
    policy = ConstraintConsistentPolicy(random_state=seed)
    alphas = list(ORACLE_GRID * scale)
    if hasattr(policy, "_fit_path"):
        # one factorisation, one small solve per ridge (as select_policy_alpha)
        path = policy._fit_path(X, ns, None, alphas)
    else:
        path = [clone(policy).set_params(alpha=a).fit(X, ns) for a in alphas]
    errors = [unconstrained_policy_error(test.pi, p.predict(test.X)) for p in path]
    best = int(np.argmin(errors))
    return path[best], float(ORACLE_GRID[best]), time.perf_counter() - start


def draw_instance(family, instance, noise, seed, sizes):
    """One instance: its data, the split, the held-out truth, the fresh data.

    The instance (plant, data seeds) depends on the family and index only,
    so every noise level sees the same plant and noise-free trajectories.

    Returns
    -------
    instance : Bunch
        ``spec`` (the drawn plant), ``data`` (at the noise level), ``train``
        and ``held`` (row indices of the trajectory split), ``test`` (the
        held-out rows at the noise-free states: ``X``, ``pi``, ``N``, ``ns``,
        ``groups``), ``fresh`` (noise-free data of another seed) and
        ``model_seed``.
    """
    draw, make, _, _ = FAMILY_DEFS[family]
    rng = np.random.RandomState([seed, FAMILIES.index(family), instance])
    spec = draw(rng)
    data_seed, fresh_seed, model_seed = (int(s) for s in rng.randint(2**31 - 1, size=3))
    n_trajectories, n_steps = sizes[family]
    data = make(spec, n_trajectories, n_steps, noise, data_seed)
    clean = data if noise == 0 else make(spec, n_trajectories, n_steps, 0.0, data_seed)
    fresh = make(spec, n_trajectories, n_steps, 0.0, fresh_seed)
    split = GroupShuffleSplit(n_splits=1, test_size=TEST_SIZE, random_state=model_seed)
    train, held = next(split.split(data.X, groups=data.trajectory))
    # scored at the noise-free states: the learnt policy against the true one
    test = Bunch(
        X=clean.X[held],
        pi=clean.pi[held],
        N=clean.N[held],
        ns=clean.ns[held],
        groups=clean.groups[held],
    )
    return Bunch(
        spec=spec,
        data=data,
        train=train,
        held=held,
        test=test,
        fresh=fresh,
        model_seed=model_seed,
    )


def instance_sizes(n_trajectories=None, n_steps=None):
    """:data:`SIZES`, with every family's counts replaced where given."""
    return {
        family: (n_trajectories or n_traj, n_steps or steps)
        for family, (n_traj, steps) in SIZES.items()
    }


def quietly(func, *args):
    """``func(*args)`` on one BLAS thread, without step 1's iteration-cap and
    the fallbacks' warnings: the results record both."""
    with threadpool_limits(1), warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        warnings.simplefilter("ignore", UserWarning)
        return func(*args)


def run_instance(family, instance, noise, seed, sizes):
    """Fit and score every method on one instance at one noise level.

    Returns one row (a dict) per method.
    """
    _, _, candidate_rows, make_direct = FAMILY_DEFS[family]
    drawn = draw_instance(family, instance, noise, seed, sizes)
    spec, data, train, held = drawn.spec, drawn.data, drawn.train, drawn.held
    test, fresh, model_seed = drawn.test, drawn.fresh, drawn.model_seed
    X, U, g = data.X[train], data.U[train], data.groups[train]
    base = dict(
        family=family,
        instance=instance,
        noise=noise,
        seed=model_seed,
        n_task_spaces=len(data.task_spaces),
        n_train=len(train),
        n_heldout=len(held),
        n_fresh=len(fresh.X),
        min_singular_value=float(
            np.linalg.svd(data.A[train], compute_uv=False)[:, -1].min()
        ),
        plant=json.dumps(
            dict(spec, task_space_names=[str(s) for s in data.task_spaces])
        ),
    )
    rows = []

    def record(method, pi_test, pi_fresh, seconds, **extra):
        rows.append(
            dict(
                base,
                method=method,
                **_scores(pi_test, pi_fresh, test, fresh),
                fit_seconds=seconds,
                **extra,
            )
        )

    step1, t_step1 = _timed(
        lambda: NullspaceComponentRegressor(random_state=model_seed).fit(X, U, groups=g)
    )
    fixed, t_fixed = _timed(
        lambda: NullspaceComponentRegressor(
            smoothing=1e-4, random_state=model_seed
        ).fit(X, U, groups=g)
    )
    for method in TWO_STEP:
        constraint = None
        if method == "constraint":
            constraint = TaskConstraintEstimator(
                candidate_rows(data), random_state=model_seed
            )
        if method == "gcv":
            policy = ConstraintConsistentPolicy(random_state=model_seed)
        elif method == "loto":
            policy = ConstraintConsistentPolicyCV(
                cv=LeaveOneGroupOut(), random_state=model_seed
            )
        else:
            policy = ConstraintConsistentPolicyCV(random_state=model_seed)
        own, t_own = (
            (fixed, t_fixed) if method == "fixed smoothing" else (step1, t_step1)
        )
        learner = TwoStepNullspaceLearner(
            FrozenEstimator(own), policy, constraint=constraint
        )
        _, seconds = _timed(lambda learner=learner: learner.fit(X, U, g))
        fallbacks = getattr(learner, "constraint_fallback_", None)
        record(
            method,
            learner.predict(test.X),
            learner.predict(fresh.X),
            t_own + seconds,
            E_ns_heldout=nullspace_error(
                test.ns, learner.predict_nullspace(test.X, test.groups)
            ),
            fallbacks=np.nan if fallbacks is None else int(np.sum(fallbacks)),
            rel_alpha=(np.nan if method == "gcv" else float(learner.policy_.alpha_)),
        )
    for method, estimator in (
        ("direct", make_direct(model_seed)),
        ("ccl", ConstraintConsistentPolicy(random_state=model_seed)),
    ):
        _, seconds = _timed(lambda est=estimator: est.fit(X, U))
        record(method, estimator.predict(test.X), estimator.predict(fresh.X), seconds)
    for method, components in (
        ("step1_best", step1.predict(X, groups=g)),
        ("oracle", data.ns[train]),
    ):
        best, rel_alpha, seconds = _best_ridge(X, components, model_seed, test)
        record(
            method,
            best.predict(test.X),
            best.predict(fresh.X),
            seconds,
            rel_alpha=rel_alpha,
        )
    return rows


# ------------------------------------------------------------------ reports
def _g(value):
    return "-" if not np.isfinite(value) else f"{value:.2g}"


def _median_p90(values):
    return f"{_g(values.median())} / {_g(values.quantile(0.9))}"


FAMILY_NOTES = {
    "toy": "2-D toy, 2-5 random unit constraints, a random linear / sinusoidal / "
    "limit-cycle policy",
    "planar2": "2-link arms, 2-4 task spaces of 1 row (named or tilted)",
    "planar3": "3-link arms, 2-4 task spaces of 2 rows (named or tilted)",
    "planar4": "4-link arms, 2-4 task spaces of 2 rows (named or tilted)",
    "lwr7": "7-DOF KUKA LWR, random posture, 3-5 task spaces of 3 coordinates in "
    "task frames tilted up to 45 degrees, p = 2",
}


def write_markdown(frame, path, *, stamp, sizes, wall, argv, model_selection=None):
    """The report: an overview, one table per family, the targets.

    ``model_selection``: the frame of ``bench_model_selection.py``'s CSV, for
    the item-4 targets (None: the section says where to get them).
    """
    families = [f for f in FAMILIES if f in set(frame.family)]
    noises = sorted(frame.noise.unique())
    n_instances = frame.groupby("family").instance.nunique()
    lines = [
        "# Generalisation to new plants: the defaults",
        "",
        commit_line(stamp),
        "",
        produced_by("bench_generalisation.py", argv, wall)
        + ". Every instance is a new random plant "
        "and policy (module docstring), fitted with the defaults only (seeded), "
        f"on {100 * (1 - TEST_SIZE):.0f} % of its trajectories; scored at the "
        f"noise-free states of the other {100 * TEST_SIZE:.0f} % (held out whole) "
        "and of a fresh data set of the same plant and policy. `noise`: Gaussian "
        "noise of that fraction of each column's standard deviation on the "
        "observed states and actions. Cells are median / 90th percentile over the "
        "instances; `beats direct`: instances where the method's held-out nUPE is "
        "below `direct`'s. `oracle`: step 2 on the true nullspace components with "
        "the best ridge of a relative grid, judged on the held-out truth.",
        "",
        "| family | instances | trajectories x steps per task space |",
        "|---|---|---|",
    ]
    for family in families:
        n_traj, n_steps = sizes[family]
        lines.append(f"| {family} | {n_instances[family]} | {n_traj} x {n_steps} |")
    lines += [
        "",
        "## Overview: median held-out nUPE",
        "",
        "| family | noise | " + " | ".join(METHODS) + " |",
        "|---|---|" + "---|" * len(METHODS),
    ]
    for family in families:
        for noise in noises:
            sub = frame[(frame.family == family) & (frame.noise == noise)]
            cells = [_g(sub[sub.method == m].nUPE_heldout.median()) for m in METHODS]
            lines.append(f"| {family} | {noise:g} | " + " | ".join(cells) + " |")
    for family in families:
        lines += [
            "",
            f"## {family}",
            "",
            FAMILY_NOTES[family] + ".",
            "",
            "| noise | method | nUPE held-out | nUPE fresh | nCPE held-out | "
            "nCPE fresh | E_ns held-out | beats direct | fit time (s) |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for noise in noises:
            sub = frame[(frame.family == family) & (frame.noise == noise)]
            direct = sub[sub.method == "direct"].set_index("instance").nUPE_heldout
            for method in METHODS:
                m = sub[sub.method == method]
                beats = "-"
                if method in TWO_STEP:
                    wins = m.set_index("instance").nUPE_heldout < direct
                    beats = f"{int(wins.sum())} / {len(wins)}"
                e_ns = _median_p90(m.E_ns_heldout) if method in TWO_STEP else "-"
                lines.append(
                    f"| {noise:g} | {method} | {_median_p90(m.nUPE_heldout)} | "
                    f"{_median_p90(m.nUPE_fresh)} | {_median_p90(m.nCPE_heldout)} | "
                    f"{_median_p90(m.nCPE_fresh)} | {e_ns} | {beats} | "
                    f"{_g(m.fit_seconds.median())} |"
                )
        con = frame[(frame.family == family) & (frame.method == "constraint")]
        lines += [
            "",
            f"`constraint` fell back to step 1's components in "
            f"{int(con.fallbacks.sum())} of {int(con.n_task_spaces.sum())} task "
            "spaces. Relative ridges chosen (all noise levels):",
        ]
        for method in ("default", "constraint", "step1_best", "oracle"):
            sel = frame[(frame.family == family) & (frame.method == method)]
            rel = sel.rel_alpha.dropna().value_counts().sort_index()
            lines.append(
                f"- `{method}`: " + ", ".join(f"{a:.0e} ({n})" for a, n in rel.items())
            )
    lines += ["", *task_space_lines(frame), "", *target_lines(frame)]
    lines += ["", *model_selection_lines(model_selection)]
    lines.append("")
    text = "\n".join(lines)
    path.write_text(text)
    return text


def task_space_lines(frame):
    """Median held-out nUPE (no noise) by the number of task spaces."""
    methods = ("default", "gcv", "loto", "constraint", "step1_best")
    lines = [
        "## By the number of task spaces (no noise, median held-out nUPE)",
        "",
        "`loto` beside `gcv` shows what holding out one of two task spaces "
        "does without projections (the default does it where step 1's "
        "directions turn); `loto < gcv`: instances where it is lower.",
        "",
        "| family | task spaces | instances | "
        + " | ".join(methods)
        + " | loto < gcv |",
        "|---|---|---|" + "---|" * (len(methods) + 1),
    ]
    clean = frame[frame.noise == 0]
    for family in [f for f in FAMILIES if f in set(clean.family)]:
        sub = clean[clean.family == family]
        for two, part in sub.groupby(sub.n_task_spaces == 2, sort=False):
            table = part.pivot_table(
                index="instance", columns="method", values="nUPE_heldout"
            )
            wins = int((table["loto"] < table["gcv"]).sum())
            cells = [_g(table[m].median()) for m in methods]
            lines.append(
                f"| {family} | {'2' if two else '3 or more'} | {len(table)} | "
                + " | ".join(cells)
                + f" | {wins} / {len(table)} |"
            )
    return lines


def target_lines(frame):
    """The defaults issue's targets on this bench (no noise, held-out nUPE)."""
    lines = [
        "## Targets (defaults only, held-out trajectories, no noise)",
        "",
        "| family | default median <= step1_best median | p90 <= 10x median | "
        "beats direct in >= 95 % | fit time <= 2x fixed smoothing's | stretch: "
        "<= max(2x "
        "oracle, 1e-2) |",
        "|---|---|---|---|---|---|",
    ]
    clean = frame[frame.noise == 0]
    for family in [f for f in FAMILIES if f in set(clean.family)]:
        sub = clean[clean.family == family]

        def by(method, column="nUPE_heldout", sub=sub):
            return sub[sub.method == method].set_index("instance")[column]

        default, best = by("default"), by("step1_best")
        wins = (default < by("direct")).mean()
        time_ratio = (
            by("default", "fit_seconds").median()
            / by("fixed smoothing", "fit_seconds").median()
        )
        stretch = max(2 * by("oracle").median(), 1e-2)
        cells = [
            (
                default.median() <= best.median(),
                f"{_g(default.median())} vs {_g(best.median())}",
            ),
            (
                default.quantile(0.9) <= 10 * default.median(),
                f"{default.quantile(0.9) / default.median():.2g}x",
            ),
            (wins >= 0.95, f"{100 * wins:.0f} %"),
            (time_ratio <= 2, f"{time_ratio:.2g}x"),
            (default.median() <= stretch, f"{_g(default.median())} vs {_g(stretch)}"),
        ]
        lines.append(
            f"| {family} | "
            + " | ".join(f"{'met' if ok else 'NOT met'}: {text}" for ok, text in cells)
            + " |"
        )
    return lines + _constraint_target_lines(frame)


#: the fold design and scoring ``docs/model-selection.md`` recommends
RECOMMENDED_DESIGN = "task spaces, log"


def model_selection_lines(frame):
    """Item 4's targets, from ``bench_model_selection.py``'s results.

    That bench fits a grid of settings per instance under two fold designs,
    some 20 fits per instance: too costly to repeat here at this bench's
    sizes, so its own run (stamped with its commit and sizes) is read.
    """
    lines = [
        "## Targets of the score (from `bench_model_selection.py`)",
        "",
    ]
    if frame is None:
        return lines + [
            "No `model_selection.csv` given (`--model-selection`): run "
            "`python benchmarks/bench_model_selection.py` first.",
        ]
    import bench_model_selection

    summary = bench_model_selection.summarise(frame)
    commits = ", ".join(f"`{c}`" for c in sorted(set(frame.commit.astype(str))))
    lines += [
        f"Read from that bench's CSV (commit {commits}; its sizes and grid are "
        "in its own report, `model_selection.md`). Per family, the design the "
        f"guide recommends (`{RECOMMENDED_DESIGN}`) and the plain score on the "
        "same folds: the median Spearman correlation between the CV score "
        "and minus the true nUPE on fresh data (target at least 0.8) and the "
        "instances whose pick's true nUPE is at most max(1.5x the grid's "
        "best, best + 1e-3) (target at least 80 %). The `, truth` row ranks "
        "by the held-out rows' true error on the same folds: the ceiling of "
        "any score on them.",
        "",
        "| family | design | instances | Spearman median | good picks | targets |",
        "|---|---|---|---|---|---|",
    ]
    for family in [f for f in FAMILIES if f in set(summary.family)]:
        for design in (RECOMMENDED_DESIGN, "task spaces", "task spaces, truth"):
            sub = summary[(summary.family == family) & (summary.design == design)]
            if sub.empty:
                continue
            rho, good = sub.spearman.median(), sub.good_pick.mean()
            met = bench_model_selection.target_label(sub, design)
            lines.append(
                f"| {family} | {design} | {len(sub)} | {rho:.2f} | "
                f"{int(sub.good_pick.sum())} / {len(sub)} ({100 * good:.0f} %) "
                f"| {met} |"
            )
    return lines


def _constraint_target_lines(frame):
    """The constraint issue's target: the 7-DOF family's median held-out nCPE
    with learnt constraints at most 0.02 (no noise, as the targets above);
    the noisy levels beside it."""
    sub = frame[(frame.family == "lwr7") & (frame.method == "constraint")]
    if sub.empty or 0 not in set(sub.noise):
        return []
    medians = sub.groupby("noise").nCPE_heldout.median()
    clean = medians.loc[0]
    others = ", ".join(
        f"{_g(value)} at {100 * noise:g} % noise"
        for noise, value in medians.items()
        if noise != 0
    )
    return [
        "",
        "Learnt constraints (`constraint`), lwr7: median held-out nCPE at most "
        f"0.02 without noise: {'met' if clean <= 0.02 else 'NOT met'}: "
        f"{_g(clean)}" + (f" ({others})." if others else "."),
    ]


def write_figure(frame, path, *, stamp):
    """Held-out nUPE by method, one panel per family, one colour per noise."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    families = [f for f in FAMILIES if f in set(frame.family)]
    noises = sorted(frame.noise.unique())
    fig, axes = plt.subplots(
        1, len(families), figsize=(3.2 * len(families), 3.6), squeeze=False
    )
    jitter = np.random.RandomState(0)
    width = 0.8 / len(noises)
    for ax, family in zip(axes[0], families, strict=True):
        for j, noise in enumerate(noises):
            for i, method in enumerate(METHODS):
                values = frame[
                    (frame.family == family)
                    & (frame.noise == noise)
                    & (frame.method == method)
                ].nUPE_heldout.to_numpy()
                x = i - 0.4 + width * (j + 0.5)
                ax.scatter(
                    x + jitter.uniform(-0.3, 0.3, len(values)) * width,
                    np.maximum(values, 1e-16),
                    s=6,
                    color=f"C{j}",
                    alpha=0.6,
                    label=f"noise {noise:g}" if i == 0 else None,
                )
                if len(values):
                    ax.hlines(
                        np.median(values), x - width / 2, x + width / 2, color="k"
                    )
        ax.set_yscale("log")
        ax.set_xticks(range(len(METHODS)), METHODS, rotation=45, ha="right")
        ax.set_title(family)
        ax.grid(True, axis="y", alpha=0.3)
    axes[0][0].set_ylabel("nUPE on held-out trajectories")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(
        path,
        dpi=110,
        metadata=png_metadata(stamp, "benchmarks/bench_generalisation.py"),
    )
    plt.close(fig)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--families", nargs="+", choices=FAMILIES, default=list(FAMILIES)
    )
    parser.add_argument("--n-instances", type=int, default=20)
    parser.add_argument("--noise", type=float, nargs="+", default=[0.0, 0.01, 0.05])
    parser.add_argument("--n-jobs", type=int, default=1)
    parser.add_argument(
        "--out-dir", type=Path, default=Path(__file__).parent / "results"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--n-trajectories",
        type=int,
        default=None,
        help="trajectories per task space for every family (default: per family)",
    )
    parser.add_argument(
        "--n-steps", type=int, default=None, help="steps per trajectory (default: 40)"
    )
    parser.add_argument(
        "--model-selection",
        type=Path,
        default=Path(__file__).parent / "results" / "model_selection.csv",
        help="bench_model_selection.py's CSV, for the score's targets",
    )
    args = parser.parse_args(argv)
    argv = list(sys.argv[1:] if argv is None else argv)
    sizes = instance_sizes(args.n_trajectories, args.n_steps)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    stamp = source_stamp()
    start = time.perf_counter()

    def one(family, instance, noise):
        return quietly(run_instance, family, instance, noise, args.seed, sizes)

    # the slowest families first, so that the workers finish together
    tasks = [
        (family, instance, noise)
        for family in sorted(args.families, key=FAMILIES.index, reverse=True)
        for instance in range(args.n_instances)
        for noise in args.noise
    ]
    results = joblib.Parallel(n_jobs=args.n_jobs)(
        joblib.delayed(one)(*task) for task in tasks
    )
    frame = pd.DataFrame([row for rows in results for row in rows])
    frame["family"] = pd.Categorical(frame.family, categories=FAMILIES, ordered=True)
    frame["method"] = pd.Categorical(frame.method, categories=METHODS, ordered=True)
    frame = frame.sort_values(["family", "instance", "noise", "method"])
    frame["family"] = frame.family.astype(str)
    frame["method"] = frame.method.astype(str)
    frame["commit"] = stamp
    wall = time.perf_counter() - start
    frame.to_csv(args.out_dir / "generalisation.csv", index=False)
    text = write_markdown(
        frame,
        args.out_dir / "generalisation.md",
        stamp=stamp,
        sizes=sizes,
        wall=wall,
        argv=argv,
        model_selection=(
            pd.read_csv(args.model_selection)
            if args.model_selection.is_file()
            else None
        ),
    )
    write_figure(frame, args.out_dir / "generalisation.png", stamp=stamp)
    print(text)
    return frame, text


if __name__ == "__main__":
    os.environ.setdefault("PYTHONHASHSEED", "0")
    main()
