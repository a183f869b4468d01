"""Planning at scale: the precomputed :class:`Roadmap` against the landed ``plan()``.

The roadmap searches the full tangent graph with Dijkstra; ``plan()`` searches
the lazily built graph with A*.  Both are exact, so lengths must agree to 1e-9
relative, and on generic scenes (a unique shortest path) so must the sequence
of circles the path runs along.  Scenes have 250 discs at most, to keep the
test to a few seconds; the 1,000- to 10,000-disc comparison is in
``benchmarks/bench_plan_scale.py`` (docs/PERFORMANCE.md, "Planning at scale").
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarmshaper.errors import InputError
from swarmshaper.planning import Arc, plan
from swarmshaper.planning.roadmap import Roadmap

REL = 1e-9


def _scene(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The benchmark's scene: radii in [1, 3], centres in a square of side 4 sqrt(n)."""
    rng = np.random.default_rng(seed)
    side = 4.0 * math.sqrt(n)
    start, goal = np.array([-1.0, -1.0]), np.array([side + 1.0, side + 1.0])
    while True:
        d = np.column_stack([rng.uniform(0.0, side, (n, 2)), rng.uniform(1.0, 3.0, n)])
        if all((np.hypot(*(d[:, :2] - p).T) - d[:, 2]).min() > 1e-6 for p in (start, goal)):
            return d, start, goal


def _circles(res) -> list[tuple[float, float, float]]:
    """The circles the path runs along, in order (consecutive repeats merged)."""
    out: list[tuple[float, float, float]] = []
    for piece in res.path.pieces:
        if isinstance(piece, Arc) and abs(piece.sweep) > 1e-9:
            key = (round(piece.center[0], 9), round(piece.center[1], 9), round(piece.radius, 9))
            if not out or out[-1] != key:
                out.append(key)
    return out


def _same(a, b, *, circles: bool = True) -> None:
    assert a.reachable == b.reachable
    if not a.reachable:
        assert a.enclosing_cluster == b.enclosing_cluster
        return
    assert b.length == pytest.approx(a.length, rel=REL)
    assert b.path.polyline[0] == pytest.approx(a.path.polyline[0])
    assert b.path.polyline[-1] == pytest.approx(a.path.polyline[-1])
    if circles:
        assert _circles(b) == _circles(a)


@pytest.mark.parametrize("n, seed", [(250, 1), (250, 2), (120, 3)])
def test_random_scenes_match_plan(n: int, seed: int) -> None:
    d, start, goal = _scene(n, seed)
    rm = Roadmap(d)
    _same(plan(start, goal, d), rm.plan(start, goal))


def test_many_queries_one_roadmap() -> None:
    d, _, _ = _scene(150, 7)
    rm = Roadmap(d)
    rng = np.random.default_rng(70)
    side = 4.0 * math.sqrt(150)
    done = 0
    while done < 6:
        s, g = rng.uniform(-2.0, side + 2.0, (2, 2))
        if min((np.hypot(*(d[:, :2] - p).T) - d[:, 2]).min() for p in (s, g)) <= 1e-3:
            continue
        _same(plan(s, g, d), rm.plan(s, g))
        done += 1


def test_touching_and_overlapping_discs() -> None:
    """Chains of exactly touching discs (walls), overlapping clusters, start/goal near discs."""
    rng = np.random.default_rng(11)
    discs = []
    for _ in range(12):  # touching chains: each disc tangent to the last
        c, r = rng.uniform(0.0, 40.0, 2), rng.uniform(0.8, 2.0)
        discs.append([*c, r])
        for _ in range(3):
            r2, a = rng.uniform(0.8, 2.0), rng.uniform(0.0, 2 * np.pi)
            c = c + (r + r2) * np.array([np.cos(a), np.sin(a)])
            discs.append([*c, r2])
            r = r2
    for _ in range(10):  # overlapping clusters
        c = rng.uniform(0.0, 40.0, 2)
        for _ in range(4):
            discs.append([*(c + rng.normal(0.0, 1.0, 2)), rng.uniform(0.8, 2.0)])
    d = np.array(discs)
    rm = Roadmap(d)
    # start and goal 1e-3 m outside two discs
    k0, k1 = int(np.argmin(d[:, 0] + d[:, 1])), int(np.argmax(d[:, 0] + d[:, 1]))
    u = np.array([1.0, 1.0]) / np.sqrt(2.0)
    start = d[k0, :2] - (d[k0, 2] + 1e-3) * u
    goal = d[k1, :2] + (d[k1, 2] + 1e-3) * u
    free = [min((np.hypot(*(d[:, :2] - p).T) - d[:, 2]).min() for p in (start, goal)) > 0]
    assert free[0]
    _same(plan(start, goal, d), rm.plan(start, goal))
    _same(plan([-5.0, 20.0], [45.0, 20.0], d), rm.plan([-5.0, 20.0], [45.0, 20.0]))


def test_touching_wall_blocks_the_gap() -> None:
    """Two touching discs: the zero-width gap between them is not a path (api.py)."""
    d = np.array([[0.0, 1.0, 1.0], [0.0, -1.0, 1.0]])
    rm = Roadmap(d)
    a, b = plan([-3.0, 0.0], [3.0, 0.0], d), rm.plan([-3.0, 0.0], [3.0, 0.0])
    _same(a, b, circles=False)
    assert b.length > 6.0 + 1e-6


def test_no_path_when_enclosed() -> None:
    """A ring of overlapping discs around the start: unreachable, the same conglomerate."""
    ang = np.linspace(0.0, 2 * np.pi, 16, endpoint=False)
    ring = np.column_stack([10 * np.cos(ang), 10 * np.sin(ang), np.full(16, 2.5)])
    d = np.concatenate([ring, [[30.0, 0.0, 2.0], [25.0, 8.0, 1.5]]])
    rm = Roadmap(d)
    a, b = plan([0.0, 0.0], [40.0, 0.0], d), rm.plan([0.0, 0.0], [40.0, 0.0])
    assert not b.reachable and b.length == float("inf")
    _same(a, b)
    # inside to inside is fine
    _same(plan([0.0, 0.0], [3.0, 4.0], d), rm.plan([0.0, 0.0], [3.0, 4.0]))


def test_robot_radius_and_errors() -> None:
    d, start, goal = _scene(80, 5)
    rm = Roadmap(d, robot_radius=0.3)
    _same(plan(start, goal, d, robot_radius=0.3), rm.plan(start, goal))
    with pytest.raises(InputError, match="lies inside obstacle"):
        rm.plan(d[0, :2], goal)
    with pytest.raises(InputError):
        Roadmap(d, robot_radius=-1.0)


def test_no_discs_and_straight_line() -> None:
    rm = Roadmap(np.zeros((0, 3)))
    b = rm.plan([0.0, 0.0], [3.0, 4.0])
    assert b.reachable and b.length == pytest.approx(5.0)
    rm = Roadmap([[10.0, 10.0, 1.0]])
    _same(plan([0.0, 0.0], [3.0, 4.0], [[10.0, 10.0, 1.0]]), rm.plan([0.0, 0.0], [3.0, 4.0]))


# --- the batched pieces behind plan() at scale -------------------------------------


def _odd_scenes(seed: int, count: int) -> list[np.ndarray]:
    """Small scenes with duplicates, nested discs and exactly touching pairs."""
    rng = np.random.default_rng(seed)
    out = []
    for trial in range(count):
        n = int(rng.integers(2, 50))
        d = np.column_stack([rng.uniform(0.0, 20.0, (n, 2)), rng.uniform(0.4, 3.0, n)])
        if trial % 3 == 0:
            d = np.concatenate([d, d[: n // 3]])
        elif trial % 3 == 1:
            d = np.concatenate([d, np.column_stack([d[:, :2], 0.5 * d[:, 2]])])
        else:
            a, r2 = rng.uniform(0.0, 2 * np.pi, n), rng.uniform(0.4, 2.0, n)
            u = np.column_stack([np.cos(a), np.sin(a)])
            d = np.concatenate([d, np.column_stack([d[:, :2] + (d[:, 2] + r2)[:, None] * u, r2])])
        out.append(d)
    return out


def test_uncovered_arcs_all_is_uncovered_arcs() -> None:
    from swarmshaper.planning.discs import neighbour_lists, uncovered_arcs, uncovered_arcs_all

    for d in _odd_scenes(21, 12) + [_scene(200, 4)[0]]:
        nb = neighbour_lists(d)
        got = uncovered_arcs_all(d, nb)
        for i in range(len(d)):
            want = uncovered_arcs(d, i, nb[i])
            assert got[i].shape == want.shape and np.array_equal(got[i], want)


def test_filter_prefilter_keeps_the_same_discs() -> None:
    from swarmshaper.planning.discs import filter_discs, is_covered, neighbour_lists, unique_discs

    for d in _odd_scenes(22, 12):
        # filter_discs without its pre-filter: is_covered for every disc
        keep_u, _ = unique_discs(d)
        alive = np.zeros(len(d), dtype=bool)
        alive[keep_u] = True
        nb = neighbour_lists(d)
        for i in keep_u[np.lexsort((keep_u, d[keep_u, 2]))]:
            cand = nb[i][alive[nb[i]]]
            if len(cand) and is_covered(d, int(i), cand):
                alive[i] = False
        assert np.array_equal(filter_discs(d).kept, np.flatnonzero(alive))


def _segment_set(parts) -> set[tuple[int, int, float, float]]:
    k1, k2, t1, _, t2 = parts[:5]
    return {(int(a), int(b), float(x), float(y)) for a, b, x, y in zip(k1, k2, t1, t2, strict=True)}


def test_batch_segments_are_the_per_circle_segments() -> None:
    """The batched generator finds exactly the segments of segments(), circle by circle."""
    scenes = _odd_scenes(23, 9) + [_scene(150, 6)[0]]
    for d in scenes:
        edges = Roadmap(d)._edges
        m = len(edges.nd)
        done = np.zeros(m, dtype=bool)
        want: set[tuple[int, int, float, float]] = set()
        for k in range(m):
            k2, t1, _, t2, *_ = edges.segments(k, done)
            done[k] = True
            want |= {(k, int(b), float(x), float(y)) for b, x, y in zip(k2, t1, t2, strict=True)}
        assert _segment_set(edges.all_segments(chunk=5)) == want
        # an arbitrary batch against an arbitrary done set
        rng = np.random.default_rng(m)
        done = rng.random(m) < 0.3
        ks = np.flatnonzero(~done & (rng.random(m) < 0.5))
        want = set()
        d2 = done.copy()
        for k in ks:
            k2, t1, _, t2, *_ = edges.segments(int(k), d2)
            d2[k] = True
            want |= {
                (int(k), int(b), float(x), float(y)) for b, x, y in zip(k2, t1, t2, strict=True)
            }
        assert _segment_set(edges.batch_segments(ks, done)) == want


def test_tiled_search_is_the_per_circle_search(monkeypatch) -> None:
    """plan() with tiles of circles (large scenes) gives the paths of one circle at a time."""
    import swarmshaper.planning.tangent_graph as tg

    for n, seed in ((250, 8), (200, 9)):
        d, start, goal = _scene(n, seed)
        one = plan(start, goal, d)
        assert one.stats.n_circles < len(one.kept)  # the search stopped early
        for tile in (4, 24):
            monkeypatch.setattr(tg, "TILE_FROM", 0)
            monkeypatch.setattr(tg, "AUTO_TILE", tile)
            tiled = plan(start, goal, d)
            monkeypatch.undo()
            _same(one, tiled)


def test_disc_hulls_are_disc_hull() -> None:
    from swarmshaper.planning.clusters import connected_components, disc_hull, disc_hulls

    for d in _odd_scenes(24, 12) + [_scene(200, 5)[0]]:
        comps = connected_components(d) + [np.arange(len(d))]
        for got, comp in zip(disc_hulls(d, comps), comps, strict=True):
            want = disc_hull(d, comp)
            assert got.arcs.shape == want.arcs.shape and np.array_equal(got.arcs, want.arcs)
            assert np.array_equal(got.members, want.members)
