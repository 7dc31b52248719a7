"""Command line of the paper's reproduction; run it from the repository's root.

``python -m paper reproduce toy|planar|kuka [--trials N] [--n-jobs J]
[--out DIR] [--seed S]`` reproduces one experiment of the paper: the toy
system (Tables I and II, Fig. 4), the planar 3-link arm (Tables III-V,
Fig. 5) or the 7-DOF KUKA LWR (Tables VI and VII). Each writes CSV, markdown
and (toy, planar) PNG files into ``DIR`` (default ``paper/results``).
``--trials`` defaults to the paper's count: 50, and 20 for the KUKA arm.

``python -m paper kuka RUN`` runs one of the KUKA development runs behind the
tables' choices: ``select`` (step 1's anchor by the ground-truth-free score),
``models`` (step 1's model by the score), ``sweep`` (step-1 error against the
anchor), ``protocol`` (the Direct baseline under other postures and gains,
and step 2 fed corrected components), ``ensemble`` (step 2 fed several
step-1 fits) and ``compare`` (two reproduction runs on their shared seeds).
"""

import argparse
import sys

from paper import EXPERIMENTS

_KUKA_RUNS = ("select", "models", "sweep", "protocol", "ensemble", "compare")


def reproduce(
    experiment, *, n_trials=None, n_jobs=2, out=None, master_seed=0, nullspace_fits=None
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

    Returns
    -------
    status : int
        0 on success.
    """
    kwargs = {} if n_trials is None else {"n_trials": n_trials}
    if out is not None:
        kwargs["out"] = out
    if nullspace_fits is not None:
        if experiment != "kuka":
            raise ValueError("--nullspace-fits applies to the kuka experiment only.")
        kwargs["n_nullspace_fits"] = nullspace_fits
    paths = EXPERIMENTS[experiment](n_jobs=n_jobs, master_seed=master_seed, **kwargs)
    wall = paths.pop("wall_seconds", None)
    for path in paths.values():
        print(path)
    if wall is not None:
        print(f"wall time: {wall:.0f} s")
    return 0


def kuka_run(run, *, policies=None, n_jobs=2, out=None):
    """One KUKA development run (see the module docstring); returns its files."""
    from paper import kuka

    kwargs = {"n_jobs": n_jobs} if run != "compare" else {}
    if out is not None:
        kwargs["out"] = out
    policies = kuka.POLICIES if policies is None else policies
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


def main(argv=None):
    """Entry point of ``python -m paper``."""
    parser = argparse.ArgumentParser(
        prog="python -m paper",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", required=True)
    p_rep = sub.add_parser("reproduce", help="reproduce one of the paper's experiments")
    p_rep.add_argument("experiment", choices=list(EXPERIMENTS), help="which experiment")
    p_rep.add_argument(
        "--trials",
        type=int,
        default=None,
        help="trials per setting of the tables (paper: 50; kuka 20)",
    )
    p_rep.add_argument(
        "--n-jobs", type=int, default=2, help="joblib workers over trials"
    )
    p_rep.add_argument("--out", default=None, help="output directory (paper/results)")
    p_rep.add_argument("--seed", type=int, default=0, help="master seed")
    p_rep.add_argument(
        "--nullspace-fits",
        type=int,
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
    p_kuka.add_argument("--n-jobs", type=int, default=2)
    p_kuka.add_argument("--out", default=None, help="output directory (paper/results)")
    args = parser.parse_args(argv)
    if args.command == "reproduce":
        return reproduce(
            args.experiment,
            n_trials=args.trials,
            n_jobs=args.n_jobs,
            out=args.out,
            master_seed=args.seed,
            nullspace_fits=args.nullspace_fits,
        )
    for path in _flatten(
        kuka_run(args.run, policies=args.p, n_jobs=args.n_jobs, out=args.out)
    ):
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
