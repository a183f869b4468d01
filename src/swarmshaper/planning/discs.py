"""Exact geometry of disc obstacles (Section 6.2).

A disc set is an ``(n, 3)`` array of rows ``[x, y, r]``.  Everything here is
exact up to floating point: areas are sums of closed-form arc integrals, never
pixel or polygon approximations.

The central tool is the angular description of a circle's boundary.  For a
circle ``i`` and another disc ``j`` the points of circle ``i`` lying inside disc
``j`` form one closed angular interval (possibly empty or the whole circle).
Unions and intersections of such intervals give

* the *uncovered arcs* of a circle (not inside any other disc), whose Green's
  theorem integrals sum to the area of the union of the discs;
* the arcs of a circle lying inside *all* other discs, which bound the common
  (intersection) area of Figure 6.5.

For an arc of circle ``(c, r)`` from angle ``a`` to ``b`` the Green's integral
``1/2 \\oint (x dy - y dx)`` equals ``1/2 cross(P_a, P_b) + r^2/2 (d - sin d)`` with
``d = b - a``: the shoelace term of the chord ``P_a P_b`` (an edge of the polygon
``Q_1 Q_2 ... Q_k`` of Figure 6.5) plus the circular segment cut off by that chord.
Summed around a region this is exactly the thesis's decomposition "polygon plus
arched areas".
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

__all__ = [
    "TWO_PI",
    "FilterResult",
    "as_discs",
    "circle_intersections",
    "common_area",
    "covered_intervals",
    "exclusive_area",
    "filter_discs",
    "intersecting_pairs",
    "is_covered",
    "lens_area",
    "neighbour_lists",
    "touching_pairs",
    "pairwise_intersections",
    "uncovered_arcs",
    "union_area",
    "unique_discs",
]

TWO_PI = 2.0 * np.pi
_ANG_TOL = 1e-10  # angular slack (rad) below which a gap between covered arcs is closed


def as_discs(discs: np.ndarray | Sequence[Sequence[float]]) -> np.ndarray:
    """Return ``discs`` as a float ``(n, 3)`` array (no validation of values).

    Parameters
    ----------
    discs
        ``(n, 3)`` rows ``[x, y, r]``; an empty sequence gives shape ``(0, 3)``.
    """
    arr = np.asarray(discs, dtype=float)
    if arr.size == 0:
        return np.zeros((0, 3))
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"discs must have shape (n, 3), got {arr.shape}")
    return arr


# ---------------------------------------------------------------------------
# pairwise geometry
# ---------------------------------------------------------------------------


def circle_intersections(d1: Sequence[float], d2: Sequence[float]) -> np.ndarray:
    """Intersection points of two circles.

    Parameters
    ----------
    d1, d2
        ``[x, y, r]`` of each circle.

    Returns
    -------
    np.ndarray
        ``(m, 2)`` with ``m = 0`` (disjoint, nested or concentric), ``1`` (tangent)
        or ``2``.  The two points are ordered so that the first lies to the left of
        the centre line ``c1 -> c2``.
    """
    x1, y1, r1 = (float(v) for v in d1)
    x2, y2, r2 = (float(v) for v in d2)
    dx, dy = x2 - x1, y2 - y1
    d = float(np.hypot(dx, dy))
    if d == 0.0 or d > r1 + r2 or d < abs(r1 - r2):
        return np.zeros((0, 2))
    a = (r1 * r1 - r2 * r2 + d * d) / (2.0 * d)  # distance from c1 to the chord
    h2 = r1 * r1 - a * a
    ex, ey = dx / d, dy / d
    px, py = x1 + a * ex, y1 + a * ey
    if h2 <= (1e-14 * max(r1, r2)) ** 2:
        return np.array([[px, py]])
    h = np.sqrt(h2)
    return np.array([[px - h * ey, py + h * ex], [px + h * ey, py - h * ex]])


def intersecting_pairs(discs: np.ndarray, *, strict: bool = True, tol: float = 0.0) -> np.ndarray:
    """All pairs ``(i, j)``, ``i < j``, of discs that overlap.

    Parameters
    ----------
    discs
        ``(n, 3)`` discs.
    strict
        If true, count only pairs whose interiors overlap (``d < r_i + r_j``);
        otherwise tangent pairs (``d <= r_i + r_j + tol``) count too.
    tol
        Distance slack (m) for counting a pair as tangent (``strict=False`` only).

    Returns
    -------
    np.ndarray
        ``(p, 2)`` int array, sorted lexicographically.
    """
    discs = as_discs(discs)
    n = len(discs)
    if n < 2:
        return np.zeros((0, 2), dtype=int)
    tree = cKDTree(discs[:, :2])
    pairs = tree.query_pairs(2.0 * float(discs[:, 2].max()) + tol, output_type="ndarray")
    if len(pairs) == 0:
        return np.zeros((0, 2), dtype=int)
    i, j = pairs[:, 0], pairs[:, 1]
    d = np.hypot(*(discs[j, :2] - discs[i, :2]).T)
    rsum = discs[i, 2] + discs[j, 2]
    keep = d < rsum if strict else d <= rsum + tol
    out = np.sort(pairs[keep], axis=1)
    return out[np.lexsort((out[:, 1], out[:, 0]))]


def touching_pairs(discs: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Pairs of discs touching from outside (``|d - r_i - r_j| <= tol``) and the touch points.

    Returns
    -------
    pairs
        ``(p, 2)`` int array.
    points
        ``(p, 2)`` touch points ``c_i + r_i (c_j - c_i) / (r_i + r_j)``.
    """
    discs = as_discs(discs)
    pairs = intersecting_pairs(discs, strict=False, tol=tol)
    if len(pairs) == 0:
        return pairs, np.zeros((0, 2))
    i, j = pairs[:, 0], pairs[:, 1]
    v = discs[j, :2] - discs[i, :2]
    d = np.hypot(v[:, 0], v[:, 1])
    rsum = discs[i, 2] + discs[j, 2]
    t = np.abs(d - rsum) <= tol
    pairs, v, rsum, i = pairs[t], v[t], rsum[t], i[t]
    pts = discs[i, :2] + (discs[i, 2] / rsum)[:, None] * v
    return pairs, pts


def neighbour_lists(discs: np.ndarray, *, strict: bool = True) -> list[np.ndarray]:
    """For each disc, the indices of the discs overlapping it (see :func:`intersecting_pairs`).

    Returns
    -------
    list of np.ndarray
        ``n`` sorted int arrays.
    """
    discs = as_discs(discs)
    n = len(discs)
    pairs = intersecting_pairs(discs, strict=strict)
    if len(pairs) == 0:
        return [np.zeros(0, dtype=int) for _ in range(n)]
    both = np.concatenate([pairs, pairs[:, ::-1]])
    both = both[np.lexsort((both[:, 1], both[:, 0]))]
    starts = np.searchsorted(both[:, 0], np.arange(n + 1))
    return [both[starts[k] : starts[k + 1], 1] for k in range(n)]


def pairwise_intersections(discs: np.ndarray) -> list[tuple[int, int, np.ndarray]]:
    """Intersection points of every pair of overlapping circles.

    Returns
    -------
    list of (i, j, points)
        ``points`` is ``(m, 2)`` as in :func:`circle_intersections` (``m`` is 2
        except for tangency); nested pairs are omitted.
    """
    discs = as_discs(discs)
    out = []
    for i, j in intersecting_pairs(discs, strict=False):
        pts = circle_intersections(discs[i], discs[j])
        if len(pts):
            out.append((int(i), int(j), pts))
    return out


def lens_area(d1: Sequence[float], d2: Sequence[float]) -> float:
    """Closed-form common area of two discs (the ``S_12`` of Figure 6.2)."""
    x1, y1, r1 = (float(v) for v in d1)
    x2, y2, r2 = (float(v) for v in d2)
    d = float(np.hypot(x2 - x1, y2 - y1))
    if d >= r1 + r2:
        return 0.0
    if d <= abs(r1 - r2):
        return float(np.pi * min(r1, r2) ** 2)
    a1 = np.arccos(np.clip((d * d + r1 * r1 - r2 * r2) / (2 * d * r1), -1, 1))
    a2 = np.arccos(np.clip((d * d + r2 * r2 - r1 * r1) / (2 * d * r2), -1, 1))
    return float(r1 * r1 * (a1 - np.sin(2 * a1) / 2) + r2 * r2 * (a2 - np.sin(2 * a2) / 2))


# ---------------------------------------------------------------------------
# angular interval sets on a circle
# ---------------------------------------------------------------------------
# An interval set is an (m, 2) array of disjoint [a, b] with 0 <= a < b <= 2 pi,
# sorted by a.  Intervals wrapping through angle 0 are stored split in two.


def _norm(a: np.ndarray) -> np.ndarray:
    return np.mod(a, TWO_PI)


def _split(centre: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Interval set of the arcs ``[centre - half, centre + half]`` (half in [0, pi])."""
    if np.any(half >= np.pi - _ANG_TOL):
        return np.array([[0.0, TWO_PI]])
    lo = _norm(centre - half)
    hi = lo + 2.0 * half
    wrap = hi > TWO_PI
    n, w = len(lo), int(np.count_nonzero(wrap))
    # the rows [lo, hi] that do not wrap, then [lo, 2 pi] and [0, hi - 2 pi] of those that do
    out = np.empty((n + w, 2))
    out[: n - w, 0] = lo[~wrap]
    out[: n - w, 1] = hi[~wrap]
    out[n - w : n, 0] = lo[wrap]
    out[n - w : n, 1] = TWO_PI
    out[n:, 0] = 0.0
    out[n:, 1] = hi[wrap] - TWO_PI
    return out


def _merge(iv: np.ndarray, tol: float = _ANG_TOL) -> np.ndarray:
    """Union of intervals, closing gaps shorter than ``tol``."""
    if len(iv) == 0:
        return np.zeros((0, 2))
    iv = iv[np.argsort(iv[:, 0], kind="stable")]
    # running maximum of ends decides where a new block starts
    ends = np.maximum.accumulate(iv[:, 1])
    new_block = np.empty(len(iv), dtype=bool)
    new_block[0] = True
    new_block[1:] = iv[1:, 0] > ends[:-1] + tol
    block_id = np.cumsum(new_block) - 1
    starts = iv[new_block, 0]
    block_ends = np.zeros(len(starts))
    np.maximum.at(block_ends, block_id, iv[:, 1])
    return np.column_stack([starts, block_ends])


def _complement(iv: np.ndarray, tol: float = _ANG_TOL) -> np.ndarray:
    """Complement in ``[0, 2 pi]`` of a merged interval set, dropping slivers < tol."""
    if len(iv) == 0:
        return np.array([[0.0, TWO_PI]])
    a = np.concatenate([[0.0], iv[:, 1]])
    b = np.concatenate([iv[:, 0], [TWO_PI]])
    keep = b - a > tol
    return np.column_stack([a[keep], b[keep]])


def _intersect(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Intersection of two merged interval sets."""
    if len(p) == 0 or len(q) == 0:
        return np.zeros((0, 2))
    lo = np.maximum(p[:, None, 0], q[None, :, 0])
    hi = np.minimum(p[:, None, 1], q[None, :, 1])
    ok = hi > lo
    out = np.column_stack([lo[ok], hi[ok]])
    return out[np.argsort(out[:, 0])] if len(out) else np.zeros((0, 2))


def covered_intervals(
    discs: np.ndarray, i: int, others: np.ndarray
) -> tuple[np.ndarray, bool, bool]:
    """Angular intervals of circle ``i`` lying inside each disc of ``others``.

    Parameters
    ----------
    discs
        ``(n, 3)`` discs.
    i
        The circle.
    others
        ``(m,)`` indices of other discs (``i`` itself must not be among them).

    Returns
    -------
    intervals
        ``(p, 2)`` unmerged interval set: the union of the per-disc closed arcs
        ``[phi - alpha, phi + alpha]`` of the circles that cross circle ``i``.
    full
        True if some disc of ``others`` contains disc ``i`` (so circle ``i`` is
        inside it entirely).
    disjoint
        True if some disc of ``others`` misses circle ``i`` entirely, i.e. is
        disjoint from disc ``i`` or nested strictly inside it.  Used by the
        intersection (common area) computation.
    """
    others = np.asarray(others, dtype=int)
    if len(others) == 0:
        return np.zeros((0, 2)), False, False
    ci, ri = discs[i, :2], discs[i, 2]
    v = discs[others, :2] - ci
    d = np.hypot(v[:, 0], v[:, 1])
    rj = discs[others, 2]
    scale = max(ri, 1e-300)
    contains_i = d + ri <= rj + 1e-12 * scale
    misses = (d >= ri + rj) | (d + rj <= ri - 1e-12 * scale)
    cross = ~contains_i & ~misses
    if not np.any(cross):
        return np.zeros((0, 2)), bool(np.any(contains_i)), bool(np.any(misses))
    dc, rc = d[cross], rj[cross]
    # law of cosines: points of circle i inside disc j are within alpha of the
    # direction phi towards c_j
    cosa = (ri * ri + dc * dc - rc * rc) / (2.0 * ri * dc)
    alpha = np.arccos(np.clip(cosa, -1.0, 1.0))
    phi = np.arctan2(v[cross, 1], v[cross, 0])
    return _split(phi, alpha), bool(np.any(contains_i)), bool(np.any(misses))


def uncovered_arcs(discs: np.ndarray, i: int, others: np.ndarray) -> np.ndarray:
    """Arcs of circle ``i`` not inside any disc of ``others`` (interval set, may be empty)."""
    iv, full, _ = covered_intervals(discs, i, others)
    if full:
        return np.zeros((0, 2))
    return _complement(_merge(iv))


def uncovered_arcs_all(discs: np.ndarray, nbrs: list[np.ndarray]) -> list[np.ndarray]:
    """:func:`uncovered_arcs` ``(discs, i, nbrs[i])`` for every disc ``i``, all at once.

    The same arithmetic as :func:`covered_intervals`, :func:`_split`,
    :func:`_merge` and :func:`_complement`, pair by pair and row by row (the
    running maximum of :func:`_merge` is taken along the rows of a padded
    matrix, so no value is shifted or rounded differently): the results are
    identical, without a Python loop over the discs.

    Parameters
    ----------
    discs
        ``(n, 3)`` discs.
    nbrs
        ``n`` index arrays, none containing its own disc (as :func:`neighbour_lists`).
    """
    n = len(discs)
    if n == 0:
        return []
    cnt = np.array([len(b) for b in nbrs], dtype=int)
    row = np.repeat(np.arange(n), cnt)
    oth = np.concatenate(nbrs).astype(int) if cnt.sum() else np.zeros(0, dtype=int)
    ci, ri = discs[row, :2], discs[row, 2]
    v = discs[oth, :2] - ci
    d = np.hypot(v[:, 0], v[:, 1])
    rj = discs[oth, 2]
    scale = np.maximum(ri, 1e-300)
    contains_i = d + ri <= rj + 1e-12 * scale
    misses = (d >= ri + rj) | (d + rj <= ri - 1e-12 * scale)
    cross = ~contains_i & ~misses
    empty = np.zeros(n, dtype=bool)  # rows with no uncovered arc
    empty[row[contains_i]] = True
    crow, dc, rc, ric = row[cross], d[cross], rj[cross], ri[cross]
    cosa = (ric * ric + dc * dc - rc * rc) / (2.0 * ric * dc)
    alpha = np.arccos(np.clip(cosa, -1.0, 1.0))
    phi = np.arctan2(v[cross, 1], v[cross, 0])
    empty[crow[alpha >= np.pi - _ANG_TOL]] = True  # _split gives the whole circle
    lo = _norm(phi - alpha)
    hi = lo + 2.0 * alpha
    wrap = hi > TWO_PI
    prow = np.concatenate([crow[~wrap], crow[wrap], crow[wrap]])
    plo = np.concatenate([lo[~wrap], lo[wrap], np.zeros(int(wrap.sum()))])
    phi_ = np.concatenate([hi[~wrap], np.full(int(wrap.sum()), TWO_PI), hi[wrap] - TWO_PI])
    keep = ~empty[prow]
    out = [np.zeros((0, 2)) if empty[i] else np.array([[0.0, TWO_PI]]) for i in range(n)]
    if keep.any():
        sets = _row_complements(prow[keep], plo[keep], phi_[keep], _ANG_TOL, _ANG_TOL)
        for r, iv in sets.items():
            out[r] = iv
    return out


def _row_complements(
    row: np.ndarray, lo: np.ndarray, hi: np.ndarray, merge_tol: float, comp_tol: float
) -> dict[int, np.ndarray]:
    """``_complement(_merge(arcs, merge_tol), comp_tol)`` of the arcs of each row, at once.

    Parameters
    ----------
    row, lo, hi
        Arcs ``[lo, hi]`` (within ``[0, 2 pi]``) and the row each belongs to.
    merge_tol, comp_tol
        The tolerances of :func:`_merge` and :func:`_complement`.

    Returns
    -------
    dict
        Row -> interval set, for every row with an arc; the same values as the
        per-row calls (the running maximum of :func:`_merge` is taken along the
        rows of a padded matrix, so nothing is shifted or rounded differently).
    """
    order = np.lexsort((lo, row))
    row, lo, hi = row[order], lo[order], hi[order]
    rows_u, rid, rcount = np.unique(row, return_inverse=True, return_counts=True)
    rstart = np.cumsum(rcount) - rcount
    pos = np.arange(len(row)) - rstart[rid]
    mat = np.full((len(rows_u), int(rcount.max())), -np.inf)
    mat[rid, pos] = hi
    run = np.maximum.accumulate(mat, axis=1)
    prev = np.where(pos > 0, run[rid, np.maximum(pos - 1, 0)], -np.inf)
    new = (pos == 0) | (lo > prev + merge_tol)
    first = np.flatnonzero(new)
    b_row, b_lo = row[first], lo[first]
    b_hi = np.maximum.reduceat(hi, first)
    # the complement: [0 or the previous end, start] before each block, [last end, 2 pi]
    head = np.r_[True, b_row[1:] != b_row[:-1]]
    a = np.where(head, 0.0, np.r_[0.0, b_hi[:-1]])
    last = np.r_[b_row[1:] != b_row[:-1], True]
    g_row = np.concatenate([b_row, b_row[last]])
    g_a = np.concatenate([a, b_hi[last]])
    g_b = np.concatenate([b_lo, np.full(int(last.sum()), TWO_PI)])
    g_k = np.concatenate([np.arange(len(b_row)), np.flatnonzero(last) + 0.5])  # order in row
    ok = g_b - g_a > comp_tol
    g_row, g_a, g_b, g_k = g_row[ok], g_a[ok], g_b[ok], g_k[ok]
    o = np.lexsort((g_k, g_row))
    g_row, g_a, g_b = g_row[o], g_a[o], g_b[o]
    starts = np.searchsorted(g_row, rows_u)
    ends = np.searchsorted(g_row, rows_u, side="right")
    return {
        r: np.column_stack([g_a[s0:s1], g_b[s0:s1]])
        for r, s0, s1 in zip(rows_u.tolist(), starts.tolist(), ends.tolist(), strict=True)
    }


def _arc_green(disc: np.ndarray, iv: np.ndarray) -> float:
    """Sum over arcs of ``1/2 (x dy - y dx)`` along circle ``disc`` (counter-clockwise).

    Each term is the chord's shoelace contribution (a polygon edge of Figure 6.5)
    plus the circular segment between chord and arc.
    """
    if len(iv) == 0:
        return 0.0
    cx, cy, r = disc
    a, b = iv[:, 0], iv[:, 1]
    pax, pay = cx + r * np.cos(a), cy + r * np.sin(a)
    pbx, pby = cx + r * np.cos(b), cy + r * np.sin(b)
    chord = 0.5 * (pax * pby - pay * pbx)
    dth = b - a
    segment = 0.5 * r * r * (dth - np.sin(dth))
    return float(np.sum(chord + segment))


# ---------------------------------------------------------------------------
# areas
# ---------------------------------------------------------------------------


def unique_discs(discs: np.ndarray, *, rtol: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    """Indices of distinct discs and, for every disc, the kept disc it duplicates.

    Two discs are duplicates when centres and radii agree to ``rtol`` times the
    scene scale; the lowest index of each group is kept.

    Returns
    -------
    keep
        ``(u,)`` sorted indices of the first disc of each group.
    rep
        ``(n,)`` index of the representative (kept) disc of each disc.
    """
    discs = as_discs(discs)
    n = len(discs)
    rep = np.arange(n)
    if n < 2:
        return rep.copy(), rep
    scale = float(np.max(np.abs(discs))) or 1.0
    tree = cKDTree(discs)
    pairs = tree.query_pairs(rtol * scale, output_type="ndarray")
    if len(pairs):
        # union-find so that chains of near-equal discs share one representative
        parent = np.arange(n)

        def find(k: int) -> int:
            while parent[k] != k:
                parent[k] = parent[parent[k]]
                k = parent[k]
            return k

        for a, b in pairs:
            ra, rb = find(int(a)), find(int(b))
            if ra != rb:
                parent[max(ra, rb)] = min(ra, rb)
        rep = np.array([find(k) for k in range(n)])
    keep = np.flatnonzero(rep == np.arange(n))
    return keep, rep


def union_area(discs: np.ndarray) -> float:
    """Exact area of the union of discs by Green's theorem on the boundary arcs.

    The boundary of the union is the set of uncovered arcs; integrating
    ``1/2 (x dy - y dx)`` counter-clockwise around every circle's uncovered arcs
    gives the outer boundary positively and the boundaries of holes negatively,
    so the sum is the area.

    Parameters
    ----------
    discs
        ``(n, 3)`` discs (duplicates allowed).
    """
    discs = as_discs(discs)
    if len(discs) == 0:
        return 0.0
    keep, _ = unique_discs(discs)
    discs = discs[keep]
    nbrs = neighbour_lists(discs)
    total = 0.0
    for i in range(len(discs)):
        total += _arc_green(discs[i], uncovered_arcs(discs, i, nbrs[i]))
    return float(total)


def common_area(discs: np.ndarray) -> float:
    """Exact common (intersection) area of any number of discs (Figure 6.5).

    The intersection is convex and bounded by the arcs of each circle that lie
    inside all the other discs.  Its area is the polygon through the arc end
    points ``Q_1 ... Q_k`` plus the circular segments over each chord, which is
    what :func:`_arc_green` sums.

    Parameters
    ----------
    discs
        ``(k, 3)`` discs, ``k >= 1`` (duplicates allowed).
    """
    discs = as_discs(discs)
    k = len(discs)
    if k == 0:
        raise ValueError("common_area needs at least one disc")
    keep, _ = unique_discs(discs)
    discs = discs[keep]
    k = len(discs)
    if k == 1:
        return float(np.pi * discs[0, 2] ** 2)
    if k == 2:
        return lens_area(discs[0], discs[1])
    total = 0.0
    idx = np.arange(k)
    for i in range(k):
        others = idx[idx != i]
        iv, _, disjoint = covered_intervals(discs, i, others)
        # a disc missing circle i: either the discs are disjoint (area 0) or it is
        # nested inside disc i, in which case circle i bounds nothing
        if disjoint:
            ci = discs[i]
            v = discs[others, :2] - ci[:2]
            d = np.hypot(v[:, 0], v[:, 1])
            if np.any(d >= ci[2] + discs[others, 2]):
                return 0.0
            continue
        # arcs of circle i inside every other disc: intersect the per-disc arcs
        inside = np.array([[0.0, TWO_PI]])
        ci = discs[i]
        for j in others:
            sub, full, _ = covered_intervals(discs, i, np.array([j]))
            if full:
                continue
            inside = _intersect(inside, _merge(sub, tol=0.0))
            if len(inside) == 0:
                break
        total += _arc_green(ci, inside)
    return float(max(total, 0.0))


def exclusive_area(
    discs: np.ndarray, i: int, *, method: str = "auto", max_neighbours: int = 10
) -> float:
    """Area of disc ``i`` not covered by any other disc (the ``S_i^{...}`` of Section 6.2).

    Parameters
    ----------
    discs
        ``(n, 3)`` discs.
    i
        The disc.
    method
        ``"inclusion-exclusion"``: the thesis's formula
        ``S_i - sum S_ij + sum S_ijk - ...`` over the discs overlapping ``i``;
        only sets of mutually overlapping discs contribute, so the sum runs over
        cliques of the overlap graph.  ``"union"``: ``area(U + i) - area(U)``
        with ``U`` the union of the overlapping discs.  ``"auto"`` uses
        inclusion-exclusion for at most ``max_neighbours`` overlapping discs.
    max_neighbours
        Size limit for inclusion-exclusion (its cost grows exponentially).
    """
    discs = as_discs(discs)
    nbr = neighbour_lists(discs)[i]
    if method == "auto":
        method = "inclusion-exclusion" if len(nbr) <= max_neighbours else "union"
    if method == "union":
        with_i = union_area(discs[np.concatenate([[i], nbr])])
        return float(max(with_i - union_area(discs[nbr]), 0.0))
    if method != "inclusion-exclusion":
        raise ValueError(f"unknown method {method!r}")
    if len(nbr) > max_neighbours:
        raise ValueError(f"disc {i} has {len(nbr)} overlapping discs (> {max_neighbours})")
    sub = discs[np.concatenate([[i], nbr])]
    m = len(nbr)
    adj = np.zeros((m + 1, m + 1), dtype=bool)
    for a, b in intersecting_pairs(sub):
        adj[a, b] = adj[b, a] = True
    total = float(np.pi * discs[i, 2] ** 2)
    # enumerate cliques containing disc 0 (= i) by extension in index order
    stack: list[tuple[tuple[int, ...], np.ndarray]] = [((0,), np.arange(1, m + 1))]
    while stack:
        members, cand = stack.pop()
        for pos, c in enumerate(cand):
            if not all(adj[c, q] for q in members):
                continue
            new = (*members, int(c))
            sign = -1.0 if len(new) % 2 == 0 else 1.0
            total += sign * common_area(sub[list(new)])
            stack.append((new, cand[pos + 1 :]))
    return float(max(total, 0.0))


# ---------------------------------------------------------------------------
# filtering
# ---------------------------------------------------------------------------


def is_covered(discs: np.ndarray, i: int, others: np.ndarray) -> bool:
    """Exact test: is disc ``i`` inside the union of the discs ``others``?

    Disc ``i`` is covered iff (a) its boundary circle is covered and (b) the union
    of ``others`` has no hole inside disc ``i``.  If (a) holds, an uncovered part
    of disc ``i`` would be a bounded component of the complement of the union,
    lying inside disc ``i``; its boundary consists of arcs of circles ``j`` that
    are not covered by the discs other than ``j`` and lie inside disc ``i``.  So
    (b) is checked by looking, on every circle ``j``, for an arc inside disc ``i``
    that no other disc of ``others`` covers.

    Parameters
    ----------
    discs
        ``(n, 3)`` discs.
    i
        The tested disc.
    others
        ``(m,)`` candidate covering discs (any superset of those overlapping ``i``
        is fine; non-overlapping ones are ignored).  Exact duplicates of disc
        ``i`` must not be included twice in the caller's bookkeeping: a duplicate
        covers ``i``.
    """
    others = np.asarray(others, dtype=int)
    others = others[others != i]
    if len(others) == 0:
        return False
    iv, full, _ = covered_intervals(discs, i, others)
    if full:
        return True
    if len(_complement(_merge(iv))) > 0:  # (a) part of the boundary is exposed
        return False
    ci, ri = discs[i, :2], discs[i, 2]
    for j in others:
        cj, rj = discs[j, :2], discs[j, 2]
        d = float(np.hypot(*(ci - cj)))
        if d >= ri + rj:
            continue
        # arc of circle j inside disc i
        if d + rj <= ri:
            inside = np.array([[0.0, TWO_PI]])
        elif d + ri <= rj:
            continue  # j contains i: handled by `full` above
        else:
            cosa = (rj * rj + d * d - ri * ri) / (2.0 * rj * d)
            alpha = float(np.arccos(np.clip(cosa, -1.0, 1.0)))
            phi = float(np.arctan2(ci[1] - cj[1], ci[0] - cj[0]))
            inside = _merge(_split(np.array([phi]), np.array([alpha])), tol=0.0)
        rest = others[others != j]
        jv, jfull, _ = covered_intervals(discs, int(j), rest)
        if jfull:
            continue
        exposed = _intersect(inside, _complement(_merge(jv)))
        if len(exposed) and np.any(exposed[:, 1] - exposed[:, 0] > 1e3 * _ANG_TOL):
            return False
    return True


@dataclass(frozen=True, eq=False)
class FilterResult:
    """Outcome of :func:`filter_discs`.

    Attributes
    ----------
    kept
        ``(k,)`` sorted indices of the valid (kept) discs.
    removed
        ``(n - k,)`` sorted indices of the invalid discs (covered by the kept ones).
    duplicate_of
        ``(n,)`` for each disc the index of the kept disc it exactly duplicates,
        or ``-1``.
    """

    kept: np.ndarray
    removed: np.ndarray
    duplicate_of: np.ndarray


def filter_discs(discs: np.ndarray) -> FilterResult:
    """Remove every disc that the union of the other discs covers (Section 6.2).

    A disc is invalid when its exclusive area is zero (the thesis prints the
    condition reversed).  Discs are examined from the smallest radius up, each
    against the discs still kept; removing one covered disc at a time never
    changes the union, so the kept discs have exactly the union of the input.
    The kept set is minimal (no kept disc is covered by the other kept discs,
    because each was tested against a superset of them) but, depending on the
    order, not necessarily the smallest possible.  Of a group of identical discs
    the lowest index is kept.

    Parameters
    ----------
    discs
        ``(n, 3)`` discs.
    """
    discs = as_discs(discs)
    n = len(discs)
    keep_u, rep = unique_discs(discs)
    dup = np.where(rep != np.arange(n), rep, -1)
    alive = np.zeros(n, dtype=bool)
    alive[keep_u] = True
    if n:
        nbrs = neighbour_lists(discs)
        # a disc whose circle is partly exposed by all its neighbours is exposed by any
        # subset of them, so is_covered would stop at its test (a): skip the call
        exposed = [len(u) > 0 for u in uncovered_arcs_all(discs, nbrs)]
        order = keep_u[np.lexsort((keep_u, discs[keep_u, 2]))]
        for i in order:
            if exposed[i]:
                continue
            cand = nbrs[i][alive[nbrs[i]]]
            if len(cand) and is_covered(discs, int(i), cand):
                alive[i] = False
    return FilterResult(
        kept=np.flatnonzero(alive), removed=np.flatnonzero(~alive), duplicate_of=dup
    )
