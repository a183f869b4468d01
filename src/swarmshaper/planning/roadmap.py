"""A precomputed tangent graph for repeated queries among the same discs (Section 6.4).

:func:`~swarmshaper.planning.api.plan` builds the tangent graph lazily for one
query: A* generates a circle's segments when it first expands a node on it.  On
large scenes that is still most of the cost (at 5,000 random discs A* with the
Euclidean heuristic expands about 40% of the circles, each costing a few
milliseconds of array work).  :class:`Roadmap` pays for the whole graph once --
every free segment between two circles and every arc edge -- and then answers
each query with only its start and goal tangents plus one Dijkstra run in
compiled code (:func:`scipy.sparse.csgraph.dijkstra`).

The graph is the same one the lazy search explores: the per-circle segments come
from the same generator (``_CircleEdges`` in
:mod:`~swarmshaper.planning.tangent_graph`), usable arcs are the uncovered arcs
cut at touching points (the walls of :mod:`~swarmshaper.planning.api`), and arc
edges join consecutive tangent points of one usable arc, wrapping around a
fully usable circle.  Two differences, neither changing the shortest length:

* no convex-hull replacement of conglomerates: it depends on where start and
  goal lie, and ``plan(prune=False)`` shows it never changes the length; covered
  discs are still filtered (Section 6.2), which does not depend on the query;
* the tolerances (touching, checker slack) scale with the discs' coordinates
  alone, not with start and goal as well, so scenes whose discs come within
  about ``1e-9`` times that scale of touching may be judged differently.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from swarmshaper.errors import InputError
from swarmshaper.limits import MAX_PATH_SAMPLES
from swarmshaper.planning.api import PlanResult, validate_point, validate_scene
from swarmshaper.planning.clusters import _winding, boundary_loops, connected_components
from swarmshaper.planning.discs import (
    TWO_PI,
    _complement,
    _intersect,
    _merge,
    _split,
    filter_discs,
    neighbour_lists,
    touching_pairs,
    uncovered_arcs_all,
)
from swarmshaper.planning.path import Arc, Path, Segment
from swarmshaper.planning.tangent_graph import (
    SearchStats,
    _CircleEdges,
    append_step,
    point_tangents,
)

__all__ = ["Roadmap"]

_TINY = 1e-300  # floor on edge weights: csgraph must see zero-length edges as edges


def _arc_edges(
    idx: np.ndarray,
    circ: np.ndarray,
    arcid: np.ndarray,
    theta: np.ndarray,
    arc_off: np.ndarray,
    arc_lo: np.ndarray,
    arc_full: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Arc edges between consecutive nodes of each usable arc (both directions).

    Parameters
    ----------
    idx, circ, arcid, theta
        Per node: its index, circle, usable-arc id on that circle and polar angle.
    arc_off, arc_lo, arc_full
        Global arc numbering (``arc_off[k] + arcid``), each arc's start angle and
        whether it is the full circle.

    Returns
    -------
    u, v, sweep, circle
        Directed edges ``u -> v`` with signed sweep (rad; positive counter-clockwise)
        and the circle carrying them, as the lazy search's ``arc_next`` /
        ``arc_prev`` define them.
    """
    if len(idx) == 0:
        return idx, idx, np.zeros(0), idx
    g = arc_off[circ] + arcid
    t = np.where(theta < arc_lo[g] - 1e-9, theta + TWO_PI, theta)
    order = np.lexsort((idx, t, g))
    g, t, idx, c = g[order], t[order], idx[order], circ[order]
    same = g[1:] == g[:-1]
    u0, u1 = idx[:-1][same], idx[1:][same]
    dt = (t[1:] - t[:-1])[same]
    cc = c[:-1][same]
    first = np.flatnonzero(np.r_[True, ~same])
    last = np.r_[first[1:] - 1, len(g) - 1]
    wrap = (last > first) & arc_full[g[first]]
    u0 = np.concatenate([u0, idx[last[wrap]]])
    u1 = np.concatenate([u1, idx[first[wrap]]])
    dt = np.concatenate([dt, t[first[wrap]] + TWO_PI - t[last[wrap]]])
    cc = np.concatenate([cc, c[first[wrap]]])
    return (
        np.concatenate([u0, u1]),
        np.concatenate([u1, u0]),
        np.concatenate([dt, -dt]),
        np.concatenate([cc, cc]),
    )


def _dedupe(
    u: np.ndarray, v: np.ndarray, w: np.ndarray, *extra: np.ndarray
) -> tuple[np.ndarray, ...]:
    """Keep the lightest of parallel edges ``u -> v`` (a sparse matrix would add them)."""
    if len(u) == 0:
        return (u, v, w, *extra)
    order = np.lexsort((w, v, u))
    us, vs = u[order], v[order]
    keep = np.r_[True, (us[1:] != us[:-1]) | (vs[1:] != vs[:-1])]
    return tuple(a[order][keep] for a in (u, v, w, *extra))


class Roadmap:
    """The full tangent graph of one set of discs, for many start-goal queries.

    Parameters
    ----------
    discs
        ``(n, 3)`` obstacle discs ``[x, y, r]``.
    robot_radius
        Clearance: every disc is inflated by this radius (m).
    spacing
        Sample spacing (m) of the returned paths' polylines.
    progress
        Called as ``progress(circles_done, circles_total)`` while the graph is built.

    Raises
    ------
    InputError
        Bad discs or robot radius (as :func:`~swarmshaper.planning.api.plan`).

    Attributes
    ----------
    build_time_s
        Wall-clock time (s) spent building the graph.
    n_nodes, n_edges
        Tangent points and directed edges of the query-independent graph.
    """

    def __init__(
        self,
        discs: object,
        *,
        robot_radius: float = 0.0,
        spacing: float = 0.05,
        progress: Callable[[int, int], None] | None = None,
    ) -> None:
        t0 = time.perf_counter()
        d_in, rr = validate_scene(discs, robot_radius, spacing)
        self.robot_radius = rr
        self.spacing = float(spacing)
        d_all = d_in.copy()
        d_all[:, 2] += rr
        self._d_all = d_all
        scale = float(np.max(np.abs(d_all))) + 1.0 if len(d_all) else 1.0
        tol = 1e-9 * scale
        self._tol = tol

        # the query-independent part of plan()'s pipeline (see api.py)
        fr = filter_discs(d_all)
        self.kept, self.removed = fr.kept, fr.removed
        d = d_all[self.kept]
        comps = connected_components(d, tol=tol)
        nbrs = neighbour_lists(d)
        usable = uncovered_arcs_all(d, nbrs)
        self.clusters = tuple(tuple(int(self.kept[v]) for v in comp) for comp in comps)
        self._label = np.empty(len(d), dtype=int)
        for c, comp in enumerate(comps):
            self._label[comp] = c
        self._d = d
        # the loops of the union's boundary, for the per-query separation test
        self._loops = boundary_loops(d, usable, tol=1e3 * tol) if len(d) else None
        tpairs, tpoints = touching_pairs(d, tol)
        for (i, j), pt in zip(tpairs, tpoints, strict=True):
            for k in (i, j):
                v = pt - d[k, :2]
                cut = _split(np.array([np.arctan2(v[1], v[0])]), np.array([1e-9]))
                usable[k] = _intersect(usable[k], _complement(_merge(cut, tol=0.0), tol=0.0))
        walls = np.column_stack([tpoints, np.full(len(tpoints), 10.0 * tol)])
        m = len(d)
        self._node_discs = np.arange(m)
        self._edges = _CircleEdges(np.concatenate([d, walls]), self._node_discs, usable, scale)
        nd = self._edges.nd
        arcs = self._edges.look.arcs
        counts = np.array([len(a) for a in arcs], dtype=int)
        self._arc_off = np.r_[0, np.cumsum(counts)[:-1]].astype(int) if m else np.zeros(0, int)
        self._arc_lo = np.array([a for lst in arcs for a, _, _ in lst], dtype=float)
        self._arc_full = np.array([f for lst in arcs for _, _, f in lst], dtype=bool)

        # every circle's segments to the circles after it: each pair once
        k1, k2, t1, a1, t2, a2, p, q = self._edges.all_segments(progress=progress)
        s = len(k1)
        # node 2e on circle k1[e], node 2e + 1 on circle k2[e]
        self._xy = np.empty((2 * s, 2))
        self._xy[0::2], self._xy[1::2] = p, q
        self._circ = np.empty(2 * s, dtype=int)
        self._circ[0::2], self._circ[1::2] = k1, k2
        self._theta = np.empty(2 * s)
        self._theta[0::2], self._theta[1::2] = t1, t2
        self._arcid = np.empty(2 * s, dtype=int)
        self._arcid[0::2], self._arcid[1::2] = a1, a2
        ln = np.hypot(*(q - p).T)
        ev = np.arange(0, 2 * s, 2)
        su = np.concatenate([ev, ev + 1])
        sv = np.concatenate([ev + 1, ev])
        sw = np.concatenate([ln, ln])
        au, av, asw, ac = _arc_edges(
            np.arange(2 * s),
            self._circ,
            self._arcid,
            self._theta,
            self._arc_off,
            self._arc_lo,
            self._arc_full,
        )
        u = np.concatenate([su, au])
        v = np.concatenate([sv, av])
        w = np.concatenate([sw, nd[ac, 2] * np.abs(asw)])
        sweep = np.concatenate([np.zeros(len(su)), asw])
        circle = np.concatenate([np.full(len(su), -1), ac])  # -1: a segment
        self._u, self._v, self._w, self._sweep, self._ecirc = _dedupe(u, v, w, sweep, circle)
        order = np.argsort(self._circ, kind="stable")
        self._by_circle = order
        self._circle_ptr = np.searchsorted(self._circ[order], np.arange(m + 1))
        self.n_nodes = 2 * s
        self.n_edges = len(self._u)
        self.n_segment_tests = self._edges.checker.n_tests
        self.build_time_s = time.perf_counter() - t0

    def _separating(self, start: np.ndarray, goal: np.ndarray) -> int | None:
        """The conglomerate whose boundary separates start from goal, if any.

        The tail of :func:`~swarmshaper.planning.clusters.separating_component`,
        on the loops computed once at build time.
        """
        if self._loops is None:
            return None
        rows, group, closed = self._loops
        if len(rows) == 0:
            return None
        wp = _winding(self._d, rows, group, start)
        wq = _winding(self._d, rows, group, goal)
        integral = (np.abs(wp - np.round(wp)) < 1e-6) & (np.abs(wq - np.round(wq)) < 1e-6)
        sep = np.flatnonzero(closed & integral & (np.round(wp) != np.round(wq)))
        if len(sep) == 0:
            return None
        first_arc = int(np.flatnonzero(group == sep[0])[0])
        return int(self._label[int(rows[first_arc, 0])])

    def _tangents(self, p: np.ndarray, to_point: bool) -> tuple[np.ndarray, ...]:
        """Free tangent segments between point ``p`` and every circle.

        ``to_point`` orients the test as the lazy search does: circle to goal
        (True) or start to circle (False).
        """
        nd, look, checker = self._edges.nd, self._edges.look, self._edges.checker
        t = point_tangents(p, nd).ravel()
        kk = np.repeat(np.arange(len(nd)), 2)
        a = look.lookup(kk, t)
        ok = a >= 0
        t, a, kk = t[ok], a[ok], kk[ok]
        x = nd[kk, :2] + nd[kk, 2:3] * np.column_stack([np.cos(t), np.sin(t)])
        pp = np.tile(p, (len(t), 1))
        none = np.full(len(t), -1)
        if to_point:
            free = checker.free(x, pp, self._node_discs[kk], none)
        else:
            free = checker.free(pp, x, none, self._node_discs[kk])
        return kk[free], t[free], a[free], x[free]

    def plan(self, start: object, goal: object) -> PlanResult:
        """Globally shortest path from ``start`` to ``goal`` (same length as ``plan()``).

        Raises
        ------
        InputError
            Bad points, or start / goal inside (or on) an inflated obstacle.
        """
        t0 = time.perf_counter()
        start_a = validate_point(start, "start")
        goal_a = validate_point(goal, "goal")
        d_all, tol = self._d_all, self._tol
        for name, pt in (("start", start_a), ("goal", goal_a)):
            if len(d_all):
                gap = np.hypot(*(d_all[:, :2] - pt).T) - d_all[:, 2]
                k = int(np.argmin(gap))
                if gap[k] <= tol:
                    extra = " (inflated by the robot radius)" if self.robot_radius > 0 else ""
                    raise InputError(name, f"lies inside obstacle {k}{extra}")
        tests0 = self._edges.checker.n_tests

        def result(path: Path | None, stats: SearchStats, wall: int | None) -> PlanResult:
            return PlanResult(
                path=path,
                reachable=path is not None,
                length=path.length if path is not None else float("inf"),
                kept=self.kept,
                removed=self.removed,
                clusters=self.clusters,
                pruned_clusters=(),
                n_segments=path.n_segments if path is not None else 0,
                n_arcs=path.n_arcs if path is not None else 0,
                plan_time_s=time.perf_counter() - t0,
                stats=stats,
                enclosing_cluster=wall,
            )

        wall = self._separating(start_a, goal_a)
        if wall is not None:
            return result(None, SearchStats(2, 0, 0, 0), wall)

        nd, checker = self._edges.nd, self._edges.checker
        s_k, s_t, s_a, s_x = self._tangents(start_a, to_point=False)
        g_k, g_t, g_a, g_x = self._tangents(goal_a, to_point=True)
        base = self.n_nodes
        i_start, i_goal = base, base + 1
        s_idx = base + 2 + np.arange(len(s_k))
        g_idx = base + 2 + len(s_k) + np.arange(len(g_k))
        n_all = base + 2 + len(s_k) + len(g_k)
        xy = np.concatenate([self._xy, start_a[None], goal_a[None], s_x, g_x])
        circ = np.concatenate([self._circ, [-1, -1], s_k, g_k])
        theta = np.concatenate([self._theta, [0.0, 0.0], s_t, g_t])

        # arcs of circles that gained a start or goal tangent point are rebuilt
        touched = np.unique(np.concatenate([s_k, g_k]))
        hit = np.zeros(len(nd), dtype=bool)
        hit[touched] = True
        keep = (self._ecirc < 0) | ~hit[np.maximum(self._ecirc, 0)]
        lo, hi = self._circle_ptr[touched], self._circle_ptr[touched + 1]
        old = (
            np.concatenate([self._by_circle[a:b] for a, b in zip(lo, hi, strict=True)])
            if len(touched)
            else np.zeros(0, dtype=int)
        )
        n_idx = np.concatenate([old, s_idx, g_idx])
        au, av, asw, ac = _arc_edges(
            n_idx,
            circ[n_idx],
            np.concatenate([self._arcid[old], s_a, g_a]),
            theta[n_idx],
            self._arc_off,
            self._arc_lo,
            self._arc_full,
        )
        ls = np.hypot(*(s_x - start_a).T)
        lg = np.hypot(*(goal_a - g_x).T)
        qu = [np.full(len(s_idx), i_start), g_idx, au]
        qv = [s_idx, np.full(len(g_idx), i_goal), av]
        qw = [ls, lg, nd[ac, 2] * np.abs(asw)]
        qs = [np.zeros(len(s_idx) + len(g_idx)), asw]
        qc = [np.full(len(s_idx) + len(g_idx), -1), ac]  # -1: a segment
        direct = checker.free(start_a[None], goal_a[None], np.array([-1]), np.array([-1]))[0]
        if direct:
            qu.append(np.array([i_start]))
            qv.append(np.array([i_goal]))
            qw.append(np.array([float(np.hypot(*(goal_a - start_a)))]))
            qs.append(np.zeros(1))
            qc.append(np.array([-1]))
        eu, ev, ew, esw, ec = _dedupe(
            np.concatenate(qu),
            np.concatenate(qv),
            np.concatenate(qw),
            np.concatenate(qs),
            np.concatenate(qc),
        )
        eu = np.concatenate([self._u[keep], eu])
        ev = np.concatenate([self._v[keep], ev])
        ew = np.concatenate([self._w[keep], ew])
        esw = np.concatenate([self._sweep[keep], esw])
        ec = np.concatenate([self._ecirc[keep], ec])
        graph = csr_matrix((np.maximum(ew, _TINY), (eu, ev)), shape=(n_all, n_all))
        dist, pred = dijkstra(graph, directed=True, indices=i_start, return_predecessors=True)
        stats = SearchStats(
            n_nodes=n_all,
            n_expanded=int(np.count_nonzero(np.isfinite(dist))),
            n_circles=len(nd),
            n_segment_tests=self._edges.checker.n_tests - tests0,
        )
        if not np.isfinite(dist[i_goal]):
            return result(None, stats, None)
        chain = [i_goal]
        while chain[-1] != i_start:
            chain.append(int(pred[chain[-1]]))
        chain.reverse()
        # the edge of each step (the lightest u -> v: what Dijkstra relaxed)
        key = eu.astype(np.int64) * n_all + ev
        order = np.lexsort((ew, key))
        ks = key[order]
        cu, cv = np.array(chain[:-1]), np.array(chain[1:])
        pos = order[np.searchsorted(ks, cu.astype(np.int64) * n_all + cv, side="left")]
        pieces: list[Segment | Arc] = []
        for u, v, e in zip(cu.tolist(), cv.tolist(), pos.tolist(), strict=True):
            sweep, k = float(esw[e]), int(ec[e])
            arc = None if k < 0 else (nd[k, :2].copy(), float(nd[k, 2]), float(theta[u]), sweep)
            append_step(pieces, xy[u].copy(), xy[v].copy(), arc)
        path = Path(tuple(pieces), start_a, goal_a, spacing=self.spacing)
        if path.length > MAX_PATH_SAMPLES * self.spacing:
            path = Path(path.pieces, path.start, path.goal, spacing=path.length / MAX_PATH_SAMPLES)
        return result(path, stats, None)
