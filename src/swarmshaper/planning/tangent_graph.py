"""Shortest paths among disc obstacles on the tangent (visibility) graph (Section 6.4).

The shortest path from a start to a goal that avoids the interior of a union of
discs consists of straight segments tangent to the circles (or ending at start or
goal) and arcs along the exposed part of the circles.  The graph searched here
has one node per end point of a free tangent segment:

* segments: the outer and inner common tangents of every pair of discs, and the
  tangents from start and goal to every disc, kept when both tangent points lie
  on usable arcs and no disc interior is crossed;
* arcs: between consecutive nodes of one circle when both lie on the same usable
  arc (an arc of the circle that no other disc covers).

These are the thesis's three kinds of path: point to cluster (Figure 6.10: of
the tangents from a point only those touching the contour are eligible), cluster
to cluster (Figure 6.11: a path that leaves both contours on one side is an outer
common tangent, one that divides them an inner tangent) and within a cluster
(Figure 6.12: along the contour between two of its points).  The thesis's
dynamic programming over them is the shortest-path search below.

The graph is never built in full.  A* (Euclidean heuristic, which is consistent)
creates a circle's segments only when the first node on that circle is taken
from the queue; at that moment all segments touching the circle exist, so its
arc edges are complete.  The search is exact: it returns the same path as a
search of the full graph.

Segment-versus-disc tests use a uniform grid: every disc is registered in the
grid cells its (slightly enlarged) bounding box meets, and a segment is tested
exactly against the discs registered in the cells of its sample points.  Sample
points are taken in growing batches from the segment's start, so segments that
are blocked near their start (the usual case in clutter) are dropped early.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from swarmshaper.planning.discs import TWO_PI, _complement, _intersect, _merge
from swarmshaper.planning.path import Arc, Path, Segment

__all__ = [
    "SearchStats",
    "SegmentChecker",
    "bitangents",
    "point_tangents",
    "shortest_path",
]


def bitangents(d1: np.ndarray, d2: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Common tangents between one disc and many discs.

    Parameters
    ----------
    d1
        ``[x, y, r]``.
    d2
        ``(m, 3)`` discs.

    Returns
    -------
    theta1, theta2
        ``(m, 4)`` polar angles of the tangent points on circle 1 and on each
        circle 2 (columns: outer left, outer right, inner left, inner right); NaN
        where a tangent does not exist (outer: nested discs; inner: overlapping
        discs).
    kind
        ``(4,)`` +1 for outer, -1 for inner columns.
    """
    d2 = np.atleast_2d(d2)
    v = d2[:, :2] - d1[:2]
    d = np.hypot(v[:, 0], v[:, 1])
    beta = np.arctan2(v[:, 1], v[:, 0])
    th1 = np.full((len(d2), 4), np.nan)
    th2 = np.full((len(d2), 4), np.nan)
    kind = np.array([1, 1, -1, -1])
    with np.errstate(divide="ignore", invalid="ignore"):
        for s, cols in ((1.0, (0, 1)), (-1.0, (2, 3))):
            # unit normal n with n . (c2 - c1) = r1 - s r2; tangent points c1 + r1 n
            # and c2 + s r2 n
            cosg = (d1[2] - s * d2[:, 2]) / d
            ok = (d > 0) & (np.abs(cosg) <= 1.0)
            g = np.arccos(np.clip(cosg, -1.0, 1.0))
            for sign, col in zip((1.0, -1.0), cols, strict=True):
                a = beta + sign * g
                th1[:, col] = np.where(ok, np.mod(a, TWO_PI), np.nan)
                shift = 0.0 if s > 0 else np.pi
                th2[:, col] = np.where(ok, np.mod(a + shift, TWO_PI), np.nan)
    return th1, th2, kind


def point_tangents(p: np.ndarray, discs: np.ndarray) -> np.ndarray:
    """Polar angles ``(m, 2)`` of the tangent points from point ``p`` to each disc.

    NaN where ``p`` is inside or on the disc.
    """
    v = p - discs[:, :2]
    d = np.hypot(v[:, 0], v[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        g = np.arccos(discs[:, 2] / d)  # (p - c) . n = r
    ok = d > discs[:, 2]
    base = np.arctan2(v[:, 1], v[:, 0])
    out = np.column_stack([base + g, base - g])
    return np.where(ok[:, None], np.mod(out, TWO_PI), np.nan)


class SegmentChecker:
    """Exact test of many segments against the interiors of many discs.

    Parameters
    ----------
    discs
        ``(n, 3)`` obstacle discs.
    eps
        A segment is blocked by disc ``k`` when its distance to the centre is
        below ``r_k - eps``.
    """

    def __init__(self, discs: np.ndarray, eps: float) -> None:
        self.discs = discs
        self.eps = eps
        n = len(discs)
        self.n_tests = 0
        if n == 0:
            self.h = 1.0
            return
        r = discs[:, 2]
        lo = discs[:, :2] - r[:, None]
        hi = discs[:, :2] + r[:, None]
        extent = float(np.max(hi.max(0) - lo.min(0)))
        # cell of about two typical radii, but no more than ~4n cells
        big = r[r > 1e-6 * extent]  # ignore point-like blockers (touch points)
        typical = float(np.median(big)) if len(big) else 0.0
        h = max(2.0 * typical, extent / (2.0 * np.sqrt(n)), 1e-12)
        self.h = h
        self.s = 0.5 * h  # sample spacing along a segment
        m = 0.5 * self.s * (1.0 + 1e-9) + eps
        lo -= m
        hi += m
        self.origin = lo.min(0)
        self.shape = (np.floor((hi.max(0) - self.origin) / h).astype(int) + 1).clip(1)
        i0 = np.floor((lo - self.origin) / h).astype(int)
        i1 = np.floor((hi - self.origin) / h).astype(int)
        nx = i1[:, 0] - i0[:, 0] + 1
        ny = i1[:, 1] - i0[:, 1] + 1
        cnt = nx * ny
        disc_id = np.repeat(np.arange(n), cnt)
        off = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        cx = i0[disc_id, 0] + off % nx[disc_id]
        cy = i0[disc_id, 1] + off // nx[disc_id]
        cell = cx * self.shape[1] + cy
        order = np.argsort(cell, kind="stable")
        self.cell_discs = disc_id[order]
        ncell = int(self.shape[0] * self.shape[1])
        self.cell_start = np.searchsorted(cell[order], np.arange(ncell + 1))

    def free(self, p: np.ndarray, q: np.ndarray, ex1: np.ndarray, ex2: np.ndarray) -> np.ndarray:
        """Which segments ``p -> q`` avoid every disc interior.

        Parameters
        ----------
        p, q
            ``(m, 2)`` end points.
        ex1, ex2
            ``(m,)`` disc indices exempt from the test for each segment (the
            discs the segment is tangent to), ``-1`` for none.

        Returns
        -------
        np.ndarray
            ``(m,)`` bool, True where the segment is free.
        """
        m = len(p)
        blocked = np.zeros(m, dtype=bool)
        if m == 0 or len(self.discs) == 0:
            return ~blocked
        self.n_tests += m
        dv = q - p
        ln = np.hypot(dv[:, 0], dv[:, 1])
        ns = np.ceil(ln / self.s).astype(int) + 1  # samples including both ends
        active = np.arange(m)
        k0, batch = 0, 2
        ny = int(self.shape[1])
        disc_c = self.discs[:, :2]
        disc_r = self.discs[:, 2]
        while len(active):
            act = active
            kk = np.arange(k0, k0 + batch)
            den = np.maximum(ns[act] - 1, 1)[:, None]
            t = np.minimum(kk[None, :] / den, 1.0)
            pts = p[act, None, :] + t[..., None] * dv[act, None, :]
            ij = np.floor((pts - self.origin) / self.h).astype(int)
            ok = (ij[..., 0] >= 0) & (ij[..., 1] >= 0)
            ok &= (ij[..., 0] < self.shape[0]) & (ij[..., 1] < ny)
            seg = np.broadcast_to(np.arange(len(act))[:, None], ok.shape)[ok]
            cell = ij[..., 0][ok] * ny + ij[..., 1][ok]
            # consecutive samples of a segment often share a cell: drop repeats
            key = seg.astype(np.int64) * len(self.cell_start) + cell
            first = np.ones(len(key), dtype=bool)
            first[1:] = key[1:] != key[:-1]
            seg, cell = seg[first], cell[first]
            a, b = self.cell_start[cell], self.cell_start[cell + 1]
            cnt = b - a
            if cnt.sum():
                pseg = np.repeat(seg, cnt)
                pdisc = self.cell_discs[
                    np.repeat(a, cnt)
                    + (np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt))
                ]
                g = act[pseg]
                keep = (pdisc != ex1[g]) & (pdisc != ex2[g])
                g, pdisc, pseg = g[keep], pdisc[keep], pseg[keep]
                w = disc_c[pdisc] - p[g]
                den2 = np.maximum(ln[g] ** 2, 1e-300)
                tt = np.clip(np.einsum("ij,ij->i", w, dv[g]) / den2, 0.0, 1.0)
                close = w - tt[:, None] * dv[g]
                dist = np.hypot(close[:, 0], close[:, 1])
                hit = dist < disc_r[pdisc] - self.eps
                blocked[g[hit]] = True
            k0 += batch
            batch *= 2
            active = act[(~blocked[act]) & (ns[act] > k0)]
        return ~blocked


def _wrap_intervals(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Arcs ``[lo, hi]`` (``hi - lo < 2 pi``) as an unmerged interval set in ``[0, 2 pi]``."""
    lo0 = np.mod(lo, TWO_PI)
    hi0 = lo0 + (hi - lo)
    wrap = hi0 > TWO_PI
    n, w = len(lo0), int(np.count_nonzero(wrap))
    out = np.empty((n + w, 2))
    out[:n, 0] = lo0
    out[:n, 1] = np.minimum(hi0, TWO_PI)
    out[n:, 0] = 0.0
    out[n:, 1] = hi0[wrap] - TWO_PI
    return out


def _meets(iv: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Whether each closed arc ``[lo, hi]`` (shorter than ``2 pi``) meets the merged set ``iv``."""
    if len(iv) == 0:
        return np.zeros(len(lo), dtype=bool)
    lo0 = np.mod(lo, TWO_PI)
    hi0 = lo0 + (hi - lo)

    def meets(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        pos = np.searchsorted(iv[:, 1], a, side="left")  # first interval ending at or after a
        posc = np.minimum(pos, len(iv) - 1)
        return (pos < len(iv)) & (iv[posc, 0] <= b)

    return meets(lo0, hi0) | ((hi0 > TWO_PI) & meets(np.zeros_like(lo0), hi0 - TWO_PI))


def _inside(iv: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Whether each angle ``t`` lies strictly inside the merged interval set ``iv``."""
    if len(iv) == 0:
        return np.zeros(len(t), dtype=bool)
    pos = np.searchsorted(iv[:, 0], t, side="right") - 1
    posc = np.clip(pos, 0, None)
    return (pos >= 0) & (t > iv[posc, 0]) & (t < iv[posc, 1])


class _Horizon:
    """Proofs that the tangent rays leaving a circle are blocked within some distance.

    The tangent line of circle ``k`` at polar angle ``t`` is
    ``{x : (x - c_k) . n(t) = r_k}``; a ray along it leaves ``c_k + r_k n(t)`` in
    direction ``+tau(t)`` or ``-tau(t)``.  With ``c_m - c_k = d (cos phi, sin phi)``
    and ``t = phi + delta``, disc ``m`` shrunk by ``shrink`` meets the line iff
    ``|d cos(delta) - r_k| < r_m - shrink``, and the line's point nearest to
    ``c_m`` lies ahead on the ray, at distance ``-/+ d sin(delta) <= d``, iff
    ``sin(delta)`` is negative (for ``+tau``) or positive (for ``-tau``).  On those
    two open angle intervals every segment of the ray longer than ``d`` passes
    within ``r_m - shrink`` of ``c_m`` and is therefore blocked for
    :class:`SegmentChecker`, whose slack ``eps`` is far below ``shrink`` (so the
    round-off of the interval ends, far below the margin, cannot matter).

    Parameters
    ----------
    discs
        ``(n, 3)`` all blocking discs.
    shrink
        Distance margin (m), far above the checker's ``eps``.
    levels
        Growing numbers of nearest discs whose intervals are united in turn.
    """

    def __init__(
        self, discs: np.ndarray, shrink: float, levels: tuple[int, ...] = (12, 40, 160, 480)
    ) -> None:
        self.discs = discs
        self.shrink = shrink
        self.levels = levels
        self.tree = cKDTree(discs[:, :2]) if len(discs) > 1 else None

    def proofs(
        self, own: int, arcs: np.ndarray
    ) -> tuple[list[tuple[float, np.ndarray, np.ndarray]], bool, tuple[np.ndarray, np.ndarray]]:
        """Rays of circle ``own`` proved blocked, for growing sets of nearest discs.

        Parameters
        ----------
        own
            Index of the circle in ``discs``.
        arcs
            Its usable arcs (interval set); only rays leaving them matter.

        Returns
        -------
        proofs
            ``(reach, plus, minus)`` per set: every ray leaving the circle at an
            angle inside the merged interval set ``plus`` in direction ``+tau``
            (``minus``: ``-tau``) is blocked for every segment longer than ``reach``.
        complete
            Whether the last set's ``plus`` and ``minus`` both contain every
            usable arc: then no free tangent segment of the circle is longer than
            its ``reach``.
        gaps
            The usable angles (slightly widened) outside the last set's ``plus``
            and ``minus``: only rays leaving there may be free beyond its reach.
        """
        nothing = (np.zeros((0, 2)), np.zeros((0, 2)))
        if self.tree is None or len(arcs) == 0:
            return [], False, nothing
        c, r = self.discs[own, :2], float(self.discs[own, 2])
        # the search accepts angles 1e-12 outside a usable arc: cover a little more
        target = _merge(np.clip(np.asarray(arcs) + [-1e-9, 1e-9], 0.0, TWO_PI), tol=0.0)
        kq = min(self.levels[-1] + 1, len(self.discs))
        dist, idx = self.tree.query(c, k=kq)  # sorted by distance
        dist, idx = np.atleast_1d(dist), np.atleast_1d(idx)
        rho = self.discs[idx, 2] - self.shrink
        rank = np.flatnonzero((idx != own) & (rho > 0) & (dist > 0))
        d, rho = dist[rank], rho[rank]
        v = self.discs[idx[rank], :2] - c
        phi = np.arctan2(v[:, 1], v[:, 0])
        a_out = np.arccos(np.clip((r - rho) / d, -1.0, 1.0))  # cos(delta) > (r - rho) / d
        a_in = np.arccos(np.clip((r + rho) / d, -1.0, 1.0))  # cos(delta) < (r + rho) / d
        w = a_out > a_in
        rank, phi, a_out, a_in = rank[w], phi[w], a_out[w], a_in[w]
        out: list[tuple[float, np.ndarray, np.ndarray]] = []
        gaps = nothing
        for level in self.levels:
            m = min(level + 1, kq)
            sel = rank < m
            ph, ao, ai = phi[sel], a_out[sel], a_in[sel]
            plus = _merge(_wrap_intervals(ph - ao, ph - ai), tol=0.0)
            minus = _merge(_wrap_intervals(ph + ai, ph + ao), tol=0.0)
            out.append((float(dist[m - 1]), plus, minus))
            gaps = (
                _intersect(target, _complement(plus, tol=0.0)),
                _intersect(target, _complement(minus, tol=0.0)),
            )
            if len(gaps[0]) == 0 and len(gaps[1]) == 0:
                return out, True, gaps
            if m == kq:
                break
        return out, False, gaps


@dataclass(frozen=True)
class SearchStats:
    """Bookkeeping of one search.

    Attributes
    ----------
    n_nodes
        Graph nodes created (tangent points, plus start and goal).
    n_expanded
        Nodes taken from the A* queue.
    n_circles
        Circles whose tangent segments were generated.
    n_segment_tests
        Candidate segments tested against the discs.
    """

    n_nodes: int
    n_expanded: int
    n_circles: int
    n_segment_tests: int


class _Usable:
    """Lookup of usable arcs: which arc (if any) of circle ``k`` contains angle ``t``."""

    def __init__(self, usable: list[np.ndarray], tol: float) -> None:
        lo, hi, disc, ivid = [], [], [], []
        self.arcs: list[list[tuple[float, float, bool]]] = []
        for k, iv in enumerate(usable):
            arcs = _unwrap(iv)
            self.arcs.append(arcs)
            for a_id, (a, b, _) in enumerate(arcs):
                for pa, pb in ((a, min(b, TWO_PI)), (0.0, b - TWO_PI)):
                    if pb > pa or (pb == pa and b - a == 0):
                        lo.append(pa)
                        hi.append(pb)
                        disc.append(k)
                        ivid.append(a_id)
        self.key_lo = np.asarray(disc, dtype=float) * 8.0 + np.asarray(lo, dtype=float)
        self.key_hi = np.asarray(disc, dtype=float) * 8.0 + np.asarray(hi, dtype=float)
        order = np.argsort(self.key_lo, kind="stable")
        self.key_lo, self.key_hi = self.key_lo[order], self.key_hi[order]
        self.ivid = np.asarray(ivid, dtype=int)[order]
        self.tol = tol

    def lookup(self, k: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Arc id of each angle ``t`` (``[0, 2 pi)``) on circle ``k``, or -1."""
        out = np.full(len(t), -1)
        if len(self.key_lo) == 0 or len(t) == 0:
            return out
        good = np.isfinite(t)
        key = k.astype(float) * 8.0 + np.where(good, t, 0.0)
        pos = np.searchsorted(self.key_lo, key + self.tol, side="right") - 1
        posc = np.clip(pos, 0, None)
        hit = good & (pos >= 0) & (key <= self.key_hi[posc] + self.tol)
        # the interval must belong to circle k (keys of circle k lie in [8k, 8k + 2 pi])
        hit &= np.floor(self.key_lo[posc] / 8.0 + 1e-9) == k
        out[hit] = self.ivid[posc[hit]]
        return out


def _unwrap(iv: np.ndarray) -> list[tuple[float, float, bool]]:
    """Interval set in ``[0, 2 pi]`` -> arcs ``(a, b, full)`` with wrap-around joined."""
    iv = np.asarray(iv, dtype=float).reshape(-1, 2)
    if len(iv) == 0:
        return []
    if len(iv) == 1 and iv[0, 0] <= 0.0 and iv[0, 1] >= TWO_PI:
        return [(0.0, TWO_PI, True)]
    arcs = [(float(a), float(b), False) for a, b in iv]
    if len(arcs) > 1 and arcs[0][0] <= 0.0 and arcs[-1][1] >= TWO_PI:
        first = arcs.pop(0)
        last = arcs.pop()
        arcs.append((last[0], first[1] + TWO_PI, False))
    return arcs


class _CircleEdges:
    """Free tangent segments of one circle at a time (the lazy graph's edge generator).

    Shared by the A* of :func:`shortest_path` (one circle when its first node is
    expanded) and by :class:`~swarmshaper.planning.roadmap.Roadmap` (every circle
    once), so both search the same graph.

    Parameters
    ----------
    discs
        ``(n, 3)`` all blocking discs.
    node_discs
        ``(m,)`` indices of the discs whose circles may carry the path.
    usable
        ``m`` interval sets: the usable arcs of each circle of ``node_discs``.
    scale
        Coordinate scale (m) of the tolerances.
    """

    def __init__(
        self, discs: np.ndarray, node_discs: np.ndarray, usable: list[np.ndarray], scale: float
    ) -> None:
        self.node_discs = np.asarray(node_discs, dtype=int)
        self.usable = usable
        self.checker = SegmentChecker(discs, eps=1e-10 * scale)
        self.shrink = 1e-8 * scale  # 100 times the checker's slack
        self.horizon = _Horizon(discs, self.shrink)
        self.nd = discs[self.node_discs]
        self.node_tree = cKDTree(self.nd[:, :2]) if len(self.nd) else None
        self.rmax = float(self.nd[:, 2].max()) if len(self.nd) else 0.0
        self.look = _Usable(usable, tol=1e-12)

    def segments(
        self, k: int, done: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Free segments between circle ``k`` and every circle not ``done``.

        Returns
        -------
        k2, t1, a1, t2, a2, p, q
            Per segment: the other circle (position in ``node_discs``), the polar
            angle and usable-arc id of each end on circle ``k`` (``t1``, ``a1``) and
            on circle ``k2`` (``t2``, ``a2``), and the end points ``p`` (on ``k``)
            and ``q`` (on ``k2``).
        """
        nd, node_discs, shrink = self.nd, self.node_discs, self.shrink
        look, checker = self.look, self.checker
        proofs, complete, (gap_plus, gap_minus) = self.horizon.proofs(
            int(node_discs[k]), self.usable[k]
        )
        if complete:  # only circles within reach can end a free segment
            reach = proofs[-1][0] + nd[k, 2] + self.rmax + shrink
            others = np.sort(
                np.asarray(self.node_tree.query_ball_point(nd[k, :2], reach), dtype=int)
            )
            others = others[~done[others] & (others != k)]
        else:
            others = np.flatnonzero(~done)
            others = others[others != k]
            if proofs and len(others):
                # a circle beyond reach can only be met by a ray leaving through a gap:
                # its tangent points on circle k lie within eps of bearing -/+ pi / 2
                v = nd[others, :2] - nd[k, :2]
                dist = np.hypot(v[:, 0], v[:, 1])
                rsum = nd[k, 2] + nd[others, 2]
                far = np.flatnonzero(dist > proofs[-1][0] + rsum + shrink)
                beta = np.arctan2(v[far, 1], v[far, 0])
                eps = np.arcsin(np.minimum(rsum[far] / dist[far], 1.0)) + 1e-9
                up, down = beta - 0.5 * np.pi, beta + 0.5 * np.pi
                seen = _meets(gap_plus, up - eps, up + eps) | _meets(
                    gap_minus, down - eps, down + eps
                )
                keep = np.ones(len(others), dtype=bool)
                keep[far[~seen]] = False
                others = others[keep]
        empty_i, empty_f = np.zeros(0, dtype=int), np.zeros(0)
        nothing = (empty_i, empty_f, empty_i, empty_f, empty_i, np.zeros((0, 2)), np.zeros((0, 2)))
        if len(others) == 0:
            return nothing
        th1, th2, _ = bitangents(nd[k], nd[others])
        kk2 = np.repeat(others, 4)
        t1, t2 = th1.ravel(), th2.ravel()
        # cheap filters first, each on the survivors of the last (order is kept)
        sel = np.flatnonzero(np.isfinite(t1))
        a1 = look.lookup(np.full(len(sel), k), t1[sel])
        sel, a1 = sel[a1 >= 0], a1[a1 >= 0]
        if proofs and len(sel):
            # signed length of each segment along tau(t1): drop those proved blocked
            v = nd[kk2[sel], :2] - nd[k, :2]
            ts = t1[sel]
            tv = np.cos(ts) * v[:, 1] - np.sin(ts) * v[:, 0]
            gone = np.zeros(len(sel), dtype=bool)
            for reach, plus, minus in proofs:
                inside = np.where(tv > 0, _inside(plus, ts), _inside(minus, ts))
                gone |= (np.abs(tv) > reach + shrink) & inside
            sel, a1 = sel[~gone], a1[~gone]
        a2 = look.lookup(kk2[sel], t2[sel])
        sel, a1, a2 = sel[a2 >= 0], a1[a2 >= 0], a2[a2 >= 0]
        if len(sel) == 0:
            return nothing
        t1, t2, kk2 = t1[sel], t2[sel], kk2[sel]
        p = nd[k, :2] + nd[k, 2] * np.column_stack([np.cos(t1), np.sin(t1)])
        q = nd[kk2, :2] + nd[kk2, 2:3] * np.column_stack([np.cos(t2), np.sin(t2)])
        free = checker.free(p, q, np.full(len(t1), node_discs[k]), node_discs[kk2])
        f = np.flatnonzero(free)
        return kk2[f], t1[f], a1[f], t2[f], a2[f], p[f], q[f]

    def all_segments(
        self, *, chunk: int = 512, progress: Callable[[int, int], None] | None = None
    ) -> tuple[np.ndarray, ...]:
        """Every free segment between two circles, each pair once (for a full graph).

        The same candidates and tests as calling :meth:`segments` for every circle
        in index order (circle ``k`` handling the circles after it), but the
        horizon proofs, candidate filters and segment tests of ``chunk`` circles run
        as one set of array operations.  Circles whose proof is incomplete at every
        level (rays that may escape far, typically at the edge of the scene) go
        through :meth:`segments` one at a time.

        Returns
        -------
        k1, k2, t1, a1, t2, a2, p, q
            As :meth:`segments`, with ``k1`` the circle of the first end.
        """
        m = len(self.nd)
        done = np.zeros(m, dtype=bool)
        parts: list[tuple[np.ndarray, ...]] = []
        for lo in range(0, m, chunk):
            rows = np.arange(lo, min(lo + chunk, m))
            parts.append(self.batch_segments(rows, done))
            done[rows] = True
            if progress is not None:
                progress(int(rows[-1]) + 1, m)
        return _concat_segments(parts)

    def batch_segments(self, ks: np.ndarray, done: np.ndarray) -> tuple[np.ndarray, ...]:
        """Free segments between the circles ``ks`` and every circle not ``done``.

        As :meth:`segments` called for each circle of ``ks`` in increasing order,
        marking it done after: a pair inside ``ks`` appears once, first end on the
        smaller index.

        Returns
        -------
        k1, k2, t1, a1, t2, a2, p, q
            As :meth:`segments`, with ``k1`` the circle of the first end.
        """
        return _concat_segments(self._chunk_segments(np.sort(np.asarray(ks, dtype=int)), done))

    def _chunk_segments(self, ks: np.ndarray, done: np.ndarray) -> list[tuple[np.ndarray, ...]]:
        """:meth:`batch_segments` as a list of parts."""
        nd, hz, shrink = self.nd, self.horizon, self.shrink
        out: list[tuple[np.ndarray, ...]] = []
        in_batch = np.zeros(len(nd), dtype=bool)
        in_batch[ks] = True

        def valid(k1: np.ndarray, k2: np.ndarray) -> np.ndarray:
            # partner not done, and a pair inside the batch once (smaller index first)
            return ~done[k2] & (k2 != k1) & (~in_batch[k2] | (k2 > k1))

        ks = ks[[len(self.usable[k]) > 0 for k in ks]]  # no usable arc: no segment
        if len(ks) == 0:
            return out

        def fallback(k: int) -> None:
            k2, t1, a1, t2, a2, p, q = self.segments(int(k), done | (in_batch & (idx_all <= k)))
            out.append((np.full(len(k2), k), k2, t1, a1, t2, a2, p, q))

        idx_all = np.arange(len(nd))

        if hz.tree is None:
            for k in ks:
                fallback(k)
            return out
        n_rows = len(ks)
        row_key = 8.0 * np.arange(n_rows)  # interval sets of row i live in [8 i, 8 i + 2 pi]
        # widened usable arcs (the targets of :meth:`_Horizon.proofs`), keyed by row
        tgt = [np.clip(np.asarray(self.usable[k]) + [-1e-9, 1e-9], 0.0, TWO_PI) for k in ks]
        t_row = np.repeat(np.arange(n_rows), [len(t) for t in tgt])
        t_lo, t_hi = _merge_keyed(
            np.concatenate(tgt)[:, 0] + row_key[t_row], np.concatenate(tgt)[:, 1] + row_key[t_row]
        )
        own = self.node_discs[ks]
        c, r = nd[ks, :2], nd[ks, 2]
        kq = min(hz.levels[-1] + 1, len(hz.discs))
        dist, idx = hz.tree.query(c, k=kq)
        dist, idx = dist.reshape(n_rows, kq), idx.reshape(n_rows, kq)
        rho = hz.discs[idx, 2] - shrink
        v = hz.discs[idx, :2] - c[:, None, :]
        phi = np.arctan2(v[..., 1], v[..., 0])
        with np.errstate(divide="ignore", invalid="ignore"):
            a_out = np.arccos(np.clip((r[:, None] - rho) / dist, -1.0, 1.0))
            a_in = np.arccos(np.clip((r[:, None] + rho) / dist, -1.0, 1.0))
        ok = (idx != own[:, None]) & (rho > 0) & (dist > 0) & (a_out > a_in)
        col = np.broadcast_to(np.arange(kq), (n_rows, kq))
        pending = np.ones(n_rows, dtype=bool)
        complete = np.zeros(n_rows, dtype=bool)
        reach_last = np.zeros(n_rows)
        proofs: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        for level in hz.levels:
            mcol = min(level + 1, kq)
            sel = ok & (col < mcol) & pending[:, None]
            rr = np.broadcast_to(np.arange(n_rows)[:, None], sel.shape)[sel]
            ph, ao, ai = phi[sel], a_out[sel], a_in[sel]
            plus = _keyed_wrap(ph - ao, ph - ai, row_key[rr])
            minus = _keyed_wrap(ph + ai, ph + ao, row_key[rr])
            reach = dist[:, mcol - 1].copy()
            proofs.append((reach, *plus, *minus))
            reach_last[pending] = reach[pending]
            # complete: every target arc inside one block of plus and of minus
            t_r = np.floor(t_lo / 8.0).astype(int)
            cov = _covers(*plus, t_lo, t_hi) & _covers(*minus, t_lo, t_hi)
            bad = np.zeros(n_rows, dtype=bool)
            bad[t_r[~cov]] = True
            now = pending & ~bad
            complete |= now
            pending &= ~now
            if mcol == kq or not pending.any():
                break
        cand: list[tuple[np.ndarray, np.ndarray]] = []  # (row, other circle) pairs
        rows = np.flatnonzero(complete)
        if len(rows):
            # circles after k within reach (the complete branch of segments())
            ball = self.node_tree.query_ball_point(
                c[rows], reach_last[rows] + r[rows] + self.rmax + shrink
            )
            cnt = np.array([len(b) for b in ball], dtype=int)
            if cnt.sum():
                prow = np.repeat(rows, cnt)
                k2 = np.concatenate([np.asarray(b, dtype=int) for b in ball if len(b)])
                keep = valid(ks[prow], k2)
                cand.append((prow[keep], k2[keep]))
        rows = np.flatnonzero(~complete)
        if len(rows):
            # the other branch: every circle after k, but one beyond reach only if a ray
            # leaving through a gap of the last proof can meet it (bearing -/+ pi / 2)
            _, p_lo, p_hi, m_lo, m_hi = proofs[-1]
            g_plus = _keyed_gaps(t_lo, t_hi, p_lo, p_hi, row_key[rows])
            g_minus = _keyed_gaps(t_lo, t_hi, m_lo, m_hi, row_key[rows])
            others = np.flatnonzero(~done)
            for s0 in range(0, len(rows), 64):
                rs = rows[s0 : s0 + 64]
                prow = np.repeat(rs, len(others))
                k2 = np.tile(others, len(rs))
                keep = valid(ks[prow], k2)
                prow, k2 = prow[keep], k2[keep]
                v = nd[k2, :2] - c[prow]
                dist_c = np.hypot(v[:, 0], v[:, 1])
                rsum = r[prow] + nd[k2, 2]
                far = np.flatnonzero(dist_c > reach_last[prow] + rsum + shrink)
                beta = np.arctan2(v[far, 1], v[far, 0])
                eps = np.arcsin(np.minimum(rsum[far] / dist_c[far], 1.0)) + 1e-9
                up, down = beta - 0.5 * np.pi, beta + 0.5 * np.pi
                key = row_key[prow[far]]
                seen = _meets_keyed(*g_plus, up - eps, up + eps, key) | _meets_keyed(
                    *g_minus, down - eps, down + eps, key
                )
                keep = np.ones(len(prow), dtype=bool)
                keep[far[~seen]] = False
                cand.append((prow[keep], k2[keep]))
        if not cand:
            return out
        prow = np.concatenate([cr for cr, _ in cand])
        k2 = np.concatenate([ck for _, ck in cand])
        step = 50000  # candidate pairs at a time: bounds the arrays
        for s0 in range(0, len(prow), step):
            seg = self._candidates(prow[s0 : s0 + step], ks, k2[s0 : s0 + step], proofs, row_key)
            out.append(seg)
        return out

    def _candidates(
        self,
        prow: np.ndarray,
        ks: np.ndarray,
        k2: np.ndarray,
        proofs: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
        row_key: np.ndarray,
    ) -> tuple[np.ndarray, ...]:
        """Free tangent segments of candidate pairs (row ``prow`` of ``ks``, circle ``k2``).

        The filters of :meth:`segments` in the same order: tangent exists, usable at
        the first end, not proved blocked by any level, usable at the second end,
        then the exact segment test.
        """
        nd, shrink, look = self.nd, self.shrink, self.look
        k1 = ks[prow]
        th1, th2 = _pair_bitangents(nd[k1], nd[k2])
        prow, k1, k2 = np.repeat(prow, 4), np.repeat(k1, 4), np.repeat(k2, 4)
        t1, t2 = th1.ravel(), th2.ravel()
        sel = np.flatnonzero(np.isfinite(t1))
        a1 = look.lookup(k1[sel], t1[sel])
        sel, a1 = sel[a1 >= 0], a1[a1 >= 0]
        vv = nd[k2[sel], :2] - nd[k1[sel], :2]
        ts = t1[sel]
        tv = np.cos(ts) * vv[:, 1] - np.sin(ts) * vv[:, 0]
        key = row_key[prow[sel]] + ts
        gone = np.zeros(len(sel), dtype=bool)
        for reach, p_lo, p_hi, m_lo, m_hi in proofs:
            inside = np.where(
                tv > 0, _inside_keyed(p_lo, p_hi, key), _inside_keyed(m_lo, m_hi, key)
            )
            gone |= (np.abs(tv) > reach[prow[sel]] + shrink) & inside
        sel, a1 = sel[~gone], a1[~gone]
        a2 = look.lookup(k2[sel], t2[sel])
        sel, a1, a2 = sel[a2 >= 0], a1[a2 >= 0], a2[a2 >= 0]
        t1, t2, k1, k2 = t1[sel], t2[sel], k1[sel], k2[sel]
        p = nd[k1, :2] + nd[k1, 2:3] * np.column_stack([np.cos(t1), np.sin(t1)])
        q = nd[k2, :2] + nd[k2, 2:3] * np.column_stack([np.cos(t2), np.sin(t2)])
        free = np.zeros(len(t1), dtype=bool)
        step = 20000  # bounds the checker's sample arrays
        for s0 in range(0, len(t1), step):
            sl = slice(s0, s0 + step)
            free[sl] = self.checker.free(
                p[sl], q[sl], self.node_discs[k1[sl]], self.node_discs[k2[sl]]
            )
        f = np.flatnonzero(free)
        return k1[f], k2[f], t1[f], a1[f], t2[f], a2[f], p[f], q[f]


def _concat_segments(parts: list[tuple[np.ndarray, ...]]) -> tuple[np.ndarray, ...]:
    """Concatenate segment parts ``(k1, k2, t1, a1, t2, a2, p, q)``."""
    if not parts:
        ei, ef = np.zeros(0, dtype=int), np.zeros(0)
        return ei, ei, ef, ei, ef, ei, np.zeros((0, 2)), np.zeros((0, 2))
    return tuple(np.concatenate(c) for c in zip(*parts, strict=True))


def _merge_keyed(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Union of closed intervals (as :func:`~swarmshaper.planning.discs._merge`, ``tol=0``).

    Keys offset by 8 per row keep each row's intervals apart, so one sort merges
    every row's set at once.  Returns the sorted block starts and ends.
    """
    if len(lo) == 0:
        return np.zeros(0), np.zeros(0)
    order = np.argsort(lo, kind="stable")
    lo, hi = lo[order], hi[order]
    ends = np.maximum.accumulate(hi)
    new = np.empty(len(lo), dtype=bool)
    new[0] = True
    new[1:] = lo[1:] > ends[:-1]
    first = np.flatnonzero(new)
    last = np.r_[first[1:] - 1, len(lo) - 1]
    return lo[first], ends[last]


def _keyed_wrap(lo: np.ndarray, hi: np.ndarray, key: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Arcs ``[lo, hi]`` (``hi - lo < 2 pi``) of rows ``key``, wrapped and merged (keyed)."""
    w = _wrap_intervals(lo, hi)
    kk = np.concatenate([key, key[np.mod(lo, TWO_PI) + (hi - lo) > TWO_PI]])
    return _merge_keyed(w[:, 0] + kk, w[:, 1] + kk)


def _covers(b_lo: np.ndarray, b_hi: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Whether each keyed interval ``[lo, hi]`` lies inside one merged block."""
    if len(b_lo) == 0:
        return np.zeros(len(lo), dtype=bool)
    pos = np.searchsorted(b_lo, lo, side="right") - 1
    posc = np.clip(pos, 0, None)
    return (pos >= 0) & (b_hi[posc] >= hi)


def _inside_keyed(b_lo: np.ndarray, b_hi: np.ndarray, key: np.ndarray) -> np.ndarray:
    """Whether each keyed angle lies strictly inside a merged block (as :func:`_inside`)."""
    if len(b_lo) == 0:
        return np.zeros(len(key), dtype=bool)
    pos = np.searchsorted(b_lo, key, side="right") - 1
    posc = np.clip(pos, 0, None)
    return (pos >= 0) & (key > b_lo[posc]) & (key < b_hi[posc])


def _keyed_gaps(
    t_lo: np.ndarray, t_hi: np.ndarray, b_lo: np.ndarray, b_hi: np.ndarray, rows: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Closed cover of ``target \\ blocks`` for the rows whose keys start at ``rows``.

    The complement of the merged blocks within each row ``[8 i, 8 i + 2 pi]`` is
    taken closed (a superset of the open complement, so more far circles stay
    candidates, which is safe), then intersected with the target arcs.
    """
    # complement pieces: from each row start or block end to the next block start or row end
    starts = np.concatenate([rows, b_hi])
    b_row = np.floor(b_lo / 8.0) * 8.0
    nxt = np.searchsorted(b_lo, starts, side="left")  # first block starting at or after
    nxtc = np.minimum(nxt, max(len(b_lo) - 1, 0))
    row_of = np.floor(starts / 8.0) * 8.0
    same = (nxt < len(b_lo)) & (b_row[nxtc] == row_of) if len(b_lo) else np.zeros(len(starts), bool)
    ends = np.where(same, b_lo[nxtc] if len(b_lo) else 0.0, row_of + TWO_PI)
    c_lo, c_hi = _merge_keyed(starts, np.maximum(ends, starts))
    # intersect with the target arcs (both sorted, disjoint)
    if len(c_lo) == 0 or len(t_lo) == 0:
        return np.zeros(0), np.zeros(0)
    i0 = np.searchsorted(c_hi, t_lo, side="left")
    i1 = np.searchsorted(c_lo, t_hi, side="right")
    cnt = np.maximum(i1 - i0, 0)
    ti = np.repeat(np.arange(len(t_lo)), cnt)
    ci = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt) + np.repeat(i0, cnt)
    lo = np.maximum(t_lo[ti], c_lo[ci])
    hi = np.minimum(t_hi[ti], c_hi[ci])
    ok = hi >= lo
    return _merge_keyed(lo[ok], hi[ok])


def _meets_keyed(
    g_lo: np.ndarray, g_hi: np.ndarray, lo: np.ndarray, hi: np.ndarray, key: np.ndarray
) -> np.ndarray:
    """:func:`_meets` for keyed sets: does arc ``[lo, hi]`` of row ``key`` meet its blocks."""
    if len(g_lo) == 0:
        return np.zeros(len(lo), dtype=bool)
    lo0 = np.mod(lo, TWO_PI)
    hi0 = lo0 + (hi - lo)

    def meets(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        pos = np.searchsorted(g_hi, a, side="left")  # first block ending at or after a
        posc = np.minimum(pos, len(g_lo) - 1)
        return (pos < len(g_lo)) & (g_lo[posc] <= b)

    first = meets(key + lo0, key + np.minimum(hi0, TWO_PI))
    return first | ((hi0 > TWO_PI) & meets(key, key + hi0 - TWO_PI))


def _pair_bitangents(d1: np.ndarray, d2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`bitangents` for pairs of discs ``d1[i], d2[i]`` (the same arithmetic)."""
    v = d2[:, :2] - d1[:, :2]
    d = np.hypot(v[:, 0], v[:, 1])
    beta = np.arctan2(v[:, 1], v[:, 0])
    th1 = np.full((len(d2), 4), np.nan)
    th2 = np.full((len(d2), 4), np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        for s, cols in ((1.0, (0, 1)), (-1.0, (2, 3))):
            cosg = (d1[:, 2] - s * d2[:, 2]) / d
            ok = (d > 0) & (np.abs(cosg) <= 1.0)
            g = np.arccos(np.clip(cosg, -1.0, 1.0))
            for sign, col in zip((1.0, -1.0), cols, strict=True):
                a = beta + sign * g
                th1[:, col] = np.where(ok, np.mod(a, TWO_PI), np.nan)
                shift = 0.0 if s > 0 else np.pi
                th2[:, col] = np.where(ok, np.mod(a + shift, TWO_PI), np.nan)
    return th1, th2


AUTO_TILE = 24
"""Circles per tile of :func:`shortest_path` on large scenes (measured, docs/PERFORMANCE.md)."""
TILE_FROM = 500
"""Below this many circles :func:`shortest_path` generates one circle at a time."""


def _tiles(centres: np.ndarray, per_tile: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Square cells of the centres' bounding box holding about ``per_tile`` centres each.

    Returns the circles sorted by cell, each cell's start in that order, and each
    circle's cell.
    """
    lo = centres.min(0)
    ext = np.maximum(centres.max(0) - lo, 1e-12)
    h = max(float(np.sqrt(ext[0] * ext[1] * per_tile / len(centres))), 1e-12)
    shape = np.floor(ext / h).astype(int) + 1
    ij = np.minimum(np.floor((centres - lo) / h).astype(int), shape - 1)
    cell = ij[:, 0] * shape[1] + ij[:, 1]
    members = np.argsort(cell, kind="stable")
    ptr = np.searchsorted(cell[members], np.arange(shape[0] * shape[1] + 1))
    return members, ptr, cell


def shortest_path(
    start: np.ndarray,
    goal: np.ndarray,
    discs: np.ndarray,
    node_discs: np.ndarray,
    usable: list[np.ndarray],
    *,
    spacing: float = 0.05,
    progress: Callable[[int, int], None] | None = None,
    tile: int | None = None,
) -> tuple[Path | None, SearchStats]:
    """A* on the lazily generated tangent graph.

    Parameters
    ----------
    start, goal
        ``(2,)`` points outside every disc.
    discs
        ``(n, 3)`` all obstacle discs (used to test segments).
    node_discs
        ``(m,)`` indices of the discs whose circles may carry the path.
    usable
        ``m`` interval sets (``(p, 2)`` in ``[0, 2 pi]``): the arcs of each circle of
        ``node_discs`` the path may use; they must not be inside any disc.
    spacing
        Sample spacing of the returned path's polyline.
    progress
        Called as ``progress(circles_done, circles_total)`` each time circles'
        segments are generated (an upper bound: the search usually stops first).
    tile
        Circles whose segments are generated together: when A* first reaches a
        circle, the circles of its tile (a square cell of the centres' bounding
        box holding about ``tile`` circles) not yet generated are generated with
        it in one batch (:meth:`_CircleEdges.batch_segments`).  Generating a
        circle early keeps the search exact (its arcs are complete either way);
        it only trades extra circles for fewer, vectorised batches.  ``1``: one
        circle at a time; None: :data:`AUTO_TILE` circles when there are more
        than :data:`TILE_FROM` circles, else 1.

    Returns
    -------
    path
        The shortest path, or None when the goal cannot be reached.
    stats
        :class:`SearchStats`.
    """
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    node_discs = np.asarray(node_discs, dtype=int)
    scale = float(np.max(np.abs(np.concatenate([discs.ravel(), start, goal])))) + 1.0
    edges = _CircleEdges(discs, node_discs, usable, scale)
    checker, nd, look = edges.checker, edges.nd, edges.look
    if tile is None:
        tile = AUTO_TILE if len(nd) > TILE_FROM else 1
    members, tile_ptr, tile_of = (
        _tiles(nd[:, :2], tile) if tile > 1 and len(nd) else (None, None, None)
    )

    # node storage (0 = start, 1 = goal)
    xs: list[float] = [start[0], goal[0]]
    ys: list[float] = [start[1], goal[1]]
    circ: list[int] = [-1, -1]  # position in node_discs
    theta: list[float] = [0.0, 0.0]
    arcid: list[int] = [-1, -1]
    partner: list[int] = [-1, -1]
    seglen: list[float] = [0.0, 0.0]
    on_circle: list[list[int]] = [[] for _ in range(len(nd))]
    arc_next: dict[int, tuple[int, float]] = {}
    arc_prev: dict[int, tuple[int, float]] = {}
    start_edges: list[int] = []
    done = np.zeros(len(nd), dtype=bool)
    n_done = [0]

    def add_pairs(k1, t1, a1, k2, t2, a2, p, q) -> None:
        """Add segment node pairs; k2 == -2 means the second end is the goal."""
        base = len(xs)
        m = len(t1)
        ln = np.hypot(*(q - p).T).tolist()
        for e in range(m):
            u, w = base + 2 * e, base + 2 * e + 1
            xs.extend((p[e, 0], q[e, 0]))
            ys.extend((p[e, 1], q[e, 1]))
            circ.extend((int(k1[e]), int(k2[e])))
            theta.extend((float(t1[e]), float(t2[e])))
            arcid.extend((int(a1[e]), int(a2[e])))
            partner.extend((w, u))
            seglen.extend((ln[e], ln[e]))
            on_circle[int(k1[e])].append(u)
            on_circle[int(k2[e])].append(w)

    def add_goal_edges(ks: np.ndarray) -> None:
        t = point_tangents(goal, nd[ks]).ravel()
        kc = np.repeat(ks, 2)
        a = look.lookup(kc, t)
        ok = a >= 0
        if not np.any(ok):
            return
        t, a, kc = t[ok], a[ok], kc[ok]
        p = nd[kc, :2] + nd[kc, 2:3] * np.column_stack([np.cos(t), np.sin(t)])
        kk = node_discs[kc]
        free = checker.free(p, np.tile(goal, (len(t), 1)), kk, np.full(len(t), -1))
        for e in np.flatnonzero(free):
            u = len(xs)
            k = int(kc[e])
            xs.append(p[e, 0])
            ys.append(p[e, 1])
            circ.append(k)
            theta.append(float(t[e]))
            arcid.append(int(a[e]))
            partner.append(1)
            seglen.append(float(np.hypot(*(goal - p[e]))))
            on_circle[k].append(u)

    def materialize(k0: int) -> None:
        if members is None:
            ks = np.array([k0])
            k2, t1, a1, t2, a2, p, q = edges.segments(k0, done)
            k1 = np.full(len(k2), k0)
        else:
            t = tile_of[k0]
            ks = members[tile_ptr[t] : tile_ptr[t + 1]]
            ks = ks[~done[ks]]
            k1, k2, t1, a1, t2, a2, p, q = edges.batch_segments(ks, done)
        add_pairs(k1, t1, a1, k2, t2, a2, p, q)
        add_goal_edges(ks)
        done[ks] = True
        n_done[0] += len(ks)
        if progress is not None:
            progress(n_done[0], len(nd))
        for k in ks.tolist():
            arc_edges(k)

    def arc_edges(k: int) -> None:
        # arc edges between consecutive nodes on the same usable arc
        nodes = on_circle[k]
        arcs = look.arcs[k]
        by_arc: dict[int, list[tuple[float, int]]] = {}
        for v in nodes:
            a, b, _ = arcs[arcid[v]]
            t = theta[v]
            if t < a - 1e-9:
                t += TWO_PI
            by_arc.setdefault(arcid[v], []).append((t, v))
        for a_id, lst in by_arc.items():
            lst.sort()
            a, b, full = arcs[a_id]
            for (t0, v0), (t1_, v1) in zip(lst[:-1], lst[1:], strict=True):
                arc_next[v0] = (v1, t1_ - t0)
                arc_prev[v1] = (v0, t1_ - t0)
            if full and len(lst) > 1:
                (t0, v0), (t1_, v1) = lst[-1], lst[0]
                arc_next[v0] = (v1, t1_ + TWO_PI - t0)
                arc_prev[v1] = (v0, t1_ + TWO_PI - t0)

    def expand_start() -> None:
        if len(nd):
            t = point_tangents(start, nd)
            kk = np.repeat(np.arange(len(nd)), 2)
            t = t.ravel()
            a = look.lookup(kk, t)
            ok = a >= 0
            t, a, kk = t[ok], a[ok], kk[ok]
            q = nd[kk, :2] + nd[kk, 2:3] * np.column_stack([np.cos(t), np.sin(t)])
            p = np.tile(start, (len(t), 1))
            free = checker.free(p, q, np.full(len(t), -1), node_discs[kk])
            for e in np.flatnonzero(free):
                u = len(xs)
                xs.append(q[e, 0])
                ys.append(q[e, 1])
                circ.append(int(kk[e]))
                theta.append(float(t[e]))
                arcid.append(int(a[e]))
                partner.append(0)
                seglen.append(float(np.hypot(*(q[e] - start))))
                on_circle[int(kk[e])].append(u)
                start_edges.append(u)

    gx, gy = float(goal[0]), float(goal[1])

    def h(v: int) -> float:
        return float(np.hypot(xs[v] - gx, ys[v] - gy))

    g: dict[int, float] = {0: 0.0}
    parent: dict[int, tuple[int, int, float]] = {}  # node -> (prev, kind, sweep)
    heap: list[tuple[float, float, int]] = [(h(0), 0.0, 0)]
    closed: set[int] = set()
    expanded = 0

    def relax(u: int, v: int, w: float, kind: int, sweep: float) -> None:
        nv = g[u] + w
        if nv < g.get(v, np.inf):
            g[v] = nv
            parent[v] = (u, kind, sweep)
            heapq.heappush(heap, (nv + h(v), nv, v))

    while heap:
        _, gv, v = heapq.heappop(heap)
        if v in closed or gv > g.get(v, np.inf):
            continue
        closed.add(v)
        expanded += 1
        if v == 1:
            break
        if v == 0:
            if checker.free(start[None], goal[None], np.array([-1]), np.array([-1]))[0]:
                relax(0, 1, float(np.hypot(*(goal - start))), 0, 0.0)
            expand_start()
            for u in start_edges:
                relax(0, u, seglen[u], 0, 0.0)
            continue
        k = circ[v]
        if not done[k]:
            materialize(k)
        relax(v, partner[v], seglen[v], 0, 0.0)
        r = float(nd[k, 2])
        if v in arc_next:
            u, dt = arc_next[v]
            relax(v, u, r * dt, 1, dt)
        if v in arc_prev:
            u, dt = arc_prev[v]
            relax(v, u, r * dt, 1, -dt)

    stats = SearchStats(
        n_nodes=len(xs),
        n_expanded=expanded,
        n_circles=int(done.sum()),
        n_segment_tests=checker.n_tests,
    )
    if 1 not in closed:
        return None, stats
    chain = [1]
    while chain[-1] != 0:
        chain.append(parent[chain[-1]][0])
    chain.reverse()
    pieces: list[Segment | Arc] = []
    for u, v in zip(chain[:-1], chain[1:], strict=True):
        _, kind, sweep = parent[v]
        pu = np.array([xs[u], ys[u]])
        pv = np.array([xs[v], ys[v]])
        k = circ[u]
        arc = None if kind == 0 else (nd[k, :2].copy(), float(nd[k, 2]), theta[u], sweep)
        append_step(pieces, pu, pv, arc)
    return Path(tuple(pieces), start, goal, spacing=spacing), stats


def append_step(
    pieces: list[Segment | Arc],
    pu: np.ndarray,
    pv: np.ndarray,
    arc: tuple[np.ndarray, float, float, float] | None,
) -> None:
    """One step of a graph path onto ``pieces`` (the A* search and :class:`Roadmap`).

    ``arc`` None: the segment ``pu -> pv`` (nothing when they coincide).
    Otherwise ``(centre, radius, theta0, sweep)``: merged into the previous
    piece when that is an arc of the same circle turning the same way, else
    appended (nothing for a zero sweep).
    """
    if arc is None:
        if np.hypot(*(pv - pu)) > 0:
            pieces.append(Segment(pu, pv))
        return
    c, r, theta0, sweep = arc
    last = pieces[-1] if pieces else None
    if (
        isinstance(last, Arc)
        and np.array_equal(last.center, c)
        and last.radius == r
        and np.sign(last.sweep) == np.sign(sweep)
    ):
        pieces[-1] = Arc(c, r, last.theta0, last.sweep + sweep)
    elif sweep != 0:
        pieces.append(Arc(c, r, theta0, sweep))
