"""Learn nullspace (redundancy-resolution) policies from constrained demonstrations.

A redundant robot (or a person) doing many tasks issues actions
``u = A^+ b + N pi``: a task-space part set by the task constraint ``A`` and
command ``b``, and a nullspace part ``N pi``, ``N = I - A^+ A``, set by the
policy ``pi`` that resolves redundancy. Given states ``x``, actions ``u`` and
which task space each sample was recorded in, this package learns ``pi``
(Towell, Howard & Vijayakumar, IROS 2010).
"""

from sklearn_nullspace._basis import LinearFeatures, RBFFeatures
from sklearn_nullspace._constraint import TaskConstraintEstimator
from sklearn_nullspace._local import LocalLinearRegressor
from sklearn_nullspace._nullspace import NullspaceComponentRegressor
from sklearn_nullspace._policy import (
    ConstraintConsistentPolicy,
    ConstraintConsistentPolicyCV,
)
from sklearn_nullspace._two_step import TwoStepNullspaceLearner, select_policy_alpha

__version__ = "0.1.0"

__all__ = [
    "ConstraintConsistentPolicy",
    "ConstraintConsistentPolicyCV",
    "LinearFeatures",
    "LocalLinearRegressor",
    "NullspaceComponentRegressor",
    "RBFFeatures",
    "TaskConstraintEstimator",
    "TwoStepNullspaceLearner",
    "__version__",
    "select_policy_alpha",
]
