"""Disc geometry, areas and filtering (Section 6.2)."""

from __future__ import annotations

import numpy as np
import pytest
from _planning_shapes import disc_polygon, polygon_area_bracket

from swarmshaper.planning.discs import (
    circle_intersections,
    common_area,
    exclusive_area,
    filter_discs,
    intersecting_pairs,
    is_covered,
    lens_area,
    pairwise_intersections,
    union_area,
)


def random_scene(rng: np.random.Generator, n: int, side: float = 10.0) -> np.ndarray:
    return np.column_stack([rng.uniform(0, side, (n, 2)), rng.uniform(0.4, 2.5, n)])


def ring(n: int, radius: float, r: float, centre=(0.0, 0.0)) -> np.ndarray:
    t = np.arange(n) * 2 * np.pi / n
    return np.column_stack(
        [centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t), np.full(n, r)]
    )


def test_circle_intersections():
    pts = circle_intersections([0, 0, 1], [1, 0, 1])
    np.testing.assert_allclose(pts, [[0.5, np.sqrt(3) / 2], [0.5, -np.sqrt(3) / 2]])
    np.testing.assert_allclose(circle_intersections([0, 0, 1], [2, 0, 1]), [[1, 0]])
    assert len(circle_intersections([0, 0, 1], [3, 0, 1])) == 0
    assert len(circle_intersections([0, 0, 3], [0.5, 0, 1])) == 0
    assert len(circle_intersections([0, 0, 1], [0, 0, 1])) == 0


def test_pairwise_intersections_lie_on_both_circles():
    rng = np.random.default_rng(0)
    d = random_scene(rng, 20)
    for i, j, pts in pairwise_intersections(d):
        for k in (i, j):
            np.testing.assert_allclose(np.hypot(*(pts - d[k, :2]).T), d[k, 2], atol=1e-9)
    assert len(intersecting_pairs(d, strict=False)) >= len(pairwise_intersections(d))


def test_lens_area_closed_form():
    # two unit discs at distance 1: 2 pi / 3 - sqrt(3) / 2
    assert lens_area([0, 0, 1], [1, 0, 1]) == pytest.approx(2 * np.pi / 3 - np.sqrt(3) / 2)
    assert lens_area([0, 0, 1], [3, 0, 1]) == 0.0
    assert lens_area([0, 0, 3], [0.5, 0, 1]) == pytest.approx(np.pi)


@pytest.mark.parametrize("seed", range(6))
def test_common_area_bracketed_by_polygons(seed):
    rng = np.random.default_rng(seed)
    k = int(rng.integers(2, 7))
    d = np.column_stack([rng.uniform(0, 2, (k, 2)), rng.uniform(1.0, 2.5, k)])
    inner = disc_polygon(*d[0], 256, False)
    outer = disc_polygon(*d[0], 256, True)
    for row in d[1:]:
        inner = inner.intersection(disc_polygon(*row, 256, False))
        outer = outer.intersection(disc_polygon(*row, 256, True))
    area = common_area(d)
    assert inner.area - 1e-12 <= area <= outer.area + 1e-12
    if k == 2:
        assert area == pytest.approx(lens_area(d[0], d[1]), rel=1e-12)


def test_common_area_special_cases():
    assert common_area(np.array([[0, 0, 1.0]])) == pytest.approx(np.pi)
    nested = np.array([[0, 0, 3.0], [0.2, 0, 2.0], [0.1, 0.1, 0.5]])
    assert common_area(nested) == pytest.approx(np.pi * 0.25)
    disjoint = np.array([[0, 0, 1.0], [0.5, 0, 1.0], [5, 0, 1.0]])
    assert common_area(disjoint) == 0.0
    dup = np.array([[0, 0, 1.0], [0, 0, 1.0], [1, 0, 1.0]])
    assert common_area(dup) == pytest.approx(lens_area([0, 0, 1], [1, 0, 1]))


@pytest.mark.parametrize("seed", range(8))
def test_union_area_bracketed_by_polygons(seed):
    rng = np.random.default_rng(100 + seed)
    d = random_scene(rng, int(rng.integers(1, 40)))
    if seed == 0:  # nested discs and an exact duplicate
        d = np.concatenate([d, [[d[0, 0], d[0, 1], d[0, 2] / 2], d[1]]])
    lo, hi = polygon_area_bracket(d)
    assert lo - 1e-9 <= union_area(d) <= hi + 1e-9


def test_union_area_with_a_hole():
    d = ring(12, 3.0, 1.0)
    lo, hi = polygon_area_bracket(d)
    a = union_area(d)
    assert lo <= a <= hi
    assert a < 12 * np.pi  # overlaps counted once


@pytest.mark.parametrize("seed", range(4))
def test_exclusive_area_methods_agree(seed):
    rng = np.random.default_rng(200 + seed)
    d = random_scene(rng, 14, side=6.0)
    for i in range(len(d)):
        a = exclusive_area(d, i, method="inclusion-exclusion", max_neighbours=16)
        b = exclusive_area(d, i, method="union")
        assert a == pytest.approx(b, abs=1e-9 * np.pi * d[i, 2] ** 2 + 1e-12)


def test_exclusive_area_three_discs_formula():
    # S_1^{23} = S_1 - S_12 - S_13 + S_123 (Figure 6.3)
    d = np.array([[0, 0, 1.0], [1, 0, 1.0], [0.5, 0.8, 1.0]])
    expected = np.pi - lens_area(d[0], d[1]) - lens_area(d[0], d[2]) + common_area(d)
    assert exclusive_area(d, 0) == pytest.approx(expected)


@pytest.mark.parametrize("seed", range(10))
def test_filter_preserves_union_and_is_minimal(seed):
    rng = np.random.default_rng(300 + seed)
    n = int(rng.integers(5, 60))
    d = np.column_stack([rng.uniform(0, 8, (n, 2)), rng.uniform(0.3, 2.5, n)])
    d = np.concatenate([d, d[:3]])  # duplicates
    res = filter_discs(d)
    assert len(res.kept) + len(res.removed) == len(d)
    assert union_area(d[res.kept]) == pytest.approx(union_area(d), rel=1e-9)
    kept = res.kept
    for pos, i in enumerate(kept):
        others = np.delete(kept, pos)
        assert not is_covered(d, int(i), others)
    for i in res.removed:
        assert exclusive_area(d, int(i), method="union") < 1e-9
    # a later duplicate never survives; the first copy is kept unless it is covered
    for k in range(3):
        assert n + k not in kept
        assert res.duplicate_of[n + k] == k


def test_filter_example_removes_contained_and_covered():
    d = np.array(
        [
            [0, 0, 2.0],
            [0.5, 0, 1.0],  # inside disc 0
            [2, 0, 2.0],
            [1, 0.0, 1.5],  # covered by 0 and 2 together
            [6, 0, 1.0],
        ]
    )
    res = filter_discs(d)
    assert list(res.removed) == [1, 3]
    assert list(res.kept) == [0, 2, 4]


def test_disc_over_a_hole_is_kept():
    rg = ring(12, 3.0, 1.0)
    big = np.array([[0, 0, 3.0]])
    res = filter_discs(np.concatenate([rg, big]))
    assert 12 in res.kept  # its boundary is covered but the hole inside is not
    plug = np.array([[0, 0, 2.5]])
    d = np.concatenate([rg, big, plug])
    assert not is_covered(d, 12, np.arange(12))
    assert is_covered(d, 12, np.r_[np.arange(12), 13])  # the plug fills the hole
    res = filter_discs(d)
    assert list(res.removed) == [13]  # smallest first: the plug lies inside the big disc
    assert union_area(d[res.kept]) == pytest.approx(union_area(d), rel=1e-9)


def test_union_area_property_based():
    hypothesis = pytest.importorskip("hypothesis")
    st = hypothesis.strategies

    disc = st.tuples(
        st.floats(0, 6, allow_nan=False), st.floats(0, 6, allow_nan=False), st.floats(0.2, 2.5)
    )

    @hypothesis.settings(max_examples=40, deadline=None, derandomize=True)
    @hypothesis.given(st.lists(disc, min_size=1, max_size=12))
    def check(rows):
        d = np.array(rows, dtype=float)
        lo, hi = polygon_area_bracket(d, m=128)
        a = union_area(d)
        assert lo - 1e-9 <= a <= hi + 1e-9
        kept = filter_discs(d).kept
        assert union_area(d[kept]) == pytest.approx(a, rel=1e-9)

    check()


def test_four_disc_grouping_of_figure_6_4():
    # S_3^{1'2} = S_3 - S_31' - S_32 + S_31'2 with P_1' = P_1 + P_4,
    # S_31' = S_13 + S_34 - S_134 and S_31'2 = S_312 + S_342 - S_1234
    p1, p2, p3, p4 = [0.0, 0, 1.2], [2.2, 0.3, 1.1], [1.1, 0.6, 1.0], [0.9, 1.8, 1.0]
    d = np.array([p1, p2, p3, p4])

    def s(*discs):
        return common_area(np.array(discs))

    s31p = s(p1, p3) + s(p3, p4) - s(p1, p3, p4)
    s31p2 = s(p3, p1, p2) + s(p3, p4, p2) - s(p1, p2, p3, p4)
    s3 = np.pi * p3[2] ** 2 - s31p - s(p3, p2) + s31p2
    assert exclusive_area(d, 2) == pytest.approx(s3, abs=1e-12)
    assert exclusive_area(d, 2, method="union") == pytest.approx(s3, abs=1e-9)
