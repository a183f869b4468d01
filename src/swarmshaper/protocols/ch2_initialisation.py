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
generous).  Candidates are searched best-first by an exact lower bound
(each neighbour to its nearest map point, from a KD-tree), so the result is
the exact minimiser of (2.9) while most LSAs are skipped.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

__all__ = ["initial_mapping"]


def initial_mapping(
    displacements: np.ndarray,
    D: np.ndarray,
    sensing_range: float,
    tree: cKDTree | None = None,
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
    tree = cKDTree(D) if tree is None else tree
    # lower bound per candidate: each neighbour at its nearest point other than d'
    q = (D[:, None, :] + displacements[None, :, :]).reshape(-1, 2)
    dist, idx = tree.query(q, k=2)
    cand = np.repeat(np.arange(m), k)
    first_is_self = idx[:, 0] == cand
    nearest = np.where(first_is_self, dist[:, 1], dist[:, 0])
    lb = (nearest**2).reshape(m, k).sum(axis=1)
    order = np.lexsort((np.arange(m), lb))
    best = (np.inf, -1, np.empty(0, dtype=np.intp))
    for c in order:
        if lb[c] > best[0] + 1e-12:
            break
        # D_{d'}: the points within max(R, distance to the k-th nearest other point)
        near = np.asarray(tree.query_ball_point(D[c], sensing_range), dtype=np.intp)
        pts = near[near != c]
        if pts.size < k:
            d_c, i_c = tree.query(D[c], k=k + 1)
            radius = float(np.max(d_c))
            near = np.asarray(tree.query_ball_point(D[c], radius + 1e-12), dtype=np.intp)
            pts = near[near != c]
        diff = displacements[:, None, :] - (D[pts][None, :, :] - D[c])
        cost = np.einsum("ijk,ijk->ij", diff, diff)
        rows, cols = linear_sum_assignment(cost)
        total = float(cost[rows, cols].sum())
        if total < best[0] - 1e-12 or (abs(total - best[0]) <= 1e-12 and c < best[1]):
            neigh = np.empty(k, dtype=np.intp)
            neigh[rows] = pts[cols]
            best = (total, int(c), neigh)
    return best[1], best[2], best[0]
