"""Chapter 3 per-robot local structures: communal neighbours (3.4), Section 3.5 definitions.

Everything here is a pure function of what one robot has: its own sensed
displacements, or map points it has decided.  Nothing takes positions.

Local indexing
--------------
As in :mod:`swarmshaper.protocols.ch4_groups`: a robot with ``k`` sensed
neighbours works over ``k + 1`` local indices, ``0`` for itself and ``j`` for
the neighbour in row ``j - 1`` of ``displacements``; the local points are
``[0, 0]`` followed by the displacements, and the displacement between two
neighbours is the difference of their displacements.  The robot is in range
of every neighbour it senses, even when a noisy reading lies beyond R.

Readings of the text (Section 3.2.1, (3.3)-(3.4); Section 3.5, Definitions 3.5.1-3.5.3, (3.17))
-----------------------------------------------------------------------------------------------
g_i (3.3)
    The robot and every robot within R of it (``|x' - x_i| <= R`` holds for
    ``x' = x_i``), i.e. all ``k + 1`` local indices.
s_l^i, communal-neighbour triples ((3.4) i) and ii), Section 3.2.1)
    Three members of g_i that are i) mutually within R and ii) *compact* in
    g_i.  Condition ii) has the same form as (3.6) (d) and the same two
    readings, behind the option ``compactness`` (see
    :mod:`swarmshaper.formations.scalable`): ``"empty"`` (default, no other
    member of g_i in the closed triangle, i.e. the triple is exclusive in g_i
    by Definition 3.5.1) or ``"spread"`` (the printed distance test: every
    other member is at least the triple's longest side from some member of
    the triple).  The default matches the formation's default: when the team
    occupies lattice sites without holes, every triple that contains the robot
    is a triangle of Delta-Pi (a site inside it would be within R of the robot
    and so in g_i).  A triple without the robot is judged against g_i only, so
    two robots may judge it differently, as the text's definition implies.
    Both readings refuse three collinear robots: a triple is mapped
    to a triangle of Delta-Pi, never to three points on a line.  The text does
    not require x_i to be in s_l^i; the control law (3.8) sums over the triples
    that contain it (``own_only=True``), while Protocol 3.5.1 (Step 0, (3.18))
    ranks every triple of a reference set, so the default returns all.
two-robot groups (Protocol 3.5.1 (B), (3.23))
    The text maps "two robots in s_l^i" through Pi but never says when such a
    group exists.  Read as: a pair of members of g_i within R of each other
    that no communal triple contains (:func:`communal_pairs`); so every
    in-range pair, and in particular every neighbour of the robot, lies in
    some group, as the remark after (3.23) ("All the s_l^i includes all the
    robots in g_i") needs.
m_j^i, communal group references (3.4) iii)
    The maximal groups of mutually in-range members of g_i (maximal cliques);
    every one contains the robot.  Computed by
    :func:`swarmshaper.protocols.ch4_groups.mutual_neighbour_groups`, the same
    structure as the groups G_k^i of (4.2).
w_j^i (3.4) iv)
    The groups (triples and pairs) contained in ``m_j^i``.
Definition 3.5.1, exclusiveness
    :func:`~swarmshaper.formations.scalable.is_exclusive` (shared with the
    formation's (3.6) (d)); the garbled inequality and its two boundary
    readings are documented there.
Definition 3.5.3, compatibility
    A is compatible in B when every two shared members have the same map
    difference in both: ``d^A(x') - d^A(x'') = d^B(x') - d^B(x'')``.  This is
    symmetric, and equivalent to ``d^A - d^B`` being constant on ``A & B``.
(3.17), residue energy
    ``L = sum over x', x'' in X' of |x' - x'' - d(x') + d(x'')|^2``, the
    printed double sum over ordered pairs (each unordered pair counts twice;
    halving it changes no decision of Protocol 3.5.1).
"""

from __future__ import annotations

import itertools
import math
import numbers
from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from swarmshaper.errors import InputError
from swarmshaper.formations.scalable import (
    COMPACTNESS,
    Compactness,
    is_exclusive,
)
from swarmshaper.formations.scalable import _points as _array
from swarmshaper.protocols.ch4_groups import local_points, mutual_neighbour_groups

__all__ = [
    "Ch3LocalGroups",
    "best_group_mapping",
    "ch3_local_groups",
    "communal_group_references",
    "communal_pairs",
    "communal_triples",
    "compact_triples",
    "is_compatible",
    "is_exclusive",
    "reference_sets",
    "residue_energy",
]

#: Relative slack when checking that sensed displacements lie within R.
_RANGE_SLACK = 1e-9
#: Most members a group may have in :func:`best_group_mapping` (it tries p! orders).
_MAX_MAPPED = 6


def _local_view(
    displacements: ArrayLike, R: float, check_range: bool
) -> tuple[np.ndarray, np.ndarray]:
    """The local points and their in-range matrix; the robot is adjacent to all."""
    pts = local_points(displacements)
    if isinstance(R, bool) or not (isinstance(R, numbers.Real) and math.isfinite(R) and R > 0):
        raise InputError("R", "must be a positive number")
    lengths = np.hypot(pts[1:, 0], pts[1:, 1])
    if check_range:
        far = np.flatnonzero(lengths > R * (1.0 + _RANGE_SLACK))
        if far.size:
            j = int(far[0])
            raise InputError(
                "displacements",
                f"row {j} is {lengths[j]:.6g} m away, beyond the sensing range R = {R:g} m",
            )
    diff = pts[:, None, :] - pts[None, :, :]
    adj = np.hypot(diff[..., 0], diff[..., 1]) <= R
    adj[0, :] = adj[:, 0] = True  # a sensed neighbour is in range, noise or not
    return pts, adj


def _check_compactness(compactness: str) -> None:
    if compactness not in COMPACTNESS:
        raise InputError("compactness", f"must be one of {', '.join(COMPACTNESS)}")


# ---------------------------------------------------------------------------
# (3.4) groups of communal neighbours, references, sets
# ---------------------------------------------------------------------------


def communal_triples(
    displacements: ArrayLike,
    R: float,
    *,
    compactness: Compactness = "empty",
    own_only: bool = False,
    check_range: bool = True,
    tol: float = 1e-9,
) -> list[tuple[int, int, int]]:
    """(3.4) The communal-neighbour triples s_l^i seen by one robot.

    A triple of local indices is returned when its three members are i)
    mutually within R, not collinear, and ii) compact in g_i (reading
    ``compactness``, see the module docstring).

    Parameters
    ----------
    displacements
        ``(k, 2)`` sensed ``x_j - x_i``.
    R
        Sensing range (m), ``> 0``.
    compactness
        ``"empty"`` or ``"spread"``.
    own_only
        Keep only the triples containing the robot (index 0), the ones the
        control law (3.8) sums over.
    check_range
        Refuse displacements longer than R (a caller's mistake).  Brains pass
        False: a noisy reading may lie beyond R, and the robot is in range of
        every neighbour it senses.
    tol
        Relative tolerance of the collinearity and compactness tests.

    Returns
    -------
    list of (int, int, int)
        Sorted triples of local indices, in lexicographic order.
    """
    _check_compactness(compactness)
    pts, adj = _local_view(displacements, R, check_range)
    tri = _triple_index(pts.shape[0], own_only)
    keep = compact_triples(pts, tri, compactness, adjacency=adj, tol=tol)
    return [(int(p), int(q), int(r)) for p, q, r in tri[keep]]


def _triple_index(n: int, own_only: bool) -> np.ndarray:
    """``(T, 3)`` the triples of ``range(n)`` in lexicographic order (with 0 only)."""
    if own_only:
        pairs = list(itertools.combinations(range(1, n), 2))
        return np.array([(0, q, r) for q, r in pairs], dtype=np.intp).reshape(-1, 3)
    return np.array(list(itertools.combinations(range(n), 3)), dtype=np.intp).reshape(-1, 3)


def compact_triples(
    points: np.ndarray,
    triples: np.ndarray,
    compactness: Compactness = "empty",
    *,
    adjacency: np.ndarray | None = None,
    tol: float = 1e-9,
) -> np.ndarray:
    """Which triples of a point set are communal-neighbour triples, all at once.

    The vectorised test behind :func:`communal_triples`: a triple passes when
    its members are mutually adjacent (``adjacency``; None: all are), not
    collinear (:func:`~swarmshaper.formations.scalable.is_collinear`), and
    compact in the whole set (reading ``compactness``, the test of
    :func:`~swarmshaper.formations.scalable.compactness_violation`, with the
    same tolerances: one ``tol`` times the set's extent for ``"empty"``).

    Parameters
    ----------
    points
        ``(n, 2)`` the set g (local points; only differences matter).
    triples
        ``(T, 3)`` member indices into ``points``.
    compactness
        ``"empty"`` or ``"spread"``.
    adjacency
        ``(n, n)`` bool in-range matrix, or None.
    tol
        Relative tolerance.

    Returns
    -------
    np.ndarray
        ``(T,)`` bool.
    """
    _check_compactness(compactness)
    tri = np.asarray(triples, dtype=np.intp).reshape(-1, 3)
    n = points.shape[0]
    if tri.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    ok = np.ones(tri.shape[0], dtype=bool)
    if adjacency is not None:
        a, b, c = tri.T
        ok &= adjacency[a, b] & adjacency[a, c] & adjacency[b, c]
    P = points[tri]  # (T, 3, 2)
    sides = P[:, [1, 2, 2]] - P[:, [0, 0, 1]]  # edges 01, 02, 12
    side_len = np.hypot(sides[..., 0], sides[..., 1])
    span = side_len.max(axis=1)
    area2 = np.abs(sides[:, 0, 0] * sides[:, 1, 1] - sides[:, 0, 1] * sides[:, 1, 0])
    ok &= (span > 0) & (area2 > tol * span * span)  # is_collinear
    member = np.zeros((tri.shape[0], n), dtype=bool)
    member[np.arange(tri.shape[0])[:, None], tri] = True
    if compactness == "spread":
        far = np.hypot(
            points[None, :, None, 0] - P[:, None, :, 0], points[None, :, None, 1] - P[:, None, :, 1]
        ).max(axis=2)  # (T, n) farthest vertex
        bad = (far < span[:, None] * (1.0 - tol)) & ~member
        return ok & ~bad.any(axis=1)
    # "empty": Definition 3.5.1 "closed", as formations.scalable._separated on a triangle
    pts_all = points
    eps = tol * max(float(np.max(np.ptp(pts_all, axis=0))), 1e-300)
    separated = np.zeros((tri.shape[0], n), dtype=bool)
    for e, (p, r) in enumerate(((0, 2), (0, 1), (1, 0))):  # edge e, its start, the third vertex
        edge = sides[:, e]
        length = side_len[:, e]
        live = length > eps
        unit = np.where(live[:, None], edge / np.maximum(length, 1e-300)[:, None], 0.0)
        normal = np.stack([-unit[:, 1], unit[:, 0]], axis=1)
        start = P[:, p]
        s_third = np.einsum("tk,tk->t", P[:, r] - start, normal)
        side = np.where(s_third > eps, 1.0, -1.0)
        s_out = np.einsum("tnk,tk->tn", pts_all[None, :, :] - start[:, None, :], normal)
        separated |= live[:, None] & (s_out * side[:, None] < -eps)
    return ok & ~(~separated & ~member).any(axis=1)


def communal_pairs(
    displacements: ArrayLike,
    R: float,
    *,
    compactness: Compactness = "empty",
    own_only: bool = False,
    check_range: bool = True,
    tol: float = 1e-9,
) -> list[tuple[int, int]]:
    """The two-robot groups of Protocol 3.5.1 (B): in-range pairs in no triple.

    Parameters
    ----------
    displacements, R, compactness, check_range, tol
        As for :func:`communal_triples` (the triples decide which pairs are
        left over).
    own_only
        Keep only the pairs containing the robot (index 0).

    Returns
    -------
    list of (int, int)
        Sorted pairs of local indices, in lexicographic order.
    """
    _check_compactness(compactness)
    pts, adj = _local_view(displacements, R, check_range)
    triples = communal_triples(
        pts[1:], R, compactness=compactness, own_only=own_only, check_range=False, tol=tol
    )
    return _leftover_pairs(adj, triples, own_only)


def _leftover_pairs(
    adj: np.ndarray, triples: list[tuple[int, int, int]], own_only: bool
) -> list[tuple[int, int]]:
    """In-range pairs that no triple contains (with ``own_only``, those holding 0)."""
    covered = {pair for tri in triples for pair in itertools.combinations(tri, 2)}
    out = []
    for pair in itertools.combinations(range(adj.shape[0]), 2):
        if own_only and pair[0] != 0:
            break
        if adj[pair] and pair not in covered:
            out.append(pair)
    return out


def communal_group_references(
    displacements: ArrayLike, R: float, *, check_range: bool = True
) -> list[tuple[int, ...]]:
    """(3.4) iii) The communal group references m_j^i: maximal in-range cliques of g_i.

    Parameters
    ----------
    displacements, R, check_range
        As for :func:`communal_triples`.

    Returns
    -------
    list of tuple of int
        Sorted local indices; every reference contains 0.  Largest first, then
        lexicographic.  A robot with no neighbours has the single reference ``(0,)``.
    """
    pts, _ = _local_view(displacements, R, check_range)
    groups = mutual_neighbour_groups(pts[1:], R, check_range=False)
    return [tuple(int(v) for v in g) for g in groups]


def reference_sets(
    groups: Sequence[Sequence[int]], references: Sequence[Sequence[int]]
) -> list[list[tuple[int, ...]]]:
    """(3.4) iv) The sets w_j^i: for each reference m_j^i, the groups it contains.

    Parameters
    ----------
    groups
        Groups of local indices (the triples, and the pairs, of the robot).
    references
        The references m_j^i, e.g. from :func:`communal_group_references`.

    Returns
    -------
    list of list of tuple of int
        ``out[j]`` lists, in the given order, the groups that are subsets of
        ``references[j]``.
    """
    refs = [_index_set(m, f"references[{j}]") for j, m in enumerate(references)]
    grps = [tuple(sorted(_index_set(g, f"groups[{k}]"))) for k, g in enumerate(groups)]
    return [[g for g in grps if set(g) <= m] for m in refs]


def _index_set(values: Sequence[int], field: str) -> set[int]:
    try:
        items = [int(v) for v in values]
    except (TypeError, ValueError):
        raise InputError(field, "must be a sequence of local indices") from None
    if any(v < 0 for v in items) or len(set(items)) != len(items):
        raise InputError(field, "must hold distinct local indices >= 0")
    return set(items)


class Ch3LocalGroups(NamedTuple):
    """One robot's Chapter 3 groups, all in local indices (0 = the robot)."""

    #: s_l^i: the communal-neighbour triples.
    triples: list[tuple[int, int, int]]
    #: the two-robot groups (in-range pairs in no triple).
    pairs: list[tuple[int, int]]
    #: m_j^i: the communal group references.
    references: list[tuple[int, ...]]
    #: w_j^i: per reference, its triples then its pairs.
    sets: list[list[tuple[int, ...]]]


def ch3_local_groups(
    displacements: ArrayLike,
    R: float,
    *,
    compactness: Compactness = "empty",
    own_only: bool = False,
    check_range: bool = True,
    tol: float = 1e-9,
) -> Ch3LocalGroups:
    """All the (3.4) structures of one robot at once.

    Parameters are those of :func:`communal_triples`.
    """
    kw = {"compactness": compactness, "own_only": own_only, "tol": tol}
    pts, adj = _local_view(displacements, R, check_range)
    disp = pts[1:]
    triples = communal_triples(disp, R, check_range=False, **kw)
    pairs = _leftover_pairs(adj, triples, own_only)
    references = communal_group_references(disp, R, check_range=False)
    return Ch3LocalGroups(triples, pairs, references, reference_sets(triples + pairs, references))


# ---------------------------------------------------------------------------
# Definition 3.5.3, (3.17), the minimisations of (3.18) and (3.23)
# ---------------------------------------------------------------------------


def _map_point(value: object, field: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(field, "must be a point [x, y]") from None
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise InputError(field, "must be a finite point [x, y]")
    return arr


def is_compatible(
    maps_a: Mapping[int, ArrayLike], maps_b: Mapping[int, ArrayLike], *, tol: float = 1e-9
) -> bool:
    """Definition 3.5.3: whether group A's mappings are compatible in group B's.

    Parameters
    ----------
    maps_a, maps_b
        Local index -> map point ``(2,)`` of each member, as decided in A and
        in B.  The shared members are the common keys.
    tol
        Relative tolerance (times the largest map coordinate, at least 1 m).

    Returns
    -------
    bool
        True when ``d^A(x') - d^A(x'') = d^B(x') - d^B(x'')`` for every two
        shared members (always with fewer than two).
    """
    shared = sorted(set(maps_a) & set(maps_b))
    if len(shared) < 2:
        return True
    da = np.array([_map_point(maps_a[k], f"maps_a[{k}]") for k in shared])
    db = np.array([_map_point(maps_b[k], f"maps_b[{k}]") for k in shared])
    scale = max(1.0, float(np.abs(da).max()), float(np.abs(db).max()))
    offset = da - db  # constant on A & B exactly when the differences agree
    return bool(np.all(np.hypot(*(offset - offset[0]).T) <= tol * scale))


def residue_energy(points: ArrayLike, maps: ArrayLike) -> float:
    """(3.17) The formation residue energy L of a group under a mapping.

    Parameters
    ----------
    points
        ``(p, 2)`` the members' local points (only differences are used).
    maps
        ``(p, 2)`` their map points ``d(x')``.

    Returns
    -------
    float
        ``sum_{x', x''} |x' - x'' - d(x') + d(x'')|^2`` over ordered pairs (m^2).
    """
    x = _array(points, "points")
    d = _array(maps, "maps")
    if x.shape != d.shape:
        raise InputError("maps", f"must match points {x.shape}, got {d.shape}")
    r = x - d
    diff = r[:, None, :] - r[None, :, :]
    return float(np.einsum("ijk,ijk->", diff, diff))


def best_group_mapping(
    points: ArrayLike, candidates: ArrayLike, *, tol: float = 1e-9
) -> tuple[float, int, tuple[int, ...]]:
    """The mapping of a group onto candidate point sets with the least residue energy.

    The inner minimisation of (3.18) (``candidates`` = the triangles of
    Delta-Pi) and (3.23) (``candidates`` = Pi): over every candidate and every
    order of its points.  Candidates are only defined up to a translation,
    which does not change L.

    Parameters
    ----------
    points
        ``(p, 2)`` the members' local points, ``1 <= p <= 6``.
    candidates
        ``(c, p, 2)`` point sets, e.g. ``ScalableFormation.group_candidates(p)``.
    tol
        Energies within ``tol`` times the squared extent of the points count as
        equal; the first such (candidate order, then orders of its points in
        lexicographic order) wins, so a translated input gives the same answer.

    Returns
    -------
    energy : float
        The least L (3.17).
    index : int
        The candidate.
    assignment : tuple of int
        Member ``m`` is mapped to ``candidates[index][assignment[m]]``.
    """
    x = _array(points, "points")
    p = x.shape[0]
    if not 1 <= p <= _MAX_MAPPED:
        raise InputError("points", f"must hold 1 to {_MAX_MAPPED} members, got {p}")
    try:
        cand = np.array(candidates, dtype=float)
    except (TypeError, ValueError):
        raise InputError("candidates", "must be an array of point sets") from None
    if cand.ndim != 3 or cand.shape[0] == 0 or cand.shape[1:] != (p, 2):
        raise InputError("candidates", f"must have shape (c, {p}, 2), got {cand.shape}")
    if not np.all(np.isfinite(cand)):
        raise InputError("candidates", "must be finite")
    perms = np.array(list(itertools.permutations(range(p))), dtype=np.intp)
    r = x[None, None, :, :] - cand[:, perms, :]  # (c, p!, p, 2) residuals x - d
    centred = r - r.mean(axis=2, keepdims=True)
    # sum over ordered pairs |r_a - r_b|^2 = 2 p sum_a |r_a - mean r|^2
    energy = 2.0 * p * np.einsum("cqpk,cqpk->cq", centred, centred)
    extent = max(float(np.max(np.ptp(x, axis=0))), 1.0)
    best = float(energy.min())
    flat = int(np.flatnonzero(energy.ravel() <= best + tol * extent**2)[0])
    index, order = divmod(flat, perms.shape[0])
    return float(energy[index, order]), index, tuple(int(v) for v in perms[order])
