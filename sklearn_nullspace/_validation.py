"""Input checks shared by the estimators; every failure names the problem."""

import numpy as np
from sklearn.utils.validation import check_array, check_consistent_length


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
    return groups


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
    y = check_array(y, ensure_2d=False, dtype=np.float64, input_name=name)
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
