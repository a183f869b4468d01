"""Disc clusters (Section 6.3): connected conglomerates, convex hulls, convex clusters.

Three notions are used:

* a *conglomerate* is a connected component of the overlap graph (discs that
  intersect or touch are joined);
* the *hull* of a disc set is its convex hull, bounded by arcs of some of the
  circles (the hull arcs) joined by outer common tangents;
* a *convex cluster* is a disc set grown as the thesis describes: from each disc,
  add overlapping discs one at a time while the segment test of Figure 6.9
  accepts the result; repeated clusters and clusters contained in others are
  dropped.

Reading of the thesis's "contour points".  For two intersecting discs the thesis
lists six contour points that "line up to be the contour and possible paths
around the two discs", and a convex contour that "always holds".  We read the
contour of a disc set as the boundary of its convex hull and its contour points
as the end points and mid points of the hull arcs: for two overlapping discs
these are the four tangent points of the outer common tangents and the two arc
mid points, six points in convex position.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components as _cc

from swarmshaper.planning.discs import (
    _ANG_TOL,
    TWO_PI,
    _complement,
    _merge,
    _row_complements,
    _split,
    as_discs,
    intersecting_pairs,
    neighbour_lists,
)

__all__ = [
    "ClusterResult",
    "DiscHull",
    "connected_components",
    "disc_hull",
    "hull_arc_intervals",
    "identify_clusters",
    "boundary_loops",
    "segment_test",
    "separating_component",
]


def connected_components(
    discs: np.ndarray, *, strict: bool = False, tol: float = 0.0
) -> list[np.ndarray]:
    """Conglomerates: connected components of the overlap graph.

    Parameters
    ----------
    discs
        ``(n, 3)`` discs.
    strict
        If true only discs whose interiors overlap are joined; by default tangent
        discs are joined too (no path can pass between them), with ``tol`` slack.
    tol
        Distance slack (m) for tangency.

    Returns
    -------
    list of np.ndarray
        Sorted index arrays, ordered by their smallest index.
    """
    discs = as_discs(discs)
    n = len(discs)
    if n == 0:
        return []
    pairs = intersecting_pairs(discs, strict=strict, tol=tol)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = _cc(graph, directed=False)
    comps: dict[int, list[int]] = {}
    for k, lab in enumerate(labels):
        comps.setdefault(int(lab), []).append(k)
    return sorted((np.array(v) for v in comps.values()), key=lambda a: int(a[0]))


@dataclass(frozen=True, eq=False)
class DiscHull:
    """Convex hull of a set of discs.

    Attributes
    ----------
    discs
        ``(n, 3)`` the full disc array the indices refer to.
    members
        ``(m,)`` indices of the discs whose hull this is.
    arcs
        ``(h, 3)`` hull arcs ``[disc, a, b]`` in counter-clockwise order, angles in
        radians with ``a < b <= a + 2 pi``; the outward normal of the hull at the
        point ``c + r (cos t, sin t)`` of an arc is ``(cos t, sin t)``.  Between
        consecutive arcs the hull boundary is a straight edge (an outer common
        tangent, possibly of zero length).
    """

    discs: np.ndarray
    members: np.ndarray
    arcs: np.ndarray

    @property
    def hull_discs(self) -> np.ndarray:
        """Sorted indices of the discs that touch the hull boundary."""
        return np.unique(self.arcs[:, 0].astype(int))

    def arc_points(self) -> tuple[np.ndarray, np.ndarray]:
        """Start and end points ``(h, 2)`` of each hull arc."""
        d = self.discs[self.arcs[:, 0].astype(int)]
        a, b = self.arcs[:, 1], self.arcs[:, 2]
        p = d[:, :2] + d[:, 2:3] * np.column_stack([np.cos(a), np.sin(a)])
        q = d[:, :2] + d[:, 2:3] * np.column_stack([np.cos(b), np.sin(b)])
        return p, q

    def contour_points(self) -> np.ndarray:
        """The contour points ``Q``: arc start, mid and end points, ``(k, 2)``, in order."""
        d = self.discs[self.arcs[:, 0].astype(int)]
        pts = []
        for (x, y, r), (_, a, b) in zip(d, self.arcs, strict=True):
            for t in (a, 0.5 * (a + b), b):
                pts.append((x + r * np.cos(t), y + r * np.sin(t)))
        pts_arr = np.array(pts)
        # drop consecutive repeats (zero-length edges between touching arcs)
        keep = np.ones(len(pts_arr), dtype=bool)
        keep[1:] = np.hypot(*(np.diff(pts_arr, axis=0)).T) > 1e-12 * self._scale()
        return pts_arr[keep]

    def edges(self) -> tuple[np.ndarray, np.ndarray]:
        """Straight hull edges: ``(h, 2)`` start points (end of arc k) and end points."""
        p, q = self.arc_points()
        return q, np.roll(p, -1, axis=0)

    def _scale(self) -> float:
        m = self.discs[self.members]
        return float(np.max(np.abs(m[:, :2])) + np.max(m[:, 2]))

    def contains(self, points: np.ndarray, *, tol: float = 0.0) -> np.ndarray:
        """Whether each point lies in the hull (within ``tol`` of it counts).

        Parameters
        ----------
        points
            ``(k, 2)``.

        Returns
        -------
        np.ndarray
            ``(k,)`` bool.
        """
        points = np.atleast_2d(np.asarray(points, dtype=float))
        return self.signed_distance(points) <= tol

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Distance from each point to the hull, negative inside (``(k,)``).

        Outside the hull the value is exact.  Inside it is the negated distance to
        the boundary, which is also exact because the hull is convex: it is the
        minimum over directions of ``h(theta) - u . p``.
        """
        points = np.atleast_2d(np.asarray(points, dtype=float))
        idx = self.arcs[:, 0].astype(int)
        d = self.discs[idx]
        best = np.full(len(points), np.inf)
        # distance to the arcs: radial if the direction lies within the arc
        for (x, y, r), (_, a, b) in zip(d, self.arcs, strict=True):
            v = points - (x, y)
            ang = np.mod(np.arctan2(v[:, 1], v[:, 0]) - a, TWO_PI)
            within = ang <= (b - a) + 1e-15
            rad = np.abs(np.hypot(v[:, 0], v[:, 1]) - r)
            best = np.where(within, np.minimum(best, rad), best)
        p, q = self.edges()
        p_all, q_all = self.arc_points()
        for k in range(len(p)):
            best = np.minimum(best, _point_segment_distance(points, p[k], q[k]))
            best = np.minimum(best, np.hypot(*(points - p_all[k]).T))
        inside = self._inside(points)
        return np.where(inside, -best, best)

    def _inside(self, points: np.ndarray) -> np.ndarray:
        idx = self.arcs[:, 0].astype(int)
        d = self.discs[idx]
        inside = np.zeros(len(points), dtype=bool)
        for x, y, r in d:
            inside |= np.hypot(points[:, 0] - x, points[:, 1] - y) < r
        p, q = self.arc_points()
        poly = np.stack([p, q], axis=1).reshape(-1, 2)  # boundary vertices in order
        if len(poly) >= 3:
            inside |= _in_convex_polygon(points, poly)
        return inside


def _point_segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    den = float(ab @ ab)
    if den == 0.0:
        return np.hypot(*(points - a).T)
    t = np.clip(((points - a) @ ab) / den, 0.0, 1.0)
    proj = a + t[:, None] * ab
    return np.hypot(*(points - proj).T)


def _in_convex_polygon(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Strictly inside a counter-clockwise convex polygon (repeated vertices allowed)."""
    e = np.roll(poly, -1, axis=0) - poly
    keep = np.hypot(e[:, 0], e[:, 1]) > 0
    a, e = poly[keep], e[keep]
    if len(a) < 3:
        return np.zeros(len(points), dtype=bool)
    cross = e[None, :, 0] * (points[:, None, 1] - a[None, :, 1]) - e[None, :, 1] * (
        points[:, None, 0] - a[None, :, 0]
    )
    return np.all(cross > 0, axis=1)


def hull_arc_intervals(discs: np.ndarray, i: int, members: np.ndarray) -> np.ndarray:
    """Normal-angle intervals where disc ``i`` supports the hull of ``members``.

    Disc ``j`` beats disc ``i`` in direction ``u(t)`` when its support value is
    larger: ``(c_j - c_i) . u > r_i - r_j``, an open arc of directions around the
    direction of ``c_j - c_i``.  The hull arcs of ``i`` are the complement of the
    union of those arcs.

    Returns
    -------
    np.ndarray
        ``(p, 2)`` interval set in ``[0, 2 pi]``.
    """
    others = members[members != i]
    if len(others) == 0:
        return np.array([[0.0, TWO_PI]])
    v = discs[others, :2] - discs[i, :2]
    d = np.hypot(v[:, 0], v[:, 1])
    dr = discs[i, 2] - discs[others, 2]
    tol = 1e-12 * (np.max(np.abs(discs[members])) + 1.0)
    # identical discs: the lower index supports the hull
    same = (d <= tol) & (np.abs(dr) <= tol)
    if np.any(same & (others < i)):
        return np.zeros((0, 2))
    if np.any(-dr > d + tol):  # disc i strictly inside another disc
        return np.zeros((0, 2))
    beats = (dr < d - tol) & ~same
    if not np.any(beats):
        return np.array([[0.0, TWO_PI]])
    half = np.arccos(np.clip(dr[beats] / d[beats], -1.0, 1.0))
    phi = np.arctan2(v[beats, 1], v[beats, 0])
    return _complement(_merge(_split(phi, half), tol=0.0), tol=1e-12)


def disc_hull(discs: np.ndarray, members: np.ndarray | None = None) -> DiscHull:
    """Convex hull of the discs ``members`` (all discs by default).

    Parameters
    ----------
    discs
        ``(n, 3)`` discs.
    members
        Indices of the discs to hull.
    """
    discs = as_discs(discs)
    members = np.arange(len(discs)) if members is None else np.asarray(members, dtype=int)
    rows = []
    for i in members:
        for a, b in hull_arc_intervals(discs, int(i), members):
            rows.append((int(i), a, b))
    arcs = np.array(rows, dtype=float).reshape(-1, 3)
    arcs = arcs[np.argsort(arcs[:, 1], kind="stable")]
    # join an arc ending at 2 pi with the same disc's arc starting at 0
    if len(arcs) > 1 and arcs[0, 1] <= 1e-12 and arcs[-1, 2] >= TWO_PI - 1e-12:
        if int(arcs[0, 0]) == int(arcs[-1, 0]):
            first = arcs[0].copy()
            arcs = arcs[1:].copy()
            arcs[-1, 2] = first[2] + TWO_PI
    return DiscHull(discs=discs, members=members, arcs=arcs)


def disc_hulls(discs: np.ndarray, comps: list[np.ndarray]) -> list[DiscHull]:
    """:func:`disc_hull` ``(discs, comp)`` for each of ``comps``, at once (identical arcs).

    :func:`hull_arc_intervals` of every member against the other members of its
    conglomerate, pair by pair with the same arithmetic, and the unions and
    complements row by row (:func:`~swarmshaper.planning.discs._row_complements`).
    """
    discs = as_discs(discs)
    comps = [np.asarray(c, dtype=int) for c in comps]
    if not comps:
        return []
    sizes = np.array([len(c) for c in comps], dtype=int)
    mem = np.concatenate(comps)
    n_rows = len(mem)
    rstart = np.cumsum(sizes) - sizes
    ccomp = np.repeat(np.arange(len(comps)), sizes)
    # each member against every other member of its conglomerate, in member order
    per = sizes[ccomp]
    row = np.repeat(np.arange(n_rows), per)
    off = np.arange(per.sum()) - np.repeat(np.cumsum(per) - per, per)
    oth_pos = rstart[ccomp[row]] + off
    keep = oth_pos != row
    row, oth = row[keep], mem[oth_pos[keep]]
    me = mem[row]
    tol_c = np.array([1e-12 * (np.max(np.abs(discs[c])) + 1.0) for c in comps])
    tol = tol_c[ccomp[row]]
    v = discs[oth, :2] - discs[me, :2]
    d = np.hypot(v[:, 0], v[:, 1])
    dr = discs[me, 2] - discs[oth, 2]
    same = (d <= tol) & (np.abs(dr) <= tol)
    empty = np.zeros(n_rows, dtype=bool)  # no hull arc (the early returns)
    empty[row[same & (oth < me)]] = True
    empty[row[-dr > d + tol]] = True
    beats = (dr < d - tol) & ~same
    beaten = np.zeros(n_rows, dtype=bool)
    beaten[row[beats]] = True
    brow = row[beats]
    with np.errstate(divide="ignore", invalid="ignore"):  # concentric: such rows are empty
        half = np.arccos(np.clip(dr[beats] / d[beats], -1.0, 1.0))
    phi = np.arctan2(v[beats, 1], v[beats, 0])
    empty[brow[half >= np.pi - _ANG_TOL]] = True  # _split gives the whole circle
    lo = np.mod(phi - half, TWO_PI)
    hi = lo + 2.0 * half
    wrap = hi > TWO_PI
    prow = np.concatenate([brow[~wrap], brow[wrap], brow[wrap]])
    plo = np.concatenate([lo[~wrap], lo[wrap], np.zeros(int(wrap.sum()))])
    phh = np.concatenate([hi[~wrap], np.full(int(wrap.sum()), TWO_PI), hi[wrap] - TWO_PI])
    k = ~empty[prow]
    sets = _row_complements(prow[k], plo[k], phh[k], 0.0, 1e-12) if k.any() else {}
    whole = np.array([[0.0, TWO_PI]])
    out = []
    for c, comp in enumerate(comps):
        rows = []
        for j in range(int(rstart[c]), int(rstart[c] + sizes[c])):
            if empty[j]:
                continue
            for a, b in sets[j] if beaten[j] else whole:
                rows.append((int(mem[j]), a, b))
        arcs = np.array(rows, dtype=float).reshape(-1, 3)
        arcs = arcs[np.argsort(arcs[:, 1], kind="stable")]
        # as disc_hull: join an arc ending at 2 pi with the same disc's arc from 0
        if len(arcs) > 1 and arcs[0, 1] <= 1e-12 and arcs[-1, 2] >= TWO_PI - 1e-12:
            if int(arcs[0, 0]) == int(arcs[-1, 0]):
                first = arcs[0].copy()
                arcs = arcs[1:].copy()
                arcs[-1, 2] = first[2] + TWO_PI
        out.append(DiscHull(discs=discs, members=comp, arcs=arcs))
    return out


def segment_test(c1: DiscHull, c2: DiscHull, *, tol: float | None = None) -> bool:
    """The convexity test of Figure 6.9 between two conglomerates.

    For every edge ``Q_a Q_b`` of the contour polygon of ``c2`` that is not
    completely inside ``c1``, the contour points of ``c1`` must not fall on both
    sides of the line ``Q_a Q_b``; the test is applied both ways round.

    Returns
    -------
    bool
        True if the two conglomerates may form one convex cluster.
    """
    if tol is None:
        tol = 1e-9 * max(c1._scale(), c2._scale())
    for a, b in ((c1, c2), (c2, c1)):
        qa = b.contour_points()
        pa = a.contour_points()
        if len(qa) < 2:
            continue
        q1, q2 = qa, np.roll(qa, -1, axis=0)
        inside = a.contains(q1, tol=tol) & a.contains(q2, tol=tol)
        for k in np.flatnonzero(~inside):
            e = q2[k] - q1[k]
            ln = float(np.hypot(*e))
            if ln <= tol:
                continue
            side = (e[0] * (pa[:, 1] - q1[k, 1]) - e[1] * (pa[:, 0] - q1[k, 0])) / ln
            if side.max() > tol and side.min() < -tol:
                return False
    return True


@dataclass(frozen=True, eq=False)
class ClusterResult:
    """Output of :func:`identify_clusters`.

    Attributes
    ----------
    components
        Conglomerates (connected components), sorted index arrays.
    convex
        Convex clusters, sorted tuples of disc indices; clusters may share discs.
    non_convex
        Indices into ``components`` of the conglomerates that are not a single
        convex cluster.
    """

    components: list[np.ndarray]
    convex: list[tuple[int, ...]]
    non_convex: list[int]


def identify_clusters(discs: np.ndarray, *, tol: float | None = None) -> ClusterResult:
    """Convex clusters by growth from every disc (Section 6.3).

    From each disc ``P``: repeatedly take the overlapping disc ``D`` nearest to the
    current set ``S`` and accept it if :func:`segment_test` passes between the
    hull of ``S`` and the hull of ``D`` with its nearest overlapping member of
    ``S`` (a two-disc conglomerate); continue until no disc is accepted.  The
    thesis enumerates every growth order; the greedy nearest-first order used here
    is cheaper and gives the same clusters on the examples we tried.  Repeated
    clusters and clusters contained in a larger one are dropped.

    Parameters
    ----------
    discs
        ``(n, 3)`` discs, normally already filtered (:func:`filter_discs`).
    tol
        Side-test tolerance in metres (default ``1e-9`` times the scene scale).
    """
    discs = as_discs(discs)
    comps = connected_components(discs, strict=True)
    nbrs = neighbour_lists(discs, strict=True)
    found: set[tuple[int, ...]] = set()
    for p in range(len(discs)):
        s = [p]
        hull = disc_hull(discs, np.array(s))
        rejected: set[int] = set()
        while True:
            cand = sorted(
                {int(j) for k in s for j in nbrs[k]} - set(s) - rejected,
                key=lambda j: float(np.min(np.hypot(*(discs[s, :2] - discs[j, :2]).T))),
            )
            added = False
            for j in cand:
                sj = np.array(s)
                near = sj[np.isin(sj, nbrs[j])]
                partner = int(near[np.argmin(np.hypot(*(discs[near, :2] - discs[j, :2]).T))])
                pair = disc_hull(discs, np.array([partner, j]))
                if segment_test(hull, pair, tol=tol):
                    s.append(j)
                    hull = disc_hull(discs, np.array(s))
                    added = True
                    break
                rejected.add(j)
            if not added:
                break
        found.add(tuple(sorted(s)))
    clusters = sorted(found, key=lambda c: (-len(c), c))
    maximal: list[tuple[int, ...]] = []
    for c in clusters:
        if not any(set(c) <= set(m) for m in maximal):
            maximal.append(c)
    maximal.sort()
    non_convex = [
        k for k, comp in enumerate(comps) if tuple(int(v) for v in comp) not in set(maximal)
    ]
    return ClusterResult(components=comps, convex=maximal, non_convex=non_convex)


def boundary_loops(
    discs: np.ndarray, arcs: list[np.ndarray], *, tol: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Chain the uncovered arcs into the closed loops of the union's boundary.

    Every uncovered arc ends where another begins (at an intersection point of
    two circles); arcs are grouped by joining each end point to the start point
    nearest to it.

    Parameters
    ----------
    discs
        ``(n, 3)`` discs.
    arcs
        Per disc, uncovered arcs (interval sets in ``[0, 2 pi]``).
    tol
        Largest distance (m) between an end point and the start point it joins.

    Returns
    -------
    rows
        ``(m, 3)`` arcs ``[disc, a, b]`` (pieces split at angle 0 are joined).
    group
        ``(m,)`` loop id of each arc.
    closed
        ``(g,)`` bool, per loop id, whether the arcs of the loop were matched one to
        one (each end to a start within ``tol``, each start used once), so that the
        loop is a union of closed curves.
    """
    from scipy.spatial import cKDTree

    rows = []
    for i, iv in enumerate(arcs):
        iv = np.asarray(iv).reshape(-1, 2)
        if len(iv) == 0 or (len(iv) == 1 and iv[0, 1] - iv[0, 0] >= TWO_PI - 1e-15):
            continue  # no arcs, or a full circle (its own loop, winding 0 from outside)
        pieces = [list(r) for r in iv]
        if len(pieces) > 1 and pieces[0][0] <= 0.0 and pieces[-1][1] >= TWO_PI:
            first = pieces.pop(0)
            pieces[-1][1] = first[1] + TWO_PI
        rows.extend((i, a, b) for a, b in pieces)
    rows_a = np.array(rows, dtype=float).reshape(-1, 3)
    m = len(rows_a)
    if m == 0:
        return rows_a, np.zeros(0, dtype=int), np.zeros(0, dtype=bool)
    d = discs[rows_a[:, 0].astype(int)]

    def pt(t: np.ndarray) -> np.ndarray:
        return d[:, :2] + d[:, 2:3] * np.column_stack([np.cos(t), np.sin(t)])

    starts, ends = pt(rows_a[:, 1]), pt(rows_a[:, 2])
    dist, nxt = cKDTree(starts).query(ends)
    parent = np.arange(m)

    def find(k: int) -> int:
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    for k in range(m):
        if dist[k] <= tol:
            ra, rb = find(k), find(int(nxt[k]))
            if ra != rb:
                parent[max(ra, rb)] = min(ra, rb)
    root = np.array([find(k) for k in range(m)])
    _, group = np.unique(root, return_inverse=True)
    closed = np.ones(group.max() + 1, dtype=bool)
    closed[group[dist > tol]] = False
    # the matching must be one-to-one, so that each loop is a union of cycles
    hits = np.bincount(nxt[dist <= tol], minlength=m)
    closed[group[hits != 1]] = False
    return rows_a, group, closed


def _winding(discs: np.ndarray, rows: np.ndarray, group: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Winding number of each loop around ``p`` (a point outside every disc)."""
    d = discs[rows[:, 0].astype(int)]
    a0 = np.arctan2(
        d[:, 1] + d[:, 2] * np.sin(rows[:, 1]) - p[1], d[:, 0] + d[:, 2] * np.cos(rows[:, 1]) - p[0]
    )
    a1 = np.arctan2(
        d[:, 1] + d[:, 2] * np.sin(rows[:, 2]) - p[1], d[:, 0] + d[:, 2] * np.cos(rows[:, 2]) - p[0]
    )
    # seen from outside its disc an arc subtends less than pi, so the wrapped
    # difference is its swept angle
    sweep = np.angle(np.exp(1j * (a1 - a0)))
    out = np.zeros(group.max() + 1 if len(group) else 0)
    np.add.at(out, group, sweep)
    return out / TWO_PI


def separating_component(
    discs: np.ndarray,
    components: list[np.ndarray],
    arcs: list[np.ndarray],
    p: np.ndarray,
    q: np.ndarray,
    *,
    tol: float = 1e-7,
) -> int | None:
    """A conglomerate whose boundary separates points ``p`` and ``q``, if any.

    The boundary of the union consists of closed loops (:func:`boundary_loops`).
    The winding number of a closed loop is the same at any two points joined by a
    path that avoids the loop; a path in the free space avoids every loop.  So if
    some loop winds a different number of times around ``p`` and around ``q``, no
    free path joins them.  Conversely, if ``p`` lies in a hole of a conglomerate
    and ``q`` does not lie in the same hole, the loop bounding that hole winds
    around exactly one of them.  The test is therefore exact whenever the loops
    are chained correctly; loops that could not be closed are ignored (which can
    only make the answer None, never a wrong separation).

    Parameters
    ----------
    discs
        ``(n, 3)`` discs.
    components
        Conglomerates (index arrays) partitioning the discs.
    arcs
        Per disc, the uncovered arcs (interval sets in ``[0, 2 pi]``).
    p, q
        ``(2,)`` points outside every disc.
    tol
        End-point matching tolerance (m) for chaining the loops.

    Returns
    -------
    int or None
        Index into ``components`` of a separating conglomerate, or None.
    """
    if len(discs) == 0:
        return None
    rows, group, closed = boundary_loops(discs, arcs, tol=tol)
    if len(rows) == 0:
        return None
    wp = _winding(discs, rows, group, np.asarray(p, dtype=float))
    wq = _winding(discs, rows, group, np.asarray(q, dtype=float))
    integral = (np.abs(wp - np.round(wp)) < 1e-6) & (np.abs(wq - np.round(wq)) < 1e-6)
    sep = np.flatnonzero(closed & integral & (np.round(wp) != np.round(wq)))
    if len(sep) == 0:
        return None
    label = np.empty(len(discs), dtype=int)
    for c, comp in enumerate(components):
        label[comp] = c
    first_arc = int(np.flatnonzero(group == sep[0])[0])
    return int(label[int(rows[first_arc, 0])])
