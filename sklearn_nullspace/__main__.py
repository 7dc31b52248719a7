"""Command line: ``python -m sklearn_nullspace demo | fit | predict``.

``demo`` generates demonstrations under several task constraints on two of the
built-in plants (the paper's 2-D toy system and the planar 3-link arm), fits
the two-step learner with its defaults (seeded; on the arm also with the
arm's Jacobian as the constraint's candidate rows) and the direct baseline
(plain regression of ``u``, paper eq. 4) on 80 % of the trajectories, and
prints their errors on the other 20 % (held out whole) and on a fresh data
set of the same plant, side by side.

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
from sklearn.model_selection import GroupShuffleSplit
from sklearn.pipeline import make_pipeline

from sklearn_nullspace import (
    ConstraintConsistentPolicyCV,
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


def _demo_problems(seed):
    """(name, make_data(random_state), candidate rows or None) per demo plant."""
    arm = make_planar_arm(random_state=seed).plant
    return [
        (
            "toy, linear policy, 2 constraints",
            lambda random_state: make_toy(policy="linear", random_state=random_state),
            None,
        ),
        (
            "planar 3-link arm, 3 task spaces",
            lambda random_state: make_planar_arm(random_state=random_state),
            arm.jacobian,
        ),
    ]


def evaluate_methods(make_data, candidate_rows=None, *, seed=0, n_jobs=None):
    """Fit the default learner and the direct baseline; return rows of errors.

    Parameters
    ----------
    make_data : callable
        ``make_data(random_state)`` returns a dataset of
        :mod:`sklearn_nullspace.datasets` (with ``trajectory`` labels).
    candidate_rows : callable or None, default=None
        The plant's Jacobian: if given, a third method learns each task
        space's constraint from it (``TaskConstraintEstimator``).
    seed : int, default=0
        Seeds the data, the split and the estimators; the fresh data set is
        drawn with ``seed + 1``.
    n_jobs : int or None, default=None
        Parallel jobs for step 1.

    Returns
    -------
    rows : list of dict
        One row per method with keys ``method``, ``E_ns`` (held out),
        ``nUPE`` and ``nCPE`` (held out), ``nUPE_fresh`` and ``nCPE_fresh``
        and ``fit_seconds``.
    """
    data, fresh = make_data(seed), make_data(seed + 1)
    split = GroupShuffleSplit(n_splits=1, test_size=0.2, random_state=seed)
    train, test = next(split.split(data.X, groups=data.trajectory))
    X, U, groups = data.X[train], data.U[train], data.groups[train]

    def learner(constraint=None):
        return TwoStepNullspaceLearner(
            NullspaceComponentRegressor(n_jobs=n_jobs, random_state=seed),
            constraint=constraint,
        )

    methods = [("two-step (ours)", learner())]
    if candidate_rows is not None:
        constraint = TaskConstraintEstimator(candidate_rows, random_state=seed)
        methods.append(("two-step + Jacobian", learner(constraint)))
    direct = make_pipeline(RBFFeatures(100, random_state=seed), Ridge(alpha=1e-8))
    methods.append(("direct (eq. 4)", direct))
    rows = []
    for name, model in methods:
        start = time.perf_counter()
        if model is direct:
            model.fit(X, U)
            ns = model.predict(data.X[test])
        else:
            model.fit(X, U, groups)
            ns = model.predict_nullspace(data.X[test], data.groups[test])
        seconds = time.perf_counter() - start
        pi, pi_fresh = model.predict(data.X[test]), model.predict(fresh.X)
        rows.append(
            {
                "method": name,
                "E_ns": nullspace_error(data.ns[test], ns),
                "nUPE": unconstrained_policy_error(data.pi[test], pi),
                "nCPE": constrained_policy_error(data.pi[test], pi, data.N[test]),
                "nUPE_fresh": unconstrained_policy_error(fresh.pi, pi_fresh),
                "nCPE_fresh": constrained_policy_error(fresh.pi, pi_fresh, fresh.N),
                "fit_seconds": seconds,
            }
        )
    return rows


def demo(seed=0, n_jobs=None, out=sys.stdout):
    """Run the demo and print a markdown table of held-out errors."""
    print(
        "Errors on held-out trajectories (20 %) and on a fresh data set, "
        "normalised; lower is better.\n",
        file=out,
    )
    print(
        "| plant | method | E_ns | nUPE | nCPE | nUPE fresh | nCPE fresh | fit time |",
        file=out,
    )
    print("|---|---|---|---|---|---|---|---|", file=out)
    for name, make_data, rows in _demo_problems(seed):
        for row in evaluate_methods(make_data, rows, seed=seed, n_jobs=n_jobs):
            print(
                f"| {name} | {row['method']} | {row['E_ns']:.2e} | {row['nUPE']:.2e} "
                f"| {row['nCPE']:.2e} | {row['nUPE_fresh']:.2e} "
                f"| {row['nCPE_fresh']:.2e} | {row['fit_seconds']:.2f} s |",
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
        ConstraintConsistentPolicyCV(
            RBFFeatures(args.policy_rbf, random_state=args.seed)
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
