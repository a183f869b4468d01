"""Chapter 2 Initialisation (2.9): each robot's first mapping decision.

For every candidate own point d' in D, robot i assigns its sensed
neighbours to distinct points of D_{d'} (the points within R_{d'} of d')
minimising the squared displacement mismatch
``sum_j |(x_j - x_i) - (d(x_j) - d')|^2`` (the sign in the printed (2.9) is
a typo, see the notes); it takes the best d'.  For a fixed d' this is a
linear assignment problem (scipy's ``linear_sum_assignment``).

R_{d'} is the smallest radius not below the sensing range R that gives
D_{d'} at least as many points as the robot's neighbourhood (the thesis
requires only the size condition; starting from R keeps the choice
generous).  The minimum is found exactly by branch and bound: every
candidate gets a lower bound, the larger of

* the sum over neighbours of the cost of their cheapest point of D_{d'}
  (each neighbour alone), and
* the sum of the k smallest per-point minima (k distinct points are used),

and LSAs are solved in order of the bound while it can still beat the best.
The sets D_{d'} depend only on D, R and the neighbourhood size k, which
every robot knows (the robots store D, Remark 2.3.1), so they are computed
once per k for the whole map (:class:`MapIndex`) and every robot's
Initialisation reads them; the mismatch costs of all candidates are one
vectorised array, from which each LSA takes its block.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

__all__ = ["MapIndex", "initial_mapping"]

#: candidates are costed in blocks of this many (bounds the temporary arrays)
_BLOCK = 4096


class MapIndex:
    """The sets D_{d'} of every candidate d', for each neighbourhood size k.

    Formation knowledge that every robot has; a cache of it, built on first
    use per k.  The column order of each set is the KD-tree's, as a single
    ``query_ball_point`` returns it (so results do not depend on the cache).

    Parameters
    ----------
    D
        ``(m, 2)`` objective map.
    sensing_range
        R (m).
    tree
        Optional prebuilt ``cKDTree(D)``.
    """

    def __init__(self, D: np.ndarray, sensing_range: float, tree: cKDTree | None = None) -> None:
        self.D = np.asarray(D, dtype=float)
        self.R = float(sensing_range)
        self.tree = cKDTree(self.D) if tree is None else tree
        self._within_R: np.ndarray | None = None
        self._sets: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def sets(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(nbr, count, rel)`` for neighbourhood size k.

        ``nbr`` ``(m, P)`` the point indices of each D_{d'} (padded with -1),
        ``count`` ``(m,)`` their numbers, ``rel`` ``(m, P, 2)`` ``D[p] - D[d']``.
        """
        if k in self._sets:
            return self._sets[k]
        m = self.D.shape[0]
        tree = self.tree
        if self._within_R is None:
            self._within_R = tree.query_ball_point(self.D, self.R, return_sorted=False)
        near = list(self._within_R)
        counts_R = np.array([len(p) - 1 for p in near])
        short = np.flatnonzero(counts_R < k)
        if short.size:
            dist, _ = tree.query(self.D[short], k=k + 1)
            radius = np.max(dist.reshape(short.size, -1), axis=1) + 1e-12
            wide = tree.query_ball_point(self.D[short], radius, return_sorted=False)
            for c, pts in zip(short.tolist(), wide, strict=True):
                near[c] = pts
        sets = [np.asarray(p, dtype=np.intp) for p in near]
        sets = [p[p != c] for c, p in enumerate(sets)]
        count = np.array([p.size for p in sets], dtype=np.intp)
        width = int(count.max()) if m else 0
        nbr = np.full((m, width), -1, dtype=np.intp)
        for c, p in enumerate(sets):
            nbr[c, : p.size] = p
        rel = self.D[np.maximum(nbr, 0)] - self.D[:, None, :]
        self._sets[k] = (nbr, count, rel)
        return self._sets[k]


def initial_mapping(
    displacements: np.ndarray,
    D: np.ndarray,
    sensing_range: float,
    tree: cKDTree | None = None,
    index: MapIndex | None = None,
) -> tuple[int, np.ndarray, float]:
    """Solve (2.9) for one robot.

    Parameters
    ----------
    displacements
        ``(k, 2)`` sensed ``x_j - x_i``.
    D
        ``(m, 2)`` objective map, ``m >= k + 1``.
    sensing_range
        R (m).
    tree
        Optional prebuilt ``cKDTree(D)``.
    index
        Optional :class:`MapIndex` of ``D`` under R, shared between robots.

    Returns
    -------
    own, neighbours, cost
        The robot's own point, ``(k,)`` the private map points of its
        neighbours (2.4), and the minimum of (2.9).  Ties go to the lowest
        point index.
    """
    m = D.shape[0]
    k = displacements.shape[0]
    if k == 0:
        return 0, np.empty(0, dtype=np.intp), 0.0
    if k + 1 > m:
        raise ValueError("more neighbours than map points")
    index = MapIndex(D, sensing_range, tree) if index is None else index
    nbr, count, rel = index.sets(k)
    valid = nbr >= 0
    disp = np.asarray(displacements, dtype=float)
    costs = np.empty((m, k, nbr.shape[1]))
    for a in range(0, m, _BLOCK):
        b = min(m, a + _BLOCK)
        # (2.9) mismatch of neighbour j at point p for candidate d' (same operations,
        # in the same order, as one candidate's cost matrix)
        diff = disp[None, :, None, :] - rel[a:b, None, :, :]
        costs[a:b] = np.einsum("cjpk,cjpk->cjp", diff, diff)
    costs[~np.broadcast_to(valid[:, None, :], costs.shape)] = np.inf
    lb_rows = costs.min(axis=2).sum(axis=1)
    col_min = costs.min(axis=1)
    lb_cols = np.partition(col_min, k - 1, axis=1)[:, :k].sum(axis=1)
    lb = np.maximum(lb_rows, lb_cols)
    order = np.lexsort((np.arange(m), lb))
    best = (np.inf, -1, np.empty(0, dtype=np.intp))
    for c in order:
        if lb[c] > best[0] + 1e-12:
            break
        cost = costs[c, :, : count[c]]
        rows, cols = linear_sum_assignment(cost)
        total = float(cost[rows, cols].sum())
        if total < best[0] - 1e-12 or (abs(total - best[0]) <= 1e-12 and c < best[1]):
            neigh = np.empty(k, dtype=np.intp)
            neigh[rows] = nbr[c, cols]
            best = (total, int(c), neigh)
    return best[1], best[2], best[0]
