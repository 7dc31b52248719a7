"""Input checks shared by the estimators; every failure names the problem."""

import numbers

import numpy as np
from scipy.sparse import issparse
from sklearn.utils.validation import check_array, check_consistent_length, validate_data

# Magnitudes the estimators compute with. Squared distances, squared norms and
# the curvature penalty's fourth powers of the state spread stay finite (and
# out of float64's subnormal range) for data within these bounds; data outside
# them are rejected with a message instead of giving inf or NaN.
MAX_MAGNITUDE = 1e60
MIN_MAGNITUDE = 1e-60


def check_scale(A, name):
    """Raise a ValueError if ``A`` (finite) is too large or too small to compute with.

    Parameters
    ----------
    A : ndarray
        Validated, finite values.
    name : str
        What ``A`` is, for the message (``"X"``, ``"y"``...).
    """
    A = np.asarray(A)
    if A.size == 0 or A.dtype.kind not in "fiu":
        return
    largest = float(np.max(np.abs(A)))
    if largest > MAX_MAGNITUDE:
        raise ValueError(
            f"{name} has entries as large as {largest:.3g}; beyond {MAX_MAGNITUDE:g} "
            "the squared distances and norms computed from it overflow. Rescale "
            f"{name} (other units, or sklearn.preprocessing.StandardScaler)."
        )
    if 0 < largest < MIN_MAGNITUDE:
        raise ValueError(
            f"{name} has no entry larger than {largest:.3g} in magnitude; below "
            f"{MIN_MAGNITUDE:g} the squared distances and norms computed from it "
            f"underflow. Rescale {name} (other units, or "
            "sklearn.preprocessing.StandardScaler)."
        )


def validate_states(estimator, X, *, reset=False, **kwargs):
    """``validate_data`` for states ``X`` alone, then :func:`check_scale`."""
    X = validate_data(estimator, X, reset=reset, **kwargs)
    check_scale(X, "X")
    return X


def validate_states_targets(estimator, X, y):
    """``validate_data`` for states and targets at fit, then :func:`check_scale`.

    Returns ``X`` (float64), the targets as a 2-D float64 array, and whether
    they were 1-D.
    """
    if issparse(y):
        raise TypeError(
            "y is a sparse matrix; the actions must be dense: use y.toarray()."
        )
    X, y = validate_data(estimator, X, y, multi_output=True, y_numeric=True)
    X = np.asarray(X, dtype=np.float64)
    check_scale(X, "X")
    Y, was_1d = as_2d_targets(y)
    check_scale(Y, "y")
    return X, Y, was_1d


def check_groups(groups, n_samples, *, name="groups"):
    """Return ``groups`` as a 1-D array of length ``n_samples`` (all zeros if None)."""
    if groups is None:
        return np.zeros(n_samples, dtype=int)
    groups = check_array(groups, ensure_2d=False, dtype=None, ensure_all_finite=False)
    if groups.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got an array of shape {groups.shape}.")
    if len(groups) != n_samples:
        raise ValueError(
            f"{name} has {len(groups)} entries but X has {n_samples} samples; "
            f"give one {name} label per sample."
        )
    if groups.dtype.kind == "f" and not np.isfinite(groups).all():
        raise ValueError(f"{name} contains NaN or infinity.")
    if groups.dtype.kind == "O":
        _check_object_labels(groups, name)
    return groups


def _check_object_labels(groups, name):
    """Object labels must be present and of one kind (numbers or strings)."""
    missing = [i for i, g in enumerate(groups) if g is None or g != g]  # NaN != NaN
    if missing:
        raise ValueError(
            f"{name} has {len(missing)} missing label(s) (None or NaN), the first "
            f"at row {missing[0]}; give every sample its task space."
        )
    kinds = {
        "string"
        if isinstance(g, str)
        else "number"
        if isinstance(g, numbers.Number)
        else type(g).__name__
        for g in groups
    }
    if len(kinds) > 1:
        raise TypeError(
            f"{name} mixes labels of kinds {sorted(kinds)}; use one kind, e.g. all "
            "strings."
        )


def check_known_groups(groups, known):
    """Raise a ValueError naming any label of ``groups`` not in ``known``."""
    unknown = np.setdiff1d(np.unique(groups), known)
    if unknown.size:
        raise ValueError(
            f"unknown group label(s) {unknown.tolist()}; the model was fitted on "
            f"groups {np.asarray(known).tolist()}."
        )


def check_targets(y, n_samples, n_outputs, *, name="y"):
    """Return ``y`` as a finite float64 array of shape (n_samples, n_outputs).

    ``n_outputs`` is the output dimension of the fitted model; a 1-D ``y`` is
    one output. Every mismatch raises a ValueError that names it.
    """
    if issparse(y):
        raise TypeError(f"{name} is a sparse matrix; it must be dense: use .toarray().")
    y = check_array(y, ensure_2d=False, dtype=np.float64, input_name=name)
    check_scale(y, name)
    if y.ndim == 1:
        y = y[:, None]
    if len(y) != n_samples:
        raise ValueError(f"{name} has {len(y)} rows but X has {n_samples} samples.")
    if y.shape[1] != n_outputs:
        raise ValueError(
            f"{name} has {y.shape[1]} output(s) but the model was fitted on "
            f"{n_outputs}."
        )
    return y


def as_2d_targets(Y):
    """Return ``(Y2d, was_1d)`` so 1-D targets are handled as one output."""
    Y = np.asarray(Y, dtype=np.float64)
    if Y.ndim == 1:
        return Y[:, None], True
    return Y, False


def check_same_length(*arrays):
    """sklearn's length check, re-exported for one import site."""
    check_consistent_length(*arrays)
