"""Chapter 4 criteria for judging one robot's mapping decision (Protocol 4.3.1).

A robot i holds its groups G^i (local index arrays containing 0, the robot
itself; see :mod:`swarmshaper.protocols.ch4_groups`) and, for a candidate
decision d(G^i), one array of point indices per group, aligned with the
group's members: ``decisions[k][p]`` is d^{i,k}(x) for the member
``groups[k][p]``.  Within a group the points are distinct, since (4.9) maps
G_k^i one-to-one onto a group U_k'^n D of the division.

The functions here score such a decision; the search over decisions
(4.13)-(4.15) is not part of this module.

* :func:`overlap` - (4.10), and the first form of (4.11) on point sets.
* :func:`mapping_overlap` - (4.11) in either of its two printed forms.
* :func:`is_compact_decision` - Definition 4.3.2.
* :func:`cross_correlation` - (4.12); :func:`total_cross_correlation` - the sum
  over groups maximised by (4.14).
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import permutations

import numpy as np

from swarmshaper.errors import InputError

__all__ = [
    "COMPACTNESS_RULES",
    "OVERLAP_FORMS",
    "cross_correlation",
    "is_compact_decision",
    "mapping_overlap",
    "overlap",
    "total_cross_correlation",
]

#: Forms of (4.11); see :func:`mapping_overlap`.
OVERLAP_FORMS = ("points", "agreement")
#: Readings of Definition 4.3.2; see :func:`is_compact_decision`.
COMPACTNESS_RULES = ("anchor", "literal")


def _int_groups(groups: Sequence[Sequence[int]], field: str) -> list[np.ndarray]:
    out = []
    for k, g in enumerate(groups):
        arr = np.asarray(g)
        if arr.size == 0:
            arr = arr.astype(np.intp).reshape(0)
        if arr.ndim != 1 or not np.issubdtype(arr.dtype, np.integer):
            raise InputError(f"{field}[{k}]", "must be a 1-d array of integer indices")
        if np.unique(arr).size != arr.size:
            raise InputError(f"{field}[{k}]", "must not repeat an index")
        out.append(arr.astype(np.intp))
    return out


def _aligned(
    groups: Sequence[Sequence[int]], decisions: Sequence[Sequence[int]]
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    gs = _int_groups(groups, "groups")
    ds = _int_groups(decisions, "decisions")
    if len(gs) != len(ds):
        raise InputError("decisions", f"must hold one array per group ({len(gs)})")
    for k, (g, d) in enumerate(zip(gs, ds, strict=True)):
        if g.shape != d.shape:
            raise InputError(f"decisions[{k}]", f"must have one point per member ({g.size})")
    return gs, ds


def overlap(groups: Sequence[Sequence[int]]) -> int:
    """(4.10) V: the summed sizes of the pairwise intersections of a set of groups.

    ``V = sum over ordered pairs k1 != k2 of n(G_k1 & G_k2)``, so each unordered
    pair counts twice, as printed.  Applied to point groups d(G_k^i) this is the
    first form of (4.11).

    Parameters
    ----------
    groups
        Sequence of index collections (robots or points); each without repeats.

    Returns
    -------
    int
    """
    sets = [frozenset(int(v) for v in g) for g in _int_groups(groups, "groups")]
    total = 0
    for a, b in permutations(range(len(sets)), 2):
        total += len(sets[a] & sets[b])
    return total


def mapping_overlap(
    groups: Sequence[Sequence[int]],
    decisions: Sequence[Sequence[int]],
    *,
    form: str = "points",
) -> int:
    """(4.11) V^{d(G^i)}: the overlap of a mapping decision.

    The thesis prints (4.11) in two forms and equates them:

    ``"points"`` (default)
        ``sum_{k1 != k2} n(d(G_k1) & d(G_k2))``: how many points two groups'
        point sets share, whatever robots hold them.
    ``"agreement"``
        ``sum_{k1 != k2} sum(M_k1 * M_k2)`` read with M indexed by robot and
        point: how many robots both groups contain *and* map to the same point.

    They coincide when the decisions agree on every shared robot and no point
    is given to two different robots, i.e. when the decision is the restriction
    of one injective robot-to-point map; then both equal V^{G^i} of (4.10).

    Parameters
    ----------
    groups
        Per group, the member indices (local indices of robot i).
    decisions
        Per group, the point index of each member, aligned with ``groups``.
    form
        ``"points"`` or ``"agreement"``.

    Returns
    -------
    int
    """
    if form not in OVERLAP_FORMS:
        raise InputError("form", f"must be one of {', '.join(OVERLAP_FORMS)}")
    gs, ds = _aligned(groups, decisions)
    if form == "points":
        return overlap(ds)
    maps = [dict(zip(g.tolist(), d.tolist(), strict=True)) for g, d in zip(gs, ds, strict=True)]
    total = 0
    for a, b in permutations(range(len(maps)), 2):
        shared = maps[a].keys() & maps[b].keys()
        total += sum(1 for x in shared if maps[a][x] == maps[b][x])
    return total


def is_compact_decision(
    D: np.ndarray,
    groups: Sequence[Sequence[int]],
    decisions: Sequence[Sequence[int]],
    *,
    own: int = 0,
    rule: str = "anchor",
) -> bool:
    """Definition 4.3.2: is the decision d(G^i) compact (in the set S)?

    D^i, the compatible neighbour group, is read as the set of points that the
    decision gives to robot i's neighbours in any group (the printed "!=" is
    read as "=", as in (2.12)).  For each group k with own point
    ``o = d^{i,k}(x_i)``, let ``I = D^i - {o}`` and ``O = D - D^i - {o}``.

    ``"anchor"`` (default)
        Every point of O is strictly farther from o than every point of I:
        ``|o - d| > |o - d'|``; {o} with I is o with its nearest points, the
        same compactness as the anchor reading of (4.6).
    ``"literal"``
        The printed condition ``|o - d| > max(|o - d'|, |d - d'|)`` for all
        ``d in O``, ``d' in I``.  Taken literally (with o in neither set, since
        o in D^i or in D - D^i makes it fail with d' = o or d = o) it also asks
        every outside point to be nearer to every inside point than to o,
        which a robot in the middle of its neighbourhood can rarely satisfy.

    Parameters
    ----------
    D
        ``(m, 2)`` objective formation.
    groups
        Robot i's groups (local indices, each containing ``own``).
    decisions
        Per group, the point index of each member, aligned with ``groups``.
    own
        Robot i's local index (0 in :mod:`ch4_groups`).
    rule
        ``"anchor"`` or ``"literal"``.

    Returns
    -------
    bool
    """
    if rule not in COMPACTNESS_RULES:
        raise InputError("rule", f"must be one of {', '.join(COMPACTNESS_RULES)}")
    pts = np.asarray(D, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] == 0:
        raise InputError("formation", f"must have shape (m, 2), got {pts.shape}")
    m = pts.shape[0]
    gs, ds = _aligned(groups, decisions)
    for k, d in enumerate(ds):
        if d.size and (d.min() < 0 or d.max() >= m):
            raise InputError(f"decisions[{k}]", f"point indices must lie in 0..{m - 1}")
    owns = []
    neighbour_points: set[int] = set()
    for k, (g, d) in enumerate(zip(gs, ds, strict=True)):
        at = np.flatnonzero(g == own)
        if at.size != 1:
            raise InputError(f"groups[{k}]", f"must contain the robot (index {own})")
        owns.append(int(d[at[0]]))
        neighbour_points.update(int(v) for v in d[g != own])
    for o in owns:
        inside = np.array(sorted(neighbour_points - {o}), dtype=np.intp)
        outside = np.array(sorted(set(range(m)) - neighbour_points - {o}), dtype=np.intp)
        if inside.size == 0 or outside.size == 0:
            continue
        to_out = np.linalg.norm(pts[outside] - pts[o], axis=1)  # |o - d|
        to_in = np.linalg.norm(pts[inside] - pts[o], axis=1)  # |o - d'|
        if not to_out.min() > to_in.max():
            return False
        if rule == "literal":
            cross = np.linalg.norm(pts[outside][:, None] - pts[inside][None], axis=2)
            if not np.all(to_out[:, None] > cross):  # |o - d| > |d - d'|
                return False
    return True


def cross_correlation(points: np.ndarray, mapped: np.ndarray) -> float:
    """(4.12) J_k: summed direction cosines between robot and map displacements.

    ``J = sum over ordered pairs x' != x'' of cos(angle(x' - x'', d(x') - d(x'')))``.
    Each unordered pair counts twice; the maximum, ``g (g - 1)``, is reached
    when the group is a translated, scaled copy of its mapped points.  A pair of
    coincident robots or coincident points contributes 0 (no NaN).

    Parameters
    ----------
    points
        ``(g, 2)`` the members' positions in any common frame (robot i's
        displacements, with itself at the origin).
    mapped
        ``(g, 2)`` the points of D the decision gives them, aligned.

    Returns
    -------
    float
    """
    x = np.asarray(points, dtype=float)
    d = np.asarray(mapped, dtype=float)
    if x.ndim != 2 or x.shape[1:] != (2,) or x.shape != d.shape:
        raise InputError("mapped", f"must have the shape of points (g, 2), got {d.shape}")
    dx = x[:, None, :] - x[None, :, :]
    dd = d[:, None, :] - d[None, :, :]
    denom = np.linalg.norm(dx, axis=2) * np.linalg.norm(dd, axis=2)
    dot = np.einsum("abj,abj->ab", dx, dd)
    live = denom > 0  # also drops the diagonal x' = x''
    return float(np.sum(dot[live] / denom[live]))


def total_cross_correlation(
    group_points: Sequence[np.ndarray], group_mapped: Sequence[np.ndarray]
) -> float:
    """(4.14) objective: the sum of :func:`cross_correlation` over robot i's groups.

    Parameters
    ----------
    group_points
        Per group, ``(g_k, 2)`` member positions.
    group_mapped
        Per group, ``(g_k, 2)`` their mapped points.

    Returns
    -------
    float
    """
    if len(group_points) != len(group_mapped):
        raise InputError("group_mapped", "must hold one array per group")
    return float(
        sum(cross_correlation(x, d) for x, d in zip(group_points, group_mapped, strict=True))
    )
