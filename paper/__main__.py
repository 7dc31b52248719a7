"""Command line of the paper's reproduction; run it from the repository's root.

``python -m paper reproduce toy|planar|kuka [--trials N] [--n-jobs J]
[--out DIR] [--seed S]`` reproduces one experiment of the paper: the toy
system (Tables I and II, Fig. 4), the planar 3-link arm (Tables III-V,
Fig. 5) or the 7-DOF KUKA LWR (Tables VI and VII). Each writes CSV, markdown
and (toy, planar) PNG files into ``DIR`` (default ``paper/results``).
``--trials`` defaults to the paper's count: 50, and 20 for the KUKA arm.
An earlier run's files are kept unless ``--force``; a bad input prints one
``error:`` line (the traceback with ``--debug``).

``python -m paper kuka RUN`` runs one of the KUKA development runs behind the
tables' choices: ``select`` (step 1's anchor by the ground-truth-free score),
``models`` (step 1's model by the score), ``sweep`` (step-1 error against the
anchor), ``protocol`` (the Direct baseline under other postures and gains,
and step 2 fed corrected components), ``ensemble`` (step 2 fed several
step-1 fits) and ``compare`` (two reproduction runs on their shared seeds).
"""

import argparse
import importlib
import os
import sys

from paper import EXPERIMENTS
from paper._common import RESULTS_DIR

_KUKA_RUNS = ("select", "models", "sweep", "protocol", "ensemble", "compare")


class CommandError(Exception):
    """A bad input of the command line: reported as one ``error:`` line."""


def reproduce(
    experiment,
    *,
    n_trials=None,
    n_jobs=2,
    out=None,
    master_seed=0,
    nullspace_fits=None,
    force=False,
):
    """Run one of :data:`paper.EXPERIMENTS` and print the files it wrote.

    Parameters
    ----------
    experiment : {"toy", "planar", "kuka"}
        Experiment name.
    n_trials : int, default=None
        Trials per setting; ``None`` means the paper's count.
    n_jobs : int, default=2
        joblib workers over trials.
    out : str, default=None
        Output directory; ``None`` means ``paper/results``.
    master_seed : int, default=0
        The one seed of the run.
    nullspace_fits : int, default=None
        KUKA only: step-1 fits given to step 2 (``n_nullspace_fits``);
        ``None`` means one, as in the paper.
    force : bool, default=False
        Overwrite the files of an earlier run in ``out``.

    Returns
    -------
    status : int
        0 on success.
    """
    kwargs = {} if n_trials is None else {"n_trials": n_trials}
    if nullspace_fits is not None:
        if experiment != "kuka":
            raise ValueError("--nullspace-fits applies to the kuka experiment only.")
        kwargs["n_nullspace_fits"] = nullspace_fits
    module = importlib.import_module(f"paper.{experiment}")
    out = _check_outputs(out, module.OUTPUTS.values(), force)
    paths = EXPERIMENTS[experiment](
        n_jobs=n_jobs, master_seed=master_seed, out=out, **kwargs
    )
    wall = paths.pop("wall_seconds", None)
    for path in paths.values():
        print(path)
    if wall is not None:
        print(f"wall time: {wall:.0f} s")
    return 0


def kuka_run(run, *, policies=None, n_jobs=2, out=None, force=False):
    """One KUKA development run (see the module docstring); returns its files."""
    from paper import kuka

    policies = kuka.POLICIES if policies is None else policies
    name = kuka.RUN_FILES[run]
    names = [name.format(p=p) for p in policies] if "{p" in name else [name]
    if run == "compare" and out is None:
        out = os.path.join(RESULTS_DIR, "kuka_nullspace_fits3")
    out = _check_outputs(out, names, force)
    kwargs = {"out": out} if run == "compare" else {"out": out, "n_jobs": n_jobs}
    if run == "select":
        return [kuka.run_anchor_selection(p=p, **kwargs) for p in policies]
    if run == "models":
        return [kuka.run_model_selection(p=p, **kwargs) for p in policies]
    return {
        "sweep": kuka.run_anchor_sweep,
        "protocol": kuka.run_protocol_check,
        "ensemble": kuka.run_ensemble_check,
        "compare": kuka.compare_runs,
    }[run](**kwargs)


def _check_outputs(out, names, force):
    """The output folder, once sure that no earlier result is overwritten unasked."""
    out = RESULTS_DIR if out is None else out
    if os.path.exists(out) and not os.path.isdir(out):
        raise CommandError(f"--out {out} is a file, not a folder.")
    existing = [n for n in names if os.path.exists(os.path.join(out, n))]
    if existing and not force:
        raise CommandError(
            f"{out} already holds {', '.join(existing)}; pass --force to overwrite."
        )
    return out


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
    """The argument parser of ``python -m paper``."""
    parser = argparse.ArgumentParser(
        prog="python -m paper",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--debug", action="store_true", help="show the traceback of an error"
    )
    sub = parser.add_subparsers(dest="command", required=True)
    p_rep = sub.add_parser("reproduce", help="reproduce one of the paper's experiments")
    p_rep.add_argument("experiment", choices=list(EXPERIMENTS), help="which experiment")
    p_rep.add_argument(
        "--trials",
        type=_positive_int,
        default=None,
        help="trials per setting of the tables (paper: 50; kuka 20)",
    )
    p_rep.add_argument("--seed", type=int, default=0, help="master seed")
    p_rep.add_argument(
        "--nullspace-fits",
        type=_positive_int,
        default=None,
        help="kuka: step-1 fits given to step 2 (default 1, the paper's)",
    )
    p_kuka = sub.add_parser("kuka", help="the KUKA development runs behind the tables")
    p_kuka.add_argument(
        "run", choices=_KUKA_RUNS, help="which run (see the description)"
    )
    p_kuka.add_argument(
        "--p",
        type=float,
        nargs="+",
        default=None,
        help="policies of select and models (default: all three)",
    )
    for p in (p_rep, p_kuka):
        p.add_argument(
            "--n-jobs", type=_n_jobs, default=2, help="joblib workers over trials"
        )
        p.add_argument("--out", default=None, help="output directory (paper/results)")
        p.add_argument(
            "--force", action="store_true", help="overwrite an earlier run's files"
        )
    return parser


def main(argv=None):
    """Entry point of ``python -m paper``.

    Bad input prints one line ``error: ...`` on stderr and returns 2 (the
    traceback only with ``--debug``); nothing is written before the inputs
    are checked, each file is written atomically, and an earlier run's files
    are kept unless ``--force``.
    """
    args = build_parser().parse_args(argv)
    try:
        if args.command == "reproduce":
            return reproduce(
                args.experiment,
                n_trials=args.trials,
                n_jobs=args.n_jobs,
                out=args.out,
                master_seed=args.seed,
                nullspace_fits=args.nullspace_fits,
                force=args.force,
            )
        result = kuka_run(
            args.run,
            policies=args.p,
            n_jobs=args.n_jobs,
            out=args.out,
            force=args.force,
        )
    except Exception as exc:  # every failure is reported, none as a traceback
        if args.debug:
            raise
        message = " ".join(str(exc).split()) or type(exc).__name__
        print(f"error: {message}", file=sys.stderr)
        return 2
    for path in _flatten(result):
        print(path)
    return 0


def _flatten(result):
    """The file paths in a run's result (a path, or lists, tuples, dicts of them)."""
    if isinstance(result, str):
        return [result]
    if isinstance(result, dict):
        result = list(result.values())
    if isinstance(result, (list, tuple)):
        return [path for item in result for path in _flatten(item)]
    return []


if __name__ == "__main__":
    sys.exit(main())
