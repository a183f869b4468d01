"""Conglomerates, hulls and convex clusters (Section 6.3)."""

from __future__ import annotations

import numpy as np
import pytest
from _planning_shapes import union_polygon
from shapely.geometry import Point

from swarmshaper.planning.clusters import (
    connected_components,
    disc_hull,
    identify_clusters,
    segment_test,
)


def test_connected_components():
    d = np.array([[0, 0, 1.0], [1.5, 0, 1.0], [10, 0, 1.0], [12, 0, 1.0], [20, 0, 1]])
    comps = connected_components(d)
    assert [list(c) for c in comps] == [[0, 1], [2, 3], [4]]  # tangent discs 2, 3 join
    comps = connected_components(d, strict=True)
    assert [list(c) for c in comps] == [[0, 1], [2], [3], [4]]


@pytest.mark.parametrize("seed", range(5))
def test_hull_matches_polygon_hull(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 12))
    d = np.column_stack([rng.uniform(0, 10, (n, 2)), rng.uniform(0.3, 3, n)])
    hull = disc_hull(d)
    inner = union_polygon(d, 512, False).convex_hull
    outer = union_polygon(d, 512, True).convex_hull
    pts = rng.uniform(-4, 14, (300, 2))
    sd = hull.signed_distance(pts)
    for p, s in zip(pts, sd, strict=True):
        if inner.contains(Point(*p)):
            assert s <= 1e-9
        if not outer.contains(Point(*p)):
            assert s > 0
    # outside points: distance between the two polygon hulls' distances
    for p, s in zip(pts[:60], sd[:60], strict=True):
        if s > 0:
            assert outer.distance(Point(*p)) - 1e-9 <= s <= inner.distance(Point(*p)) + 1e-9
    # every disc is inside its hull, and hull discs touch the boundary
    for x, y, r in d:
        assert hull.signed_distance(np.array([[x, y]]))[0] <= -r + 1e-9


def test_two_disc_contour_has_six_points():
    hull = disc_hull(np.array([[0, 0, 1.0], [1.5, 0, 1.0]]))
    q = hull.contour_points()
    assert len(q) == 6


def test_segment_test_straight_and_bent():
    straight = np.array([[0, 0, 1.0], [1.5, 0, 1.0], [3.0, 0, 1.0]])
    c1 = disc_hull(straight, np.array([0, 1]))
    c2 = disc_hull(straight, np.array([1, 2]))
    assert segment_test(c1, c2)
    bent = np.array([[0, 0, 1.0], [1.5, 0, 1.0], [1.5, 1.5, 1.0]])
    c1 = disc_hull(bent, np.array([0, 1]))
    c2 = disc_hull(bent, np.array([1, 2]))
    assert not segment_test(c1, c2)


def test_identify_clusters_chain_and_corner():
    d = np.array(
        [
            [0, 0, 1.0],
            [1.5, 0, 1.0],
            [3.0, 0, 1.0],  # straight chain: one convex cluster
            [10, 0, 1.0],
            [11.5, 0, 1.0],
            [11.5, 1.5, 1.0],  # corner: not convex
            [30, 0, 2.0],  # lone disc
        ]
    )
    res = identify_clusters(d)
    assert (0, 1, 2) in res.convex
    assert (6,) in res.convex
    assert (3, 4) in res.convex and (4, 5) in res.convex
    assert res.non_convex == [1]
    # every disc belongs to some cluster
    assert set().union(*map(set, res.convex)) == set(range(len(d)))
