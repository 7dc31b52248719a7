"""Command line: ``python -m sklearn_nullspace demo | fit | predict``.

``demo`` generates demonstrations under several task constraints on two of the
built-in plants (the paper's 2-D toy system and the planar 3-link arm), fits
the two-step learner and the direct baseline (plain regression of ``u``,
paper eq. 4) on 90 % of the samples, and prints their errors on the held-out
10 % side by side.

``fit DATA.csv --state q1,q2,q3 --action dq1,dq2,dq3 --group task -o model.joblib``
learns the two-step learner from a CSV of demonstrations (one row per sample)
and saves it; ``predict model.joblib STATES.csv -o out.csv`` writes the learnt
policy (and, with ``--group``, the nullspace components) at the states of a
CSV. Model files are pickles: load only files you trust.

The paper's reproduction is not part of the installed package; run it from
the repository with ``python -m paper reproduce toy|planar|kuka``.
"""

import argparse
import os
import sys
import tempfile
import time

import numpy as np
from sklearn.linear_model import Ridge
from sklearn.model_selection import train_test_split
from sklearn.pipeline import make_pipeline

from sklearn_nullspace import (
    ConstraintConsistentPolicy,
    NullspaceComponentRegressor,
    RBFFeatures,
    TaskConstraintEstimator,
    TwoStepNullspaceLearner,
)
from sklearn_nullspace.control import _NAMED_PLANTS
from sklearn_nullspace.datasets import make_planar_arm, make_toy
from sklearn_nullspace.metrics import (
    constrained_policy_error,
    nullspace_error,
    unconstrained_policy_error,
)

# Candidate step-2 ridges for the leave-one-task-space-out selection.
POLICY_ALPHAS = (1e-10, 1e-8, 1e-6, 1e-4, 1e-2)


def _demo_problems(seed):
    """(name, dataset, step-1 basis, step-2 basis) for each demo plant."""
    toy = make_toy(policy="linear", random_state=seed)
    arm = make_planar_arm(random_state=seed)
    return [
        (
            "toy, linear policy, 2 constraints",
            toy,
            RBFFeatures(36, centers="grid"),
            RBFFeatures(36, centers="grid"),
        ),
        ("planar 3-link arm, 3 task spaces", arm, RBFFeatures(36), RBFFeatures(100)),
    ]


def evaluate_methods(data, step1_basis, step2_basis, *, seed=0, n_jobs=None):
    """Fit the two-step learner and the direct baseline; return rows of errors.

    Parameters
    ----------
    data : Bunch
        A dataset from :mod:`sklearn_nullspace.datasets`.
    step1_basis, step2_basis : transformer
        Feature maps of step 1 (per group) and of the policy.
    seed : int, default=0
        Seeds the split and the estimators.
    n_jobs : int or None, default=None
        Parallel jobs for step 1.

    Returns
    -------
    rows : list of dict
        One row per method with keys ``method``, ``E_ns``, ``nUPE``, ``nCPE``
        and ``fit_seconds``; errors on the held-out 10 %.
    """
    idx_train, idx_test = train_test_split(
        np.arange(len(data.X)), test_size=0.1, random_state=seed
    )
    X, U, groups = data.X, data.U, data.groups
    # With three or more task spaces, step 2's ridge is chosen by holding out
    # each task space in turn (with two, one left is too few to tell).
    alphas = POLICY_ALPHAS if len(np.unique(groups[idx_train])) >= 3 else None
    learner = TwoStepNullspaceLearner(
        NullspaceComponentRegressor(step1_basis, n_jobs=n_jobs, random_state=seed),
        ConstraintConsistentPolicy(step2_basis, random_state=seed),
        policy_alphas=alphas,
    )
    direct = make_pipeline(
        RBFFeatures(
            step2_basis.n_centers, centers=step2_basis.centers, random_state=seed
        ),
        Ridge(alpha=1e-8),
    )
    rows = []
    for name, model in [("two-step (ours)", learner), ("direct (eq. 4)", direct)]:
        start = time.perf_counter()
        if model is learner:
            model.fit(X[idx_train], U[idx_train], groups[idx_train])
            ns = model.predict_nullspace(X[idx_test], groups[idx_test])
        else:
            model.fit(X[idx_train], U[idx_train])
            ns = model.predict(X[idx_test])
        seconds = time.perf_counter() - start
        pi = model.predict(X[idx_test])
        test = idx_test
        rows.append(
            {
                "method": name,
                "E_ns": nullspace_error(data.ns[test], ns),
                "nUPE": unconstrained_policy_error(data.pi[test], pi),
                "nCPE": constrained_policy_error(data.pi[test], pi, data.N[test]),
                "fit_seconds": seconds,
            }
        )
    return rows


def demo(seed=0, n_jobs=None, out=sys.stdout):
    """Run the demo and print a markdown table of held-out errors."""
    print("Held-out errors (10 % of samples), normalised; lower is better.\n", file=out)
    print("| plant | method | E_ns | nUPE | nCPE | fit time |", file=out)
    print("|---|---|---|---|---|---|", file=out)
    for name, data, b1, b2 in _demo_problems(seed):
        for row in evaluate_methods(data, b1, b2, seed=seed, n_jobs=n_jobs):
            print(
                f"| {name} | {row['method']} | {row['E_ns']:.2e} | {row['nUPE']:.2e} "
                f"| {row['nCPE']:.2e} | {row['fit_seconds']:.2f} s |",
                file=out,
            )
    print(
        "\nE_ns: nullspace-component error (step 1; for direct, its prediction of u);"
        "\nnUPE / nCPE: policy error unconstrained / under the data's constraints.",
        file=out,
    )


class CommandError(Exception):
    """A bad input of the command line: reported as one ``error:`` line."""


#: First line of every model file written by ``fit``; checked before unpickling.
MODEL_HEADER = b"sklearn-nullspace model file, format 1\n"


def _positive_int(text):
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def _n_jobs(text):
    value = int(text)
    if value == 0:
        raise argparse.ArgumentTypeError("must be a nonzero integer (joblib's n_jobs)")
    return value


def build_parser():
    """The argument parser of ``python -m sklearn_nullspace``."""
    parser = argparse.ArgumentParser(
        prog="python -m sklearn_nullspace",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--debug", action="store_true", help="show the traceback of an error"
    )
    sub = parser.add_subparsers(dest="command", required=True)
    p_demo = sub.add_parser("demo", help="fit two-step and direct on built-in data")
    p_demo.add_argument("--seed", type=int, default=0)
    p_demo.add_argument("--n-jobs", type=_n_jobs, default=None)
    p_fit = sub.add_parser("fit", help="learn the policy from a CSV of demonstrations")
    p_fit.add_argument("data", help="CSV file, one row per sample")
    p_fit.add_argument("--state", required=True, help="comma-separated state columns")
    p_fit.add_argument("--action", required=True, help="comma-separated action columns")
    p_fit.add_argument("--group", required=True, help="task-space label column")
    p_fit.add_argument(
        "--rbf", type=_positive_int, default=36, help="RBFs per task space (step 1)"
    )
    p_fit.add_argument(
        "--policy-rbf", type=_positive_int, default=100, help="RBFs of the policy"
    )
    p_fit.add_argument(
        "--kinematics",
        choices=sorted(_NAMED_PLANTS),
        default=None,
        help="the robot whose geometric Jacobian gives the candidate constraint "
        "rows: each task space's constraint is learnt (TaskConstraintEstimator) "
        "and step 2 uses the learnt projections; the state columns must be its "
        "joint angles in order",
    )
    p_fit.add_argument("--n-jobs", type=_n_jobs, default=None)
    p_fit.add_argument("--seed", type=int, default=0)
    p_fit.add_argument("-o", "--output", required=True, help="model file to write")
    p_pred = sub.add_parser(
        "predict", help="apply a fitted model to the states of a CSV"
    )
    p_pred.add_argument("model", help="model file written by 'fit'")
    p_pred.add_argument("data", help="CSV file with the model's state columns")
    p_pred.add_argument(
        "--group",
        default=None,
        help="task-space label column: also predict nullspace components",
    )
    p_pred.add_argument("-o", "--output", required=True, help="CSV file to write")
    for p in (p_fit, p_pred):
        p.add_argument(
            "--force", action="store_true", help="overwrite an existing output file"
        )
    return parser


def main(argv=None):
    """Entry point of ``python -m sklearn_nullspace`` and ``sklearn-nullspace``.

    Bad input (a missing file or column, a file that is not a model, data
    the estimators reject) prints one line ``error: ...`` on stderr and
    returns 2, with the traceback only under ``--debug``. Outputs are
    written only after the inputs are checked, atomically (a temporary file
    renamed into place), and an existing output is kept unless ``--force``.
    """
    args = build_parser().parse_args(argv)
    try:
        if args.command == "fit":
            return fit_csv(args)
        if args.command == "predict":
            return predict_csv(args)
        demo(seed=args.seed, n_jobs=args.n_jobs)
        return 0
    except Exception as exc:  # every failure is reported, none as a traceback
        if args.debug:
            raise
        message = " ".join(str(exc).split()) or type(exc).__name__
        print(f"error: {message}", file=sys.stderr)
        return 2


def _columns(text, option):
    names = [name.strip() for name in text.split(",") if name.strip()]
    if not names:
        raise CommandError(f"{option} names no column; give them comma-separated.")
    return names


def _read(path, columns):
    import pandas as pd

    if not os.path.isfile(path):
        raise CommandError(f"{path}: no such file.")
    try:
        frame = pd.read_csv(path)
    except (ValueError, UnicodeDecodeError) as exc:
        raise CommandError(f"{path}: not a readable CSV file ({exc}).") from exc
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise CommandError(
            f"{path}: no column(s) {missing}; it has {list(frame.columns)}"
        )
    return frame


def _check_output(path, force):
    """Refuse an existing output without ``--force`` and a missing folder."""
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise CommandError(f"{path}: the folder {folder} does not exist.")
    if os.path.exists(path) and not force:
        raise CommandError(f"{path} exists; pass --force to overwrite it.")


def _write_atomically(path, write):
    """``write(file)`` into a temporary file beside ``path``, then rename it."""
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(
        dir=folder, prefix=".tmp-", suffix=os.path.basename(path)
    )
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def save_model(path, model):
    """Write ``model`` (a dict) as a model file: the header, then a joblib pickle."""
    import joblib

    def write(f):
        f.write(MODEL_HEADER)
        joblib.dump(model, f)

    _write_atomically(path, write)


def load_model(path):
    """Read a model file written by :func:`save_model`.

    The header is checked before anything is unpickled. Model files are
    pickles: unpickling runs code, so load only files you trust.
    """
    import joblib

    if not os.path.isfile(path):
        raise CommandError(f"{path}: no such file.")
    with open(path, "rb") as f:
        if f.read(len(MODEL_HEADER)) != MODEL_HEADER:
            raise CommandError(
                f"{path} is not a model file written by 'python -m sklearn_nullspace "
                "fit' (or by another version of its format)."
            )
        try:
            saved = joblib.load(f)
        except Exception as exc:
            raise CommandError(f"{path}: the model file is damaged ({exc}).") from exc
    if not isinstance(saved, dict) or not {"model", "state", "action"} <= set(saved):
        raise CommandError(f"{path}: the model file is damaged (unexpected content).")
    return saved


def fit_csv(args):
    """``fit``: learn a TwoStepNullspaceLearner from a CSV and save it."""
    state = _columns(args.state, "--state")
    action = _columns(args.action, "--action")
    _check_output(args.output, args.force)
    frame = _read(args.data, state + action + [args.group])
    X, U, groups = frame[state], frame[action].to_numpy(), frame[args.group].to_numpy()
    constraint = None
    if args.kinematics is not None:
        plant = _NAMED_PLANTS[args.kinematics]()
        if len(state) != plant.n_joints or len(action) != plant.n_joints:
            raise CommandError(
                f"--kinematics {args.kinematics} needs {plant.n_joints} state and "
                f"action columns (its joints), got {len(state)} and {len(action)}."
            )
        constraint = TaskConstraintEstimator(plant.jacobian, random_state=args.seed)
    learner = TwoStepNullspaceLearner(
        NullspaceComponentRegressor(
            RBFFeatures(args.rbf), n_jobs=args.n_jobs, random_state=args.seed
        ),
        ConstraintConsistentPolicy(
            RBFFeatures(args.policy_rbf, random_state=args.seed)
        ),
        policy_alphas=(
            POLICY_ALPHAS
            if len(np.unique(groups)) >= 3 and constraint is None
            else None
        ),
        constraint=constraint,
    )
    learner.fit(X, U, groups)
    save_model(args.output, {"model": learner, "state": state, "action": action})
    print(f"fitted on {len(frame)} samples in task spaces {learner.groups_.tolist()}")
    for label, e1 in zip(
        learner.groups_, learner.nullspace_.training_error_, strict=True
    ):
        print(f"  {label}: training E1 {e1:.3e}")
    if constraint is not None:
        for label, c, fallback in zip(
            learner.groups_,
            learner.constraint_.n_constraints_,
            learner.constraint_fallback_,
            strict=True,
        ):
            used = "kept step 1's components" if fallback else "used in step 2"
            print(f"  {label}: learnt {c} constraint row(s), {used}")
    print(f"consistency score (1 is perfect): {learner.score(X, U, groups):.6f}")
    print(f"wrote {args.output}")
    return 0


def predict_csv(args):
    """``predict``: write the learnt policy (and nullspace parts) for a CSV's states."""
    import pandas as pd

    _check_output(args.output, args.force)
    saved = load_model(args.model)
    learner, state, action = saved["model"], saved["state"], saved["action"]
    frame = _read(args.data, state + ([args.group] if args.group else []))
    X = frame[state]
    out = pd.DataFrame(learner.predict(X), columns=[f"pi_{a}" for a in action])
    if args.group:
        ns = learner.predict_nullspace(X, frame[args.group].to_numpy())
        out[[f"ns_{a}" for a in action]] = ns
    if not np.isfinite(out.to_numpy()).all():
        raise CommandError("the predictions are not finite; nothing was written.")
    _write_atomically(args.output, lambda f: out.to_csv(f, index=False))
    print(f"wrote {len(out)} rows to {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
