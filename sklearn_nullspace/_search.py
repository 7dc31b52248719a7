"""The multistart search of step 1: screen, escape, refine.

E1 is non-convex: its global minimum is zero at ``v = ns`` (noise-free,
representable case), and it has local minima. Over a list of
:class:`~sklearn_nullspace._e1.E1Problem` (one per group, or per local
model) the search

1. *screens* every start for a few LM iterations, the deterministic ones
   first and the perturbed ones only where none of those fitted exactly,
   continues the best, and keeps the fit with the lowest objective
   (:func:`run_starts`);
2. *escapes* from kept fits that point against the actions somewhere
   (:func:`escape`);
3. *refines* each kept fit with the curvature penalty (:func:`refine`).

Every LM run is a joblib task, so the problems' starts run side by side;
each uses one BLAS thread, which makes the result the same for any
``n_jobs``. :func:`run_anchored` replaces the whole search when the anchor
penalty is on.
"""

import numpy as np
from sklearn.utils.parallel import Parallel, delayed

# LM iterations every start gets before the best are continued.
SCREEN_ITER = 15
# Rounds of escape restarts, and the relative decrease of the objective a
# restart must bring to be kept.
_ESCAPE_ROUNDS = 3
_ESCAPE_GAIN = 1e-2
# A refinement that loses more than this share of the component's energy at
# the training samples is undone: it shrinks v inside a nullspace of two or
# more dimensions, where E1 does not resist, rather than smoothing it.
_REFINE_MAX_SHRINK = 0.1


def search(
    problems, starts, escapes, *, max_iter, tol, n_jobs=None, verbose=0, refined=True
):
    """The whole multistart search: :func:`run_starts`, :func:`escape`, :func:`refine`.

    Parameters
    ----------
    problems : list of E1Problem
        The problems, solved side by side.
    starts : list of (list, list)
        Per problem, the deterministic and the perturbed starting coefficients.
    escapes : list of callable or None
        Per problem, a callable returning the wide local-differences targets
        of the escape, or None for no such starts.
    max_iter : int
        LM iterations per start.
    tol : float
        LM tolerance.
    n_jobs : int or None, default=None
        joblib workers.
    verbose : int, default=0
        joblib verbosity.
    refined : bool, default=True
        Whether to refine the kept fits; without, they can be refined with
        several smoothing weights afterwards (the refinement is the only
        stage that uses it).

    Returns
    -------
    results : list of LMResult
        The kept fit of each problem.
    """
    parallel = Parallel(n_jobs=n_jobs, verbose=verbose)
    results = run_starts(problems, starts, parallel, max_iter=max_iter, tol=tol)
    results = escape(problems, escapes, results, parallel, max_iter=max_iter, tol=tol)
    if not refined:
        return results
    return refine(problems, results, parallel, max_iter=max_iter, tol=tol)


def run_anchored(problems, anchor, *, max_iter, tol, n_jobs=None, verbose=0):
    """The anchored continuation of every problem (no start search)."""
    return Parallel(n_jobs=n_jobs, verbose=verbose)(
        delayed(problem.run_anchored)(anchor, max_iter, tol) for problem in problems
    )


def run_starts(problems, starts, parallel, *, max_iter, tol):
    """Screen the starts briefly, continue the best, keep the lowest objective.

    The deterministic starts are screened first; the perturbed ones only
    for problems where no deterministic start reached the zero-residual
    basin (nothing can beat an exact fit, so they would be wasted). Where a
    start fitted exactly, only the best continues; elsewhere the best
    quarter (at least two).
    """
    screen_iter = min(SCREEN_ITER, max_iter)

    def screen(jobs):
        runs = parallel(
            delayed(problems[i].run)(C0, screen_iter, tol) for i, C0 in jobs
        )
        for (i, _), res in zip(jobs, runs, strict=True):
            by_problem[i].append(res)

    def exact(i):
        return any(problems[i].exact(r) for r in by_problem[i])

    by_problem = [[] for _ in problems]
    screen([(i, C0) for i, (base, _) in enumerate(starts) for C0 in base])
    screen(
        [(i, C0) for i, (_, extra) in enumerate(starts) if not exact(i) for C0 in extra]
    )
    todo = []
    for i, runs in enumerate(by_problem):
        order = np.argsort([r.objective for r in runs], kind="stable")
        if exact(i):
            keep = order[:1]
        else:
            keep = order[: max(2, int(np.ceil(len(runs) / 4)))]
        todo += [(i, j) for j in keep if not runs[j].converged]
    remaining = max_iter - screen_iter
    if remaining > 0 and todo:
        continued = parallel(
            delayed(problems[i].run)(
                by_problem[i][j].coef, remaining, tol, by_problem[i][j].lam
            )
            for i, j in todo
        )
        for (i, j), res in zip(todo, continued, strict=True):
            res.n_iter += screen_iter
            by_problem[i][j] = res
    return [min(runs, key=lambda r: r.objective) for runs in by_problem]


def escape(problems, escapes, results, parallel, *, max_iter, tol):
    """Restart kept fits that point the wrong way somewhere.

    ``ns . u = ||ns||^2 >= 0``, so a fit with ``v . u < 0`` at some
    sample is wrong there. Such a local minimum often has ``v`` pointing
    against ``ns`` along a whole trajectory: to turn round, ``v`` would
    have to pass through zero, where E1 jumps, so LM cannot leave. Two
    kinds of start lead out:

    - the fit of the kept fit's own projections ``P~_n u_n = (v_n . u_n /
      ||v_n||^2) v_n``, which are the same for ``v`` and ``-v`` and point
      the right way;
    - the local-differences estimates from a wider neighbourhood
      (``escapes``, computed only when needed).

    A restart is kept if it lowers the objective by ``_ESCAPE_GAIN``
    (relative); the projection restart is repeated from an improved fit,
    at most ``_ESCAPE_ROUNDS`` rounds. Fits with no wrong-way sample never
    pay for it.
    """
    results = list(results)

    def needed(i):
        return not problems[i].exact(results[i]) and problems[i].wrong_way(
            results[i].coef
        )

    todo = [i for i in range(len(problems)) if needed(i)]
    screen_iter = min(SCREEN_ITER, max_iter)
    for round_ in range(_ESCAPE_ROUNDS):
        if not todo:
            break
        jobs = []
        for i in todo:
            jobs.append((i, problems[i].reprojected_start(results[i].coef)))
            if round_ == 0 and escapes[i] is not None:
                jobs += [(i, problems[i].least_squares(T)) for T in escapes[i]()]
        # Screened like the search's starts; only those already below the
        # kept fit go on (every restart that ended lower in the benchmark
        # was, or had a partner start that was, after 15 iterations).
        restarted = parallel(
            delayed(problems[i].run)(C0, screen_iter, tol) for i, C0 in jobs
        )
        go_on = [
            k
            for k, ((i, _), res) in enumerate(zip(jobs, restarted, strict=True))
            if not res.converged and res.objective < results[i].objective
        ]
        if max_iter > screen_iter and go_on:
            continued = parallel(
                delayed(problems[jobs[k][0]].run)(
                    restarted[k].coef, max_iter - screen_iter, tol, restarted[k].lam
                )
                for k in go_on
            )
            for k, res in zip(go_on, continued, strict=True):
                res.n_iter += screen_iter
                restarted[k] = res
        improved = set()
        for (i, _), res in zip(jobs, restarted, strict=True):
            if res.objective < (1.0 - _ESCAPE_GAIN) * results[i].objective:
                res.n_iter += results[i].n_iter
                results[i] = res
                improved.add(i)
        todo = [i for i in sorted(improved) if needed(i)]
    return results


def refine(problems, results, parallel, *, max_iter, tol):
    """Continue each kept fit with the curvature penalty, where it has one.

    A refinement, not a search: run on every start, the penalty changed
    which basin the start search ended in (toy sinusoidal problems: E1 50x
    higher on one group of 40); from the kept fit it only settles the
    directions E1 leaves free. Where the nullspace has one dimension, E1
    pins ``v`` at the training samples and the refinement keeps its energy;
    where it has more, shrinking ``v`` inside it costs E1 nothing, and a
    refinement that loses more than ``_REFINE_MAX_SHRINK`` of the energy
    (``||C||^2 = sum_n w_n ||v_n||^2``) is undone.
    """
    todo = [
        i for i, problem in enumerate(problems) if problem.refine_penalty is not None
    ]
    if not todo:
        return results
    refined = parallel(
        delayed(problems[i].run)(results[i].coef, max_iter, tol, refine=True)
        for i in todo
    )
    results = list(results)
    for i, res in zip(todo, refined, strict=True):
        kept = float(np.sum(results[i].coef ** 2))
        if np.sum(res.coef**2) < (1.0 - _REFINE_MAX_SHRINK) * kept:
            continue
        res.n_iter += results[i].n_iter
        res.converged = res.converged and results[i].converged
        results[i] = res
    return results
