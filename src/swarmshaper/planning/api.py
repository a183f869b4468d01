"""One-call planning and following: :func:`plan` and :func:`follow`.

:func:`plan` runs the Chapter 6 pipeline on disc obstacles ``[x, y, r]``:

1. validate the input and inflate every disc by the robot radius;
2. filter the discs the others cover (Section 6.2) -- they cannot change the
   free space;
3. group the kept discs into conglomerates (Section 6.3) and, where it is exact,
   replace a conglomerate by its convex hull: only discs on the hull carry the
   path, and only along their hull arcs;
4. search the tangent graph with A* (Section 6.4).

Before step 4 a winding-number test
(:func:`~swarmshaper.planning.clusters.separating_component`) checks whether a
loop of the union's boundary separates start from goal (one of them enclosed, or
the two in different holes); if so the goal is unreachable and no search is run.
The search would reach the same verdict, only after exploring everything
reachable.

Step 3 rests on this fact: if a connected union of discs has start and goal
outside its convex hull and no other obstacle reaches into the hull, a shortest
path never enters the hull's interior (a pocket of the hull is entered and left
through the same lid, and the lid is shorter).  Conglomerates that fail the
conditions keep all their circles.  ``prune=False`` skips steps 2 and 3 (exact
duplicates are still merged) and gives the same length, which the tests check.

Touching discs form a wall.  Two discs that touch from outside leave a gap of
width zero; a path squeezing through it avoids both interiors, but no robot can
follow it, and conglomerates (hence the pruning) join touching discs.  So the
planner blocks touching points: each becomes a tiny obstacle for segments, and
the usable arcs of both circles are cut there.  Discs closer than ``1e-9`` times
the scene scale count as touching.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from swarmshaper.errors import InputError
from swarmshaper.limits import (
    COORD_LIMIT,
    MAX_OBSTACLES,
    MAX_PATH_SAMPLES,
    check_finite_coordinates,
)
from swarmshaper.planning.clusters import connected_components, disc_hulls, separating_component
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
    unique_discs,
)
from swarmshaper.planning.follow import FollowResult, follow_path
from swarmshaper.planning.path import Path
from swarmshaper.planning.tangent_graph import SearchStats, shortest_path
from swarmshaper.planning.wheel_law import FollowParams

__all__ = ["PlanResult", "follow", "plan", "validate_discs", "validate_point"]


@dataclass(frozen=True, eq=False)
class PlanResult:
    """Outcome of :func:`plan`.

    Attributes
    ----------
    path
        The shortest path, or None if the goal is unreachable.
    reachable
        Whether a path exists.
    length
        Path length (m); ``inf`` when unreachable.
    kept, removed
        Indices (into the input discs) of the discs kept and removed by
        filtering; with ``prune=False`` only exact duplicates are removed.
    clusters
        Conglomerates of the kept discs, as sorted tuples of input indices.
    pruned_clusters
        Indices into ``clusters`` of the conglomerates replaced by their hull.
    n_segments, n_arcs
        Number of straight pieces and arcs of the path (0 when unreachable).
    plan_time_s
        Wall-clock planning time (s).
    stats
        Search bookkeeping (:class:`~swarmshaper.planning.tangent_graph.SearchStats`).
    enclosing_cluster
        When unreachability was proved without a search: the index into
        ``clusters`` of the conglomerate enclosing start or goal (else None).
    """

    path: Path | None
    reachable: bool
    length: float
    kept: np.ndarray
    removed: np.ndarray
    clusters: tuple[tuple[int, ...], ...]
    pruned_clusters: tuple[int, ...]
    n_segments: int
    n_arcs: int
    plan_time_s: float
    stats: SearchStats
    enclosing_cluster: int | None = None


def validate_point(value: object, field: str) -> np.ndarray:
    """Return ``value`` as a finite ``(2,)`` float array or raise :class:`InputError`.

    Both coordinates must lie within :data:`~swarmshaper.limits.COORD_LIMIT`.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise InputError(field, "must be two numbers [x, y]") from None
    if arr.shape != (2,):
        raise InputError(field, "must be two numbers [x, y]")
    return check_finite_coordinates(arr, field)


def validate_discs(discs: object, field: str = "obstacles") -> np.ndarray:
    """Return ``discs`` as a checked ``(n, 3)`` float array.

    Raises
    ------
    InputError
        Wrong shape, more than :data:`~swarmshaper.limits.MAX_OBSTACLES` discs, a
        coordinate (``obstacles[i].x``) that is not finite or beyond
        :data:`~swarmshaper.limits.COORD_LIMIT`, or a radius (``obstacles[i].r``)
        that is not positive and within that limit.
    """
    try:
        arr = np.asarray(discs, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise InputError(field, "must be a list of [x, y, r]") from None
    if arr.size == 0:
        return np.zeros((0, 3))
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InputError(field, "must be a list of [x, y, r]")
    MAX_OBSTACLES.check(len(arr), field)
    for k, name in ((0, "x"), (1, "y")):
        bad = np.flatnonzero(~np.isfinite(arr[:, k]))
        if len(bad):
            raise InputError(f"{field}[{bad[0]}].{name}", "must be finite")
    bad = np.flatnonzero(~(np.isfinite(arr[:, 2]) & (arr[:, 2] > 0)))
    if len(bad):
        raise InputError(f"{field}[{bad[0]}].r", "must be positive and finite")
    check_finite_coordinates(arr, field, columns=("x", "y", "r"))
    return arr


def _interval_set(a: float, b: float) -> np.ndarray:
    """Unwrapped arc ``[a, b]`` (``b <= a + 2 pi``) as an interval set in ``[0, 2 pi]``."""
    if b - a >= TWO_PI - 1e-15:
        return np.array([[0.0, TWO_PI]])
    a0 = a % TWO_PI
    b0 = a0 + (b - a)
    if b0 <= TWO_PI:
        return np.array([[a0, b0]])
    return np.array([[0.0, b0 - TWO_PI], [a0, TWO_PI]])


def validate_scene(discs: object, robot_radius: object, spacing: float) -> tuple[np.ndarray, float]:
    """The checked discs ``(n, 3)`` and robot radius of a planning call (``plan``,
    ``Roadmap``); an :class:`InputError` naming the argument otherwise."""
    d_in = validate_discs(discs)
    try:
        rr = float(robot_radius)
    except (TypeError, ValueError, OverflowError):
        raise InputError("robot_radius", "must be a finite number >= 0") from None
    if not np.isfinite(rr) or rr < 0:
        raise InputError("robot_radius", "must be a finite number >= 0")
    check_finite_coordinates(rr, "robot_radius")
    if not (np.isfinite(spacing) and spacing > 0):
        raise InputError("spacing", "must be positive")
    if len(d_in) and float(np.max(d_in[:, 2])) + rr > COORD_LIMIT:
        k = int(np.argmax(d_in[:, 2]))
        raise InputError(
            f"obstacles[{k}].r", "inflated by the robot radius, exceeds the coordinate limit"
        )
    return d_in, rr


def plan(
    start: object,
    goal: object,
    discs: object,
    *,
    robot_radius: float = 0.0,
    prune: bool = True,
    spacing: float = 0.05,
    progress: Callable[[int, int], None] | None = None,
) -> PlanResult:
    """Globally shortest path from ``start`` to ``goal`` among disc obstacles.

    Parameters
    ----------
    start, goal
        ``(2,)`` points (m).
    discs
        ``(n, 3)`` obstacle discs ``[x, y, r]``.
    robot_radius
        Clearance: every disc is inflated by this radius (m).
    prune
        Filter covered discs and replace conglomerates by their hulls where exact.
    spacing
        Sample spacing (m) of the path's polyline; coarser for a path so long
        that it would need more than :data:`~swarmshaper.limits.MAX_PATH_SAMPLES`
        samples.
    progress
        Called as ``progress(circles_done, circles_total)`` during the search.

    Returns
    -------
    PlanResult

    Raises
    ------
    InputError
        Bad input (see :func:`validate_point`, :func:`validate_discs`), or start /
        goal inside (or on) an inflated obstacle.
    """
    t0 = time.perf_counter()
    start_a = validate_point(start, "start")
    goal_a = validate_point(goal, "goal")
    d_in, rr = validate_scene(discs, robot_radius, spacing)
    d_all = d_in.copy()
    d_all[:, 2] += rr
    scale = float(np.max(np.abs(np.concatenate([d_all.ravel(), start_a, goal_a])))) + 1.0
    tol = 1e-9 * scale
    for name, p in (("start", start_a), ("goal", goal_a)):
        if len(d_all):
            gap = np.hypot(*(d_all[:, :2] - p).T) - d_all[:, 2]
            k = int(np.argmin(gap))
            if gap[k] <= tol:
                extra = " (inflated by the robot radius)" if rr > 0 else ""
                raise InputError(name, f"lies inside obstacle {k}{extra}")

    if prune:
        fr = filter_discs(d_all)
        kept, removed = fr.kept, fr.removed
    else:
        kept, _ = unique_discs(d_all)
        removed = np.setdiff1d(np.arange(len(d_all)), kept)
    d = d_all[kept]
    comps = connected_components(d, tol=tol)
    nbrs = neighbour_lists(d)
    usable = uncovered_arcs_all(d, nbrs)  # uncovered_arcs of each disc, at once
    clusters = tuple(tuple(int(kept[v]) for v in comp) for comp in comps)
    wall = separating_component(d, comps, usable, start_a, goal_a, tol=1e3 * tol)
    if wall is not None:  # one of start, goal is enclosed: no search needed
        return PlanResult(
            path=None,
            reachable=False,
            length=float("inf"),
            kept=kept,
            removed=removed,
            clusters=clusters,
            pruned_clusters=(),
            n_segments=0,
            n_arcs=0,
            plan_time_s=time.perf_counter() - t0,
            stats=SearchStats(n_nodes=2, n_expanded=0, n_circles=0, n_segment_tests=0),
            enclosing_cluster=wall,
        )
    # touching discs: cut both circles' usable arcs at the touch point
    tpairs, tpoints = touching_pairs(d, tol)
    for (i, j), pt in zip(tpairs, tpoints, strict=True):
        for k in (i, j):
            v = pt - d[k, :2]
            cut = _split(np.array([np.arctan2(v[1], v[0])]), np.array([1e-9]))
            usable[k] = _intersect(usable[k], _complement(_merge(cut, tol=0.0), tol=0.0))
    is_node = np.ones(len(d), dtype=bool)
    pruned: list[int] = []
    if prune and len(d):
        tree = cKDTree(d[:, :2])
        rmax = float(d[:, 2].max())
        label = np.empty(len(d), dtype=int)
        for c, comp in enumerate(comps):
            label[comp] = c
        # hull of one or two discs is their union's boundary anyway
        big = [c for c, comp in enumerate(comps) if len(comp) >= 3]
        hulls = dict(zip(big, disc_hulls(d, [comps[c] for c in big]), strict=True))
        for c, comp in enumerate(comps):
            if c not in hulls:
                continue
            hull = hulls[c]
            if np.any(hull.signed_distance(np.array([start_a, goal_a])) <= tol):
                continue
            lo = d[comp, :2] - d[comp, 2:3]
            hi = d[comp, :2] + d[comp, 2:3]
            centre = 0.5 * (lo.min(0) + hi.max(0))
            rad = 0.5 * float(np.hypot(*(hi.max(0) - lo.min(0)))) + rmax
            near = np.array(tree.query_ball_point(centre, rad), dtype=int)
            near = near[label[near] != c]
            if len(near) and np.any(hull.signed_distance(d[near, :2]) < d[near, 2] + tol):
                continue
            pruned.append(c)
            on_hull = hull.hull_discs
            is_node[comp] = False
            is_node[on_hull] = True
            for i in on_hull:
                rows = hull.arcs[hull.arcs[:, 0].astype(int) == i]
                acc = np.zeros((0, 2))
                for _, a, b in rows:
                    acc = np.concatenate([acc, _interval_set(a, b)])
                acc = acc[np.argsort(acc[:, 0])]
                usable[i] = _intersect(usable[i], acc)
    node_idx = np.flatnonzero(is_node)
    walls = np.column_stack([tpoints, np.full(len(tpoints), 10.0 * tol)])
    path, stats = shortest_path(
        start_a,
        goal_a,
        np.concatenate([d, walls]),
        node_idx,
        [usable[i] for i in node_idx],
        spacing=spacing,
        progress=progress,
    )
    if path is not None and path.length > MAX_PATH_SAMPLES * spacing:
        # keep the polyline (and path.csv) bounded for very long paths
        path = Path(path.pieces, path.start, path.goal, spacing=path.length / MAX_PATH_SAMPLES)
    return PlanResult(
        path=path,
        reachable=path is not None,
        length=path.length if path is not None else float("inf"),
        kept=kept,
        removed=removed,
        clusters=clusters,
        pruned_clusters=tuple(pruned),
        n_segments=path.n_segments if path is not None else 0,
        n_arcs=path.n_arcs if path is not None else 0,
        plan_time_s=time.perf_counter() - t0,
        stats=stats,
        enclosing_cluster=None,
    )


def follow(path: Path, params: FollowParams | None = None) -> FollowResult:
    """Drive the two-wheeled robot of (6.1) along ``path`` with the law (6.2).

    See :func:`swarmshaper.planning.follow.follow_path`.
    """
    return follow_path(path, params)
