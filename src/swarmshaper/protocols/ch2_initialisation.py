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
generous).  The sets D_{d'} depend only on D, R and the neighbourhood size
k, which every robot knows (the robots store D, Remark 2.3.1), so they are
computed once per k for the whole map (:class:`MapIndex`) and every robot's
Initialisation reads them.

The minimum is found exactly by branch and bound in two stages.

1. *Sliced bounds for every candidate.*  For any unit vector w,
   ``|a - b|^2 >= (w.a - w.b)^2``, and for two orthogonal directions the
   two squares add up to ``|a - b|^2``; so the LSA of d' is at least the
   sum over the two directions of the best one-dimensional matching of the
   projected displacements to the projected points of D_{d'}.  In one
   dimension an optimal matching preserves order: with ``|D_{d'}| = k`` it
   pairs the sorted values (a dot product with the map's sorted
   projections, stored in the index, so all m candidates cost one batched
   matrix-vector product per frame), and with more points the j-th sorted
   displacement meets one of the points ``j .. j + |D_{d'}| - k``.  Two
   frames (at 0 and 45 degrees) are tried and the larger taken.
2. *Exact bounds and LSAs for the survivors.*  The 8 candidates with the
   best sliced bounds are solved for an incumbent; the others that it
   cannot rule out follow in the order of their sliced bounds, in blocks
   growing threefold (each block is cut by the best so far), each block
   getting its cost matrices and the larger of two bounds (the k smallest
   column minima; row minima plus the k smallest row-reduced column
   minima), with an LSA solved while its bound can still beat the best.

The result is that of the full search this replaced (every candidate in the
order of its row/column bound, then index, an LSA each until the bound
exceeds the best; a cost within 1e-12 of the best replaces it only from a
lower index), to the last bit: the candidates whose costs lie below the
first gap wider than that tolerance above the minimum are replayed through
that rule on that search's own cost matrices (every other candidate costs
more than all of them by over the tolerance, so it could neither take nor
keep the choice), so the own point, the neighbours' points and the cost
are the same (tests/test_init_fast.py checks 200 cases).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

__all__ = ["MapIndex", "initial_mapping"]

#: the reference algorithm's tie tolerance on (2.9) costs
_TIE = 1e-12
#: relative slack of the pruning: a candidate is dropped only when a bound beats the
#: best by this much (far above the rounding of any bound or cost)
_SLACK = 1e-9
#: cost values closer than this are "tied or nearly" for the replay of the tie rule
_GAP = 4 * _TIE
#: candidates solved first for an incumbent; then blocks growing by this factor
_FIRST, _GROWTH = 8, 3
#: elements of the largest matrix-vector product BLAS runs on one thread (OpenBLAS)
_GEMV_SIZE = 8192
#: orthonormal frames at 0 and 45 degrees: directions (u, v) in pairs (three frames
#: or four prune a little more but cost as much time and more memory)
_ANGLES = np.deg2rad([0.0, 90.0, 45.0, 135.0])
_DIRS = np.stack([np.cos(_ANGLES), np.sin(_ANGLES)], axis=1)


def _ragged(
    lists: list[list[int]], rows: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """``query_ball_point`` lists as flat ``(row, point)`` pairs, each point's own index
    left out (a point is not its own neighbour); ``rows`` names the lists' rows."""
    sizes = np.fromiter(map(len, lists), dtype=np.intp, count=len(lists))
    pts = np.fromiter(itertools.chain.from_iterable(lists), dtype=np.intp, count=int(sizes.sum()))
    row = np.repeat(np.arange(len(lists)) if rows is None else rows, sizes)
    other = pts != row
    return row[other], pts[other]


@dataclass(frozen=True)
class _Sliced:
    """Sorted projections of every D_{d'} for the sliced bounds (one k)."""

    #: candidates with exactly k points in D_{d'} (square LSAs)
    sq: np.ndarray
    #: ``(frames, chunks, rows, 2k + 1)`` float32: per frame and square candidate
    #: the sorted projections on u, on v, and their total sum of squares, so a
    #: matrix-vector product gives the bound; in chunks of rows small enough that
    #: BLAS keeps each product on one thread (threads only contend on a busy machine)
    sq_mat: np.ndarray
    #: ``(n_sq,)`` each candidate's largest sum of squares (scales the rounding)
    sq_norm: np.ndarray
    #: the other candidates and ``(directions, n_rect, P)`` their sorted
    #: projections, padded with +inf
    rect: np.ndarray
    rect_proj: np.ndarray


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
        self._within_R: tuple[np.ndarray, np.ndarray] | None = None
        self._sets: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._sliced: dict[int, _Sliced] = {}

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
            self._within_R = _ragged(tree.query_ball_point(self.D, self.R, return_sorted=False))
        row, pts = self._within_R
        count = np.bincount(row, minlength=m)
        short = np.flatnonzero(count < k)
        if short.size:
            # R_{d'} grown to the k-th nearest point (and every point at that distance)
            dist, _ = tree.query(self.D[short], k=k + 1)
            radius = np.max(dist.reshape(short.size, -1), axis=1) + 1e-12
            w_row, w_pts = _ragged(
                tree.query_ball_point(self.D[short], radius, return_sorted=False), short
            )
            keep = count[row] >= k
            row = np.concatenate([row[keep], w_row])
            pts = np.concatenate([pts[keep], w_pts])
            count = np.bincount(row, minlength=m)
        # each set in the tree's order: place i of its row at column i
        start = np.zeros(m, dtype=np.intp)
        np.cumsum(count[:-1], out=start[1:])
        order = np.argsort(row, kind="stable")
        row, pts = row[order], pts[order]
        width = int(count.max()) if m else 0
        nbr = np.full((m, width), -1, dtype=np.intp)
        nbr[row, np.arange(row.size) - start[row]] = pts
        rel = self.D[np.maximum(nbr, 0)] - self.D[:, None, :]
        self._sets[k] = (nbr, count, rel)
        return self._sets[k]

    def sliced(self, k: int) -> _Sliced:
        """The sorted projections of every D_{d'} for neighbourhood size k (cached)."""
        if k in self._sliced:
            return self._sliced[k]
        nbr, count, rel = self.sets(k)
        sq = np.flatnonzero(count == k)
        rect = np.flatnonzero(count != k)
        proj = np.einsum("cpx,fx->fcp", rel, _DIRS)
        proj[:, nbr < 0] = np.inf  # padding sorts last
        proj.sort(axis=2)
        u, v = proj[0::2][:, sq, :k], proj[1::2][:, sq, :k]
        norm = np.einsum("fcj,fcj->fc", u, u) + np.einsum("fcj,fcj->fc", v, v)
        mat = np.concatenate([u, v, norm[:, :, None]], axis=2).astype(np.float32)
        rows = max(1, _GEMV_SIZE // mat.shape[2])
        chunks = -(-sq.size // rows)
        padded = np.zeros((mat.shape[0], chunks * rows, mat.shape[2]), dtype=np.float32)
        padded[:, : sq.size] = mat
        self._sliced[k] = _Sliced(
            sq=sq,
            sq_mat=padded.reshape(mat.shape[0], chunks, rows, mat.shape[2]),
            sq_norm=norm.max(axis=0, initial=0.0),
            rect=rect,
            rect_proj=np.ascontiguousarray(proj[:, rect]),
        )
        return self._sliced[k]


def _sliced_bounds(disp: np.ndarray, sl: _Sliced, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Lower bounds on every candidate's LSA from one-dimensional matchings.

    Square candidates get the best of the frames; the others only the
    first frame's (refine them with :func:`_rect_bounds`).  Returned lowered
    by more than their rounding, so that they stay below the exact costs.

    Returns
    -------
    bound, a
        ``(m,)`` the bounds and ``(directions, k)`` the sorted projections of
        the neighbours.
    """
    a = np.sort(_DIRS @ disp.T, axis=1)
    k = a.shape[1]
    bound = np.empty(m)
    if sl.sq.size:
        # sum_j (a_j - b_j)^2 = |a|^2 + |b|^2 - 2 a.b over u and v: one product per frame
        vec = np.concatenate([-2.0 * a[0::2], -2.0 * a[1::2], np.ones((a.shape[0] // 2, 1))], 1)
        size = np.einsum("fj,fj->f", a, a)
        size = size[0::2] + size[1::2]
        prod = np.matmul(sl.sq_mat, vec.astype(np.float32)[:, None, :, None])
        per_frame = prod.reshape(prod.shape[0], -1)[:, : sl.sq.size] + size[:, None]
        # float32 rounding of a (2k + 1)-term product: below (2k + 3) eps |terms| and
        # |terms| <= 2 (|a|^2 + |b|^2); the bound is lowered by four times that
        slack = (8 * (2 * k + 3) * 6e-8) * (float(size.max()) + sl.sq_norm)
        bound[sl.sq] = per_frame.max(axis=0) - slack
    if sl.rect.size:
        bound[sl.rect] = _rect_bounds(a, sl.rect_proj, k, 0)
    return bound, a


def _rect_bounds(a: np.ndarray, proj: np.ndarray, k: int, frame: int) -> np.ndarray:
    """Frame ``frame``'s bound for candidates with more than k points in D_{d'}.

    In one dimension an optimal matching preserves order, so the j-th sorted
    neighbour meets one of the sorted points ``j .. j + P - k``.
    """
    total = 0.0
    for f in (2 * frame, 2 * frame + 1):
        best = None
        for s in range(proj.shape[2] - k + 1):
            gap = a[f] - proj[f, :, s : s + k]
            np.square(gap, out=gap)
            best = gap if best is None else np.minimum(best, gap, out=best)
        total = total + best.sum(axis=1)
    return total


def _reference_costs(
    disp: np.ndarray, rel: np.ndarray, nbr: np.ndarray, cand: np.ndarray, k: int
) -> tuple[np.ndarray, np.ndarray]:
    """The reference algorithm's cost matrices of ``cand`` and its bound on them.

    Returns ``(costs, lb)``: ``(s, k, P)`` mismatches with +inf at the padding,
    and ``max(sum of row minima, sum of the k smallest column minima)``, with
    the reference's operations, so the values are bit for bit its own.
    """
    costs = _mismatch(disp, rel[cand])
    costs[np.broadcast_to((nbr[cand] < 0)[:, None, :], costs.shape)] = np.inf
    lb_rows = costs.min(axis=2).sum(axis=1)
    lb_cols = np.partition(costs.min(axis=1), k - 1, axis=1)[:, :k].sum(axis=1)
    return costs, np.maximum(lb_rows, lb_cols)


def _mismatch(disp: np.ndarray, rel: np.ndarray) -> np.ndarray:
    """(2.9) mismatch ``|disp_j - rel_cp|^2`` of neighbour j at point p, ``(s, k, P)``."""
    diff = disp[None, :, None, :] - rel[:, None, :, :]
    return np.einsum("cjpk,cjpk->cjp", diff, diff)


def _pruning_costs(
    disp: np.ndarray, rel: np.ndarray, count: np.ndarray, cand: np.ndarray, k: int
) -> tuple[np.ndarray, np.ndarray]:
    """Cost matrices of ``cand`` (as wide as their largest set) and a lower bound.

    The entries are the reference's up to the last bit (the reference's einsum may
    fuse a multiply-add where this does not; on x86_64 with numpy 2.4 they are
    equal), at a quarter of the cost.  The bound is the larger of the sum of
    the k smallest column minima and the row-reduced bound (row minima, then
    the k smallest reduced column minima: k distinct columns are used).
    """
    width = int(count[cand].max())
    r = rel[cand, :width]
    costs = disp[None, :, 0, None] - r[:, None, :, 0]
    dy = disp[None, :, 1, None] - r[:, None, :, 1]
    costs *= costs
    dy *= dy
    costs += dy
    short = count[cand] < width
    if short.any():
        pad = np.where(np.arange(width) < count[cand, None], 0.0, np.inf)
        costs += pad[:, None, :]
    row_min = costs.min(axis=2)
    col_min = costs.min(axis=1)
    red_min = (costs - row_min[:, :, None]).min(axis=1)
    if width > k:
        col_min.partition(k - 1, axis=1)
        red_min.partition(k - 1, axis=1)
    lb_cols = col_min[:, :k].sum(axis=1)
    lb_red = row_min.sum(axis=1) + red_min[:, :k].sum(axis=1)
    return costs, np.maximum(lb_cols, lb_red)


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
    disp = np.asarray(displacements, dtype=float)
    sl = index.sliced(k)
    bound, a = _sliced_bounds(disp, sl, m)

    # every candidate whose LSA was solved: (candidate, cost)
    solved: list[tuple[int, float]] = []
    best = np.inf

    def beats(lb: np.ndarray | float) -> np.ndarray | bool:
        return lb <= best + _SLACK * (1.0 + best)

    def solve(cand: np.ndarray, by_bound: bool) -> None:
        """LSAs of ``cand`` (in their bounds' order if ``by_bound``) while they can win."""
        nonlocal best
        costs, lb = _pruning_costs(disp, rel, count, cand, k)
        order = np.argsort(lb, kind="stable").tolist() if by_bound else range(cand.size)
        for i in order:
            if not beats(lb[i]):
                if by_bound:
                    break
                continue
            c = int(cand[i])
            cost = costs[i, :, : count[c]]
            rows, cols = linear_sum_assignment(cost)
            total = float(cost[rows, cols].sum())
            solved.append((c, total))
            best = min(best, total)

    # an incumbent from the best sliced bounds ...
    first = np.argpartition(bound, _FIRST - 1)[:_FIRST] if m > _FIRST else np.arange(m)
    solve(first[np.argsort(bound[first], kind="stable")], by_bound=False)
    # ... then every other candidate it cannot rule out, by the tighter bounds
    bound[first] = np.inf
    live = np.flatnonzero(beats(bound))
    if sl.rect.size and live.size:
        is_rect = count[live] != k
        rect_live = live[is_rect]
        if rect_live.size:
            proj = sl.rect_proj[:, np.searchsorted(sl.rect, rect_live)]
            for frame in range(1, _DIRS.shape[0] // 2):
                bound[rect_live] = np.maximum(bound[rect_live], _rect_bounds(a, proj, k, frame))
            live = live[beats(bound[live])]
    live = live[np.argsort(bound[live], kind="stable")]
    pos, size = 0, _FIRST * _GROWTH
    while pos < live.size:
        # the best so far rules out more of the rest after every block
        block = live[pos : pos + size]
        block = block[beats(bound[block])]
        if block.size == 0:
            break
        solve(block, by_bound=True)
        pos, size = pos + size, size * _GROWTH
    return _replay_ties(solved, best, disp, rel, nbr, count, k)


def _replay_ties(
    solved: list[tuple[int, float]],
    best: float,
    disp: np.ndarray,
    rel: np.ndarray,
    nbr: np.ndarray,
    count: np.ndarray,
    k: int,
) -> tuple[int, np.ndarray, float]:
    """The reference algorithm's choice, from the candidates near the minimum.

    Every candidate not solved costs more than ``best`` by the pruning slack.
    The near ones are those below the first gap wider than ``_GAP`` (plus the
    last-bit differences of the pruning costs) in the solved costs; all others
    cost more than any of them by over the tie tolerance, so they can neither
    take nor keep the reference's choice, and the reference's rule (visit by
    its bound then index, stop once that bound exceeds the best, keep the
    first within the tolerance or the lower index) replayed on the near ones,
    with the reference's own cost matrices, gives its result.  If the solved
    costs leave no such gap below the slack (never seen), every candidate is
    replayed.
    """
    totals = np.array([s[1] for s in solved])
    order = np.argsort(totals, kind="stable")
    t = totals[order]
    gap = _GAP + 2e-15 * (1.0 + abs(best))
    wide = np.flatnonzero(np.diff(t) > gap)
    last = int(wide[0]) if wide.size else t.size - 1
    if t[last] + gap < best + 0.5 * _SLACK * (1.0 + best):
        cand = np.array([solved[i][0] for i in order[: last + 1]], dtype=np.intp)
    else:
        cand = np.arange(count.shape[0])
    costs, lb = _reference_costs(disp, rel, nbr, cand, k)
    pick = (np.inf, -1, np.empty(0, dtype=np.intp))
    for i in np.lexsort((cand, lb)).tolist():
        if lb[i] > pick[0] + _TIE:
            break
        c = int(cand[i])
        cost = costs[i, :, : count[c]]
        rows, cols = linear_sum_assignment(cost)
        total = float(cost[rows, cols].sum())
        if total < pick[0] - _TIE or (abs(total - pick[0]) <= _TIE and c < pick[1]):
            neigh = np.empty(k, dtype=np.intp)
            neigh[rows] = nbr[c, cols]
            pick = (total, c, neigh)
    return pick[1], pick[2], pick[0]
