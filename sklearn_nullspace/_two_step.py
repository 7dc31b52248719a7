"""The two-step method (paper Algorithm 1) as one estimator."""

import inspect
import numbers
import warnings

import numpy as np
from scipy.sparse import issparse
from sklearn import get_config
from sklearn.base import BaseEstimator, MultiOutputMixin, RegressorMixin, clone
from sklearn.pipeline import Pipeline
from sklearn.utils import check_random_state
from sklearn.utils._param_validation import HasMethods, Interval, StrOptions
from sklearn.utils.metadata_routing import get_routing_for_object
from sklearn.utils.validation import (
    _check_sample_weight,
    check_is_fitted,
    validate_data,
)

from sklearn_nullspace._nullspace import NullspaceComponentRegressor
from sklearn_nullspace._policy import (
    ConstraintConsistentPolicy,
    ConstraintConsistentPolicyCV,
)
from sklearn_nullspace._threads import single_threaded_method
from sklearn_nullspace._validation import (
    check_groups,
    check_scale,
    check_targets,
    validate_states,
)
from sklearn_nullspace._weights import held_out_weights
from sklearn_nullspace.metrics import total_variance

__all__ = ["TwoStepNullspaceLearner", "select_policy_alpha"]

# A learnt constraint whose joint fit leaves more than this fraction of the
# unconstrained fit's residual does not explain the actions (right ones leave
# orders of magnitude less: tests/test_constraint.py checks < 1e-3 on a
# tilted 7-DOF arm).
_MAX_UNEXPLAINED = 0.1


class TwoStepNullspaceLearner(MultiOutputMixin, RegressorMixin, BaseEstimator):
    """Learn the redundancy-resolution policy from demonstrations of many tasks.

    Step 1 (``nullspace``) learns the nullspace component of the actions
    separately for each group of samples recorded under the same task
    constraint; step 2 (``policy``) fits one policy consistent with all of
    them by constraint-consistent learning. Neither the constraints ``A`` nor
    the task commands ``b`` need to be known: only which task space each
    sample was recorded in.

    Parameters
    ----------
    nullspace : estimator or None, default=None
        Step-1 estimator; ``None`` means ``NullspaceComponentRegressor()``.
    policy : estimator or None, default=None
        Step-2 estimator; ``None`` means ``ConstraintConsistentPolicyCV()``,
        whose ridge is chosen by holding out one task space at a time (the
        policy learnt without a task space must predict that task space's
        nullspace motion), seeded with the step-1 estimator's
        ``random_state`` when that is an int (also through a
        ``FrozenEstimator``), so that a seeded step 1 makes the whole fit
        repeatable. A policy whose ``fit`` takes ``groups``
        (or a ``Pipeline`` ending in one) is given the task-space labels.
    policy_alphas : sequence of float or None, default=None
        Deprecated: give ``policy=ConstraintConsistentPolicyCV(alphas=...)``
        (relative ridges, the default step 2) instead. If given, the
        step-2 ridge ``alpha`` is chosen among these absolute values by
        leave-one-task-space-out consistency (:func:`select_policy_alpha`),
        and ``policy=None`` means ``ConstraintConsistentPolicy()``.
    n_nullspace_fits : int, default=1
        Number of step-1 fits, each with its own ``random_state`` (and so its
        own basis, e.g. its k-means centres), whose outputs all go to step 2
        as separate samples. The first fit uses ``nullspace`` as given; the
        others draw their seeds from its ``random_state``. Use 2-3 where the
        nullspace has more than one dimension: there each fit's small error
        out of the nullspace, which is what misleads step 2, is partly its
        own, and stacking averages it down, at ``k`` times the step-1 cost.
        With one fit it is the paper's method.

    constraint : TaskConstraintEstimator or None, default=None
        If given, each group's constraint is learnt from step 1's components
        and the actions (``TaskConstraintEstimator.fit(X, v, groups,
        actions=u)``), and step 2 is fitted on the actions with the learnt
        projections, ``min sum ||N_hat_n (u_n - pi(x_n))||^2``: every
        nullspace direction at a sample is used, and step 1's error out of
        the nullspace is gone (``docs/constraints.md``). Use it where the
        nullspace has more than one dimension, or where the constraint's
        candidate rows are known (a robot's Jacobian). A group whose learnt
        constraint does not explain its actions (the joint fit leaves more
        than a tenth of the unconstrained fit's residual,
        ``constraint_.objective_``, or no constraint was found) keeps step
        1's components, with a ``UserWarning`` (``constraint_fallback_``).
        Needs a ``policy`` whose ``fit`` takes ``projections``, or a
        ``Pipeline`` ending in one.
    component_weights : {"held-out", "uniform"}, default="held-out"
        How step 2 weights step 1's components. ``"held-out"``: by how far
        each moves when its part of the data is held out
        (``NullspaceComponentRegressor.held_out_components_``), in the task
        spaces where E1 leaves the moved direction free, so that the few
        components a single trajectory decides do not mislead the policy
        (``weights = 1 / (1 + c / median(c))``, ``docs/settings.md``).
        Multiplies ``sample_weight``. Needs the held-out components, which
        step 1 makes when it chooses ``smoothing`` (the default,
        ``"auto"``); without them, with ``constraint`` and for a policy
        whose ``fit`` takes no ``sample_weight``, every sample weighs
        alike. ``"uniform"``: every sample alike, the paper's method; give
        it with a GCV step 2 (``ConstraintConsistentPolicy()``), with which
        the weights were measured to hurt on noisy data.

    Attributes
    ----------
    nullspace_ : NullspaceComponentRegressor
        Fitted step-1 estimator (the first of ``nullspace_fits_``); used by
        :meth:`predict_nullspace`, :meth:`decompose` and :meth:`score`.
    nullspace_fits_ : list of NullspaceComponentRegressor
        All ``n_nullspace_fits`` fitted step-1 estimators.
    policy_ : ConstraintConsistentPolicy
        Fitted step-2 estimator.
    policy_alpha_errors_ : ndarray of shape (n_alphas,)
        Leave-one-task-space-out error of each of ``policy_alphas`` (only
        when the deprecated ``policy_alphas`` is given).
    constraint_ : TaskConstraintEstimator
        The fitted constraint estimator (with ``constraint``).
    constraint_removed_ : ndarray of shape (n_groups,)
        Fraction of the energy of step 1's components that each group's
        learnt projection removes (with ``constraint``): step 1's error out of
        the learnt nullspace, small when the constraint is right.
    constraint_fallback_ : ndarray of shape (n_groups,) of bool
        Groups that kept step 1's components (with ``constraint``).
    component_weights_ : ndarray of shape (n_nullspace_fits * n_samples,)
        Step 2's weight of each step-1 component (``component_weights``;
        without ``sample_weight``), in the order of the fits' stacked
        samples; all ones where E1 sees the held-out moves. Not set with
        ``component_weights="uniform"``, with ``constraint``, or for a
        policy that takes no ``sample_weight``.
    groups_ : ndarray of shape (n_groups,)
        Group labels seen in fit.
    n_features_in_ : int
        Number of features seen during fit.
    feature_names_in_ : ndarray of shape (n_features_in_,)
        Names of features seen during fit, when ``X`` has string column names.

    Notes
    -----
    ``score`` needs no ground truth, so it can drive ``GridSearchCV`` on real
    demonstrations; see :meth:`score`.

    References
    ----------
    C. Towell, M. Howard, S. Vijayakumar. Learning Nullspace Policies. IROS 2010.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_nullspace import TwoStepNullspaceLearner
    >>> from sklearn_nullspace import NullspaceComponentRegressor
    >>> from sklearn_nullspace import ConstraintConsistentPolicy, LinearFeatures
    >>> rng = np.random.default_rng(0)
    >>> X = rng.uniform(-1, 1, size=(400, 2))
    >>> groups = np.repeat([0, 1], 200)
    >>> task = np.where(groups[:, None] == 0, [1.0, 0.0], [0.0, 1.0])  # A_k
    >>> pi = -0.5 * X
    >>> U = (1 - task) * pi + task * rng.uniform(-1, 1, size=(400, 1))
    >>> est = TwoStepNullspaceLearner(
    ...     NullspaceComponentRegressor(LinearFeatures(), random_state=0),
    ...     ConstraintConsistentPolicy(LinearFeatures())).fit(X, U, groups)
    >>> bool(np.abs(est.predict(X) - pi).max() < 1e-6)
    True
    """

    __metadata_request__fit = {"groups": True}
    __metadata_request__score = {"groups": True}

    _parameter_constraints = {
        "nullspace": [HasMethods(["fit", "predict"]), None],
        "policy": [HasMethods(["fit", "predict"]), None],
        "policy_alphas": ["array-like", None],
        "n_nullspace_fits": [Interval(numbers.Integral, 1, None, closed="left")],
        "constraint": [HasMethods(["fit", "predict_projection"]), None],
        "component_weights": [StrOptions({"held-out", "uniform"})],
    }

    def __init__(
        self,
        nullspace=None,
        policy=None,
        *,
        policy_alphas=None,
        n_nullspace_fits=1,
        constraint=None,
        component_weights="held-out",
    ):
        self.nullspace = nullspace
        self.policy = policy
        self.policy_alphas = policy_alphas
        self.n_nullspace_fits = n_nullspace_fits
        self.constraint = constraint
        self.component_weights = component_weights

    def _make_nullspace(self):
        return (
            clone(self.nullspace)
            if self.nullspace is not None
            else NullspaceComponentRegressor()
        )

    @single_threaded_method
    def fit(self, X, y, groups=None, sample_weight=None):
        """Fit step 1 per group, then step 2 on all step-1 predictions.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            States.
        y : array-like of shape (n_samples, d) or (n_samples,)
            Observed actions.
        groups : array-like of shape (n_samples,), default=None
            Task-space label of each sample; ``None`` means one task space.
        sample_weight : array-like of shape (n_samples,), default=None
            Weight of each sample in both steps (and in the selection of
            ``policy_alphas``).

        Returns
        -------
        self : TwoStepNullspaceLearner
            The fitted estimator.
        """
        self._validate_params()
        if issparse(y):
            raise TypeError("y is a sparse matrix; the actions must be dense.")
        X, Y = validate_data(self, X, y, multi_output=True, y_numeric=True)
        check_scale(X, "X")
        check_scale(Y, "y")
        groups = check_groups(groups, len(X))
        # A refit without a constraint must not keep an earlier fit's.
        for name in (
            "constraint_",
            "constraint_removed_",
            "constraint_fallback_",
            "component_weights_",
        ):
            self.__dict__.pop(name, None)
        weighted = {} if sample_weight is None else {"sample_weight": sample_weight}
        self.nullspace_fits_ = [
            step1.fit(X, Y, groups=groups, **weighted)
            for step1 in self._nullspace_estimators()
        ]
        self.nullspace_ = self.nullspace_fits_[0]
        self.groups_ = self.nullspace_.groups_
        # Every fit's components are samples of step 2 in their own right.
        components = [f.predict(X, groups=groups) for f in self.nullspace_fits_]
        V = np.concatenate(components)
        k = len(self.nullspace_fits_)
        stack = (lambda a: np.concatenate([a] * k)) if k > 1 else np.asarray
        X_all, groups_all = stack(X), stack(groups)
        if weighted:
            weighted = {"sample_weight": stack(np.asarray(sample_weight, dtype=float))}
        policy = self._make_policy()
        if self.constraint is not None:
            if self.policy_alphas is not None:
                raise ValueError(
                    "policy_alphas cannot be combined with constraint; the default "
                    "step 2 (ConstraintConsistentPolicyCV) chooses its ridge with them."
                )
            self.policy_ = self._fit_with_constraint(
                policy, X, np.asarray(Y, dtype=np.float64), V, groups, sample_weight
            )
            return self
        w = weighted.get("sample_weight")
        key = _fit_key(policy, "sample_weight")
        if self.component_weights == "held-out" and key is not None:
            U = np.asarray(Y, dtype=np.float64).reshape(components[0].shape)
            self.component_weights_ = np.concatenate(
                [
                    _component_weights(fit, U, Vk, groups)
                    for fit, Vk in zip(self.nullspace_fits_, components, strict=True)
                ]
            )
            w = self.component_weights_ * (
                1.0 if w is None else _check_sample_weight(w, X_all)
            )
        if self.policy_alphas is not None:
            U = stack(np.asarray(Y, dtype=np.float64)).reshape(V.shape)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", FutureWarning)
                alpha, self.policy_alpha_errors_ = select_policy_alpha(
                    policy, X_all, U, V, groups_all, self.policy_alphas, w
                )
            policy.set_params(alpha=alpha)
        grouped = _groups_param(policy, groups_all)
        weighted = {} if w is None else {(key or str)("sample_weight"): w}
        self.policy_ = policy.fit(X_all, V, **grouped, **weighted)
        return self

    def _make_policy(self):
        """The step-2 estimator to fit: ``policy`` or the default, seeded."""
        if self.policy_alphas is not None:
            warnings.warn(
                "policy_alphas is deprecated: give policy="
                "ConstraintConsistentPolicyCV(alphas=...) (relative ridges, chosen "
                "by held-out task spaces; the default step 2) instead.",
                FutureWarning,
                stacklevel=4,
            )
        if self.policy is not None:
            return clone(self.policy)
        if self.policy_alphas is not None:
            return ConstraintConsistentPolicy()
        nullspace = self._make_nullspace()
        # A wrapped step 1 (FrozenEstimator) hides its parameters but not
        # its attributes.
        seed = nullspace.get_params().get(
            "random_state", getattr(nullspace, "random_state", None)
        )
        seed = seed if isinstance(seed, numbers.Integral) else None
        return ConstraintConsistentPolicyCV(random_state=seed)

    def _fit_constraints(self, X, U, V, groups, sample_weight):
        """Fit ``constraint`` and decide, per group, whether to use it.

        Returns the fitted estimator, its projections (n, d, d), the fraction
        of each group's component energy they remove, and which groups fall
        back to step 1's components.
        """
        weighted = {} if sample_weight is None else {"sample_weight": sample_weight}
        est = clone(self.constraint).fit(X, V, groups=groups, actions=U, **weighted)
        N = est.predict_projection(X, groups=groups)
        removed = np.zeros(len(est.groups_))
        for g, label in enumerate(est.groups_):
            mask = groups == label
            Vg = V[mask]
            energy = float(np.sum(Vg**2))
            kept = np.einsum("nij,nj->ni", N[mask], Vg)
            removed[g] = float(np.sum((Vg - kept) ** 2)) / max(
                energy, np.finfo(float).tiny
            )
        fallback = (est.objective_ > _MAX_UNEXPLAINED) | (est.n_constraints_ == 0)
        if fallback.any():
            warnings.warn(
                "the learnt constraint of group(s) "
                f"{est.groups_[fallback].tolist()} does not explain the actions "
                f"(relative residual {np.round(est.objective_[fallback], 3).tolist()}"
                f", more than {_MAX_UNEXPLAINED}, or no rows); those groups keep "
                "step 1's components. Check that each group was recorded under "
                "one constraint and that the candidate rows can express it.",
                UserWarning,
                stacklevel=3,
            )
        return est, N, removed, fallback

    def _fit_with_constraint(self, policy, X, U, V, groups, sample_weight):
        """Step 2 with learnt projections (rows of fallback groups: step 1's)."""
        fit_key = _projections_key(policy)
        n = len(X)
        U = U.reshape(n, -1)
        V0 = V[:n].reshape(n, -1)
        w = None if sample_weight is None else np.asarray(sample_weight, dtype=float)
        est, N, removed, fallback = self._fit_constraints(X, U, V0, groups, w)
        self.constraint_ = est
        self.constraint_removed_ = removed
        self.constraint_fallback_ = fallback
        learnt = ~np.isin(groups, est.groups_[fallback])
        # A fallback row enters as its component v with P = v v^T / ||v||^2,
        # which is exactly the objective of the fit without projections.
        parts_X, parts_Y, parts_P, parts_w = [X[learnt]], [U[learnt]], [N[learnt]], []
        parts_g = [groups[learnt]]
        if w is not None:
            parts_w.append(w[learnt])
        for k in range(len(V) // n):
            Vk = V[k * n : (k + 1) * n].reshape(n, -1)[~learnt]
            norms = np.linalg.norm(Vk, axis=1)
            keep = norms > 0
            dirs = Vk[keep] / norms[keep, None]
            parts_X.append(X[~learnt][keep])
            parts_g.append(groups[~learnt][keep])
            parts_Y.append(Vk[keep])
            parts_P.append(dirs[:, :, None] * dirs[:, None, :])
            if w is not None:
                parts_w.append(w[~learnt][keep])
        params = {fit_key("projections"): np.concatenate(parts_P)}
        params.update(_groups_param(policy, np.concatenate(parts_g)))
        if w is not None:
            params[fit_key("sample_weight")] = np.concatenate(parts_w)
        return policy.fit(np.concatenate(parts_X), np.concatenate(parts_Y), **params)

    def _learnt(self, groups):
        """Rows whose group uses its learnt constraint."""
        if getattr(self, "constraint_", None) is None:
            return np.zeros(len(groups), dtype=bool)
        used = self.constraint_.groups_[~self.constraint_fallback_]
        return np.isin(groups, used)

    @single_threaded_method
    def predict_projection(self, X, groups=None):
        """Learnt nullspace projections ``N_hat = I - A_hat^+ A_hat`` (``constraint``).

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            States.
        groups : array-like of shape (n_samples,), default=None
            Group labels seen in fit (optional with one group). A group not
            seen in fit, or one that fell back to step 1's components
            (``constraint_fallback_``), raises ``ValueError``.

        Returns
        -------
        N : ndarray of shape (n_samples, d, d)
        """
        check_is_fitted(self)
        if getattr(self, "constraint_", None) is None:
            raise ValueError(
                "predict_projection needs a learner fitted with constraint."
            )
        X = validate_states(self, X)
        groups = self._groups_or_single(groups, len(X))
        rejected = np.intersect1d(
            np.unique(groups), self.constraint_.groups_[self.constraint_fallback_]
        )
        if rejected.size:
            raise ValueError(
                f"the learnt constraint of group(s) {rejected.tolist()} was not used "
                "(constraint_fallback_): no projection is known for them."
            )
        return self.constraint_.predict_projection(X, groups)

    def _nullspace_estimators(self):
        first = self._make_nullspace()
        if self.n_nullspace_fits == 1:
            return [first]
        if "random_state" not in first.get_params():
            raise ValueError(
                "n_nullspace_fits > 1 needs a step-1 estimator with a random_state "
                f"parameter (to vary its basis); {type(first).__name__} has none."
            )
        rng = check_random_state(first.get_params()["random_state"])
        seeds = rng.randint(np.iinfo(np.int32).max, size=self.n_nullspace_fits - 1)
        return [first] + [clone(first).set_params(random_state=int(s)) for s in seeds]

    @single_threaded_method
    def predict(self, X):
        """Predict the learnt policy ``pi(x)`` (unconstrained).

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            States.

        Returns
        -------
        pi : ndarray of shape (n_samples, d) or (n_samples,)
        """
        check_is_fitted(self)
        X = validate_states(self, X)
        return self.policy_.predict(X)

    @single_threaded_method
    def predict_nullspace(self, X, groups=None):
        """Predict the nullspace component under each row's (seen) task space.

        Step 1's model of it; for a group with a learnt constraint
        (``constraint``), the learnt policy under the learnt constraint,
        ``N_hat(x) pi(x)``, which has neither step 1's shrinkage nor its
        error out of the nullspace.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            States.
        groups : array-like of shape (n_samples,), default=None
            Task-space labels seen in fit (optional with one group).

        Returns
        -------
        ns : ndarray of shape (n_samples, d) or (n_samples,)
        """
        check_is_fitted(self)
        X = validate_states(self, X)
        ns = self.nullspace_.predict(X, groups=groups)
        # Groups with a learnt constraint: the learnt policy under it, N_hat pi.
        flat = self._project_learnt(
            X,
            groups,
            ns.reshape(len(X), -1),
            lambda rows: np.asarray(self.policy_.predict(X[rows])).reshape(
                rows.sum(), -1
            ),
        )
        return flat.reshape(ns.shape)

    def _project_learnt(self, X, groups, ns, values):
        """``ns`` (n, d) with the rows of learnt groups set to ``N_hat values``.

        ``values(rows)`` gives the vectors of the rows in the boolean mask
        ``rows``, computed only where a group has a learnt constraint.
        """
        if getattr(self, "constraint_", None) is None:
            return ns
        g = self._groups_or_single(groups, len(X))
        learnt = self._learnt(g)
        if learnt.any():
            N = self.constraint_.predict_projection(X[learnt], g[learnt])
            ns[learnt] = np.einsum("nij,nj->ni", N, values(learnt))
        return ns

    def _groups_or_single(self, groups, n):
        if groups is None and len(self.groups_) == 1:
            return np.full(n, self.groups_[0], dtype=self.groups_.dtype)
        return check_groups(groups, n)

    @single_threaded_method
    def decompose(self, X, Y, groups=None):
        """Split observed actions into task-space and nullspace parts.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            States.
        Y : array-like of shape (n_samples, d) or (n_samples,)
            Observed actions.
        groups : array-like of shape (n_samples,), default=None
            Task-space labels seen in fit (optional with one group).

        Returns
        -------
        task_part : ndarray of shape (n_samples, d) or (n_samples,)
            ``Y - ns``: the estimated ``A^+ b``.
        nullspace_part : ndarray of shape (n_samples, d) or (n_samples,)
            The estimated ``N pi``: ``N_hat y`` for a group with a learnt
            constraint (exact when the constraint is), step 1's component
            otherwise.
        """
        check_is_fitted(self)
        X = validate_states(self, X)
        ns = self.nullspace_.predict(X, groups=groups)
        flat = ns.reshape(len(X), -1)
        Y = check_targets(Y, len(X), flat.shape[1], name="Y")
        ns = self._project_learnt(X, groups, flat, lambda rows: Y[rows]).reshape(
            ns.shape
        )
        return Y.reshape(ns.shape) - ns, ns

    @single_threaded_method
    def score(self, X, y, groups=None, sample_weight=None):
        """Consistency of the policy with held-out actions; needs no ground truth.

        For each row, ``v_n`` is the nullspace component estimated for its task
        space: the fitted step-1 model for a task space seen in fit, and for an
        unseen one a step-1 model fitted here on the given rows of that task
        space (same settings as ``nullspace``). The score compares the
        observation's component along ``v_hat_n`` with the policy's::

            1 - sum_n w_n (v_hat_n . (y_n - pi(x_n)))^2
                  / sum_n w_n ||y_n - mean(y)||^2

        For the true policy and ``v = ns`` every term is zero, since
        ``v_hat . y = ||ns|| = v_hat . pi``. Higher is better; 1 is perfect.

        With ``constraint``, a row whose group has a learnt constraint
        contributes ``||N_hat_n (y_n - pi(x_n))||^2`` instead: every direction
        of its learnt nullspace, not only ``v_hat``'s. A task space not seen
        in fit gets its step-1 model and its constraint fitted here on the
        given rows, with the same fallback as in fit.

        The directions ``v_hat`` come from the learner's own step 1, so two
        learners with different step-1 models are measured with different
        rulers: compare settings of one model with it (an anchor weight, a
        ridge), not model classes (``docs/settings.md``). Held-out task
        spaces score at very different levels; ``GridSearchCV(scoring=
        neg_log_inconsistency_scorer)`` (:mod:`sklearn_nullspace.metrics`)
        combines them by their geometric mean error instead of the mean score.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            States.
        y : array-like of shape (n_samples, d) or (n_samples,)
            Observed actions.
        groups : array-like of shape (n_samples,), default=None
            Task-space labels; labels not seen in fit are allowed. ``None``
            means the single task space seen in fit, or one new task space.
        sample_weight : array-like of shape (n_samples,), default=None
            Sample weights.

        Returns
        -------
        score : float
        """
        check_is_fitted(self)
        X = np.asarray(validate_states(self, X), dtype=np.float64)
        pi = np.asarray(self.policy_.predict(X)).reshape(len(X), -1)
        U = check_targets(y, *pi.shape)
        if groups is None and len(self.groups_) == 1:
            groups = np.full(len(X), self.groups_[0], dtype=self.groups_.dtype)
        # None with several seen task spaces: all rows are one new task space
        # (not the seen task space that check_groups' label 0 would pick).
        new_task_space = groups is None
        groups = check_groups(groups, len(X))
        V = np.zeros_like(U)
        N = np.zeros((len(X), U.shape[1], U.shape[1]))
        projected = np.zeros(len(X), dtype=bool)
        has_constraint = getattr(self, "constraint_", None) is not None
        for label in np.unique(groups):
            mask = groups == label
            seen = label in self.groups_ and not new_task_space
            if seen:
                pred = self.nullspace_.predict(X[mask], groups=groups[mask])
            else:
                step1 = self._make_nullspace().fit(
                    X[mask], U[mask], groups=groups[mask]
                )
                pred = step1.predict(X[mask], groups=groups[mask])
            V[mask] = np.asarray(pred).reshape(-1, U.shape[1])
            if not has_constraint:
                continue
            if seen:
                if self._learnt(groups[mask])[0]:
                    N[mask] = self.constraint_.predict_projection(X[mask], groups[mask])
                    projected[mask] = True
            else:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", UserWarning)
                    est, N_new, _, fallback = self._fit_constraints(
                        X[mask], U[mask], V[mask], groups[mask], None
                    )
                if not fallback[0]:
                    N[mask] = N_new
                    projected[mask] = True
        norms = np.linalg.norm(V, axis=1)
        directions = V / np.where(norms > 0, norms, 1.0)[:, None]
        sq = np.einsum("ij,ij->i", directions, U - pi) ** 2
        if projected.any():
            resid = np.einsum("nij,nj->ni", N[projected], (U - pi)[projected])
            sq[projected] = np.sum(resid**2, axis=1)
        w = None if sample_weight is None else np.asarray(sample_weight, dtype=float)
        total = total_variance(U, sample_weight=w)
        if total <= 0:
            raise ValueError("Y has zero variance; the score is undefined.")
        return 1.0 - float(np.average(sq, weights=w)) / total

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.regressor_tags.poor_score = True  # score() is consistency, not R^2
        return tags


def _component_weights(step1, U, V, groups):
    """Step 2's weights of one step-1 fit's components (ones without its
    held-out components, e.g. a fixed ``smoothing``)."""
    held = getattr(step1, "held_out_components_", None)
    if held is None or np.shape(held) != V.shape:
        return np.ones(len(V))
    return held_out_weights(U, V, held, groups)


def _fit_key(policy, param):
    """How ``policy.fit`` takes ``param``: a function of the name, or None.

    A policy whose ``fit`` takes it by name gets it so; a ``Pipeline``
    ending in one gets it by metadata routing when that is on (if the last
    step requests it), else as ``<last step>__<name>`` (scikit-learn's step
    parameters).
    """
    if param in inspect.signature(policy.fit).parameters:
        return lambda name: name
    if isinstance(policy, Pipeline):
        name, last = policy.steps[-1]
        if param in inspect.signature(last.fit).parameters:
            if get_config()["enable_metadata_routing"]:
                requests = get_routing_for_object(last).fit.requests
                return (lambda key: key) if requests.get(param) is True else None
            return lambda key: f"{name}__{key}"
    return None


def _projections_key(policy):
    """:func:`_fit_key` of ``projections``, which the constraint path needs."""
    key = _fit_key(policy, "projections")
    if key is None:
        raise ValueError(
            "constraint needs a policy whose fit takes projections (or a Pipeline "
            f"ending in one); {type(policy).__name__}.fit does not."
        )
    return key


def _groups_param(policy, groups):
    """``{key: groups}`` for a policy whose ``fit`` takes ``groups``, else ``{}``."""
    key = _fit_key(policy, "groups")
    return {} if key is None else {key("groups"): groups}


def select_policy_alpha(policy, X, U, V, groups, alphas, sample_weight=None):
    """Choose step 2's ridge by leave-one-task-space-out consistency (deprecated).

    Deprecated: :class:`ConstraintConsistentPolicyCV` (the default step 2 of
    :class:`TwoStepNullspaceLearner`) asks the same question with relative
    ridges and also with learnt projections.

    For each task space ``k`` and each ``alpha``, a clone of ``policy`` is
    fitted on the step-1 outputs ``V`` of the other task spaces and scored on
    task space ``k``'s own samples by ``(v_hat . (u - pi(x)))^2``, with
    ``v_hat`` the direction of task space ``k``'s step-1 output: the
    component of the observed action along its nullspace direction must
    match the policy's. No ground truth is used.

    Parameters
    ----------
    policy : ConstraintConsistentPolicy
        Template step-2 estimator: cloned and fitted once per held-out task
        space, each candidate ``alpha`` solved from that one factorisation.
    X : ndarray of shape (n_samples, n_features)
        States.
    U : ndarray of shape (n_samples, d)
        Observed actions.
    V : ndarray of shape (n_samples, d)
        Step-1 outputs (nullspace components) for each sample's task space.
    groups : ndarray of shape (n_samples,)
        Task-space labels; at least two distinct.
    alphas : sequence of float
        Candidate ridge penalties.
    sample_weight : ndarray of shape (n_samples,), default=None
        Sample weights of the fits and of the held-out errors.

    Returns
    -------
    alpha : float
        The candidate with the lowest mean error.
    errors : ndarray of shape (n_alphas,)
        Mean over held-out task spaces of the error normalised by the total
        variance of that task space's actions.
    """
    warnings.warn(
        "select_policy_alpha is deprecated: use ConstraintConsistentPolicyCV, "
        "which chooses relative ridges by held-out task spaces.",
        FutureWarning,
        stacklevel=2,
    )
    X, U, V = (np.asarray(a, dtype=np.float64) for a in (X, U, V))
    labels = np.unique(groups)
    if len(labels) < 2:
        raise ValueError(
            "policy_alphas needs two or more task spaces to hold one out; got "
            f"{len(labels)}."
        )
    alphas = np.asarray(alphas, dtype=np.float64).ravel()
    if alphas.size == 0 or np.any(alphas < 0) or not np.all(np.isfinite(alphas)):
        raise ValueError(
            f"policy_alphas must be non-negative finite floats, got {alphas}."
        )
    norms = np.linalg.norm(V, axis=1)
    directions = V / np.where(norms > 0, norms, 1.0)[:, None]
    w = None if sample_weight is None else np.asarray(sample_weight, dtype=np.float64)
    errors = np.zeros(len(alphas))
    for label in labels:
        held = groups == label
        w_fit, w_held = (None, None) if w is None else (w[~held], w[held])
        total = total_variance(U[held], sample_weight=w_held)
        if hasattr(policy, "_fit_path"):
            # One factorisation per held-out task space; each alpha is one small solve.
            path = clone(policy)._fit_path(X[~held], V[~held], w_fit, list(alphas))
        else:
            weighted = {} if w is None else {"sample_weight": w_fit}
            path = [
                clone(policy).set_params(alpha=a).fit(X[~held], V[~held], **weighted)
                for a in alphas
            ]
        for i, fitted in enumerate(path):
            pi = np.asarray(fitted.predict(X[held])).reshape(-1, U.shape[1])
            sq = np.einsum("ij,ij->i", directions[held], U[held] - pi) ** 2
            error = np.average(sq, weights=w_held)
            errors[i] += error / max(total, np.finfo(float).tiny) / len(labels)
    return float(alphas[int(np.argmin(errors))]), errors
