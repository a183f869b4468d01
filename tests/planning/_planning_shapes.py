"""Shared helpers for the planning tests: polygon approximations of discs."""

from __future__ import annotations

import numpy as np
import shapely
from scipy.sparse.csgraph import dijkstra
from shapely.geometry import LineString, Polygon
from shapely.ops import unary_union


def disc_polygon(x: float, y: float, r: float, m: int, outer: bool) -> Polygon:
    """Regular m-gon inscribed in (outer=False) or circumscribed about the disc."""
    rad = r / np.cos(np.pi / m) if outer else r
    t = np.arange(m) * 2 * np.pi / m
    return Polygon(np.column_stack([x + rad * np.cos(t), y + rad * np.sin(t)]))


def union_polygon(discs: np.ndarray, m: int, outer: bool):
    return unary_union([disc_polygon(x, y, r, m, outer) for x, y, r in discs])


def polygon_area_bracket(discs: np.ndarray, m: int = 256) -> tuple[float, float]:
    return union_polygon(discs, m, False).area, union_polygon(discs, m, True).area


def _rings(geom):
    polys = getattr(geom, "geoms", [geom])
    for p in polys:
        yield p.exterior
        yield from p.interiors


def polygon_shortest(start, goal, discs: np.ndarray, m: int, outer: bool) -> float:
    """Shortest start-goal path avoiding the interior of the polygonised discs.

    Visibility graph over the union's vertices, edges tested with shapely.
    """
    u = union_polygon(discs, m, outer)
    verts = [np.asarray(start, float), np.asarray(goal, float)]
    for ring in _rings(u):
        verts.extend(np.asarray(ring.coords)[:-1])
    v = np.array(verts)
    n = len(v)
    i, j = np.triu_indices(n, 1)
    lines = np.array([LineString([v[a], v[b]]) for a, b in zip(i, j, strict=True)])
    shapely.prepare(u)
    crosses = shapely.relate_pattern(lines, u, "T********")
    w = np.full((n, n), 0.0)
    ok = ~crosses
    length = np.hypot(*(v[j] - v[i]).T)
    w[i[ok], j[ok]] = np.maximum(length[ok], 1e-300)
    w = w + w.T
    dist = dijkstra(w, directed=False, indices=0)
    return float(dist[1])
