"""Chapter 4 per-robot local structures: groups, formation division, minimal topology.

Everything here is a pure function of what one robot has: its own sensed
displacements (a :class:`~swarmshaper.engine.localview.LocalView` row) or the
objective formation D that every robot stores.  Nothing takes positions.

Local indexing
--------------
A robot with ``k`` sensed neighbours works over ``k + 1`` *local* indices:
``0`` is the robot itself and ``j = 1..k`` is the neighbour in row ``j - 1``
of ``displacements``.  The local points are therefore ``[0, 0]`` followed by
the displacements (:func:`local_points`); the displacement between two
neighbours is the difference of their displacements, so the robot knows every
pairwise distance of its neighbourhood without any global coordinate (4.3).

Contents
--------
* :func:`maximal_cliques` - Bron-Kerbosch with pivoting over a boolean adjacency
  matrix (no graph library in the package).
* :func:`mutual_neighbour_groups` - the exclusive mutual neighbour groups G_k^i
  of (4.2), read as the maximal cliques of the in-range graph containing the
  robot.
* :func:`formation_division` / :func:`divide_formation` - the division U D of
  (4.6); :func:`check_assumption_4_3_1` and :func:`perturb_formation` for
  Assumption 4.3.1.
* :func:`minimal_local_topology` - Definition 4.3.1, and
  :func:`own_control_partners`, the neighbours a robot is tied to by it.
* :func:`ch4_control` - the normalised control law (4.8) over given edges.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache

import numpy as np

from swarmshaper.errors import InputError
from swarmshaper.protocols.controllers import unit_edge_control

__all__ = [
    "DIVISION_RULES",
    "assumption_4_3_1_violations",
    "ch4_control",
    "check_assumption_4_3_1",
    "divide_formation",
    "formation_division",
    "local_points",
    "maximal_cliques",
    "minimal_local_topology",
    "mutual_neighbour_groups",
    "own_control_partners",
    "perturb_formation",
]

#: Readings of condition ii) of (4.6); see :func:`formation_division`.
DIVISION_RULES = ("anchor", "mutual")

#: Relative slack when checking that sensed displacements lie within R.
_RANGE_SLACK = 1e-9


# ---------------------------------------------------------------------------
# input checks
# ---------------------------------------------------------------------------


def _as_points(value: object, field: str, *, allow_empty: bool = True) -> np.ndarray:
    """``value`` as a finite float ``(n, 2)`` array, or :class:`InputError`."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(field, "must be an array of [x, y] rows") from None
    if arr.size == 0 and allow_empty:
        return np.zeros((0, 2))
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise InputError(field, f"must have shape (n, 2), got {arr.shape}")
    if arr.shape[0] == 0 and not allow_empty:
        raise InputError(field, "must hold at least one point")
    if not np.all(np.isfinite(arr)):
        raise InputError(field, "must be finite")
    return arr


def _pairwise(points: np.ndarray) -> np.ndarray:
    """``(n, n)`` Euclidean distances between the rows of ``points``."""
    diff = points[:, None, :] - points[None, :, :]
    return np.hypot(diff[..., 0], diff[..., 1])


# ---------------------------------------------------------------------------
# (4.2) exclusive mutual neighbour groups
# ---------------------------------------------------------------------------


def maximal_cliques(adjacency: np.ndarray) -> list[tuple[int, ...]]:
    """All maximal cliques of an undirected graph (Bron-Kerbosch with Tomita pivoting).

    Parameters
    ----------
    adjacency
        ``(n, n)`` boolean, symmetric; the diagonal is ignored.

    Returns
    -------
    list of tuple of int
        Every maximal clique as a sorted tuple of vertex indices, ordered largest
        first, then lexicographically.  An isolated vertex is a clique of size
        one; the empty graph has no cliques.
    """
    adj = np.asarray(adjacency)
    if adj.ndim != 2 or adj.shape[0] != adj.shape[1]:
        raise InputError("adjacency", f"must be a square matrix, got shape {adj.shape}")
    adj = adj.astype(bool)
    if not np.array_equal(adj, adj.T):
        raise InputError("adjacency", "must be symmetric")
    n = adj.shape[0]
    # Vertex sets as Python ints (bit v = vertex v); neighbour masks exclude v itself.
    nbr = [0] * n
    for v in range(n):
        row = adj[v].copy()
        row[v] = False
        nbr[v] = sum(1 << int(u) for u in np.flatnonzero(row))

    found: list[int] = []

    def expand(clique: int, cand: int, excl: int) -> None:
        if cand == 0:
            if excl == 0:
                found.append(clique)
            return
        # Pivot: the vertex of cand | excl with most neighbours in cand (first on ties).
        pool = cand | excl
        pivot, best = -1, -1
        while pool:
            low = pool & -pool
            u = low.bit_length() - 1
            count = (cand & nbr[u]).bit_count()
            if count > best:
                pivot, best = u, count
            pool ^= low
        todo = cand & ~nbr[pivot]
        while todo:
            low = todo & -todo
            v = low.bit_length() - 1
            expand(clique | low, cand & nbr[v], excl & nbr[v])
            cand &= ~low
            excl |= low
            todo ^= low

    if n:
        expand(0, (1 << n) - 1, 0)
    cliques = [tuple(v for v in range(n) if mask >> v & 1) for mask in found]
    cliques.sort(key=lambda c: (-len(c), c))
    return cliques


def local_points(displacements: np.ndarray) -> np.ndarray:
    """The robot's local point set: itself at the origin, then its neighbours.

    Parameters
    ----------
    displacements
        ``(k, 2)`` sensed ``x_j - x_i``.

    Returns
    -------
    np.ndarray
        ``(k + 1, 2)``; row 0 is ``[0, 0]`` (the robot), row ``j`` is
        ``displacements[j - 1]``.  These are the sets G-bar of (4.3).
    """
    disp = _as_points(displacements, "displacements")
    return np.vstack([np.zeros((1, 2)), disp])


def mutual_neighbour_groups(
    displacements: np.ndarray, R: float, *, check_range: bool = True
) -> list[np.ndarray]:
    """(4.2) The exclusive mutual neighbour groups G_k^i of one robot.

    Read as the maximal cliques that contain the robot in the graph over the
    robot and its sensed neighbours, with an edge wherever two of them are at
    most ``R`` apart: condition i) of (4.2) says every two members are in range,
    condition ii) that no further neighbour can join.  Every sensed neighbour
    is in range of the robot, so these are exactly the maximal cliques of the
    neighbours' in-range graph, each with the robot added; computing them needs
    only differences of the robot's own displacements.  As the thesis remarks
    after (4.5), they equal the maximal cliques containing the robot in the
    in-range graph of the whole team.

    Parameters
    ----------
    displacements
        ``(k, 2)`` sensed ``x_j - x_i`` to the robot's k neighbours, each of
        length at most ``R``.
    R
        Sensing range (m), ``> 0``.
    check_range
        Refuse displacements longer than R (a caller's mistake).  Brains pass
        False: a noisy sensor reading may lie beyond R (sensor data is never
        bad input), and the robot is in range of every neighbour it senses.

    Returns
    -------
    list of np.ndarray
        Each group as a sorted ``(g,)`` int array of local indices (0 = the
        robot, ``j`` = neighbour ``displacements[j - 1]``), so every group starts
        with 0.  Ordered largest first, then lexicographically.  A robot with no
        neighbours has the single group ``[0]``.  Every neighbour lies in some
        group, as (4.4) requires.

    Raises
    ------
    InputError
        If ``R`` is not positive or a displacement is longer than ``R``.
    """
    disp = _as_points(displacements, "displacements")
    if not (np.isfinite(R) and R > 0):
        raise InputError("R", "must be a positive number")
    lengths = np.hypot(disp[:, 0], disp[:, 1])
    far = np.flatnonzero(lengths > R * (1.0 + _RANGE_SLACK)) if check_range else []
    if len(far):
        j = int(far[0])
        raise InputError(
            "displacements",
            f"row {j} is {lengths[j]:.6g} m away, beyond the sensing range R = {R:g} m",
        )
    k = disp.shape[0]
    if k == 0:
        return [np.zeros(1, dtype=np.intp)]
    # (4.3) neighbour-to-neighbour displacements are differences of sensed ones.
    in_range = _pairwise(disp) <= R
    groups = []
    for clique in maximal_cliques(in_range):
        groups.append(np.array((0, *(c + 1 for c in clique)), dtype=np.intp))
    # Adding 0 to every clique keeps "largest first, then lexicographic".
    return groups


# ---------------------------------------------------------------------------
# (4.6) division U D of the objective formation, Assumption 4.3.1
# ---------------------------------------------------------------------------


def _anchor_groups(dist: np.ndarray, size: int) -> list[tuple[int, ...] | None]:
    """For each point q, q with its ``size - 1`` nearest points, or None on a tie."""
    m = dist.shape[0]
    out: list[tuple[int, ...] | None] = []
    for q in range(m):
        row = dist[q].copy()
        row[q] = -1.0  # the anchor first, even if another point coincides with it
        order = np.argsort(row, kind="stable")
        if size < m and not row[order[size - 1]] < row[order[size]]:
            out.append(None)  # no strict gap: the group is not defined for this anchor
            continue
        out.append(tuple(sorted(int(v) for v in order[:size])))
    return out


def formation_division(D: np.ndarray, size: int, *, rule: str = "anchor") -> list[tuple[int, ...]]:
    """(4.6) U^size D: the compact groups of ``size`` points of the formation.

    Condition ii) of (4.6) is garbled in the text.  Two readings:

    ``"anchor"`` (default)
        Some member q has every other member strictly nearer to it than any
        point outside the group: the group is a point with its ``size - 1``
        nearest points.  This is the reading under which Assumption 4.3.1 (no
        point has two others at the same distance) is exactly what makes the
        division unique, and it guarantees a group of every size around every
        point, which (4.6) needs to give every robot group a counterpart with
        ``n(G_k^i) = n(U_k'^i D)``.
    ``"mutual"``
        Every member has that property: the group is the ``size``-nearest set of
        each of its members.  Stricter; some sizes may have no group at all.

    Parameters
    ----------
    D
        ``(m, 2)`` objective formation.
    size
        Group size, ``1 <= size <= m``.
    rule
        ``"anchor"`` or ``"mutual"``.

    Returns
    -------
    list of tuple of int
        Distinct groups, each a sorted tuple of point indices, in lexicographic
        order.  Comparisons are strict: an anchor whose ``size``-th and
        ``size + 1``-th nearest points tie yields no group (run
        :func:`check_assumption_4_3_1` first to rule ties out).
    """
    pts = _as_points(D, "formation", allow_empty=False)
    m = pts.shape[0]
    if isinstance(size, bool) or not isinstance(size, int | np.integer) or not 1 <= size <= m:
        raise InputError("size", f"must be an integer between 1 and {m}")
    if rule not in DIVISION_RULES:
        raise InputError("rule", f"must be one of {', '.join(DIVISION_RULES)}")
    anchored = _anchor_groups(_pairwise(pts), int(size))
    groups = sorted({g for g in anchored if g is not None})
    if rule == "mutual":
        # A group is mutual iff each of its members produces it as an anchor.
        groups = [g for g in groups if all(anchored[q] == g for q in g)]
    return groups


def divide_formation(
    D: np.ndarray, *, sizes: Sequence[int] | None = None, rule: str = "anchor"
) -> dict[int, list[tuple[int, ...]]]:
    """(4.6) The whole division U D = {U^1 D, ..., U^m D}, keyed by group size.

    Parameters
    ----------
    D
        ``(m, 2)`` objective formation.
    sizes
        The sizes to compute (default ``1..m``).
    rule
        See :func:`formation_division`.

    Returns
    -------
    dict
        ``size -> formation_division(D, size, rule=rule)``.
    """
    pts = _as_points(D, "formation", allow_empty=False)
    wanted = range(1, pts.shape[0] + 1) if sizes is None else sizes
    return {int(s): formation_division(pts, int(s), rule=rule) for s in wanted}


def assumption_4_3_1_violations(D: np.ndarray, tol: float = 1e-9) -> list[tuple[int, int, int]]:
    """Triples breaking Assumption 4.3.1, without raising.

    Parameters
    ----------
    D
        ``(m, 2)`` objective formation.
    tol
        Two distances differing by at most ``tol`` (m) count as equal.

    Returns
    -------
    list of (i, j, l)
        Point i has points j < l at equal distance (within ``tol``); j and l are
        adjacent in i's distance order.  Sorted.  Empty when the assumption holds.
    """
    pts = _as_points(D, "formation", allow_empty=False)
    if not (np.isfinite(tol) and tol >= 0):
        raise InputError("tol", "must be a number >= 0")
    m = pts.shape[0]
    dist = _pairwise(pts)
    found: list[tuple[int, int, int]] = []
    for i in range(m):
        others = np.delete(np.arange(m), i)
        order = others[np.argsort(dist[i, others], kind="stable")]
        gaps = np.diff(dist[i, order])
        for p in np.flatnonzero(gaps <= tol):
            j, l_ = sorted((int(order[p]), int(order[p + 1])))
            found.append((i, j, l_))
    return sorted(found)


def _coincident(dist: np.ndarray, tol: float) -> tuple[int, int] | None:
    """The first pair of points closer than ``tol``, if any."""
    close = np.argwhere(np.triu(dist <= tol, k=1))
    return (int(close[0, 0]), int(close[0, 1])) if close.size else None


def check_assumption_4_3_1(D: np.ndarray, tol: float = 1e-9) -> None:
    """Raise unless Assumption 4.3.1 holds: no point has two others at one distance.

    Coincident points (closer than ``tol``) are rejected too, whatever m.

    Parameters
    ----------
    D
        ``(m, 2)`` objective formation.
    tol
        Absolute tolerance (m) within which two distances count as equal.

    Raises
    ------
    InputError
        On field ``"formation"``, naming (0-based) the offending points.
    """
    pts = _as_points(D, "formation", allow_empty=False)
    if not (np.isfinite(tol) and tol >= 0):
        raise InputError("tol", "must be a number >= 0")
    pair = _coincident(_pairwise(pts), tol)
    if pair is not None:
        raise InputError("formation", f"points {pair[0]} and {pair[1]} coincide")
    bad = assumption_4_3_1_violations(pts, tol)
    if not bad:
        return
    dist = _pairwise(pts)
    shown = "; ".join(
        f"point {i} is {dist[i, j]:.6g} m from both points {j} and {l_}" for i, j, l_ in bad[:3]
    )
    more = f" (and {len(bad) - 3} more)" if len(bad) > 3 else ""
    raise InputError(
        "formation",
        f"breaks Assumption 4.3.1 (equal distances within {tol:g} m): {shown}{more}; "
        "perturb_formation can separate them",
    )


def perturb_formation(
    D: np.ndarray,
    rng: np.random.Generator,
    scale: float = 1e-6,
    *,
    tol: float = 1e-9,
    max_rounds: int = 100,
) -> np.ndarray:
    """Opt-in tiny perturbation that makes Assumption 4.3.1 hold.

    If D already satisfies :func:`check_assumption_4_3_1` it is returned
    unchanged (a copy; no random numbers are drawn).  Otherwise each round adds
    to the *original* D independent offsets uniform in ``[-a, a]`` per
    coordinate, with ``a = scale * s`` and ``s`` the minimum spacing of D, and
    stops at the first round that passes the check; so no point moves by more
    than ``a * sqrt(2)``.  With the default ``scale = 1e-6`` a formation spaced
    tens of metres apart moves by at most about 1e-5 m.

    Parameters
    ----------
    D
        ``(m, 2)`` objective formation.
    rng
        Source of the offsets.
    scale
        Offset bound as a fraction of the minimum spacing, ``> 0``.
    tol
        Tolerance of the check (m); the bound ``a`` must exceed it.
    max_rounds
        Rounds before giving up.

    Returns
    -------
    np.ndarray
        ``(m, 2)`` the perturbed formation.

    Raises
    ------
    InputError
        If points coincide (the spacing is zero), ``a <= tol``, or no round passed.
    """
    pts = _as_points(D, "formation", allow_empty=False)
    if not (np.isfinite(scale) and scale > 0):
        raise InputError("scale", "must be a positive number")
    if not (np.isfinite(tol) and tol >= 0):
        raise InputError("tol", "must be a number >= 0")
    if not assumption_4_3_1_violations(pts, tol):
        return pts.copy()
    dist = _pairwise(pts)
    pair = _coincident(dist, tol)
    if pair is not None:
        raise InputError("formation", f"points {pair[0]} and {pair[1]} coincide")
    spacing = float(np.min(dist[np.triu_indices(pts.shape[0], k=1)]))
    amount = scale * spacing
    if amount <= tol:
        raise InputError("scale", f"offset bound {amount:g} m must exceed tol = {tol:g} m")
    for _ in range(max_rounds):
        cand = pts + rng.uniform(-amount, amount, size=pts.shape)
        if not assumption_4_3_1_violations(cand, tol):
            return cand
    raise InputError(
        "formation", f"Assumption 4.3.1 still fails after {max_rounds} perturbations; raise scale"
    )


# ---------------------------------------------------------------------------
# Definition 4.3.1 minimal local topology
# ---------------------------------------------------------------------------


def minimal_local_topology(points: np.ndarray, *, tie_rtol: float = 1e-9) -> list[tuple[int, int]]:
    """Definition 4.3.1: the control edges of one group.

    The division operator splits a group A with more than two members at its
    longest pair (a, b) into the two subgroups ``A - {b}`` and ``A - {a}``
    (E_1^1 and E_2^1 of the 1-st division), and splits each of those again,
    until every piece is a pair (a pair is left as it is: E^1 A = A for
    n(A) = 2).  After ``n - 2`` divisions there are ``2^(n-2)`` pairs, some
    repeated; the distinct pairs are the control edges.  For ``n >= 3`` the
    longest pair of the group is never an edge ("the edges least possible to
    be disconnected are chosen").  The edges connect the group: by induction
    each subgroup is connected and the two subgroups share ``n - 2 >= 1``
    members.

    Parameters
    ----------
    points
        ``(g, 2)`` the members' points, in any common frame (displacements from
        the robot, or points of D); only their differences are used.
    tie_rtol
        Pair lengths within this relative tolerance of the longest count as
        equally long; among them the lexicographically smallest index pair is
        split.  This keeps the result deterministic and unchanged by a
        translation of ``points`` (which perturbs lengths by rounding only).

    Returns
    -------
    list of (int, int)
        Distinct edges ``(p, q)`` with ``p < q`` (row indices of ``points``),
        sorted.  Empty for fewer than two members; one edge for two.

    Notes
    -----
    Subgroups are memoised, so the cost is at most the number of distinct
    subgroups reached (bounded by ``2^g``); the groups of Chapter 4 are small.
    """
    pts = _as_points(points, "points")
    if not (np.isfinite(tie_rtol) and tie_rtol >= 0):
        raise InputError("tie_rtol", "must be a number >= 0")
    g = pts.shape[0]
    if g < 2:
        return []
    # plain floats: the groups are small, and numpy's per-call cost dominated
    dist = _pairwise(pts).tolist()
    keep = 1.0 - tie_rtol

    @cache
    def leaves(members: tuple[int, ...]) -> frozenset[tuple[int, int]]:
        if len(members) == 2:
            return frozenset([members])
        pairs = [(dist[a][b], a, b) for k, a in enumerate(members) for b in members[k + 1 :]]
        longest = max(length for length, _, _ in pairs)
        # first pair in lexicographic (row, col) order among the longest
        a, b = next((a, b) for length, a, b in pairs if length >= longest * keep)
        drop_b = tuple(v for v in members if v != b)  # E_1^1: remove x_k2
        drop_a = tuple(v for v in members if v != a)  # E_2^1: remove x_k1
        return leaves(drop_b) | leaves(drop_a)

    return sorted(leaves(tuple(range(g))))


def own_control_partners(
    displacements: np.ndarray, groups: Sequence[np.ndarray], *, tie_rtol: float = 1e-9
) -> list[np.ndarray]:
    """The members each group's minimal local topology ties to the robot.

    In (4.8) robot i sums, for each of its groups G_k^i, over the members x_j
    joined to it by a control edge of Definition 4.3.1.

    Parameters
    ----------
    displacements
        ``(k, 2)`` the robot's sensed displacements.
    groups
        Groups of local indices containing 0, e.g. from
        :func:`mutual_neighbour_groups`.
    tie_rtol
        See :func:`minimal_local_topology`.

    Returns
    -------
    list of np.ndarray
        Per group, the sorted local indices ``j >= 1`` with an edge to 0.
    """
    pts = local_points(displacements)
    out = []
    for k, grp in enumerate(groups):
        members = np.asarray(grp, dtype=np.intp)
        if members.ndim != 1 or np.any(members < 0) or np.any(members >= pts.shape[0]):
            raise InputError(f"groups[{k}]", "must be local indices 0..k")
        where = np.flatnonzero(members == 0)
        if where.size != 1:
            raise InputError(f"groups[{k}]", "must contain the robot (index 0) once")
        edges = minimal_local_topology(pts[members], tie_rtol=tie_rtol)
        s = int(where[0])
        partners = [members[q if p == s else p] for p, q in edges if s in (p, q)]
        out.append(np.array(sorted(int(v) for v in partners), dtype=np.intp))
    return out


# ---------------------------------------------------------------------------
# (4.8) control law
# ---------------------------------------------------------------------------


def ch4_control(
    displacements_edges: np.ndarray, desired_edges: np.ndarray, *, eps: float = 1e-9
) -> np.ndarray:
    """(4.8) One robot's command: the sum of unit edge errors over its control edges.

    The printed double fraction of (4.8) is read as: for each group G_k^i and
    each member x_j joined to x_i by a control edge (Definition 4.3.1), add
    ``phi / |phi|`` with ``phi_j = (x_j - x_i) - (d(x_j) - d(x_i))``, both maps
    taken from that group's decision.  A neighbour that is a control partner in
    several groups contributes once per group, as in the double sum.

    Parameters
    ----------
    displacements_edges
        ``(q, 2)`` sensed ``x_j - x_i`` of the q control edges (stacked over all
        of the robot's groups).
    desired_edges
        ``(q, 2)`` the matching ``d(x_j) - d(x_i)``.
    eps
        Edges whose error is at most ``eps`` (m) long contribute 0 (the guard of
        the zero-length edge; no NaN).

    Returns
    -------
    np.ndarray
        ``(2,)`` u_i.
    """
    x = _as_points(displacements_edges, "displacements_edges")
    d = _as_points(desired_edges, "desired_edges")
    if x.shape != d.shape:
        raise InputError("desired_edges", f"must match displacements_edges {x.shape}")
    phi = x - d  # phi_j^{i,k} of (4.8)
    u, _ = unit_edge_control(np.zeros(phi.shape[0], dtype=np.intp), phi, 1, eps=eps)
    return u[0]
