"""Starting fits of step 1: the direct fit, local differences, perturbations.

E1 is non-convex, and purely random weights almost never reach its global
minimum, so every start is a least-squares fit of some estimate of ``ns``:

- the *direct* start fits the actions ``u`` themselves (what the authors'
  toolbox does);
- the *local-differences* starts fit ``u`` with the local task-space
  directions removed (:func:`local_nullspace_targets`). Trajectories with
  different task commands that pass through the same region differ in their
  actions by ``A^+ (b_n - b_m)``, which lies in the task space (the row space
  of ``A``); what varies smoothly with the state (the nullspace component)
  does not. So the residuals of a local affine fit of the actions on the
  states span the task space, and removing their principal directions from
  ``u`` estimates ``ns`` without knowing ``A``. The task-space dimension is
  not known either: every rank 1 ... d-1 gives one start, and E1 decides.
  Where only one trajectory passes, nothing is left to estimate from and
  the start is poor; the direct start and the perturbations cover that case;
- *perturbed* starts add noise to those (:func:`perturbed_starts`).
"""

import numbers

import numpy as np
from sklearn.neighbors import NearestNeighbors

# Neighbourhood size of the local-differences starts (resolves a constraint
# that varies with the state), and the wider one of the escape starts, which
# averages out the spread of the first samples of trajectories that start
# apart (toy sinusoidal problems: two groups of 40 that stalled in local
# minima from 30 neighbours alone; as a search start it displaced better ones).
NEIGHBOURS = 30
WIDE_NEIGHBOURS = 100
# Neighbour rows (samples x neighbours) per block in the local-differences
# estimate: bounds its (block, n_neighbors, d) temporaries.
_NEIGHBOUR_BLOCK = 8192 * 30


def local_nullspace_targets(X, U, rank, n_neighbors=NEIGHBOURS):
    """Estimate ``ns`` by removing the local task-space directions from ``u``.

    Around each state, an affine fit of the actions of its ``n_neighbors``
    nearest neighbours on their states absorbs everything that varies smoothly
    with the state -- the nullspace component, and the task command along a
    single trajectory. What is left is the spread of the task commands of
    different trajectories through the same region, ``A^+ (b_m - b_mean)``,
    which lies in the task space. Its ``rank`` principal directions estimate
    the task space; projecting them out of ``u`` estimates ``N u = ns``.

    Parameters
    ----------
    X : ndarray of shape (n_samples, n_features)
        States of one task space.
    U : ndarray of shape (n_samples, d)
        Actions.
    rank : int or sequence of int
        Assumed task-space dimension ``k`` (1 <= k < d); a sequence gives one
        estimate per rank from one neighbour search and one set of local fits.
    n_neighbors : int, default=30
        Neighbourhood size (the sample itself included).

    Returns
    -------
    ns_estimate : ndarray of shape (n_samples, d), or a list of them
        One per rank when ``rank`` is a sequence.
    """
    ranks = [rank] if isinstance(rank, numbers.Integral) else list(rank)
    n_neighbors = min(n_neighbors, len(X))
    if n_neighbors <= X.shape[1] + 1:  # too few for an affine fit: nothing to remove
        outs = [U.copy() for _ in ranks]
    else:
        outs = [np.empty_like(U) for _ in ranks]
        nn = NearestNeighbors(n_neighbors=n_neighbors).fit(X)
        block = max(1, _NEIGHBOUR_BLOCK // n_neighbors)
        for start in range(0, len(X), block):
            rows = slice(start, min(start + block, len(X)))
            idx = nn.kneighbors(X[rows], return_distance=False)
            _remove_task_directions(X, U, rows, idx, ranks, outs)
    return outs[0] if isinstance(rank, numbers.Integral) else outs


def _remove_task_directions(X, U, rows, idx, ranks, outs):
    """One block of rows of :func:`local_nullspace_targets` (neighbours ``idx``)."""
    offsets = X[idx] - X[rows, None, :]
    # In units of each neighbourhood's spread, so that the ridge below (and
    # hence the targets) do not depend on the units of X.
    spread = np.sqrt(np.mean(offsets**2, axis=(1, 2), keepdims=True))
    offsets /= np.where(spread > 0, spread, 1.0)
    design = np.concatenate([np.ones(offsets.shape[:2] + (1,)), offsets], axis=2)
    design_t = design.transpose(0, 2, 1)
    # Batched matmul, not einsum: several times faster for these small products.
    gram = design_t @ design
    # A tiny ridge keeps degenerate neighbourhoods (collinear states) solvable.
    trace = np.trace(gram, axis1=1, axis2=2)[:, None, None]
    gram += 1e-10 * trace * np.eye(design.shape[2])
    local = U[idx]
    coef = np.linalg.solve(gram, design_t @ local)
    residuals = local - design @ coef
    _, vecs = np.linalg.eigh(residuals.transpose(0, 2, 1) @ residuals)
    u = U[rows]
    for out, k in zip(outs, ranks, strict=True):
        task = vecs[:, :, -k:]  # largest spread: the task directions
        along = np.einsum("nik,ni->nk", task, u)
        out[rows] = u - np.einsum("nik,nk->ni", task, along)


def initial_targets(X, U, init):
    """Targets whose least-squares fits are the deterministic starts.

    Parameters
    ----------
    X : ndarray of shape (n_samples, n_features)
        States of one group.
    U : ndarray of shape (n_samples, d)
        Its actions.
    init : {"auto", "direct", "differences"}
        Which starts: the direct fit, the local differences (every rank), or
        both.

    Returns
    -------
    targets : list of ndarray of shape (n_samples, d)
    """
    targets = []
    if init in ("auto", "direct"):
        targets.append(U)
    if init in ("auto", "differences"):
        # All ranks from one neighbour search (the costly part at large n).
        targets += local_nullspace_targets(X, U, range(1, U.shape[1]))
    return targets or [U]


def perturbed_starts(base, n_restarts, rng):
    """``n_restarts`` random perturbations of the coefficient arrays ``base``.

    Each perturbs one of ``base`` in turn by Gaussian noise of half its RMS:
    measured to keep about half the starts in the global basin (random
    weights: almost none).
    """
    perturbed = []
    for i in range(n_restarts):
        C = base[i % len(base)]
        rms = np.linalg.norm(C) / np.sqrt(C.size) + np.finfo(float).tiny
        perturbed.append(C + 0.5 * rms * rng.standard_normal(C.shape))
    return perturbed


class WideTargets:
    """Local-differences estimates of one group from ``WIDE_NEIGHBOURS``
    neighbours, computed on first use and shared by the group's subproblems
    (the escape starts of :func:`sklearn_nullspace._search.escape`)."""

    def __init__(self, X, U):
        self.X, self.U, self._targets = X, U, None

    def rows(self, keep):
        """A callable returning the estimates at the rows ``keep``."""

        def targets():
            if self._targets is None:
                self._targets = local_nullspace_targets(
                    self.X, self.U, range(1, self.U.shape[1]), WIDE_NEIGHBOURS
                )
            return [T[keep] for T in self._targets]

        return targets
