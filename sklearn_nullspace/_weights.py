"""Step 2's sample weights from step 1's held-out components.

Step 1's errors are heavy-tailed over the samples: most components are
accurate and a few are far off, where a single trajectory decides them and
E1 does not pin down their direction. Step 2 amplifies those few along the
weakly constrained directions. ``NullspaceComponentRegressor`` already
predicts every training sample from the fit without its part (the held-out
parts that choose ``smoothing``); how far that moves a sample's component,

    c_n = || v_held_n - v_n ||^2,

measures how much the component rests on its own part's data. Weighting
step 2's samples by ``1 / (1 + c_n / median(c))`` is then a noise model
for ``v``: a sample whose component its part alone decides counts less.

A large ``c_n`` means an error only where the data there leave the
component free. Where they pin it (a constraint that does not turn with the
state, as the toy systems'), the part's own actions contradict the held-out
prediction: its E1 residual grows by about as much as the prediction moved,
and the full fit, which sees those actions, is right. So each task space's
*visible share* is the median, over its 10 % most-moved samples, of the
share of the move that E1 sees, and the samples are weighted only where
the task spaces' median share is below 0.3; otherwise all keep weight 1.
The choice is made for all task spaces at once: weighting some and not
others would shift step 2's balance between them (``docs/settings.md``
has the measurements).
"""

import numpy as np

# Share of the held-out move E1 sees at a sample, below which (median over a
# task space's most-moved samples) the task space is weighted.
_VISIBLE_SHARE = 0.3
# The most-moved samples of a task space that decide: its top tenth.
_TOP_SHARE = 0.1


def e1_residual(V, U):
    """Per-sample E1 residual ``||P~ u - v||^2``, with ``P~ = v v^T / ||v||^2``.

    Zero where ``v`` is zero (no direction to project on).
    """
    norms = np.linalg.norm(V, axis=1)
    safe = np.where(norms > 0, norms, 1.0)
    unit = V / safe[:, None]
    residual = np.sum(unit * U, axis=1)[:, None] * unit - V
    return np.where(norms > 0, np.sum(residual**2, axis=1), 0.0)


def held_out_weights(U, V, V_held, groups):
    """Step 2's sample weights from step 1's components and held-out ones.

    Parameters
    ----------
    U : ndarray of shape (n_samples, d)
        Actions.
    V : ndarray of shape (n_samples, d)
        Step 1's components at the samples.
    V_held : ndarray of shape (n_samples, d)
        The same as predicted by the fit without each sample's part
        (``NullspaceComponentRegressor.held_out_components_``).
    groups : ndarray of shape (n_samples,)
        Task-space labels.

    Returns
    -------
    weights : ndarray of shape (n_samples,)
        In ``(0, 1]``: ``1 / (1 + c / median(c))`` where E1 does not see the
        task spaces' held-out moves, all ones where it does (module
        docstring).
    """
    moved = np.sum((V_held - V) ** 2, axis=1)
    if visible_share(U, V, V_held, groups, moved) >= _VISIBLE_SHARE:
        return np.ones(len(V))
    return move_weights(moved)


def move_weights(moved):
    """``1 / (1 + c / median(c))`` of the squared moves ``c`` (the mean
    where more than half are zero; all ones where none moved)."""
    scale = np.median(moved)
    if scale <= 0:
        scale = np.mean(moved)
    if scale <= 0:
        return np.ones(len(moved))
    return 1.0 / (1.0 + moved / scale)


def visible_share(U, V, V_held, groups, moved=None):
    """The median over task spaces of the share of the held-out move E1 sees.

    Per task space: the median, over its most-moved tenth of samples, of
    the rise of E1's residual from ``V`` to ``V_held`` over the squared
    move. Near 1 where E1 pins the components, near 0 where it leaves the
    moved directions free. 1 where nothing moved.
    """
    if moved is None:
        moved = np.sum((V_held - V) ** 2, axis=1)
    seen = e1_residual(V_held, U) - e1_residual(V, U)
    shares = []
    for label in np.unique(groups):
        c = moved[groups == label]
        top = (c >= np.quantile(c, 1.0 - _TOP_SHARE)) & (c > 0)
        if top.any():
            shares.append(np.median(seen[groups == label][top] / c[top]))
    return float(np.median(shares)) if shares else 1.0
