"""The sparse assignment solver of the centralised reference's sparse path.

:func:`solve_candidates` assigns n robots to m >= n formation points when each
robot may only take a few candidate points (a sparse bipartite graph),
warm-started by the previous round of
:func:`~swarmshaper.protocols.reference.centralised_reference`'s alternation.

A forward auction (Bertsekas, "The
auction algorithm for assignment and other network flow problems",
Interfaces 20(4), 1990; Jacobi bidding, epsilon-scaling down to
``2e-5`` of the candidate cost range, vectorised over all bidders),
warm-started from the previous round's prices and assignment, assigns
all but the last 1 % of the robots; those rows are the slow part of an
auction (long bidding wars one step per round).  They are finished by
shortest augmenting paths on the reduced costs (Jonker-Volgenant's
primal-dual step) computed with :func:`scipy.sparse.csgraph.dijkstra`.
For ``m <= 2000`` the finish is instead the exact sparse solver
:func:`scipy.sparse.csgraph.min_weight_full_bipartite_matching` (LAPJVsp)
on the whole candidate graph, warm-started by the auction prices when
``n == m``, so that every round is an exact assignment on its candidates.
LAPJVsp is not used above that size because its augmentation scans all
``m`` columns at every Dijkstra step: measured at ``n = m = 10,000`` a
single call took 15 to 150 s even for starts within a few metres of
the formation, and minutes for spread-out starts at ``n = 1000``
without prices.  Zero weights are shifted by a small positive constant
before they enter a sparse matrix, since sparse formats may drop
explicit zeros.

Why not one SciPy call.  Measured (issue 18; the reference's sparse path,
``method="sparse"``, on the ``benchmarks/bench_reference.py`` cases and the
sparse cases of ``tests/test_reference.py``, wall time of a whole
``centralised_reference`` call, this solver first), with each round's
candidate assignment replaced by

* :func:`scipy.sparse.csgraph.min_weight_full_bipartite_matching` on the
  candidate graph, cold (no auction, no prices): the same totals and the
  same assignments wherever it finished, but it stalls on spread-out
  starts: n = 300 0.18 s against 2.5 s, n = 400 0.24 s against more than
  560 s (stopped), n = 1000 1.9 s against more than 600 s (stopped);
* :func:`scipy.optimize.linear_sum_assignment` on the dense n x m matrix
  with ``inf`` outside the candidates: the same results up to n = 1000
  (spread n = 1000: 1.9 s against 6.2 s), then at n = 3000 (spread) 5.2 s
  against 259 s and a different, longer, reference (189,425.16 m against
  189,422.02 m: the alternation took another path); its n x m matrix would
  need 800 MB at n = 10,000.

Both fail "the same results at comparable speed", so the auction stays; it
is what supplies the prices that make LAPJVsp fast where LAPJVsp is used.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.sparse import csr_array
from scipy.sparse.csgraph import dijkstra, min_weight_full_bipartite_matching

__all__ = ["solve_candidates"]

_EPS_FINAL = 2e-5  # final auction epsilon, relative to the candidate cost range
_EPS_WARM = 1e-3  # smallest starting epsilon of a warm-started auction, relative
_THETA = 8.0  # epsilon reduction per auction phase
_AUCTION_LEFT = 0.01  # fraction of rows the auction leaves to the exact finish
_LAPJVSP_MAX = 2000  # finish by LAPJVsp up to this many formation points


def solve_candidates(
    cand: np.ndarray,
    cost: np.ndarray,
    m: int,
    p: np.ndarray,
    a: np.ndarray,
    eps: float | None,
) -> tuple[np.ndarray, np.ndarray]:
    """Minimum-cost injective assignment of the rows on their candidate columns.

    Parameters
    ----------
    cand, cost
        Shape (N, W): each row's candidate columns, sorted and without
        repeats, and their costs (``inf`` marks a padding slot); the graph
        must hold a full matching of the rows.
    m
        Number of columns, ``>= N``.
    p, a
        Warm start: prices (m,) and assignment (N,), ``-1`` = free.
    eps
        First auction epsilon (absolute), or None for a cold start.

    Returns
    -------
    tuple
        ``(assignment, prices)``: column of each row, and the prices that
        warm-start the next call.
    """
    n = len(cand)
    finite = cost[np.isfinite(cost)]
    lo, hi = float(finite.min()), float(finite.max())
    scale = hi - lo if hi > lo else max(hi, 1.0)
    eps_final = scale * _EPS_FINAL
    eps = scale / 4 if eps is None else min(max(eps, scale * _EPS_WARM), scale / 4)
    left = max(10, int(_AUCTION_LEFT * n))
    a, p, dummy = _auction(cand, cost, m, p, a, eps, eps_final, left=left, big=2 * scale)
    if m <= _LAPJVSP_MAX:
        return _lapjvsp(cand, cost, m, p, scale), p
    return _augment(cand, cost, m, p, a, dummy, scale)


def _auction(
    cand: np.ndarray,
    cost: np.ndarray,
    m: int,
    p: np.ndarray,
    a: np.ndarray,
    eps: float,
    eps_final: float,
    *,
    left: int,
    big: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Forward auction with epsilon-scaling on candidate lists (Bertsekas 1990).

    Minimises ``sum_i cost[i, t_i]`` with ``a_i = cand[i, t_i]`` injective.
    Rows are robots; ``m - N`` implicit dummy rows of cost 0 for every
    column take the points nobody uses.  All free rows bid at once (Jacobi)
    for their best column at ``price + (second best - best) + eps``; the
    highest bid wins.  Each phase first frees the rows that violate
    eps-complementary slackness, then bids until at most ``left`` rows are
    free; then ``eps`` shrinks by ``_THETA`` down to ``eps_final``.

    Parameters
    ----------
    cand, cost
        Shape (N, W): candidate columns of each row and their costs
        (``inf`` marks a padding slot).
    m
        Number of columns, ``>= N``.
    p, a
        Warm start: prices (m,) and assignment (N,), ``-1`` = free.
    eps, eps_final
        First and last epsilon.
    left
        Rows left free for the caller's finishing step.
    big
        Stands in for a missing second-best value.

    Returns
    -------
    tuple
        ``(a, p, dummy)``; ``a`` may still hold up to ``left`` free rows
        (more if the round cap was hit); ``dummy`` (m,) marks the columns
        held by dummy rows, all of them when the auction stops.
    """
    n_rows = len(cand)
    n_dummy = m - n_rows
    p = p - p.min()  # only differences matter; keeps the prices small
    a = a.copy()
    owner = np.full(m, -1, dtype=np.intp)
    held = np.flatnonzero(a >= 0)
    owner[a[held]] = held
    dummy = np.zeros(m, dtype=bool)  # columns held by a dummy row
    rounds, max_rounds = 0, 20_000 + 2 * n_rows  # a safety net: the finish copes with any rest
    eps = max(eps, eps_final)
    while True:
        val = cost + p[cand]
        best = val.min(axis=1)
        held = np.flatnonzero(a >= 0)
        mine = np.where(cand[held] == a[held, None], val[held], np.inf).min(axis=1)
        bad = held[mine > best[held] + eps]
        owner[a[bad]] = -1
        a[bad] = -1
        if n_dummy:
            dummy &= p <= p.min() + eps
        free_dummies = n_dummy - int(dummy.sum())
        while rounds < max_rounds:
            free = np.flatnonzero(a < 0)
            if len(free) <= left and free_dummies == 0:
                break
            rounds += 1
            if len(free):
                vals = cost[free] + p[cand[free]]
                r = np.arange(len(free))
                j = np.argmin(vals, axis=1)
                v1 = vals[r, j]
                vals[r, j] = np.inf
                v2 = vals.min(axis=1)
                v2 = np.where(np.isfinite(v2), v2, v1 + big)
                col = cand[free, j]
                bid = p[col] + (v2 - v1) + eps
                order = np.lexsort(
                    (-bid, col)
                )  # highest bid per column first, ties to the lower row
                col_sorted = col[order]
                win = order[np.r_[True, col_sorted[1:] != col_sorted[:-1]]]
                wcol, wrow = col[win], free[win]
                lost = owner[wcol]
                a[lost[lost >= 0]] = -1
                free_dummies += int(dummy[wcol].sum())
                dummy[wcol] = False
                owner[wcol] = wrow
                a[wrow] = wcol
                p[wcol] = bid[win]
            if free_dummies:
                # identical dummies: the k cheapest open columns, each at the (k+1)-th price + eps
                open_cols = np.flatnonzero(~dummy)
                part = np.argpartition(p[open_cols], free_dummies)
                take = open_cols[part[:free_dummies]]
                price = p[open_cols[part[free_dummies]]] + eps
                lost = owner[take]
                a[lost[lost >= 0]] = -1
                owner[take] = -1
                dummy[take] = True
                p[take] = price
                free_dummies = 0
        if eps <= eps_final or rounds >= max_rounds:
            return a, p, dummy
        eps = max(eps / _THETA, eps_final)


def _augment(
    cand: np.ndarray,
    cost: np.ndarray,
    m: int,
    p: np.ndarray,
    a: np.ndarray,
    dummy: np.ndarray,
    scale: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Assign the free rows by shortest augmenting paths on the reduced costs.

    The primal-dual step of the Hungarian / Jonker-Volgenant methods: with
    reduced costs ``cost + p - u`` (``u`` making matched edges tight),
    Dijkstra (:func:`scipy.sparse.csgraph.dijkstra`, from all free rows at
    once) finds shortest alternating paths to unheld columns; prices rise by
    the usual ``max(0, d* - d)`` and vertex-disjoint paths, nearest first,
    are augmented together.  Dummy rows (``dummy`` marks their columns) are
    pooled into one node that may leave its column for any other at the
    price difference, so that the set of unused points can move as well.
    The auction leaves reduced costs only eps-feasible, so the few slightly
    negative ones are clamped to 0: the result is optimal up to that eps.
    """
    n_rows, width = cand.shape
    a, p, dummy = a.copy(), p.copy(), dummy.copy()
    ok = np.isfinite(cost)
    er = np.repeat(np.arange(n_rows), width)[ok.ravel()]
    ec, ew = cand[ok], cost[ok]
    pool = n_rows + m  # the dummy rows, as one node
    n_nodes = pool + 1
    # nodes: rows 0..N-1 with their candidate arcs, columns with one arc (to the row holding
    # them, or to the pool), then the pool with an arc to every column
    indptr = np.concatenate(
        [np.searchsorted(er, np.arange(n_rows)), len(er) + np.arange(m + 1), [len(er) + 2 * m]]
    )
    owner = np.full(m, -1, dtype=np.intp)
    held = np.flatnonzero(a >= 0)
    owner[a[held]] = held
    tiny = scale * 1e-12  # positive arc weights: sparse formats may drop explicit zeros
    limit = scale * 1e-3
    cols = np.arange(m)
    while True:
        free = np.flatnonzero(a < 0)
        if len(free) == 0:
            return a, p
        val = ew + p[ec]
        u = np.minimum.reduceat(val, indptr[:n_rows])
        matched = ec == a[er]
        u[er[matched]] = val[matched]
        w = np.maximum(val - u[er], 0.0) + tiny
        heads = np.where(owner >= 0, owner, np.where(dummy, pool, cols + n_rows))
        data = np.concatenate([w, np.full(m, tiny), p - p.min() + tiny])
        graph = csr_array(
            (data, np.concatenate([ec + n_rows, heads, cols + n_rows]), indptr),
            shape=(n_nodes, n_nodes),
        )
        dist, pred, _ = dijkstra(
            graph, indices=free, return_predecessors=True, min_only=True, limit=limit
        )
        dc = dist[n_rows:pool]
        ends = np.flatnonzero((owner < 0) & ~dummy & np.isfinite(dc))
        if len(ends) == 0:
            if not math.isfinite(limit):  # pragma: no cover - the candidates hold a full matching
                raise RuntimeError("no augmenting path in the candidate graph")
            limit = limit * 4 if limit < 10 * scale else math.inf
            continue
        ends = ends[np.argsort(dc[ends], kind="stable")]
        used = np.zeros(n_nodes, dtype=bool)
        paths: list[list[int]] = []
        dstar = 0.0
        for j in ends:
            path = [int(j) + n_rows]  # alternating column, row, column, ... back to a free row
            seen = {path[0]}
            valid = True
            while valid:
                r = int(pred[path[-1]])
                # a node met twice (or no predecessor) is no augmenting path: skip it
                valid = r >= 0 and not used[r] and r not in seen
                if not valid:
                    break
                path.append(r)
                seen.add(r)
                if r == pool:
                    nxt = int(pred[pool])  # the column the dummy leaves
                else:
                    if a[r] < 0:
                        break  # a free row: the start of this path
                    nxt = int(a[r]) + n_rows
                valid = nxt >= 0 and not used[nxt] and nxt not in seen
                path.append(nxt)
                seen.add(nxt)
            if not valid:
                continue  # shares a node with a path taken in this pass
            used[path] = True
            paths.append(path)
            dstar = max(dstar, float(dc[j]))
            if len(paths) == len(free):
                break
        if not paths:
            # no usable path in the shortest-path forest (it can only happen through the
            # pooled dummy node): finish exactly on the candidate graph instead
            return _lapjvsp(cand, cost, m, p, scale), p
        reached = dc < dstar
        p[reached] += dstar - dc[reached]
        for path in paths:
            for t in range(0, len(path) - 1, 2):
                col, r = path[t] - n_rows, path[t + 1]
                if r == pool:  # the dummy moves here from the next column of the path
                    dummy[col] = True
                    dummy[path[t + 2] - n_rows] = False
                else:
                    a[r] = col
                    owner[col] = r


def _lapjvsp(cand: np.ndarray, cost: np.ndarray, m: int, p: np.ndarray, scale: float) -> np.ndarray:
    """Exact assignment on the candidate graph by LAPJVsp, warm-started by prices when square."""
    n_rows, width = cand.shape
    ok = np.isfinite(cost)
    if n_rows == m:
        # prices shift the objective by a constant only when every column is used; one spare
        # column makes LAPJVsp skip its square-case start, which stalled for minutes here
        val, shape = cost + p[cand], (n_rows, m + 1)
    else:
        val, shape = cost, (n_rows, m)
    val = val - np.where(ok, val, np.inf).min(axis=1, keepdims=True)
    rows = np.repeat(np.arange(n_rows), width)[ok.ravel()]
    graph = csr_array((val[ok] + scale * 1e-9, (rows, cand[ok])), shape=shape)
    return min_weight_full_bipartite_matching(graph)[1].astype(np.intp)
