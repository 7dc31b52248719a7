"""Step 1: learn the nullspace component of motion, one model per task space.

For the samples of one group (one task constraint ``A_k``) we learn ``v(x)``
with ``v(x_n) ~ ns_n`` by minimising the projection error E1 (paper eq. 8)
with Levenberg-Marquardt and the analytic Jacobian. The pieces live in their
own modules; this one holds the estimator:

- :mod:`sklearn_nullspace._e1`: one E1 problem (orthonormal features,
  actions, weights, penalties) and its LM runs;
- :mod:`sklearn_nullspace._starts`: the starting fits (direct, local
  differences, perturbations);
- :mod:`sklearn_nullspace._penalties`: the curvature and anchor penalties;
- :mod:`sklearn_nullspace._search`: the multistart search (screen, escape,
  refine).
"""

import numbers
import warnings

import numpy as np
from sklearn.base import BaseEstimator, MultiOutputMixin, RegressorMixin, clone
from sklearn.exceptions import ConvergenceWarning
from sklearn.utils import check_random_state
from sklearn.utils._param_validation import HasMethods, Interval, StrOptions
from sklearn.utils.parallel import Parallel
from sklearn.utils.validation import (
    _check_sample_weight,
    check_is_fitted,
)

from sklearn_nullspace._basis import RBFFeatures, linear_in_features
from sklearn_nullspace._e1 import E1Problem, local_linear_problems
from sklearn_nullspace._local import LocalLinearMixture
from sklearn_nullspace._penalties import curvature_gram
from sklearn_nullspace._search import refine, run_anchored, search
from sklearn_nullspace._starts import WideTargets, initial_targets, perturbed_starts
from sklearn_nullspace._threads import single_threaded_method
from sklearn_nullspace._validation import (
    check_groups,
    check_known_groups,
    check_targets,
    validate_states,
    validate_states_targets,
)
from sklearn_nullspace.metrics import projection_error

__all__ = ["NullspaceComponentRegressor"]

# A group whose E1 exceeds this fraction of its fitted component's energy
# (relative_error_) is not one constraint family: step 1 warns. Measured in
# benchmarks/results/mixed_groups.md.
MIXED_GROUP_ERROR = 0.25
# Held-out errors within this fraction of the best count as equal when a
# list of smoothing weights is chosen from (pick_smoothing).
_SMOOTHING_TIE = 0.03
# smoothing="auto": the weights it chooses from, and the one it keeps where
# the held-out parts cannot choose (too few samples, or none predicted).
AUTO_SMOOTHING = (1e-5, 1e-4, 1e-3, 1e-2)
FALLBACK_SMOOTHING = 1e-4


def _relative_error(U, V):
    """``sum ||P~ u - v||^2 / sum ||v||^2``, ``P~`` the projection onto ``v``."""
    sq = np.einsum("ij,ij->i", V, V)
    energy = float(np.sum(sq))
    if energy == 0:
        return np.inf
    along = np.einsum("ij,ij->i", U, V) / np.where(sq > 0, sq, 1.0)
    return float(np.sum((along[:, None] * V - V) ** 2)) / energy


# Relative singular-value cut-off of the orthonormalised features: directions
# the training states barely excite would need huge weights and extrapolate
# wildly between samples.
_RCOND = 1e-10


class _ParametricComponent:
    """``v(x) = W phi(x)`` for one group."""

    def __init__(self, basis, coef):
        self.basis = basis
        self.coef = coef

    def predict(self, X):
        return linear_in_features(self.basis, X, self.coef)


class NullspaceComponentRegressor(MultiOutputMixin, RegressorMixin, BaseEstimator):
    """Step 1: learn the nullspace component of the actions, per task space.

    Fits one model ``v_k(x)`` of the nullspace component ``ns = N pi`` for each
    group ``k`` of samples recorded under the same (unknown) task constraint,
    by minimising the projection error E1 (paper eq. 8) with
    Levenberg-Marquardt and the analytic Jacobian. E1 is non-convex; a
    multistart search (direct and local-differences starts, perturbations,
    escapes from wrong-way minima, a smoothing refinement) finds its global
    minimum far more reliably than one start. See the user guide
    (``docs/method.md``) for how it works and ``docs/settings.md`` for the
    measurements behind each default.

    Parameters
    ----------
    basis : transformer or None, default=None
        Feature map for ``model="parametric"``; cloned and fitted on each
        group's own states. ``None`` means ``RBFFeatures(n_centers=36)``.
        More features represent a more complex ``ns`` but need more samples
        per group and time (the cost grows as ``(d * n_features)^2``).
    model : {"parametric", "local_linear"}, default="parametric"
        ``"parametric"``: ``v(x) = W phi(x)`` (paper Sec. III-A).
        ``"local_linear"``: locally weighted linear models with Gaussian
        receptive fields of variance ``sigma2`` (paper Sec. III-B); use it
        when no global feature map suits the states.
    sigma2 : float, default=0.25
        Receptive-field variance of the local linear models, absolute: in
        squared units of ``X`` (states in other units need ``sigma2`` scaled
        by the square of the conversion factor). Unused with
        ``model="parametric"``, whose default basis places and sizes its
        features from the data.
    init : {"auto", "direct", "differences"}, default="auto"
        Starting fits: ``"direct"`` is the least-squares fit of ``u`` (the
        authors' toolbox), ``"differences"`` the local-differences estimates
        of ``ns`` (they need several trajectories through the same region),
        ``"auto"`` both. Keep ``"auto"`` unless a start is useless for the data.
    n_restarts : int, default=4
        Additional starts: random perturbations of the starting fits, run
        only where no starting fit reaches E1 = 0. More make the search more
        reliable on hard problems, at a proportional cost.
    alpha : float, default=0.0
        Ridge penalty ``alpha * ||W||^2`` on the feature weights.
    anchor : float, default=0.0
        Weight ``mu`` of a penalty ``mu * sum_n ||v(x_n) - v_direct(x_n)||^2``
        that keeps ``v`` near the direct (least-squares) fit of the actions;
        dimensionless, since both terms are sums of squared actions. 0 (the
        paper's method) minimises E1 alone. Use it when the nullspace has
        more than one dimension: then every projection of ``ns`` onto a
        subspace of the nullspace is an exact zero of E1 too, and E1 alone
        lets ``v`` shrink into such subspaces; the penalty selects the largest
        consistent component, ``ns`` itself, but biases ``v`` towards the
        direct fit's task part by about ``mu``: choose it with
        ``GridSearchCV`` over task-space folds (1e-4 to 1e-3 suited a 7-DOF
        arm). Leave it at 0 where the nullspace is 1-D. With ``anchor > 0``
        the fit is a continuation from the direct fit, ``mu = 1, 10^-0.5,
        ...`` down to ``anchor``, and ``init``, ``n_restarts`` and
        ``smoothing`` are unused.
    smoothing : float, list of float or "auto", default="auto"
        Weight of a curvature penalty that refines the kept fit of the
        parametric model. The penalty is the summed squared second
        derivatives of ``v`` at the training states, normalised so that a
        ``v`` of average roughness costs ``smoothing`` times its own squared
        norm summed over the samples: dimensionless, so one value means the
        same whatever the units of ``X`` and ``y`` and the number of samples.
        E1 hardly constrains ``v`` where a single trajectory passes, and the
        penalty chooses the smoothest ``v`` there. 0 turns it off; larger
        values bias well-determined fits, and where the nullspace has two or
        more dimensions they let ``v`` shrink into a subspace of it (see
        ``anchor``). No single weight suits every plant
        (``docs/settings.md``), so by default the data choose. A list of
        weights chooses one of them by held-out E1: the search runs once,
        its fit is refined with each weight, and each refinement is scored
        (:meth:`score`, no ground truth) on each of ``smoothing_cv``
        contiguous parts of every group's samples (mostly whole
        trajectories, when the samples are stored trajectory after
        trajectory) as predicted by the fit without that part, to first
        order (one Gauss-Newton step); the smallest weight whose mean
        held-out error ``1 - score`` is within 3 % of the best is kept. It
        costs one refinement per weight. It needs enough trajectories per
        group that the held-out ones pass among the others (fit warns when
        no weight predicts them). ``"auto"`` is the list ``1e-5, 1e-4,
        1e-3, 1e-2``, and 1e-4 without a warning where a group has fewer
        than ``2 * smoothing_cv`` samples or no weight predicts the
        held-out parts. No effect with ``model="local_linear"`` or
        ``anchor > 0``.
    smoothing_cv : int, default=5
        Number of contiguous parts per group when ``smoothing`` is a list or
        ``"auto"``.
    max_iter : int, default=300
        Maximum number of LM iterations per start.
    tol : float, default=1e-10
        Relative tolerance of the LM stopping rules.
    n_jobs : int or None, default=None
        Parallel jobs over groups, local models and starts (joblib).
    random_state : int, RandomState instance or None, default=None
        Seeds the restarts and the default basis; pass an int for repeatable
        fits. Results are the same for any ``n_jobs``.
    verbose : int, default=0
        Verbosity of the joblib loops.

    Attributes
    ----------
    groups_ : ndarray of shape (n_groups,)
        The group labels seen in fit, sorted.
    models_ : dict
        Fitted model of each group label.
    training_error_ : ndarray of shape (n_groups,)
        Training E1 of each group, normalised by the total variance of its
        actions (:func:`~sklearn_nullspace.metrics.projection_error`).
    relative_error_ : ndarray of shape (n_groups,)
        Training E1 of each group relative to the energy of its fitted
        component, ``sum ||P~ u - v||^2 / sum ||v||^2``: near 0 for the
        actions of one task space (the noise's share along ``v``), large for
        a group that mixes constraints. Above 0.25 fit warns
        (``docs/settings.md``).
    smoothing_ : float
        The smoothing weight of the fit (``smoothing``, or the one chosen
        from the list).
    smoothing_scores_ : ndarray of shape (n_weights, smoothing_cv)
        With a list of weights (or ``"auto"``'s): the held-out score of each
        weight (rows, in the order given) on each part (columns).
    held_out_components_ : ndarray of shape (n_samples, d)
        With a list of weights (or ``"auto"``'s): the kept weight's
        components at the training samples, in their order, as predicted by
        the fit without their part (to first order, as for the scores).
        Where they differ from the fit's own, the sample's component rests
        on its own part's data; :class:`TwoStepNullspaceLearner` reads them
        to weight step 2 (``component_weights``).
    n_iter_ : ndarray of shape (n_groups,)
        LM iterations of the kept start (summed over local models).
    converged_ : ndarray of shape (n_groups,)
        Whether every kept LM run stopped on its tolerance.
    n_local_models_ : ndarray of shape (n_groups,)
        Local models per group (``model="local_linear"`` only).
    n_skipped_local_models_ : ndarray of shape (n_groups,)
        Local models left out for too little data (``"local_linear"`` only).
    n_features_in_ : int
        Number of features seen during fit.
    feature_names_in_ : ndarray of shape (n_features_in_,)
        Names of features seen during fit, when ``X`` has string column names.

    See Also
    --------
    TwoStepNullspaceLearner : Step 1 and step 2 together.

    References
    ----------
    C. Towell, M. Howard, S. Vijayakumar. Learning Nullspace Policies. IROS 2010.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_nullspace import NullspaceComponentRegressor, RBFFeatures
    >>> rng = np.random.default_rng(0)
    >>> X = rng.uniform(-1, 1, size=(200, 2))
    >>> ns = -0.1 * X * [0.0, 1.0]               # N = diag(0, 1), pi = -0.1 x
    >>> U = ns + [1.0, 0.0] * rng.uniform(-1, 1, size=(200, 1))
    >>> est = NullspaceComponentRegressor(RBFFeatures(9, centers="grid"),
    ...                                   random_state=0).fit(X, U)
    >>> bool(np.abs(est.predict(X) - ns).max() < 1e-3)
    True
    """

    __metadata_request__fit = {"groups": True}
    __metadata_request__predict = {"groups": True}
    __metadata_request__score = {"groups": True}

    _parameter_constraints = {
        "basis": [HasMethods(["fit", "transform"]), None],
        "model": [StrOptions({"parametric", "local_linear"})],
        "sigma2": [Interval(numbers.Real, 0, None, closed="neither")],
        "init": [StrOptions({"auto", "direct", "differences"})],
        "n_restarts": [Interval(numbers.Integral, 0, None, closed="left")],
        "alpha": [Interval(numbers.Real, 0, None, closed="left")],
        "anchor": [Interval(numbers.Real, 0, None, closed="left")],
        "smoothing": [
            Interval(numbers.Real, 0, None, closed="left"),
            StrOptions({"auto"}),
            "array-like",
        ],
        "smoothing_cv": [Interval(numbers.Integral, 2, None, closed="left")],
        "max_iter": [Interval(numbers.Integral, 1, None, closed="left")],
        "tol": [Interval(numbers.Real, 0, None, closed="left")],
        "n_jobs": [numbers.Integral, None],
        "random_state": ["random_state"],
        "verbose": ["verbose"],
    }

    def __init__(
        self,
        basis=None,
        *,
        model="parametric",
        sigma2=0.25,
        init="auto",
        n_restarts=4,
        alpha=0.0,
        anchor=0.0,
        smoothing="auto",
        smoothing_cv=5,
        max_iter=300,
        tol=1e-10,
        n_jobs=None,
        random_state=None,
        verbose=0,
    ):
        self.basis = basis
        self.model = model
        self.sigma2 = sigma2
        self.init = init
        self.n_restarts = n_restarts
        self.alpha = alpha
        self.anchor = anchor
        self.smoothing = smoothing
        self.smoothing_cv = smoothing_cv
        self.max_iter = max_iter
        self.tol = tol
        self.n_jobs = n_jobs
        self.random_state = random_state
        self.verbose = verbose

    @single_threaded_method
    def fit(self, X, y, groups=None, sample_weight=None):
        """Fit one nullspace-component model per group.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            States.
        y : array-like of shape (n_samples, d) or (n_samples,)
            Observed actions ``u``.
        groups : array-like of shape (n_samples,), default=None
            Task-space label of each sample; ``None`` means one group.
        sample_weight : array-like of shape (n_samples,), default=None
            Weight of each sample in E1 (the starting fits' neighbourhoods and
            the basis's centres use the states unweighted).

        Returns
        -------
        self : NullspaceComponentRegressor
            The fitted estimator.
        """
        self._validate_params()
        X, U, self._y_1d = validate_states_targets(self, X, y)
        groups = check_groups(groups, len(X))
        self.groups_ = np.unique(groups)
        w = _check_weights(sample_weight, X, groups, self.groups_)
        grid, folds = self._smoothing_grid(groups)
        if grid is None:  # an earlier fit's
            self.__dict__.pop("smoothing_scores_", None)
            self.__dict__.pop("held_out_components_", None)
        rng = check_random_state(self.random_state)
        basis_seed = rng.randint(np.iinfo(np.int32).max)

        # One E1 problem per group (parametric) or per local model, each with
        # its starting targets, escape targets and owner (label, local index).
        problems, locals_ = [], {}
        for label in self.groups_:
            mask = groups == label
            Xg, Ug, wg = X[mask], U[mask], None if w is None else w[mask]
            _check_group_data(label, Xg, Ug, self.model)
            targets = [Ug] if self.anchor > 0 else initial_targets(Xg, Ug, self.init)
            wide = WideTargets(Xg, Ug) if self.init in ("auto", "differences") else None
            if self.model == "parametric":
                # With a list, each weight is set before its refinement.
                unset = self.anchor > 0 or grid is not None
                smoothing = 0.0 if unset else self.smoothing_
                locals_[label], problem = _parametric_problem(
                    self.basis, label, Xg, Ug, wg, basis_seed, self.alpha, smoothing
                )
                escape = wide and wide.rows(slice(None))
                problems.append((problem, targets, escape, (label, 0)))
                continue
            centers, skipped, local = local_linear_problems(
                Xg, Ug, self.sigma2, self.alpha, _RCOND, sample_weight=wg
            )
            if skipped.all():
                raise ValueError(
                    f"group {_label(label)!r}: every local model has too little data "
                    f"(sigma2={self.sigma2}); use a larger sigma2 or more samples."
                )
            locals_[label] = (centers, skipped)
            for m, keep, problem in local:
                sub_targets = [T[keep] for T in targets]
                problems.append(
                    (problem, sub_targets, wide and wide.rows(keep), (label, m))
                )

        subs = [p[0] for p in problems]
        fit_kw = dict(
            max_iter=self.max_iter,
            tol=self.tol,
            n_jobs=self.n_jobs,
            verbose=self.verbose,
        )
        if self.anchor > 0:
            results = run_anchored(subs, self.anchor, **fit_kw)
        else:
            starts = []
            for sub, targets, _, _ in problems:
                base = [sub.least_squares(T) for T in targets]
                starts.append((base, perturbed_starts(base, self.n_restarts, rng)))
            escapes = [p[2] for p in problems]
            results = search(subs, starts, escapes, refined=grid is None, **fit_kw)
            if grid is not None:
                results = self._choose_smoothing(
                    grid, folds, problems, results, U, groups, w
                )
        self._store(X, U, groups, w, problems, results, locals_)
        return self

    def _smoothing_grid(self, groups):
        """The checked weights to choose from and the held-out folds.

        ``(None, None)`` for a single weight, which is then ``smoothing_``.
        """
        if isinstance(self.smoothing, numbers.Real):
            self.smoothing_ = float(self.smoothing)
            return None, None
        if isinstance(self.smoothing, str):  # "auto"
            counts = np.unique(groups, return_counts=True)[1]
            small = counts.min() < 2 * self.smoothing_cv
            if self.model != "parametric" or self.anchor > 0 or small:
                # Unused, or too few samples to hold any out: no choice.
                self.smoothing_ = FALLBACK_SMOOTHING
                return None, None
            return np.array(AUTO_SMOOTHING), contiguous_folds(groups, self.smoothing_cv)
        grid = np.asarray(self.smoothing, dtype=np.float64)
        if grid.ndim != 1 or grid.size == 0 or not np.all(np.isfinite(grid)):
            raise ValueError(
                "smoothing must be a non-negative float or a non-empty list of "
                f"them, got {self.smoothing!r}."
            )
        if np.any(grid < 0):
            raise ValueError(f"smoothing weights must be >= 0, got {self.smoothing!r}.")
        if self.model != "parametric" or self.anchor > 0:
            raise ValueError(
                "a list of smoothing weights needs model='parametric' and anchor=0, "
                "where the weight is used."
            )
        return grid, contiguous_folds(groups, self.smoothing_cv)

    def _choose_smoothing(self, grid, folds, problems, searched, U, groups, w):
        """Refine the searched fits with each weight and keep the best one's.

        Each weight's held-out score on each part of ``folds`` (held-out
        rows, a contiguous part of every group) comes from
        :meth:`E1Problem.held_out_outputs` (the refit without the part, to
        first order); sets ``smoothing_`` and ``smoothing_scores_``
        and returns the kept weight's fits.
        """
        position = np.empty(len(groups), dtype=int)  # row number in its group
        for label in self.groups_:
            rows = groups == label
            position[rows] = np.arange(np.count_nonzero(rows))
        parallel = Parallel(n_jobs=self.n_jobs, verbose=self.verbose)
        subs = [p[0] for p in problems]
        scores = np.empty((len(grid), len(folds)))
        fits, held_out = [], []
        for i, weight in enumerate(grid):
            for sub in subs:
                sub.set_smoothing(float(weight))
            refined = refine(
                subs, searched, parallel, max_iter=self.max_iter, tol=self.tol
            )
            fits.append(refined)
            held_V = [np.empty((len(held), U.shape[1])) for held in folds]
            for (sub, _, _, (label, _)), res, base in zip(
                problems, refined, searched, strict=True
            ):
                in_group = [groups[held] == label for held in folds]
                parts = [
                    position[held[m]] for held, m in zip(folds, in_group, strict=True)
                ]
                outputs = sub.held_out_outputs(res.coef, parts, res is not base)
                for V, m, out in zip(held_V, in_group, outputs, strict=True):
                    V[m] = out
            whole = np.empty_like(U)
            for held, V in zip(folds, held_V, strict=True):
                whole[held] = V
            held_out.append(whole)
            for j, held in enumerate(folds):
                try:
                    scores[i, j] = 1.0 - projection_error(
                        U[held], held_V[j], sample_weight=None if w is None else w[held]
                    )
                except ValueError:  # actions without variance: no score
                    scores[i, j] = np.nan
        self.smoothing_scores_ = scores
        scored = ~np.isnan(scores).all(axis=0)
        if not scored.any():
            if isinstance(self.smoothing, str):
                self.smoothing_ = FALLBACK_SMOOTHING
                kept = int(np.flatnonzero(grid == FALLBACK_SMOOTHING)[0])
                self.held_out_components_ = held_out[kept]
                return fits[kept]
            raise ValueError(
                "no held-out part of the samples could be scored (their actions "
                "do not vary); give a single smoothing weight."
            )
        mean = scores[:, scored].mean(axis=1)
        best = pick_smoothing(grid, mean)
        self.smoothing_ = float(grid[best])
        if mean[best] < 0 and isinstance(self.smoothing, str):
            # "auto" where no weight predicts the held-out parts: they cannot
            # choose, so the weight that suits most plants.
            best = int(np.flatnonzero(grid == FALLBACK_SMOOTHING)[0])
            self.smoothing_ = FALLBACK_SMOOTHING
        elif mean[best] < 0:
            warnings.warn(
                "no smoothing weight predicts the held-out parts better than "
                f"their mean (best mean score {mean[best]:.3g}): they lie "
                "where the other trajectories do not reach, and the choice of "
                f"{self.smoothing_:g} means little. Give more trajectories per "
                "group, or a single weight.",
                UserWarning,
                stacklevel=3,
            )
        self.held_out_components_ = held_out[best]
        return fits[best]

    def _store(self, X, U, groups, w, problems, results, locals_):
        n_groups = len(self.groups_)
        self.n_iter_ = np.zeros(n_groups, dtype=int)
        self.converged_ = np.ones(n_groups, dtype=bool)
        coefs = {label: {} for label in self.groups_}
        for (sub, _, _, (label, m)), res in zip(problems, results, strict=True):
            g = int(np.searchsorted(self.groups_, label))
            self.n_iter_[g] += res.n_iter
            self.converged_[g] &= res.converged
            coefs[label][m] = sub.basis.to_weights(res.coef)
        self.models_ = _components(self.model, self.sigma2, locals_, coefs)
        if self.model == "local_linear":
            skipped = [locals_[label][1] for label in self.groups_]
            self.n_local_models_ = np.array([len(s) for s in skipped])
            self.n_skipped_local_models_ = np.array([int(s.sum()) for s in skipped])
        predictions = [self.models_[g].predict(X[groups == g]) for g in self.groups_]
        self.training_error_ = np.array(
            [
                projection_error(U[groups == g], V)
                for g, V in zip(self.groups_, predictions, strict=True)
            ]
        )
        self.relative_error_ = np.array(
            [
                _relative_error(U[groups == g], V)
                for g, V in zip(self.groups_, predictions, strict=True)
            ]
        )
        mixed = self.relative_error_ > MIXED_GROUP_ERROR
        if mixed.any():
            warnings.warn(
                f"the actions of group(s) {self.groups_[mixed].tolist()} are not "
                "explained by one nullspace component (E1 relative to the "
                f"component's energy {np.round(self.relative_error_[mixed], 3)}, "
                f"more than {MIXED_GROUP_ERROR}; relative_error_ has every "
                "group's). Check that each group holds the samples of one task "
                "space (one constraint family): a group that mixes constraints "
                "gives a policy far from the truth.",
                UserWarning,
                stacklevel=3,
            )
        if not self.converged_.all():
            warnings.warn(
                "Levenberg-Marquardt stopped on its iteration limit "
                f"(max_iter={self.max_iter}) for group(s) "
                f"{self.groups_[~self.converged_].tolist()}; increase max_iter.",
                ConvergenceWarning,
                stacklevel=3,
            )

    @single_threaded_method
    def predict(self, X, groups=None):
        """Predict the nullspace component of each row under its group's constraint.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            States.
        groups : array-like of shape (n_samples,), default=None
            Group label of each row; may be omitted when one group was fitted.

        Returns
        -------
        ns : ndarray of shape (n_samples, d) or (n_samples,)
            Predicted nullspace components.
        """
        check_is_fitted(self)
        X = np.asarray(validate_states(self, X), dtype=np.float64)
        groups = _predict_groups(groups, self.groups_, len(X))
        out = None
        for label in np.unique(groups):
            mask = groups == label
            pred = self.models_[label].predict(X[mask])
            if out is None:
                out = np.zeros((len(X), pred.shape[1]))
            out[mask] = pred
        return out[:, 0] if self._y_1d else out

    @single_threaded_method
    def score(self, X, y, groups=None, sample_weight=None):
        """One minus the normalised projection error E1; needs no ground truth.

        ``1 - sum_n w_n ||P~_n u_n - v_n||^2 / sum_n w_n ||u_n - mean(u)||^2`` with
        ``v_n`` the prediction for row n's group. 1 is a perfect fit; a model
        that predicts ``v = 0`` also scores 1 (the degenerate solution of E1),
        so use it to compare fits, not to detect collapse.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            States.
        y : array-like of shape (n_samples, d) or (n_samples,)
            Observed actions.
        groups : array-like of shape (n_samples,), default=None
            Group labels (seen in fit).
        sample_weight : array-like of shape (n_samples,), default=None
            Sample weights.

        Returns
        -------
        score : float
        """
        V = self.predict(X, groups)
        V = V.reshape(len(V), -1)
        U = check_targets(y, *V.shape)
        return 1.0 - projection_error(U, V, sample_weight=sample_weight)

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.regressor_tags.poor_score = True  # score() is 1 - E1, not R^2
        return tags


def _parametric_problem(template, label, Xg, Ug, wg, basis_seed, alpha, smoothing):
    """The fitted basis of one group and its E1 problem.

    ``template`` is the estimator's ``basis`` (None: 36 k-means RBFs),
    cloned and seeded; ``smoothing`` is 0 for anchored fits, which never
    refine (the curvature Gram takes finite differences of every feature at
    every state).
    """
    basis = clone(template) if template is not None else RBFFeatures()
    _seed_basis(basis, basis_seed)
    features = basis.fit_transform(Xg)
    if features.shape[0] < features.shape[1]:
        raise ValueError(
            f"group {_label(label)!r} has {len(Xg)} sample(s), fewer than the "
            f"{features.shape[1]} basis functions of its model."
        )

    def curvature(ortho, transform=basis.transform, Xg=Xg):
        return curvature_gram(transform, Xg, ortho)

    # A transformer may hand back its input (an identity map): then the
    # features are not ours to overwrite.
    owned = not np.may_share_memory(features, Xg)
    problem = E1Problem(features, Ug, wg, alpha, _RCOND, smoothing, curvature, owned)
    return basis, problem


def pick_smoothing(weights, scores):
    """Index of the weight a list of smoothing weights keeps.

    The smallest weight whose mean held-out error ``1 - score`` is within
    ``_SMOOTHING_TIE`` of the best one's: errors that close are within the
    folds' noise, and the least smoothing that predicts the held-out parts
    as well biases the fit least.
    """
    weights = np.asarray(weights, dtype=np.float64)
    errors = 1.0 - np.asarray(scores, dtype=np.float64)
    tied = np.flatnonzero(errors <= (1.0 + _SMOOTHING_TIE) * errors.min())
    return int(tied[np.argmin(weights[tied])])


def contiguous_folds(groups, n_folds):
    """Held-out rows of each fold: the ``j``-th contiguous part of every group.

    Demonstrations are stored trajectory after trajectory, so contiguous
    parts of a group's rows hold out (mostly) whole trajectories without
    their labels, and every fold keeps samples of every group.

    Parameters
    ----------
    groups : ndarray of shape (n_samples,)
        Group labels.
    n_folds : int
        Number of parts per group.

    Returns
    -------
    folds : list of ndarray of int
        The held-out row indices of each fold.
    """
    labels, counts = np.unique(groups, return_counts=True)
    if counts.min() < 2 * n_folds:
        small = labels[np.argmin(counts)]
        raise ValueError(
            f"group {_label(small)!r} has {counts.min()} samples, too few for "
            f"{n_folds} held-out parts; use fewer (smoothing_cv) or a single weight."
        )
    fold = np.empty(len(groups), dtype=int)
    for label in labels:
        rows = np.flatnonzero(groups == label)
        fold[rows] = np.arange(len(rows)) * n_folds // len(rows)
    return [np.flatnonzero(fold == j) for j in range(n_folds)]


def _predict_groups(groups, fitted, n_samples):
    """Checked group labels of rows to predict (all the one group if None)."""
    if groups is None:
        if len(fitted) != 1:
            raise ValueError(
                f"groups is required: the model was fitted on {len(fitted)} "
                f"groups {fitted.tolist()}."
            )
        return np.full(n_samples, fitted[0], dtype=fitted.dtype)
    groups = check_groups(groups, n_samples)
    check_known_groups(groups, fitted)
    return groups


def _components(model, sigma2, locals_, coefs):
    """The fitted component of each group from its local data and weights."""
    components = {}
    for label, local in locals_.items():
        if model == "parametric":
            components[label] = _ParametricComponent(local, coefs[label][0])
            continue
        centers, skipped = local
        used = np.flatnonzero(~skipped)
        stacked = np.stack([coefs[label][m] for m in used])
        components[label] = LocalLinearMixture(centers[used], sigma2, stacked)
    return components


def _check_weights(sample_weight, X, groups, labels):
    """Validated sample weights (None if None); every group must weigh something."""
    if sample_weight is None:
        return None
    w = _check_sample_weight(sample_weight, X, ensure_non_negative=True)
    for label in labels:
        if not np.any(w[groups == label] > 0):
            raise ValueError(
                f"sample_weight is zero for every sample of group {_label(label)!r}: "
                "nothing to fit there."
            )
    return w


def _check_group_data(label, Xg, Ug, model):
    min_samples = 2 if model == "parametric" else Xg.shape[1] + 2
    if len(Xg) < min_samples:
        raise ValueError(
            f"group {_label(label)!r} has {len(Xg)} sample(s); the {model} model needs "
            f"at least {min_samples}."
        )
    if not np.any(Ug):
        raise ValueError(
            f"all actions of group {_label(label)!r} are zero: there is no motion to "
            "learn a nullspace component from."
        )
    if not np.any(Ug != Ug[0]):
        raise ValueError(
            f"the actions y of group {_label(label)!r} are all equal (zero "
            "variance): its training error, normalised by that variance, is "
            "undefined; check that the group holds the demonstrations you meant."
        )


def _label(label):
    """A group label as a plain Python value, for messages."""
    return label.item() if isinstance(label, np.generic) else label


def _seed_basis(basis, seed):
    """Give an unseeded basis the estimator's seed, for repeatable fits."""
    params = basis.get_params(deep=False)
    if "random_state" in params and params["random_state"] is None:
        basis.set_params(random_state=seed)
