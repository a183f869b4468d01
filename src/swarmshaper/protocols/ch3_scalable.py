"""Protocol 3.5.1: scalable formations with no communication (Chapter 3).

A robot senses displacements to its neighbours (track labels, no IDs, no
messages), forms its groups of communal neighbours (3.4), maps each of its
own groups onto the scalable objective formation F by Protocol 3.5.1, and
steers by the normalised controller (3.8).

Registered protocols
--------------------
``ch3-scalable``
    Protocol 3.5.1 as written (our readings below), run at every step.
``ch3-scalable-plus``
    Our improvement (:class:`ScalablePlusProtocol`; what it assumes beyond
    the chapter is listed there), with the grain repair
    (:class:`GrainRule`) that lets large teams reach one lattice phase.

The controller (3.8) and the dynamics
-------------------------------------
``u_i = tau * sum over own groups s_l^i, over x' in s_l^i other than x_i, of
unit((x' - x_i) - (d(x') - d(x_i)))``: each term pulls the edge error to zero
(the printed ``-tau (x_i - x' - d(x_i) + d(x')) / |.|``).  The brains command
the *sum of unit vectors* without the factor tau: the ``discrete`` dynamics
plug-in applies ``x(k + 1) = x(k) + tau * command`` (3.7).  A zero-length
edge contributes nothing (:func:`~swarmshaper.protocols.controllers.unit_edge_control`).
A neighbour that lies in several own groups pulls once per group, as the sum
over groups of (3.8) says.

Readings of Protocol 3.5.1 (seed lines 1200-1330)
-------------------------------------------------
Groups (3.4) are those of :mod:`swarmshaper.protocols.ch3_groups`: the own
groups are the communal triples containing the robot (compact in g_i, option
``compactness``) and the in-range pairs with the robot in no such triple; the
references m_j^i are the maximal cliques containing the robot.

Which reference serves a triple (Step 0 names "w_l^i" without saying which)
    The maximal cliques containing a triple are the same global cliques for
    its three members (a clique containing a robot lies in its g), so every
    member can pick the same one: the largest, ties broken by the canonical
    key of the clique's geometry around the triple's centroid.
The triples Step 0 ranks (3.18)
    ``step0_triples = "reference"`` (default): the triples of m_j^i that are
    compact *in m_j^i*.  They depend on m_j^i alone, so every member of the
    reference ranks the same ones; this is what the text claims for w_j^i
    ("groups ... that can access the same set of displacements from m_j^i",
    line 946) and what the unanimity of (3.8) needs (line 1014).
    ``"own"``: the printed definition, the robot's triples s_l^i (compact in
    its own g_i) inside m_j^i; members with different surroundings may then
    rank different triples.
Growth Steps 1..q (3.19)-(3.22)
    From the Step 0 triple the group grows one robot at a time inside m_j^i.
    (a) W: the robots of m_j^i outside the group whose addition keeps the
    group exclusive in m_j^i (Definition 3.5.1, "closed": no other robot of
    m_j^i in the closed convex hull).  (b) F_j: the points of F whose addition
    keeps the mapped group exclusive in F and that no member holds yet
    (a point already held would leave the set unchanged).  F is infinite but
    only relative positions matter: map points are lattice vectors relative
    to the first point of the Step 0 triangle (in Delta-Pi's anchoring), and
    exclusiveness in F is exact integer arithmetic (Pick's theorem: the closed
    hull of lattice points holds no other lattice point iff it holds exactly
    as many as there are points).  The inner argmin of (3.19) over
    d(x_bar) in F_j has a closed form: ``L(group + x_bar)`` grows with
    ``|x_bar - mean(x' - d(x')) - d(x_bar)|``, so it is the admissible lattice
    point nearest that target.  The outer argmin is over x_bar in W.  The
    printed Steps 2..q say "x_bar in F_j" for "x_bar in W_j" and use
    ``F_{j_{q+1}}`` in the inner argmin of (3.22): read as (3.19).
    The growth path does not depend on which own group is being solved, only
    where it stops ("until d(s_l^i) is found"), so it is run once per
    reference until every own group served by it is covered; a member's map
    never changes once it is added, so each group reads the same maps as its
    own run of the protocol would.
Stuck growth
    W can be empty only in degenerate geometry (coincident robots, robots on a
    hull side).  The text does not say what happens; a group left uncovered
    is mapped alone by (3.18) on itself and counted (``Ch3Memory.fallbacks``).
Two-robot groups (3.23)
    ``argmin over Pi of L``: the desired displacement is the element of
    Upsilon nearest the sensed one (both orders of ``{v, 0}`` give +-v).
Ties (requirement of unanimity)
    Every argmin keeps the first minimiser within a relative tolerance in a
    canonical order that depends only on the reference's relative geometry:
    the members of m_j^i are sorted by their coordinates relative to the
    reference's centroid, quantised to ``1e-6`` m; Delta-Pi in table order;
    lattice points by distance, then lattice coordinates.  Robots that share
    a reference therefore compute the same maps (identical lattice vectors,
    not just up to translation), whatever their local index order or track
    labels.

Per activation the work is bounded by the neighbourhood: the own triples
(``O(k^2)`` candidates tested against ``k`` points), the maximal cliques of
g_i, and per used reference of size p the Step 0 ranking (``C(p, 3)``
triples times ``6 |Delta-Pi|`` mappings) and at most ``p - 3`` growth steps
of ``O(p)`` candidates each.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Any, Literal, NamedTuple

import numpy as np

from swarmshaper.engine.brain import Brain, BrainContext, Decision, Workspace
from swarmshaper.engine.localview import LocalView, ViewBatch
from swarmshaper.errors import InputError
from swarmshaper.formations.scalable import Compactness, ScalableFormation
from swarmshaper.options import NonNegative, StrictModel
from swarmshaper.protocols.base import PROTOCOLS
from swarmshaper.protocols.ch3_groups import compact_triples
from swarmshaper.protocols.ch4_arbitrary import EdgeStack
from swarmshaper.protocols.ch4_groups import local_points, maximal_cliques
from swarmshaper.protocols.controllers import sum_rows, unit_edge_control

__all__ = [
    "Ch3Memory",
    "Ch3Options",
    "GroupMap",
    "ScalableMapper",
    "ScalablePlusProtocol",
    "ScalableProtocol",
    "canonical_order",
    "lattice_hull_count",
    "require_lattice",
]

#: Quantum (m) of the canonical coordinates that order a reference's members.
QUANTUM = 1e-6
#: Relative tolerance of the geometric tests and of energy ties.
_TOL = 1e-9
_NONE = Decision(None, "none")
_PERMS3 = np.array(list(itertools.permutations(range(3))), dtype=np.intp)
_BLOCK = np.array(list(itertools.product(range(-2, 3), repeat=2)), dtype=np.int64)


# ---------------------------------------------------------------------------
# small exact and canonical geometry
# ---------------------------------------------------------------------------


def canonical_order(points: np.ndarray, quantum: float = QUANTUM) -> np.ndarray:
    """The order of ``points`` by their coordinates about their centroid.

    The order is a function of the set's relative geometry only (a translated
    or re-indexed copy gives the same sequence of points): coordinates
    relative to the centroid, quantised to ``quantum``, sorted by x then y.

    Parameters
    ----------
    points
        ``(p, 2)``.
    quantum
        Quantum (m); two robots that compute the same set with round-off
        differences far below it agree.

    Returns
    -------
    np.ndarray
        ``(p,)`` permutation.
    """
    q = np.round((points - points.mean(axis=0)) / quantum).astype(np.int64)
    return np.lexsort((q[:, 1], q[:, 0]))


def _geometry_key(points: np.ndarray, origin: np.ndarray) -> tuple[tuple[int, int], ...]:
    """Order-free key of a point set relative to ``origin``, quantised."""
    q = np.round((points - origin) / QUANTUM).astype(np.int64)
    return tuple(sorted((int(a), int(b)) for a, b in q))


def _hull_int(points: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """Convex hull of integer points (monotone chain, counter-clockwise, no collinear)."""
    pts = sorted(set(points))
    if len(pts) <= 2:
        return pts

    def cross(o, a, b) -> int:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[int, int]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[tuple[int, int]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return lower[:-1] + upper[:-1]


def lattice_hull_count(coords: np.ndarray) -> int:
    """Number of lattice points in the closed convex hull of integer points.

    Pick's theorem: a lattice polygon of area A with B lattice points on its
    boundary holds ``A + B / 2 + 1`` lattice points (inside or on it); a
    segment holds ``gcd(dx, dy) + 1``.  Exact integer arithmetic.

    Parameters
    ----------
    coords
        ``(p, 2)`` integer lattice coordinates, ``p >= 1``.
    """
    hull = _hull_int([(int(a), int(b)) for a, b in coords])
    if len(hull) == 1:
        return 1
    if len(hull) == 2:
        (x0, y0), (x1, y1) = hull
        return math.gcd(abs(x1 - x0), abs(y1 - y0)) + 1
    area2 = 0
    boundary = 0
    for (x0, y0), (x1, y1) in zip(hull, hull[1:] + hull[:1], strict=True):
        area2 += x0 * y1 - x1 * y0
        boundary += math.gcd(abs(x1 - x0), abs(y1 - y0))
    return (abs(area2) + boundary) // 2 + 1


def _hull_float(points: np.ndarray) -> np.ndarray:
    """Convex hull vertices (counter-clockwise) of a small float point set."""
    order = np.lexsort((points[:, 1], points[:, 0]))
    pts = points[order].tolist()
    if len(pts) <= 2:
        return np.array(pts).reshape(-1, 2)

    def cross(o, a, b) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[list[float]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0.0:
            lower.pop()
        lower.append(p)
    upper: list[list[float]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0.0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1]).reshape(-1, 2)


def _hull_holds_any(group: np.ndarray, others: np.ndarray, eps: float) -> bool:
    """Whether a point of ``others`` lies in the closed convex hull of ``group``.

    The negation of Definition 3.5.1 under the ``"closed"`` reading
    (:func:`~swarmshaper.formations.scalable.is_exclusive`): a point within
    ``eps`` of the hull counts as in it.
    """
    if others.shape[0] == 0:
        return False
    hull = _hull_float(group)
    if hull.shape[0] >= 3:
        edge = np.roll(hull, -1, axis=0) - hull
        length = np.hypot(edge[:, 0], edge[:, 1])
        rel = others[None, :, :] - hull[:, None, :]
        signed = (edge[:, None, 0] * rel[..., 1] - edge[:, None, 1] * rel[..., 0]) / length[:, None]
        return bool(np.any(np.all(signed >= -eps, axis=0)))
    a = hull[0]
    b = hull[-1]
    ab = b - a
    span = math.hypot(*ab)
    if span <= eps:
        return bool(np.any(np.hypot(*(others - a).T) <= eps))
    t = (others - a) @ ab / span
    height = np.abs(ab[0] * (others[:, 1] - a[1]) - ab[1] * (others[:, 0] - a[0])) / span
    return bool(np.any((height <= eps) & (t >= -eps) & (t <= span + eps)))


def _membership(refs: list[np.ndarray], n: int) -> np.ndarray:
    """``(len(refs), n)`` bool: which local indices each reference holds."""
    table = np.zeros((len(refs), n), dtype=bool)
    for r, m in enumerate(refs):
        table[r, m] = True
    return table


def _energy(x: np.ndarray, d: np.ndarray) -> float:
    """(3.17) residue energy over ordered pairs: ``2 p sum |r - mean r|^2``, ``r = x - d``."""
    r = x - d
    c = r - r.mean(axis=0)
    return float(2.0 * x.shape[0] * np.einsum("ij,ij->", c, c))


# ---------------------------------------------------------------------------
# Protocol 3.5.1 for one robot
# ---------------------------------------------------------------------------


class GroupMap(NamedTuple):
    """One own group of a robot and its mapping d(s_l^i).

    Attributes
    ----------
    members
        Local indices (0 = the robot), ascending.
    maps
        ``(len(members), 2)`` map points (m); only their differences are used.
        For triples they are lattice vectors relative to the first point of
        the reference's Step 0 triangle; every robot of the reference gets the
        same ones.
    reference
        The communal group reference m_j^i used (local indices), or None for
        a two-robot group.
    kind
        ``"triple"`` (Protocol 3.5.1 (A)), ``"pair"`` ((B), (3.23)) or
        ``"fallback"`` (a triple the growth could not reach, mapped alone).
    """

    members: tuple[int, ...]
    maps: np.ndarray
    reference: tuple[int, ...] | None
    kind: str


class ReferenceMap(NamedTuple):
    """The grown mapping of one reference: maps of the members reached, in order."""

    #: ``(p,)`` bool: members reached by the growth (Step 0 triple and Steps 1..q).
    mapped: np.ndarray
    #: ``(p, 2)`` int lattice coordinates of the mapped members (rows of ``mapped``).
    coords: np.ndarray
    #: members in the order they were mapped (first the Step 0 triple).
    order: list[int]


class ScalableMapper:
    """Protocol 3.5.1 on one robot's sensed displacements (pure, no state).

    Parameters
    ----------
    lattice
        The scalable formation (its Upsilon, Pi and Delta-Pi).
    R
        Sensing range (m).
    compactness
        Reading of (3.4) ii) for the robot's triples s_l^i.
    step0_triples
        ``"reference"`` or ``"own"``; see the module docstring.
    adjacency
        When two robots count as neighbours for the groups (3.4):
        ``"range"`` (the thesis: within R) or ``"lattice"``
        (``ch3-scalable-plus``: within R and their displacement nearer an
        element of Upsilon than any other displacement of F).
    """

    def __init__(
        self,
        lattice: ScalableFormation,
        R: float,
        *,
        compactness: Compactness = "empty",
        step0_triples: str = "reference",
        adjacency: str = "range",
    ) -> None:
        self.lattice = lattice
        self.R = float(R)
        self.adjacency = adjacency
        self.compactness = compactness
        self.step0_triples = step0_triples
        self.basis = np.asarray(lattice.generators, dtype=float)
        self.inv = np.linalg.inv(self.basis)
        tri = np.asarray(lattice.group_candidates(3), dtype=float)
        self.tri_coords = np.rint(tri @ self.inv).astype(np.int64)  # (c, 3, 2)
        self.tri_points = self.tri_coords @ self.basis
        self.upsilon = np.asarray(lattice.upsilon, dtype=float)
        # lattice offsets for the nearest-point search of (3.19): a disc of 2R
        reach = 2.0 * self.R + float(np.hypot(*self.basis.T).max())
        bound = [int(math.ceil(reach * math.hypot(*self.inv[:, k]))) + 1 for k in range(2)]
        ii, jj = np.meshgrid(
            np.arange(-bound[0], bound[0] + 1), np.arange(-bound[1], bound[1] + 1), indexing="ij"
        )
        off = np.column_stack([ii.ravel(), jj.ravel()]).astype(np.int64)
        self.offsets = off[np.hypot(*(off @ self.basis).T) <= reach]

    # -- (3.4) -------------------------------------------------------------------
    def local_structure(
        self, displacements: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[tuple[int, int]], list[np.ndarray]]:
        """``points, adjacency, own triples (T, 3), own pairs, references`` of one robot."""
        pts = local_points(displacements)
        n = pts.shape[0]
        diff = pts[:, None, :] - pts[None, :, :]
        adj = np.hypot(diff[..., 0], diff[..., 1]) <= self.R
        adj[0, :] = adj[:, 0] = True  # a sensed neighbour is in range, noise or not
        if self.adjacency == "lattice":
            adj &= self.lattice_adjacent(diff.reshape(-1, 2)).reshape(n, n)
            np.fill_diagonal(adj, True)
        pairs_all = np.array(list(itertools.combinations(range(1, n), 2)), dtype=np.intp).reshape(
            -1, 2
        )
        tri = np.column_stack([np.zeros(len(pairs_all), np.intp), pairs_all]).reshape(-1, 3)
        own = tri[compact_triples(pts, tri, self.compactness, adjacency=adj, tol=_TOL)]
        covered = set(own[:, 1].tolist()) | set(own[:, 2].tolist())
        pairs = [(0, j) for j in range(1, n) if j not in covered and adj[0, j]]
        cliques = maximal_cliques(adj) if n > 1 else []
        refs = [np.array(c, dtype=np.intp) for c in cliques if c[0] == 0]
        return pts, adj, own, pairs, refs

    # -- (3.18) Step 0 -----------------------------------------------------------
    def step0(self, x: np.ndarray, triples: np.ndarray) -> tuple[int, int, tuple[int, ...]]:
        """(3.18) the best triple of ``triples`` (rows into ``x``) and its triangle.

        Returns ``(row of triples, candidate of Delta-Pi, assignment)``: member
        ``a`` of the triple is mapped to ``tri_points[cand][assignment[a]]``.
        The first minimiser (triples in the given order, Delta-Pi in table
        order, assignments in lexicographic order) within the tolerance wins.
        """
        xt = x[triples]  # (T, 3, 2)
        cand = self.tri_points[:, _PERMS3]  # (c, 6, 3, 2)
        r = xt[:, None, None, :, :] - cand[None]
        c = r - r.mean(axis=3, keepdims=True)
        energy = 6.0 * np.einsum("tcqpk,tcqpk->tcq", c, c)  # (3.17), ordered pairs
        flat = energy.ravel()
        extent = max(float(np.max(np.ptp(x, axis=0))), 1.0)
        k = int(np.flatnonzero(flat <= flat.min() + _TOL * extent**2)[0])
        t, rest = divmod(k, energy.shape[1] * energy.shape[2])
        ci, q = divmod(rest, energy.shape[2])
        return t, ci, tuple(int(v) for v in _PERMS3[q])

    def _nearest_admissible(self, held: np.ndarray, target: np.ndarray) -> np.ndarray | None:
        """(3.19) inner argmin: the point of F_j nearest ``target`` (lattice coords).

        F_j: lattice points no member holds whose addition keeps the mapped
        group exclusive in F (Pick's theorem, :func:`lattice_hull_count`).
        """
        base = np.floor(target @ self.inv).astype(np.int64)
        cand = base + self.offsets
        vec = cand @ self.basis - target
        dist2 = np.round(np.einsum("ij,ij->i", vec, vec), 9)
        order = np.lexsort((cand[:, 1], cand[:, 0], dist2))
        used = {(int(a), int(b)) for a, b in held}
        for k in order.tolist():
            c = cand[k]
            if (int(c[0]), int(c[1])) in used:
                continue
            if lattice_hull_count(np.vstack([held, c])) == held.shape[0] + 1:
                return c
        return None

    def grow(self, x: np.ndarray, triples: np.ndarray, needed: np.ndarray) -> ReferenceMap:
        """Steps 0..q of Protocol 3.5.1 (A) inside one reference.

        Parameters
        ----------
        x
            ``(p, 2)`` the reference's member points, in canonical order.
        triples
            ``(T, 3)`` the triples Step 0 ranks (rows of ``x``), in
            lexicographic order; ``T >= 1``.
        needed
            ``(p,)`` bool: members the growth must reach (the own groups).

        Returns
        -------
        ReferenceMap
        """
        p = x.shape[0]
        extent = max(float(np.max(np.ptp(x, axis=0))), 1.0)
        eps = _TOL * extent
        t, ci, assign = self.step0(x, triples)  # (3.18)
        mapped = np.zeros(p, dtype=bool)
        coords = np.zeros((p, 2), dtype=np.int64)
        tri = triples[t]
        mapped[tri] = True
        coords[tri] = self.tri_coords[ci][list(assign)]
        order = [int(v) for v in tri]
        while not np.all(mapped[needed]):  # Steps 1..q (3.19)-(3.22)
            group = np.flatnonzero(mapped)
            outside = np.flatnonzero(~mapped)
            rbar = (x[group] - coords[group] @ self.basis).mean(axis=0)
            best: tuple[float, int, np.ndarray] | None = None
            found: list[tuple[float, int, np.ndarray]] = []
            for y in outside.tolist():
                rest = outside[outside != y]
                members = np.vstack([x[group], x[y]])
                if _hull_holds_any(members, x[rest], eps):
                    continue  # (a) not in W: the group would not stay exclusive in m
                c = self._nearest_admissible(coords[group], x[y] - rbar)  # (b) F_j
                if c is None:
                    continue
                e = _energy(members, np.vstack([coords[group], c]) @ self.basis)
                found.append((e, y, c))
            if not found:
                break  # stuck: W empty (degenerate geometry)
            low = min(f[0] for f in found)
            best = next(f for f in found if f[0] <= low + _TOL * extent**2)
            _, y, c = best
            mapped[y] = True
            coords[y] = c
            order.append(y)
        return ReferenceMap(mapped, coords, order)

    def _reference_triples(
        self, pts: np.ndarray, ref: np.ndarray, order: np.ndarray, all_own: np.ndarray | None
    ) -> np.ndarray:
        """The triples Step 0 ranks for reference ``ref``, as rows of the canonical order."""
        p = ref.size
        combos = np.array(list(itertools.combinations(range(p), 3)), dtype=np.intp)
        xs = pts[ref[order]]
        if all_own is None:  # "reference": compact in m_j^i
            return combos[compact_triples(xs, combos, self.compactness, tol=_TOL)]
        # "own": the robot's s_l^i (compact in g_i) that lie in m_j^i
        pos = np.full(pts.shape[0], -1, dtype=np.intp)
        pos[ref[order]] = np.arange(p)
        inside = np.all(pos[all_own] >= 0, axis=1)
        rows = np.sort(pos[all_own[inside]], axis=1)
        return rows[np.lexsort(rows.T[::-1])] if rows.size else rows.reshape(0, 3)

    def _all_own(self, pts: np.ndarray, adj: np.ndarray) -> np.ndarray | None:
        """For ``step0_triples = "own"``: every triple of g_i compact in g_i."""
        if self.step0_triples != "own":
            return None
        every = np.array(list(itertools.combinations(range(pts.shape[0]), 3)), dtype=np.intp)
        every = every.reshape(-1, 3)
        return every[compact_triples(pts, every, self.compactness, adjacency=adj, tol=_TOL)]

    def _grow_references(
        self,
        pts: np.ndarray,
        refs: list[np.ndarray],
        needs: dict[int, np.ndarray],
        all_own: np.ndarray | None,
    ) -> dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Grow each reference ``r`` of ``needs`` until its needed local indices are mapped.

        Returns, per reference, ``(pos, mapped, coords)``: ``pos[local index]``
        is the member's canonical row (-1 outside), ``mapped`` and ``coords``
        as in :class:`ReferenceMap`.
        """
        out = {}
        for r, need in needs.items():
            ref = refs[r]
            order = canonical_order(pts[ref])
            local = ref[order]  # canonical row -> local index
            pos = np.full(pts.shape[0], -1, dtype=np.intp)
            pos[local] = np.arange(ref.size)
            triples = self._reference_triples(pts, ref, order, all_own)
            needed = np.zeros(ref.size, dtype=bool)
            needed[pos[need]] = True
            if triples.shape[0] == 0:
                out[r] = (pos, np.zeros(ref.size, bool), np.zeros((ref.size, 2), np.int64))
                continue
            grown = self.grow(pts[local], triples, needed)
            out[r] = (pos, grown.mapped, grown.coords)
        return out

    def _canonical_reference(
        self,
        pts: np.ndarray,
        refs: list[np.ndarray],
        members: np.ndarray,
        table: np.ndarray | None = None,
    ) -> int | None:
        """The reference serving ``members``: the largest containing them, then by geometry.

        Every member sees the same maximal cliques containing the members, so
        every member picks the same one.
        """
        if table is None:
            table = _membership(refs, pts.shape[0])
        cands = np.flatnonzero(np.all(table[:, members], axis=1)).tolist()
        if not cands:
            return None
        centre = pts[members].mean(axis=0)
        top = max(refs[r].size for r in cands)
        return min(
            (r for r in cands if refs[r].size == top),
            key=lambda r: _geometry_key(pts[refs[r]], centre),
        )

    def edge_plan(self, displacements: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        """One edge per neighbour, its map read from one canonical reference (plus).

        The edge ``{x_i, x_j}`` takes ``d(x_j) - d(x_i)`` from the grown mapping
        of the largest reference containing both (the same choice at both
        ends, so the two ends want opposite displacements); an edge whose
        reference holds no triple of Delta-Pi's kind, or that the growth could
        not reach, takes the nearest element of Upsilon (3.23).

        Returns
        -------
        partners, desired, fallbacks
            As for :meth:`edges`.
        """
        pts, adj, _, _, refs = self.local_structure(displacements)
        n = pts.shape[0]
        all_own = self._all_own(pts, adj)
        serve: dict[int, list[int]] = {}
        table = _membership(refs, n)
        for j in range(1, n):
            r = self._canonical_reference(pts, refs, np.array([0, j]), table)
            if r is not None and refs[r].size >= 3:
                serve.setdefault(r, []).append(j)
        needs = {r: np.array([0, *js], dtype=np.intp) for r, js in serve.items()}
        maps_of = self._grow_references(pts, refs, needs, all_own)
        desired = np.zeros((n - 1, 2))
        done = np.zeros(n, dtype=bool)
        fallbacks = 0
        for r, js in serve.items():
            pos, mapped, coords = maps_of[r]
            if not mapped[pos[0]]:
                continue
            for j in js:
                if mapped[pos[j]]:
                    desired[j - 1] = (coords[pos[j]] - coords[pos[0]]) @ self.basis
                    done[j] = True
                else:
                    fallbacks += 1
        for j in np.flatnonzero(~done[1:]) + 1:
            if adj[0, j] or np.any(adj[0, 1:] & adj[j, 1:]):
                # its place in F; for a far pair with a common neighbour, out of range
                desired[j - 1] = self.nearest_lattice_vector(pts[j])
            else:  # (3.23): the only tie between the two, keep it
                desired[j - 1] = self.upsilon[int(np.argmin(np.hypot(*(self.upsilon - pts[j]).T)))]
        return np.arange(1, n, dtype=np.intp), desired, fallbacks

    def nearest_lattice_vectors(self, v: np.ndarray) -> np.ndarray:
        """``(m, 2)`` int: for each row of ``v`` the nonzero displacement of F nearest it.

        Lattice coordinates; ties go to the smaller coordinates.  With the
        reduced basis the answer lies in the 5 x 5 block around the rounded
        coordinates (which also holds the shortest vectors, for ``v`` near 0).
        """
        v = np.asarray(v, dtype=float).reshape(-1, 2)
        base = np.rint(v @ self.inv).astype(np.int64)
        cand = base[:, None, :] + _BLOCK[None, :, :]  # (m, 25, 2)
        diff = cand @ self.basis - v[:, None, :]
        dist2 = np.round(np.einsum("mkj,mkj->mk", diff, diff), 9)
        dist2[np.all(cand == 0, axis=2)] = np.inf
        # lexicographic (distance, coordinates) without a Python loop
        key = np.argsort(dist2, axis=1, kind="stable")  # _BLOCK is in coordinate order
        return cand[np.arange(v.shape[0]), key[:, 0]]

    def nearest_lattice_vector(self, v: np.ndarray) -> np.ndarray:
        """The nonzero displacement of F nearest ``v`` (m)."""
        return (self.nearest_lattice_vectors(v)[0] @ self.basis).astype(float)

    def lattice_adjacent(self, v: np.ndarray) -> np.ndarray:
        """``(m,)`` bool: the nearest nonzero displacement of F to each row is in Upsilon."""
        c = self.nearest_lattice_vectors(v)
        return np.hypot(*(c @ self.basis).T) <= self.lattice.R * (1.0 + 1e-9)

    def plan(self, displacements: np.ndarray) -> tuple[list[GroupMap], int]:
        """Protocol 3.5.1 for one robot: every own group and its mapping.

        Parameters
        ----------
        displacements
            ``(k, 2)`` the robot's sensed displacements.

        Returns
        -------
        groups : list of GroupMap
            Own triples (in lexicographic order), then own pairs.
        fallbacks : int
            Own triples the growth could not reach (mapped alone).
        """
        pts, adj, own, pairs, refs = self.local_structure(displacements)
        out: list[GroupMap] = []
        fallbacks = 0
        all_own = self._all_own(pts, adj) if own.shape[0] else None
        serve: dict[int, list[int]] = {}  # which reference serves each own triple
        table = _membership(refs, pts.shape[0])
        for t, tri in enumerate(own):
            serve.setdefault(self._canonical_reference(pts, refs, tri, table), []).append(t)
        needs = {r: own[tris].ravel() for r, tris in serve.items()}
        maps_of = self._grow_references(pts, refs, needs, all_own)
        for r, tris in sorted(serve.items()):
            pos, mapped, coords = maps_of[r]
            for t in tris:
                tri = own[t]
                rows = pos[tri]
                if np.all(mapped[rows]):
                    maps = coords[rows] @ self.basis
                    out.append(GroupMap(tuple(int(v) for v in tri), maps, tuple(refs[r]), "triple"))
                    continue
                fallbacks += 1  # the text is silent: map the triple alone by (3.18)
                _, ci, assign = self.step0(pts[tri], np.array([[0, 1, 2]]))
                maps = self.tri_points[ci][list(assign)]
                out.append(GroupMap(tuple(int(v) for v in tri), maps, tuple(refs[r]), "fallback"))
        out.sort(key=lambda g: g.members)
        for _, j in pairs:  # (B) (3.23): the nearest element of Upsilon
            v = self.upsilon[int(np.argmin(np.hypot(*(self.upsilon - pts[j]).T)))]
            out.append(GroupMap((0, j), np.array([np.zeros(2), v]), None, "pair"))
        return out, fallbacks

    def edges(self, displacements: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        """The robot's control edges of (3.8).

        Returns
        -------
        partners : np.ndarray
            ``(q,)`` local index of the other end of each edge (>= 1).
        desired : np.ndarray
            ``(q, 2)`` ``d(x') - d(x_i)`` of each edge.
        fallbacks : int
            As for :meth:`plan`.
        """
        groups, fallbacks = self.plan(displacements)
        partners: list[int] = []
        desired: list[np.ndarray] = []
        for g in groups:
            for a, j in enumerate(g.members):
                if j != 0:
                    partners.append(j)
                    desired.append(g.maps[a] - g.maps[0])
        return (
            np.asarray(partners, dtype=np.intp),
            np.asarray(desired, dtype=float).reshape(-1, 2),
            fallbacks,
        )


# ---------------------------------------------------------------------------
# grain repair (ch3-scalable-plus, option grain = "majority")
# ---------------------------------------------------------------------------

#: A generic direction that orders two lattice phases the same way at both ends.
_YIELD_DIR = np.array([math.cos(0.3), math.sin(0.3)])
_BLOCK3 = np.array(list(itertools.product(range(-1, 2), repeat=2)), dtype=np.int64)


class GrainRule:
    """Local repair of grain boundaries between patches of different lattice phase.

    Pure functions of one robot's sensed displacements (no IDs, no messages,
    no positions); see :class:`ScalablePlusProtocol` for what they assume.

    Parameters
    ----------
    lattice
        The scalable formation (its reduced generators and R).
    tolerance
        Largest error (m) of a good link.
    site_weight
        Metres of distance to a free site worth one more neighbour adjacent to it.
    phase_width
        Largest distance (m) between two phases that count as the same (their
        robots are then pulled onto one lattice by the edges).
    """

    def __init__(
        self,
        lattice: ScalableFormation,
        tolerance: float,
        site_weight: float,
        phase_width: float = 2.5,
    ) -> None:
        self.basis = np.asarray(lattice.generators, dtype=float)
        self.inv = np.linalg.inv(self.basis)
        self.R = float(lattice.R)
        self.tol = float(tolerance)
        self.width = float(phase_width)
        self.weight = float(site_weight)
        self.shortest = float(np.hypot(*self.basis.T).min())
        span = int(math.ceil(self.R / self.shortest)) + 2
        ii, jj = np.meshgrid(np.arange(-span, span + 1), np.arange(-span, span + 1), indexing="ij")
        off = np.column_stack([ii.ravel(), jj.ravel()]) @ self.basis
        self.sites = off[np.hypot(*off.T) <= self.R + self.shortest]  # includes 0

    def wrap(self, v: np.ndarray) -> np.ndarray:
        """``v`` minus its nearest lattice point (0 included): the phase offset."""
        v = np.asarray(v, dtype=float)
        flat = v.reshape(-1, 2)
        base = np.rint(flat @ self.inv)
        cand = (base[:, None, :] + _BLOCK3[None]) @ self.basis  # (m, 9, 2)
        diff = flat[:, None, :] - cand
        k = np.argmin(np.einsum("mkj,mkj->mk", diff, diff), axis=1)
        return diff[np.arange(flat.shape[0]), k].reshape(v.shape)

    def bad_links(self, d: np.ndarray) -> np.ndarray:
        """``(k,)`` bool: sensed displacements off every nonzero lattice vector
        by more than the tolerance, or near 0 (a shared site)."""
        r = np.hypot(*self.wrap(d).reshape(-1, 2).T)
        return (r > self.tol) | (np.hypot(*np.asarray(d).reshape(-1, 2).T) < 0.5 * self.shortest)

    def plan(self, d: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool] | None:
        """The repaired edges of a robot with displacements ``d`` (``(k, 2)``).

        1. Phases: each neighbour's offset ``wrap(d_j)`` from the robot's own
           lattice; the support of a phase is the number of neighbours within
           the tolerance of it.
        2. The robot keeps its own phase unless a foreign phase has more
           support, or as much and lies on the yielding side
           (``wrap(c) . e > 0`` for a fixed direction e, so of two robots
           across a boundary with equal support exactly one yields).
        3. Its site: among the sites of that phase within R that no neighbour
           is nearer to than the robot (and none within ``0.4 x`` the
           shortest displacement), adjacent to at least one neighbour of the
           phase, the one minimising ``|s| - site_weight * adjacency``.  A
           robot that leaves its phase ignores the neighbours of its old
           phase (they leave too) except within ``0.4 x`` the shortest
           displacement of the new phase's robots.  With no such site, a
           robot sharing a site with a neighbour ahead of it (``d_j . e > 0``)
           heads outwards (away from its neighbours' centroid) to the
           farthest site of its phase within R, and re-plans as its
           neighbours change (a surplus robot migrates to the patch edge).
        4. Edges: to the neighbours of the phase, each wanting the lattice
           vector ``d_j - s``; neighbours of other phases pull nothing.

        Returns
        -------
        (partners, desired, switched) or None
            Local indices (>= 1) and desired displacements of the edges, and
            whether the robot left its phase; None when no phase has the
            support of two neighbours or no site qualifies (keep the plan).
        """
        d = np.asarray(d, dtype=float).reshape(-1, 2)
        k = d.shape[0]
        if k < 2:
            return None
        r = self.wrap(d)  # (k, 2)
        cand = np.vstack([np.zeros((1, 2)), r])  # candidate phases: own, then each neighbour's
        gap = np.hypot(*self.wrap(cand[:, None, :] - r[None, :, :]).transpose(2, 0, 1))
        same = gap <= self.width  # (k + 1, k)
        support = same.sum(axis=1)
        own_phase = np.hypot(*cand.T) <= self.width
        foreign = np.flatnonzero(~own_phase)
        choice = 0
        ahead = foreign[(cand[foreign] @ _YIELD_DIR > 0.0) & (support[foreign] >= 2)]
        if ahead.size:
            choice = int(ahead[np.argmax(support[ahead])])
        if support[choice] < 2:
            return None
        members = np.flatnonzero(same[choice])
        c = cand[choice] + self.wrap(r[members] - cand[choice]).mean(axis=0)
        s = c + self.sites  # (m, 2) the sites of the phase around the robot
        dist = np.hypot(*s.T)
        gaps = np.hypot(*(d[None, :, :] - s[:, None, :]).transpose(2, 0, 1))  # (m, k)
        if choice == 0:  # no neighbour nearer the site than the robot
            free = gaps.min(axis=1) > np.maximum(dist, 0.4 * self.shortest)
        else:  # robots of its old phase are leaving too: only the others can block
            others = ~same[0] & ~same[choice]
            near = np.full(dist.shape, np.inf)
            if others.any():
                near = gaps[:, others].min(axis=1)
            free = (gaps[:, members].min(axis=1) > 0.4 * self.shortest) & (near > dist)
        free &= dist <= self.R
        to_members = gaps[:, members]
        adjacency = ((to_members <= self.R * (1 + 1e-9)) & (to_members > self.tol)).sum(axis=1)
        ok = free & (adjacency >= 1)
        if ok.any():
            score = np.where(ok, dist - self.weight * np.minimum(adjacency, 3), np.inf)
            site = s[int(np.argmin(score))]
        else:
            # a surplus robot on a shared site with no free site in range: of
            # the pair, the one with its partner ahead leaves, outwards (away
            # from its neighbours' centroid), to a site of its phase
            close = np.hypot(*d.T) < 0.4 * self.shortest
            if not np.any(close & (d @ _YIELD_DIR > 0.0)):
                return None
            out = -d.mean(axis=0)
            norm = math.hypot(*out)
            out = out / norm if norm > 1e-9 else _YIELD_DIR
            reach = np.where(dist <= self.R, s @ out, -np.inf)
            site = s[int(np.argmax(reach))]
        rel = d[members] - site
        desired = np.rint(rel @ self.inv) @ self.basis
        keep = np.hypot(*desired.T) > 0.0
        return members[keep] + 1, desired[keep], bool(choice != 0)


# ---------------------------------------------------------------------------
# the brains
# ---------------------------------------------------------------------------


_MIX = np.uint64(0x9E3779B97F4A7C15)


def _mix(x: np.ndarray) -> np.ndarray:
    """A 64-bit mixing of integers (wrapping arithmetic)."""
    z = x.astype(np.uint64) * _MIX
    z ^= z >> np.uint64(29)
    z *= np.uint64(0xBF58476D1CE4E5B9)
    z ^= z >> np.uint64(32)
    return z


def _row_sums(values: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Per-row wrapping sums of uint64 ``values`` over CSR ``offsets``."""
    n = offsets.size - 1
    out = np.zeros(n, dtype=np.uint64)
    if values.size == 0:
        return out
    nonempty = offsets[1:] > offsets[:-1]
    out[nonempty] = np.add.reduceat(values, offsets[:-1][nonempty])
    return out


def label_signature(labels: np.ndarray, offsets: np.ndarray | None = None) -> np.ndarray:
    """Order-free 63-bit hash of each row's set of track labels (CSR rows, or one row)."""
    if offsets is None:
        offsets = np.array([0, labels.size])
    with np.errstate(over="ignore"):
        h = _row_sums(_mix(labels.astype(np.int64) + 1), offsets)
        h = _mix(h.astype(np.uint64) ^ (np.diff(offsets).astype(np.uint64) << np.uint64(48)))
    return (h >> np.uint64(1)).astype(np.int64)


def displacement_signature(
    labels: np.ndarray, displacements: np.ndarray, offsets: np.ndarray | None = None
) -> np.ndarray:
    """Order-free 63-bit hash of each row's labels and displacements rounded to 1 m."""
    if offsets is None:
        offsets = np.array([0, labels.size])
    q = np.rint(displacements).astype(np.int64) & 0xFFFFF
    key = (labels.astype(np.int64) << 40) ^ (q[:, 0] << 20) ^ q[:, 1]
    with np.errstate(over="ignore"):
        h = _mix(_row_sums(_mix(key), offsets))
    return (h >> np.uint64(1)).astype(np.int64)


@dataclass
class Ch3Memory:
    """What a Chapter 3 robot remembers between activations.

    Attributes
    ----------
    labels
        ``(q,)`` track labels of the neighbours at the other ends of its
        control edges (a neighbour in several groups appears once per group).
    desired
        ``(q, 2)`` desired displacement ``d(x') - d(x_i)`` of each edge.
    seen
        Sorted track labels of the neighbours at the last protocol run.
    runs, valid
        Protocol runs, and runs that changed the control edges.
    fallbacks
        Own triples the growth could not reach, summed over runs.
    """

    labels: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.int64))
    desired: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    seen: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.int64))
    runs: int = 0
    valid: int = 0
    fallbacks: int = 0
    #: order-free hash of ``seen`` (:func:`label_signature`)
    signature: int = -1
    #: ``ch3-scalable-plus`` grain repair: in use since its first run, its runs,
    #: the runs that left the robot's phase, and the hash of the sensed
    #: displacements (1 m) at its last stalled run
    grain: bool = False
    grain_runs: int = 0
    switches: int = 0
    grain_key: int = -1
    #: the robot's own clock: activations so far, and the one of its last run
    ticks: int = 0
    last_tick: int = -(10**9)


class Ch3Options(StrictModel):
    """``ch3-scalable`` options (``[protocol_options]``).

    Attributes
    ----------
    compactness
        Reading of (3.4) ii) for the triples s_l^i (``"empty"``: no other
        member of g_i in the closed triangle; ``"spread"``: the printed
        distance test); see :mod:`swarmshaper.protocols.ch3_groups`.
    step0_triples
        The triples (3.18) ranks: ``"reference"`` (compact in m_j^i, the same
        for every member) or ``"own"`` (the robot's s_l^i inside m_j^i).
    trigger
        ``"every-step"`` (the thesis: the protocol runs at every sample) or
        ``"neighbours-changed"`` (only when the set of tracked neighbours
        changed since the last run).
    min_interval
        With ``"neighbours-changed"``: least time (s, counted on the robot's
        own clock of activations) between two protocol runs of a robot; a
        change seen sooner waits for the interval to pass.  0 (the default)
        runs at every change.
    """

    compactness: Literal["empty", "spread"] = "empty"
    step0_triples: Literal["reference", "own"] = "reference"
    trigger: Literal["every-step", "neighbours-changed"] = "every-step"
    min_interval: NonNegative = 0.0


def require_lattice(protocol: str, lattice: Any) -> ScalableFormation:
    """The brain context's lattice, or an input error naming ``protocol``."""
    if not isinstance(lattice, ScalableFormation):
        raise InputError(
            "formation",
            f"protocol '{protocol}' needs a scalable formation (a lattice, "
            "Chapter 3), not a list of points",
        )
    return lattice


def _samples(interval: float, dt: float) -> int:
    """Samples of ``dt`` in ``interval`` s (rounded up; 0 for no interval)."""
    return int(math.ceil(interval / float(dt) - 1e-9)) if interval > 0 else 0


class _Ch3Base(Brain):
    """Shared machinery: the mapper, the memory, the vectorised (3.8)."""

    Options = Ch3Options
    command = "velocity"
    objective = "lattice"
    payload = None
    claims = None

    def __init__(self, context: BrainContext, options: StrictModel | None = None) -> None:
        super().__init__(context, options)
        lattice = require_lattice(self.name, context.objective)
        self.R = float(context.sensing_range)
        self.mapper = ScalableMapper(
            lattice,
            self.R,
            compactness=self.options.compactness,
            step0_triples=self.options.step0_triples,
            adjacency=getattr(self.options, "adjacency", "range"),
        )
        self.every_step = self.options.trigger == "every-step"
        # both counted in samples of the robot's own clock of activations
        self.hold = _samples(float(self.options.min_interval), context.dt)
        self.quiet_hold = _samples(float(getattr(self.options, "quiet_interval", 0.0)), context.dt)

    def triggered(self, batch: ViewBatch, rng: np.random.Generator) -> np.ndarray:
        # "neighbours-changed" is judged in decide(): only the memory knows the last set
        return np.ones(batch.n, dtype=bool)

    def init_memory(self, view: LocalView) -> Ch3Memory:
        mem = Ch3Memory()
        self.decide(view, mem)
        mem.valid = 0
        return mem

    def plan_edges(self, view: LocalView, memory: Ch3Memory) -> tuple[np.ndarray, np.ndarray]:
        """``(labels, desired)`` of the robot's control edges from one protocol run."""
        if getattr(self.options, "edges", "group") == "nearest":
            d = view.displacements
            partners = np.arange(1, d.shape[0] + 1, dtype=np.intp)
            desired = np.array([self.mapper.nearest_lattice_vector(v) for v in d]).reshape(-1, 2)
            fallbacks = 0
        elif getattr(self.options, "edges", "group") == "edge":
            partners, desired, fallbacks = self.mapper.edge_plan(view.displacements)
        else:
            partners, desired, fallbacks = self.mapper.edges(view.displacements)
        memory.fallbacks += fallbacks
        return view.neighbour_ids[partners - 1].astype(np.int64), desired

    def decide(self, view: LocalView, memory: Ch3Memory) -> Decision:
        sig = int(label_signature(view.neighbour_ids)[0])
        memory.ticks += 1
        if not self.every_step and memory.runs:
            if sig == memory.signature or self._holding(memory):
                if self.quiet_hold and memory.ticks % self.quiet_hold:
                    return _NONE
                return self._quiet(view, memory)
        return self._run(view, memory, sig)

    def _holding(self, memory: Ch3Memory) -> bool:
        """Whether ``min_interval`` has not passed since the robot's last run."""
        return memory.runs > 0 and memory.ticks - memory.last_tick < self.hold

    def decide_batch(
        self, batch: ViewBatch, rows: np.ndarray, memories: list[Any], workspace: Workspace
    ) -> list[Decision] | None:
        """Vectorised :meth:`decide` for ``trigger = "neighbours-changed"``.

        The order-free hash of each row's track labels is compared with the one
        its memory holds; only rows whose neighbour set changed run the
        protocol (one robot at a time, each on its own view), the others
        return ``"none"`` at no Python cost per robot (plus :meth:`_quiet_rows`).
        Same outcome as :meth:`decide` row by row.
        """
        if self.every_step:
            return None
        sig = label_signature(batch.neighbour_ids, batch.offsets)
        old = np.empty(rows.size, dtype=np.int64)
        wait = np.zeros(rows.size, dtype=bool)
        ticks = np.empty(rows.size, dtype=np.int64)
        for idx, i in enumerate(rows.tolist()):
            m = memories[i]
            m.ticks += 1
            ticks[idx] = m.ticks
            old[idx] = m.signature if m.runs else -2
            wait[idx] = self._holding(m)
        out = [_NONE] * rows.size
        moved = (sig[rows] != old) & ~wait
        quiet = ~moved
        if self.quiet_hold:
            quiet &= ticks % self.quiet_hold == 0
        for idx in np.flatnonzero(moved).tolist():
            i = int(rows[idx])
            out[idx] = self._run(batch.view(i), memories[i], int(sig[i]))
        self._quiet_rows(batch, rows, quiet, memories, workspace, out)
        return out

    def _quiet(self, view: LocalView, memory: Ch3Memory) -> Decision:
        """An activation with an unchanged neighbour set (nothing for the thesis)."""
        return _NONE

    def _quiet_rows(
        self,
        batch: ViewBatch,
        rows: np.ndarray,
        quiet: np.ndarray,
        memories: list[Any],
        workspace: Workspace,
        out: list[Decision],
    ) -> None:
        """:meth:`_quiet` of the rows ``rows[quiet]``, vectorised (fills ``out``)."""

    def _run(self, view: LocalView, memory: Ch3Memory, sig: int) -> Decision:
        memory.runs += 1
        memory.last_tick = memory.ticks
        memory.seen = np.sort(view.neighbour_ids.astype(np.int64))
        memory.signature = sig
        labels, desired = self.plan_edges(view, memory)
        return self._store(memory, labels, desired)

    def _store(self, memory: Ch3Memory, labels: np.ndarray, desired: np.ndarray) -> Decision:
        changed = (
            labels.shape != memory.labels.shape
            or not np.array_equal(labels, memory.labels)
            or not np.array_equal(desired, memory.desired)
        )
        if not changed:
            return Decision(None, "none")
        memory.valid += 1
        memory.labels, memory.desired = labels, desired
        return Decision(None, "valid")

    def edge_errors(
        self, batch: ViewBatch, memories: list[Any], workspace: Workspace
    ) -> tuple[np.ndarray, np.ndarray]:
        """Each remembered edge still sensed: ``(row, phi)`` with
        ``phi = (x' - x_i) - (d(x') - d(x_i))``; reports the stop rule's sums."""
        stack = workspace.get("ch3-edges", EdgeStack)
        stack.update(batch.uid, workspace.changed, memories)
        obs, rows, des = stack.match(batch)
        phi = batch.displacements[rows] - des
        sq = np.einsum("ij,ij->i", phi, phi)
        workspace.reports["edge_norm_sum"] = float(np.sqrt(sq).sum())
        workspace.reports["edge_sq_sum"] = float(sq.sum())
        workspace.reports["neighbour_count"] = float(batch.observer.size)
        return obs, phi

    def control(self, batch: ViewBatch, memories: list[Any], workspace: Workspace) -> np.ndarray:
        obs, phi = self.edge_errors(batch, memories, workspace)
        return unit_edge_control(obs, phi, batch.n)[0]  # (3.8) without tau: see the docstring


@PROTOCOLS.register("ch3-scalable")
class ScalableProtocol(_Ch3Base):
    """Protocol 3.5.1 as written (our readings in the module docstring)."""

    name = "ch3-scalable"


class PlusOptions(Ch3Options):
    """``ch3-scalable-plus`` options; see :class:`ScalablePlusProtocol`."""

    trigger: Literal["every-step", "neighbours-changed"] = "neighbours-changed"
    linear_zone: NonNegative = 2.0
    edges: Literal["group", "edge", "nearest"] = "edge"
    adjacency: Literal["range", "lattice"] = "lattice"
    grain: Literal["off", "majority"] = "majority"
    grain_tolerance: NonNegative = 0.5
    phase_width: NonNegative = 2.5
    stall_speed: NonNegative = 0.5
    site_weight: NonNegative = 3.0
    #: time (s, on the robot's clock) between two stall tests of the grain repair
    #: on activations with nothing to re-plan; 0 tests at every activation
    quiet_interval: NonNegative = 0.0


@PROTOCOLS.register("ch3-scalable-plus")
class ScalablePlusProtocol(_Ch3Base):
    """Improved Chapter 3 protocol (ours).

    Options (:class:`PlusOptions`): ``trigger = "neighbours-changed"`` (run
    the protocol only when the set of tracked neighbours changed; the check
    is vectorised over the team in :meth:`decide_batch` by an order-free hash
    of the track labels), ``linear_zone`` (the controller (3.8) becomes linear
    within ``c tau q`` of an edge's goal, so robots settle instead of
    chattering), ``edges`` (``"edge"``: one edge per neighbour, its map from
    the largest reference containing both ends), ``adjacency = "lattice"``
    (two robots are neighbours for the groups only when their displacement is
    nearer an element of Upsilon than any other displacement of F).

    Grain repair (``grain = "majority"``, the default; ``"off"`` restores the
    earlier behaviour).  Patches that nucleate apart settle on lattices of
    different *phase* (translation modulo F); where they meet, links are in no
    Upsilon pattern and the edges of both sides hold the boundary robots in
    place: a grain boundary that (3.8) never removes.  A robot that is
    *stalled* (its command below ``stall_speed``) while it senses a *bad*
    link (farther than ``grain_tolerance`` from every nonzero lattice
    vector, or a shared site) runs :class:`GrainRule` once per configuration
    of its sensed displacements (rounded to 1 m); from then on its protocol
    runs use the rule's edges instead of Protocol 3.5.1.  The rule groups
    its neighbours by phase (``phase_width``), joins the phase *ahead* of its
    own (a fixed direction ``e`` orders the two phases of a boundary the same
    way at both ends, so exactly one side yields and boundaries sweep
    through the yielding patch), heads for a free site of that phase next to
    its robots, and keeps edges only to them (desired: exact lattice
    vectors).  A surplus robot on a shared site with no free site in range
    moves outwards.

    What it assumes beyond the thesis: a robot knows F's generators (to
    reduce a displacement modulo F), and all robots share the fixed
    direction ``e`` in the frame in which Upsilon is given (the thesis's
    robots already share that frame, since (3.8) compares sensed
    displacements with elements of Upsilon).  It uses only the robot's own
    sensed displacements, its track labels and its memory (no IDs, no
    messages, no positions); its work is ``O(k^2 + k |sites|)`` with k
    neighbours and ``|sites|`` the lattice sites within ``R + |a|``.  It is
    not proved to converge: three phases can chase each other around (each
    ahead of the next), and a boundary both of whose sides are blocked stays.
    """

    name = "ch3-scalable-plus"
    Options = PlusOptions

    def __init__(self, context: BrainContext, options: StrictModel | None = None) -> None:
        super().__init__(context, options)
        self.grain = (
            GrainRule(
                context.objective,
                float(self.options.grain_tolerance),
                float(self.options.site_weight),
                float(self.options.phase_width),
            )
            if self.options.grain == "majority"
            else None
        )

    def command_of(self, obs: np.ndarray, phi: np.ndarray, n: int) -> np.ndarray:
        """``(n, 2)`` (3.8) with a linear zone: ``phi / max(|phi|, c tau q)`` summed."""
        c = float(self.options.linear_zone)
        if c == 0.0:
            return unit_edge_control(obs, phi, n)[0]
        q = np.bincount(obs, minlength=n).astype(float)
        zone = c * self.context.dt * q[obs]
        norm = np.sqrt(np.einsum("ij,ij->i", phi, phi))
        scale = 1.0 / np.maximum(norm, np.maximum(zone, 1e-12))
        return sum_rows(obs, phi * scale[:, None], n)

    def control(self, batch: ViewBatch, memories: list[Any], workspace: Workspace) -> np.ndarray:
        obs, phi = self.edge_errors(batch, memories, workspace)
        return self.command_of(obs, phi, batch.n)

    # -- grain repair ------------------------------------------------------------
    def plan_edges(self, view: LocalView, memory: Ch3Memory) -> tuple[np.ndarray, np.ndarray]:
        if self.grain is not None and memory.grain:
            got = self._grain_edges(view, memory)
            if got is not None:
                return got
        return super().plan_edges(view, memory)

    def _grain_edges(
        self, view: LocalView, memory: Ch3Memory
    ) -> tuple[np.ndarray, np.ndarray] | None:
        res = self.grain.plan(view.displacements)
        if res is None:
            return None
        partners, desired, switched = res
        memory.grain = True
        memory.grain_runs += 1
        memory.switches += int(switched)
        return view.neighbour_ids[partners - 1].astype(np.int64), desired

    def _stalled(self, view: LocalView, memory: Ch3Memory, key: int) -> Decision:
        """A stalled robot with a bad link: the grain repair, once per configuration."""
        memory.grain_key = key
        got = self._grain_edges(view, memory)
        if got is None:
            return _NONE
        return self._store(memory, *got)

    def _own_command(self, view: LocalView, memory: Ch3Memory) -> np.ndarray:
        """The robot's command from its remembered edges and its view."""
        ids = view.neighbour_ids.astype(np.int64)
        if ids.size == 0 or memory.labels.size == 0:
            return np.zeros(2)
        order = np.argsort(ids, kind="stable")
        pos = np.minimum(np.searchsorted(ids[order], memory.labels), ids.size - 1)
        hit = ids[order][pos] == memory.labels
        rows = order[pos[hit]]
        phi = view.displacements[rows] - memory.desired[hit]
        return self.command_of(np.zeros(rows.size, dtype=np.intp), phi, 1)[0]

    def _quiet(self, view: LocalView, memory: Ch3Memory) -> Decision:
        if self.grain is None:
            return _NONE
        d = view.displacements
        if d.shape[0] == 0 or not self.grain.bad_links(d).any():
            return _NONE
        key = int(displacement_signature(view.neighbour_ids, d)[0])
        if key == memory.grain_key:
            return _NONE
        if np.hypot(*self._own_command(view, memory)) > float(self.options.stall_speed):
            return _NONE
        return self._stalled(view, memory, key)

    def _quiet_rows(self, batch, rows, quiet, memories, workspace, out) -> None:
        if self.grain is None or batch.observer.size == 0:
            return
        n = batch.n
        check = np.zeros(n, dtype=bool)
        check[rows[quiet]] = True
        links = np.flatnonzero(check[batch.observer])  # only the checked rows' links
        bad = self.grain.bad_links(batch.displacements[links])
        bad_row = np.bincount(batch.observer[links[bad]], minlength=n) > 0
        cand = np.flatnonzero(quiet & bad_row[rows])
        if cand.size == 0:
            return
        stack = workspace.get("ch3-stall-edges", EdgeStack)
        obs, lrows, des = stack.match(batch)
        u = self.command_of(obs, batch.displacements[lrows] - des, n)
        speed = np.hypot(u[:, 0], u[:, 1])
        cand = cand[speed[rows[cand]] <= float(self.options.stall_speed)]
        if cand.size == 0:
            return
        keys = displacement_signature(batch.neighbour_ids, batch.displacements, batch.offsets)
        for idx in cand.tolist():
            i = int(rows[idx])
            if keys[i] != memories[i].grain_key:
                out[idx] = self._stalled(batch.view(i), memories[i], int(keys[i]))

    def decide_batch(
        self, batch: ViewBatch, rows: np.ndarray, memories: list[Any], workspace: Workspace
    ) -> list[Decision] | None:
        """As :meth:`_Ch3Base.decide_batch`; with the grain repair, a stacked copy
        of the remembered edges (kept current here) gives every row's command
        for the stall test."""
        if self.grain is None:
            return super().decide_batch(batch, rows, memories, workspace)
        stack = workspace.get("ch3-stall-edges", EdgeStack)
        stack.update(batch.uid, workspace.changed, memories)
        out = super().decide_batch(batch, rows, memories, workspace)
        if out is not None:
            done = [int(rows[k]) for k, dec in enumerate(out) if dec.event != "none"]
            if done:
                stack.update(batch.uid, np.asarray(done, dtype=np.intp), memories)
        return out
