"""Protocol 3.5.1 for one robot: the mapping of its groups onto F (Chapter 3).

:class:`ScalableMapper` is the pure (stateless) part of Protocol 3.5.1: from
one robot's sensed displacements it forms the groups (3.4), maps each own
group onto the scalable formation F (Step 0 (3.18), growth Steps 1..q
(3.19)-(3.22), two-robot groups (3.23)) and returns the control edges of
(3.8).  The brains that run it are in :mod:`swarmshaper.protocols.ch3_scalable`.

Readings of Protocol 3.5.1 (thesis Section 3.5, (3.17)-(3.23))
--------------------------------------------------------------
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
    Section 3.2.1, after (3.4)) and what the unanimity of (3.8) needs
    (Section 3.3, the remark after (3.10)).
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
from typing import NamedTuple

import numpy as np

from swarmshaper.formations.scalable import Compactness, ScalableFormation
from swarmshaper.protocols.ch3_groups import compact_triples
from swarmshaper.protocols.ch3_hull import hull_holds_any, lattice_hull_count
from swarmshaper.protocols.ch4_groups import local_points, maximal_cliques

__all__ = [
    "GroupMap",
    "ReferenceMap",
    "ScalableMapper",
    "canonical_order",
]

#: Quantum (m) of the canonical coordinates that order a reference's members.
QUANTUM = 1e-6
#: Relative tolerance of the geometric tests and of energy ties.
_TOL = 1e-9
_PERMS3 = np.array(list(itertools.permutations(range(3))), dtype=np.intp)
_BLOCK = np.array(list(itertools.product(range(-2, 3), repeat=2)), dtype=np.int64)


# ---------------------------------------------------------------------------
# canonical order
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
        group exclusive in F (Pick's theorem,
        :func:`~swarmshaper.protocols.ch3_hull.lattice_hull_count`).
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
                if hull_holds_any(members, x[rest], eps):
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
