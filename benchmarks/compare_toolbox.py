"""Our learner on the very points the authors' CCL toolbox was run on.

The shared reference folder ``toolbox-toy`` holds the paper's toy protocol
(two 1-D constraints, 40 trajectories x 40 steps each, 10 % test split)
generated once, for the linear and the sinusoidal policy, and the toolbox's
results on it (MATLAB code under Octave; its README). This script fits our
two-step learner with the toolbox's settings where they make sense -- 36
grid RBFs per group for step 1, 100 grid RBFs for step 2, widths from the
mean distance between centres -- on the training points (``split == 0``),
scores the test points (``split == 1``) against the ground truth in the
files, times both steps, and writes ``toolbox_comparison.md`` and ``.csv``
with the toolbox's numbers and the ratios beside ours, both stamped with the
commit of the checkout (see ``_common.py``): the md's ``Commit:`` line, the
CSV's ``commit`` column.

Diagnostic rows (same data) show where the step-1 time goes: a single start
per group (from the local-differences estimate, or from the direct fit as the
toolbox does) instead of our default multi-start, and step 2 with its ridge
chosen by trajectory-wise CV on the training points (ground-truth free).

The reference folder is found at ``$SKLEARN_NULLSPACE_TOOLBOX_REF`` or else
``<repo>/../shared/reference/toolbox-toy``.

Usage::

    python benchmarks/compare_toolbox.py [--reference DIR] [--out benchmarks/results]
"""

import argparse
import os
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
from _common import commit_line, source_stamp
from sklearn.exceptions import ConvergenceWarning
from sklearn.model_selection import GridSearchCV, GroupKFold
from threadpoolctl import threadpool_limits

from sklearn_nullspace import (
    ConstraintConsistentPolicy,
    NullspaceComponentRegressor,
    RBFFeatures,
)
from sklearn_nullspace.metrics import (
    constrained_policy_error,
    nullspace_error,
    projection_error,
    unconstrained_policy_error,
)

REPO = Path(__file__).resolve().parents[1]
ENV_VAR = "SKLEARN_NULLSPACE_TOOLBOX_REF"
# Step-2 ridges of the "step-2 ridge by CV" row, strongest first.
CV_ALPHAS = (1e-6, 1e-8, 1e-10, 1e-12, 0.0)
FILES = {"linear": "data_linear.csv", "sinusoid": "data_sinusoid.csv"}

# The toolbox's results on these files, copied from the table of
# shared/reference/toolbox-toy/README.md ("The toolbox on this data"):
# MATLAB code under GNU Octave 7.3, one start from the direct fit, median of 3
# runs on a 2-core machine; errors normalised with ddof=1 variances.
TOOLBOX = {
    "linear": {
        "step1_s": 13.8,
        "step2_s": 1.29,
        "E_ns": 2.39e-2,
        "nUPE": 6.11e-2,
        "nCPE": 1.14e-3,
    },
    "sinusoid": {
        "step1_s": 11.4,
        "step2_s": 1.24,
        "E_ns": 8.48e-2,
        "nUPE": 0.340,
        "nCPE": 4.52e-2,
    },
}
# The targets: errors >= 10x lower, step 1 >= 100x faster than Octave.
ERROR_TARGET, SPEED_TARGET = 10.0, 100.0

STEP1_VARIANTS = {
    "default": {},  # direct + local-differences starts + n_restarts perturbations
    "one start (differences)": {"init": "differences", "n_restarts": 0},
    "one start (direct, as toolbox)": {"init": "direct", "n_restarts": 0},
}


def reference_dir(path=None):
    """The ``toolbox-toy`` folder: ``path``, ``$SKLEARN_NULLSPACE_TOOLBOX_REF`` or
    the default.

    Parameters
    ----------
    path : str or None, default=None
        Explicit folder.

    Returns
    -------
    folder : pathlib.Path
    """
    if path is not None:
        return Path(path)
    if os.environ.get(ENV_VAR):
        return Path(os.environ[ENV_VAR])
    return REPO.parent / "shared" / "reference" / "toolbox-toy"


def load(path):
    """Read one reference CSV into arrays (X, U, groups, trajectory, ns, pi, N,
    test mask).

    Parameters
    ----------
    path : str or pathlib.Path
        ``data_*.csv`` of the reference folder.

    Returns
    -------
    data : dict of ndarray
    """
    df = pd.read_csv(path)
    return {
        "X": df[["x1", "x2"]].to_numpy(),
        "U": df[["u1", "u2"]].to_numpy(),
        "groups": df["group"].to_numpy(),
        # Trajectory numbers restart in each group.
        "trajectory": (df["group"] * 100_000 + df["traj"]).to_numpy(),
        "ns": df[["ns1", "ns2"]].to_numpy(),
        "pi": df[["pi1", "pi2"]].to_numpy(),
        "N": df[["N11", "N12", "N21", "N22"]].to_numpy().reshape(-1, 2, 2),
        "test": df["split"].to_numpy() == 1,
    }


def _median_time(func, repeats):
    times, result = [], None
    # One BLAS thread: on a shared 2-core machine multi-threaded BLAS made the
    # same fit 2-30x slower and the timings erratic.
    with threadpool_limits(limits=1):
        for _ in range(repeats):
            start = time.perf_counter()
            result = func()
            times.append(time.perf_counter() - start)
    return statistics.median(times), result


def evaluate(data, *, step1_params=None, cv_alpha=False, repeats=3, seed=0):
    """Fit both steps on the training points, time them, score the test points.

    Parameters
    ----------
    data : dict
        Output of :func:`load`.
    step1_params : dict or None, default=None
        Extra parameters of :class:`NullspaceComponentRegressor`.
    cv_alpha : bool, default=False
        Choose the step-2 ridge by trajectory-wise CV on the training points.
    repeats : int, default=3
        Timed fits per step (median reported).
    seed : int, default=0
        ``random_state`` of step 1.

    Returns
    -------
    row : dict
    """
    tr, te = ~data["test"], data["test"]
    X, U, g = data["X"][tr], data["U"][tr], data["groups"][tr]
    step1 = NullspaceComponentRegressor(
        RBFFeatures(36, centers="grid"),
        n_jobs=1,
        random_state=seed,
        **(step1_params or {}),
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ConvergenceWarning)
        t1, step1 = _median_time(lambda: step1.fit(X, U, g), repeats)
    V = step1.predict(X, g)
    alpha = ConstraintConsistentPolicy().alpha  # the default ("gcv")
    if cv_alpha:
        # Trajectory-wise CV of the ground-truth-free consistency score.
        search = GridSearchCV(
            ConstraintConsistentPolicy(RBFFeatures(100, centers="grid")),
            {"alpha": list(CV_ALPHAS)},
            cv=GroupKFold(5),
            refit=False,
        ).fit(X, V, groups=data["trajectory"][tr])
        alpha = search.best_params_["alpha"]
    step2 = ConstraintConsistentPolicy(RBFFeatures(100, centers="grid"), alpha=alpha)
    t2, step2 = _median_time(lambda: step2.fit(X, V), repeats)
    alpha = step2.alpha_  # the penalty actually used

    Xt, gt = data["X"][te], data["groups"][te]
    ns_pred, pi_pred = step1.predict(Xt, gt), step2.predict(Xt)
    row = {
        "step1_s": t1,
        "step2_s": t2,
        "E_ns": nullspace_error(data["ns"][te], ns_pred),
        "nUPE": unconstrained_policy_error(data["pi"][te], pi_pred),
        "nCPE": constrained_policy_error(data["pi"][te], pi_pred, data["N"][te]),
        "step2_alpha": alpha,
    }
    for k in np.unique(gt):
        m = gt == k
        row[f"E_ns_g{k}"] = nullspace_error(data["ns"][te][m], ns_pred[m])
        row[f"E1_g{k}"] = projection_error(data["U"][te][m], ns_pred[m])
    for k, e, it in zip(
        step1.groups_, step1.training_error_, step1.n_iter_, strict=True
    ):
        row[f"train_E1_g{k}"] = e
        row[f"lm_iter_g{k}"] = int(it)
    row["lm_iteration_limit_warnings"] = sum(
        issubclass(w.category, ConvergenceWarning) for w in caught
    )
    return row


def oracle_step2(data, alpha):
    """Step 2 fed the true nullspace components of the training points (diagnostic).

    Uses the ground truth, so it only tells how much of the policy error is
    step 2's own; nothing is selected with it.

    Parameters
    ----------
    data : dict
        Output of :func:`load`.
    alpha : float
        Step-2 ridge.

    Returns
    -------
    nUPE, nCPE : float
    """
    tr, te = ~data["test"], data["test"]
    step2 = ConstraintConsistentPolicy(RBFFeatures(100, centers="grid"), alpha=alpha)
    pi = step2.fit(data["X"][tr], data["ns"][tr]).predict(data["X"][te])
    return (
        unconstrained_policy_error(data["pi"][te], pi),
        constrained_policy_error(data["pi"][te], pi, data["N"][te]),
    )


def _n_starts():
    """Starts per group of the default step 1 on 2-D data (direct, differences,
    restarts)."""
    return 2 + NullspaceComponentRegressor().n_restarts


def _ratio(a, b):
    return a / b if b > 0 else float("inf")


def compare(
    reference=None, out="benchmarks/results", repeats=3, variants=True, command=None
):
    """Run the comparison and write ``toolbox_comparison.md`` and ``.csv``.

    Parameters
    ----------
    reference : str or None, default=None
        The ``toolbox-toy`` folder (see :func:`reference_dir`).
    out : str, default="benchmarks/results"
        Output directory.
    repeats : int, default=3
        Timed fits per step.
    variants : bool, default=True
        Also run the diagnostic rows (single-start step 1, CV ridge in step 2).
    command : str or None, default=None
        Command line recorded in the md; ``None`` records this call.

    Returns
    -------
    paths : dict
        ``"md"`` and ``"csv"``.
    """
    stamp = source_stamp()  # the code that runs, as the run starts
    if command is None:
        command = (
            f"compare(reference={reference!r}, out={str(out)!r}, "
            f"repeats={repeats}, variants={variants})"
        )
    ref = reference_dir(reference)
    os.makedirs(out, exist_ok=True)
    rows = []
    for policy, name in FILES.items():
        data = load(ref / name)
        settings = [("ours, default", {}, False)]
        if variants:
            settings.append(("ours, step-2 ridge by CV", {}, True))
            settings += [
                (f"ours, step 1 {v}", p, False) for v, p in STEP1_VARIANTS.items() if p
            ]
        for label, params, cv in settings:
            row = evaluate(data, step1_params=params, cv_alpha=cv, repeats=repeats)
            row["oracle_nUPE"], row["oracle_nCPE"] = oracle_step2(
                data, row["step2_alpha"]
            )
            tb = TOOLBOX[policy]
            row = {
                "policy": policy,
                "variant": label,
                **row,
                "toolbox_step1_s": tb["step1_s"],
                "toolbox_step2_s": tb["step2_s"],
                "toolbox_E_ns": tb["E_ns"],
                "toolbox_nUPE": tb["nUPE"],
                "toolbox_nCPE": tb["nCPE"],
                "step1_speedup": _ratio(tb["step1_s"], row["step1_s"]),
                "step2_speedup": _ratio(tb["step2_s"], row["step2_s"]),
                "E_ns_ratio": _ratio(tb["E_ns"], row["E_ns"]),
                "nUPE_ratio": _ratio(tb["nUPE"], row["nUPE"]),
                "nCPE_ratio": _ratio(tb["nCPE"], row["nCPE"]),
            }
            rows.append(row)
    csv_path = os.path.join(out, "toolbox_comparison.csv")
    pd.DataFrame(rows).assign(commit=stamp).to_csv(csv_path, index=False)
    md_path = os.path.join(out, "toolbox_comparison.md")
    with open(md_path, "w") as f:
        f.write(_markdown(rows, repeats, stamp, command))
    return {"md": md_path, "csv": csv_path}


def _markdown(rows, repeats, stamp, command):
    lines = [
        "# Our learner vs the authors' CCL toolbox, on the same points",
        "",
        commit_line(stamp),
        "",
        f"Produced by `{command}` on the toolbox-toy reference data "
        "(`shared/reference/toolbox-toy`: `data_linear.csv`, `data_sinusoid.csv`): "
        "trained on `split == 0`, scored on the test points `split == 1`. Toolbox "
        "numbers from that folder's README (Octave 7.3, one start from the direct "
        "fit). Ratios: toolbox / ours (higher is better for us). "
        f"Targets from the issue: errors >= {ERROR_TARGET:g}x lower, step 1 "
        f">= {SPEED_TARGET:g}x faster.",
        "",
        "| policy | variant | step 1 | step 2 | E_ns | nUPE | nCPE "
        "| step-1 speed-up | E_ns ratio | nUPE ratio | nCPE ratio |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for policy in FILES:
        tb = TOOLBOX[policy]
        lines.append(
            f"| {policy} | toolbox (Octave) | {tb['step1_s']:.1f} s "
            f"| {tb['step2_s']:.2f} s | {tb['E_ns']:.2e} | {tb['nUPE']:.2e} "
            f"| {tb['nCPE']:.2e} | 1 | 1 | 1 | 1 |"
        )
        for r in (r for r in rows if r["policy"] == policy):
            lines.append(
                f"| {policy} | {r['variant']} | {r['step1_s']:.3f} s "
                f"| {r['step2_s']:.3f} s "
                f"| {r['E_ns']:.2e} | {r['nUPE']:.2e} | {r['nCPE']:.2e} "
                f"| {r['step1_speedup']:.0f}x | {r['E_ns_ratio']:.3g}x "
                f"| {r['nUPE_ratio']:.3g}x | {r['nCPE_ratio']:.3g}x |"
            )
    lines += ["", "## Targets (default settings)", ""]
    for r in (r for r in rows if r["variant"] == "ours, default"):
        checks = [
            ("E_ns", r["E_ns_ratio"] >= ERROR_TARGET, f"{r['E_ns_ratio']:.3g}x"),
            ("nUPE", r["nUPE_ratio"] >= ERROR_TARGET, f"{r['nUPE_ratio']:.3g}x"),
            ("nCPE", r["nCPE_ratio"] >= ERROR_TARGET, f"{r['nCPE_ratio']:.3g}x"),
            (
                "step-1 time",
                r["step1_speedup"] >= SPEED_TARGET,
                f"{r['step1_speedup']:.0f}x",
            ),
        ]
        lines.append(
            f"- {r['policy']}: "
            + ", ".join(
                f"{name} {val} ({'met' if ok else 'MISSED'})"
                for name, ok, val in checks
            )
        )
    lines += ["", "## What limits us where a target is missed", ""]
    lines += _findings(rows) or ["- no target missed"]
    lines += [
        "",
        "## Per group (test E_ns, test E1, training E1, LM iterations)",
        "",
        "| policy | variant | E_ns g1 | E_ns g2 | E1 g1 | E1 g2 | train E1 g1 "
        "| train E1 g2 | LM iter g1 | LM iter g2 | step-2 alpha |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['policy']} | {r['variant']} | {r['E_ns_g1']:.2e} "
            f"| {r['E_ns_g2']:.2e} "
            f"| {r['E1_g1']:.2e} | {r['E1_g2']:.2e} | {r['train_E1_g1']:.2e} "
            f"| {r['train_E1_g2']:.2e} | {r['lm_iter_g1']} | {r['lm_iter_g2']} "
            f"| {r['step2_alpha']:g} |"
        )
    lines += [
        "",
        "## Step 2 alone, fed the true nullspace components (diagnostic)",
        "",
        "Same step-2 settings and ridge as the row; uses ground truth, selects "
        "nothing.",
        "",
        "| policy | variant | step-2 alpha | nUPE | nCPE |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        if r["variant"] in ("ours, default", "ours, step-2 ridge by CV"):
            lines.append(
                f"| {r['policy']} | {r['variant']} | {r['step2_alpha']:g} "
                f"| {r['oracle_nUPE']:.2e} | {r['oracle_nCPE']:.2e} |"
            )
    lines += [
        "",
        "## Notes",
        "",
        f"- Times: median of {repeats} fits, `n_jobs=1` and one BLAS thread "
        "(threadpoolctl; multi-threaded BLAS was slower and erratic on the shared "
        "2-core machine), wall clock on a machine shared with other jobs; step 1 "
        "is `NullspaceComponentRegressor(RBFFeatures(36, "
        "centers='grid'), n_jobs=1, random_state=0).fit` on both groups, step 2 "
        "`ConstraintConsistentPolicy(RBFFeatures(100, centers='grid')).fit` on the "
        "step-1 predictions at the training points. The toolbox's times are from "
        "its README (2-core machine, Octave), not re-measured here.",
        "- Errors: ours normalise by variances with ddof = 0, the toolbox's README by "
        "ddof = 1; at these test-set sizes (n = 320) the difference is about 0.3 % "
        "(factor (n-1)/n), far below the ratios shown.",
        "- E_ns is pooled over the test points of both groups; nCPE uses the true "
        "projections N and is normalised by var(pi).",
        f"- Step-1 variants: 'default' runs {_n_starts()} starts per group (the direct "
        f"fit, the local-differences estimate, {_n_starts() - 2} perturbations), "
        "screens them for a few LM iterations (the perturbed ones only when "
        "no deterministic start fits exactly) and continues the best quarter; "
        "'one start' variants run a "
        "single start per group (`n_restarts=0` and `init='differences'` or "
        "`init='direct'`, the latter being the toolbox's protocol).",
        "- 'step-2 ridge by CV': alpha chosen from (1e-6, 1e-8, 1e-10, 1e-12, 0) by "
        "5-fold trajectory-wise CV of `ConstraintConsistentPolicy.score` on the "
        "training points' step-1 outputs (no ground truth).",
    ]
    return "\n".join(lines) + "\n"


def _findings(rows):
    """Plain-language findings for every missed target, from the measured rows."""
    out = []
    for policy in FILES:
        sel = {r["variant"]: r for r in rows if r["policy"] == policy}
        d = sel["ours, default"]
        if d["step1_speedup"] < SPEED_TARGET:
            text = (
                f"- {policy}, step-1 time: {d['step1_s']:.3f} s "
                f"({d['step1_speedup']:.0f}x) with the default {_n_starts()} starts "
                "per group "
                "(LM iterations of the kept starts "
                f"{d['lm_iter_g1']} / {d['lm_iter_g2']})."
            )
            one = sel.get("ours, step 1 one start (differences)")
            if one is not None:
                text += (
                    f" A single local-differences start per group takes "
                    f"{one['step1_s']:.3f} s ({one['step1_speedup']:.0f}x) and reaches "
                    f"E_ns {one['E_ns']:.2e} (default {d['E_ns']:.2e}): the time goes "
                    "into screening starts that this data set does not need."
                )
            direct = sel.get("ours, step 1 one start (direct, as toolbox)")
            if direct is not None:
                text += (
                    f" One start from the direct fit (the toolbox's protocol): "
                    f"{direct['step1_s']:.3f} s, E_ns {direct['E_ns']:.2e}."
                )
            out.append(text)
        for metric in ("E_ns", "nUPE", "nCPE"):
            if d[f"{metric}_ratio"] >= ERROR_TARGET:
                continue
            text = (
                f"- {policy}, {metric}: {d[metric]:.2e} vs the toolbox's "
                f"{TOOLBOX[policy][metric]:.2e} ({d[metric + '_ratio']:.3g}x). Step 1 "
                f"is not the cause: test E_ns per group {d['E_ns_g1']:.1e} / "
                f"{d['E_ns_g2']:.1e}, test E1 {d['E1_g1']:.1e} / {d['E1_g2']:.1e}."
            )
            if metric != "E_ns":
                text += (
                    f" Step 2 alone, fed the true ns, gives {metric} "
                    f"{d['oracle_' + metric]:.2e} with the default ridge "
                    f"alpha = {d['step2_alpha']:g}: the ridge biases the 100-RBF fit."
                )
                cv = sel.get("ours, step-2 ridge by CV")
                if cv is not None:
                    text += (
                        f" With the ridge chosen by CV (alpha = {cv['step2_alpha']:g}) "
                        f"{metric} is {cv[metric]:.2e} "
                        f"({cv[metric + '_ratio']:.3g}x the toolbox; "
                        f"true-ns step 2: {cv['oracle_' + metric]:.2e})."
                    )
            out.append(text)
    return out


def main(argv=None):
    """Command line of the script."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reference", default=None, help="the toolbox-toy folder")
    parser.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    parser.add_argument("--repeats", type=int, default=3, help="timed fits per step")
    args = parser.parse_args(argv)
    command = " ".join(
        ["python benchmarks/compare_toolbox.py"]
        + list(argv if argv is not None else sys.argv[1:])
    )
    paths = compare(args.reference, args.out, repeats=args.repeats, command=command)
    print(paths["md"])
    print(open(paths["md"]).read())
    return 0


if __name__ == "__main__":
    sys.exit(main())
