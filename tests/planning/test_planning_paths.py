"""Globally shortest paths among discs (Section 6.4)."""

from __future__ import annotations

import numpy as np
import pytest
from _planning_shapes import polygon_shortest

from swarmshaper.errors import InputError
from swarmshaper.planning import Arc, Segment, plan
from swarmshaper.planning.tangent_graph import bitangents, point_tangents


def ring(n: int, radius: float, r: float, centre=(0.0, 0.0)) -> np.ndarray:
    t = np.arange(n) * 2 * np.pi / n
    return np.column_stack(
        [centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t), np.full(n, r)]
    )


def assert_clear(result, discs, robot_radius=0.0):
    """Every sample of the path is outside every (inflated) disc."""
    poly = result.path.polyline
    r = discs[:, 2] + robot_radius
    gap = np.hypot(poly[:, None, 0] - discs[None, :, 0], poly[:, None, 1] - discs[None, :, 1])
    assert np.all(gap - r[None, :] >= -1e-7)


def assert_chain(path):
    np.testing.assert_allclose(path.pieces[0].start, path.start, atol=1e-12)
    np.testing.assert_allclose(path.pieces[-1].end, path.goal, atol=1e-12)
    for a, b in zip(path.pieces[:-1], path.pieces[1:], strict=True):
        np.testing.assert_allclose(a.end, b.start, atol=1e-9)
    assert path.length == pytest.approx(sum(p.length for p in path.pieces))


def one_disc_length(start, goal, c, r):
    """Closed form: two tangents and the arc between the tangent points."""
    ds = np.hypot(*(np.subtract(start, c)))
    dg = np.hypot(*(np.subtract(goal, c)))
    ang = np.arccos(np.dot(np.subtract(start, c), np.subtract(goal, c)) / (ds * dg))
    arc = ang - np.arccos(r / ds) - np.arccos(r / dg)
    return np.sqrt(ds**2 - r**2) + np.sqrt(dg**2 - r**2) + r * arc


def test_tangent_helpers():
    th1, th2, kind = bitangents(np.array([0, 0, 1.0]), np.array([[5, 0, 2.0]]))
    for col in range(4):
        p = np.array([np.cos(th1[0, col]), np.sin(th1[0, col])])
        q = np.array([5, 0]) + 2 * np.array([np.cos(th2[0, col]), np.sin(th2[0, col])])
        for c, pt in (((0, 0), p), ((5, 0), q)):
            # the segment direction is perpendicular to the radius at the tangent point
            assert abs(np.dot(q - p, pt - np.array(c))) < 1e-9
    assert list(kind) == [1, 1, -1, -1]
    t = point_tangents(np.array([3.0, 0]), np.array([[0, 0, 1.5]]))[0]
    for a in t:
        pt = 1.5 * np.array([np.cos(a), np.sin(a)])
        assert abs(np.dot(np.array([3.0, 0]) - pt, pt)) < 1e-9


def test_clear_straight_line():
    res = plan([0, 0], [10, 0], [[5, 3, 1], [5, -3, 1]])
    assert res.reachable and res.length == pytest.approx(10.0)
    assert res.n_segments == 1 and res.n_arcs == 0
    assert isinstance(res.path.pieces[0], Segment)


def test_no_obstacles_and_same_point():
    assert plan([0, 0], [3, 4], np.zeros((0, 3))).length == pytest.approx(5.0)
    assert plan([1, 1], [1, 1], [[5, 5, 1]]).length == 0.0


@pytest.mark.parametrize(
    ("start", "goal", "disc"),
    [
        ((-5, 0), (5, 0), (0, 0, 2)),
        ((-5, 0.3), (6, -0.5), (0, 0, 2)),
        ((-3, -4), (7, 1), (2, -1, 2.5)),
        ((0, 0), (10, 0.5), (5, 0.2, 0.7)),
    ],
)
def test_one_disc_closed_form(start, goal, disc):
    res = plan(start, goal, [disc])
    assert res.length == pytest.approx(one_disc_length(start, goal, disc[:2], disc[2]), rel=1e-12)
    assert res.n_segments == 2 and res.n_arcs == 1
    arc = res.path.pieces[1]
    assert isinstance(arc, Arc) and arc.radius == pytest.approx(disc[2])
    assert_chain(res.path)


def test_two_overlapping_discs_closed_form():
    a, r, d = 1.0, 1.5, 6.0  # discs at (-a, 0), (a, 0); start/goal at (-d, 0), (d, 0)
    res = plan([-d, 0], [d, 0], [[-a, 0, r], [a, 0, r]])
    D = d - a
    expected = 2 * np.sqrt(D**2 - r**2) + 2 * r * (np.pi / 2 - np.arccos(r / D)) + 2 * a
    assert res.length == pytest.approx(expected, rel=1e-12)
    assert res.n_segments == 3 and res.n_arcs == 2
    assert_chain(res.path)
    assert_clear(res, np.array([[-a, 0, r], [a, 0, r]]))


def test_robot_radius_inflates():
    res = plan([-5, 0], [5, 0], [[0, 0, 1.5]], robot_radius=0.5)
    assert res.length == pytest.approx(one_disc_length((-5, 0), (5, 0), (0, 0), 2.0))
    with pytest.raises(InputError) as err:
        plan([-1.8, 0], [5, 0], [[0, 0, 1.5]], robot_radius=0.5)
    assert err.value.field == "start" and "inflated" in err.value.problem


def random_scene(rng, n, side):
    return np.column_stack([rng.uniform(0, side, (n, 2)), rng.uniform(0.5, 2.5, n)])


def free_point(rng, discs, side, margin):
    while True:
        p = rng.uniform(-2, side + 2, 2)
        if np.all(np.hypot(*(discs[:, :2] - p).T) > discs[:, 2] + margin):
            return p


@pytest.mark.parametrize("seed", range(6))
def test_optimal_against_polygon_visibility_graphs(seed):
    rng = np.random.default_rng(seed)
    d = random_scene(rng, int(rng.integers(3, 7)), 10.0)
    s = free_point(rng, d, 10.0, 0.05)
    g = free_point(rng, d, 10.0, 0.05)
    res = plan(s, g, d)
    m = 48
    lower = polygon_shortest(s, g, d, m, outer=False)  # inscribed polygons: shorter
    upper = polygon_shortest(s, g, d, m, outer=True)  # circumscribed polygons: longer
    if not res.reachable:
        assert np.isinf(upper)
        return
    assert lower - 1e-9 <= res.length <= upper + 1e-9
    assert upper - lower <= 0.01 * res.length + 1e-9
    assert_clear(res, d)
    assert_chain(res.path)


@pytest.mark.parametrize("seed", range(12))
def test_pruned_and_unpruned_agree(seed):
    rng = np.random.default_rng(1000 + seed)
    n = int(rng.integers(10, 80))
    # clumps of overlapping discs, so that whole conglomerates get pruned
    centres = rng.uniform(0, 40, (max(n // 8, 1), 2))
    pick = rng.integers(0, len(centres), n)
    xy = centres[pick] + rng.normal(0, 1.5, (n, 2))
    d = np.column_stack([xy, rng.uniform(0.5, 2.0, n)])
    s = free_point(rng, d, 40.0, 0.01)
    g = free_point(rng, d, 40.0, 0.01)
    a = plan(s, g, d, prune=True)
    b = plan(s, g, d, prune=False)
    assert a.reachable == b.reachable
    if a.reachable:
        assert a.length == pytest.approx(b.length, rel=1e-9, abs=1e-9)
        assert_clear(a, d)
        assert_chain(a.path)


def test_pruning_happens_and_is_exact():
    rng = np.random.default_rng(7)
    pruned = 0
    for _ in range(10):
        centres = rng.uniform(0, 60, (6, 2))
        xy = np.repeat(centres, 8, axis=0) + rng.normal(0, 1.2, (48, 2))
        d = np.column_stack([xy, rng.uniform(0.6, 1.6, 48)])
        s = free_point(rng, d, 60.0, 0.01)
        g = free_point(rng, d, 60.0, 0.01)
        a = plan(s, g, d)
        b = plan(s, g, d, prune=False)
        pruned += len(a.pruned_clusters)
        assert a.length == pytest.approx(b.length, rel=1e-9)
        assert a.stats.n_nodes <= b.stats.n_nodes
    assert pruned > 10


def test_cluster_with_obstacle_in_its_pocket_is_not_pruned():
    # a C-shaped conglomerate open to the right, a separate disc in its mouth
    t = np.linspace(np.pi / 3, 5 * np.pi / 3, 12)
    c = np.column_stack([5 * np.cos(t), 5 * np.sin(t), np.full(12, 1.5)])
    inner = np.array([[1.0, 0, 1.0]])
    d = np.concatenate([c, inner])
    a = plan([-10, 0], [2.5, 0], d)  # goal inside the hull: nothing pruned there
    b = plan([-10, 0], [2.5, 0], d, prune=False)
    assert a.length == pytest.approx(b.length, rel=1e-9)
    a = plan([-10, 0], [10, 0.5], d)
    b = plan([-10, 0], [10, 0.5], d, prune=False)
    assert a.pruned_clusters == ()  # the inner disc reaches into the hull
    assert a.length == pytest.approx(b.length, rel=1e-9)


def test_enclosed_goal_is_unreachable():
    d = ring(16, 5.0, 1.2)
    res = plan([-10, 0], [0, 0], d)
    assert not res.reachable and res.path is None and np.isinf(res.length)
    assert res.n_segments == 0
    res = plan([0.5, 0], [0, 0], d)  # both inside: reachable
    assert res.length == pytest.approx(0.5)
    # a gap lets the path in
    res = plan([-10, 0], [0, 0], d[1:])
    assert res.reachable
    assert_clear(res, d[1:])


def test_covered_discs_do_not_matter():
    d = np.array([[0, 0, 2.0], [0.5, 0.3, 1.0], [3, 0, 2.0], [1.5, 0, 1.2]])
    res = plan([-5, 0.5], [8, -0.5], d)
    assert list(res.removed) == [1, 3]
    ref = plan([-5, 0.5], [8, -0.5], d[[0, 2]])
    assert res.length == pytest.approx(ref.length, rel=1e-12)


def test_larger_scene_pruned_matches_unpruned():
    rng = np.random.default_rng(42)
    n = 400
    side = np.sqrt(n) * 4
    d = np.column_stack([rng.uniform(0, side, (n, 2)), rng.uniform(1, 3, n)])
    s, g = np.array([-5.0, -5.0]), np.array([side + 5, side + 5])
    a = plan(s, g, d)
    b = plan(s, g, d, prune=False)
    assert a.reachable and a.length == pytest.approx(b.length, rel=1e-9)
    assert_clear(a, d)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"start": [0, 0], "goal": [5, 0], "discs": [[2, 2, -1]]}, "obstacles[0].r"),
        ({"start": [0, 0], "goal": [5, 0], "discs": [[2, 2, 1], [1, 1, 0]]}, "obstacles[1].r"),
        ({"start": [0, 0], "goal": [5, 0], "discs": [[2, np.nan, 1]]}, "obstacles[0].y"),
        ({"start": [0, 0], "goal": [5, 0], "discs": [[2, 2, np.inf]]}, "obstacles[0].r"),
        ({"start": [0, 0], "goal": [5, 0], "discs": [[2, 2]]}, "obstacles"),
        ({"start": [0, np.inf], "goal": [5, 0], "discs": [[2, 2, 1]]}, "start"),
        ({"start": [0, 0, 0], "goal": [5, 0], "discs": [[2, 2, 1]]}, "start"),
        ({"start": [0, 0], "goal": "x", "discs": [[2, 2, 1]]}, "goal"),
        ({"start": [2, 2.5], "goal": [5, 0], "discs": [[2, 2, 1]]}, "start"),
        ({"start": [0, 0], "goal": [2, 3], "discs": [[2, 2, 1]]}, "goal"),
    ],
)
def test_bad_input(kwargs, field):
    with pytest.raises(InputError) as err:
        plan(kwargs["start"], kwargs["goal"], kwargs["discs"])
    assert err.value.field == field


def test_bad_robot_radius():
    with pytest.raises(InputError) as err:
        plan([0, 0], [5, 0], [[2, 2, 1]], robot_radius=-1)
    assert err.value.field == "robot_radius"


def test_touching_discs_form_a_wall():
    d = np.array([[-1.0, 0, 1.0], [1.0, 0, 1.0]])  # touch at the origin
    res = plan([0, -5], [0, 5], d)
    assert res.length > 10.0 + 1e-6  # not straight through the touch point
    ref = plan([0, -5], [0, 5], np.array([[0.0, 0, 1.0], [-1.0, 0, 1.0], [1.0, 0, 1.0]]))
    assert res.length == pytest.approx(ref.length, rel=1e-9)
    assert plan([0, -5], [0, 5], d, prune=False).length == pytest.approx(res.length)


def test_duplicates_and_nested_discs():
    d = np.array([[0, 0, 2.0], [0, 0, 2.0], [0.3, 0.2, 0.5], [5, 0, 1.0], [5, 0, 1.0]])
    a = plan([-4, 0], [9, 0.2], d)
    b = plan([-4, 0], [9, 0.2], d, prune=False)
    c = plan([-4, 0], [9, 0.2], d[[0, 3]])
    assert a.length == pytest.approx(c.length, rel=1e-12)
    assert b.length == pytest.approx(c.length, rel=1e-12)


@pytest.mark.parametrize("seed", range(16))
def test_matches_independent_reference(seed):
    from _planning_reference import reference_length

    rng = np.random.default_rng(5000 + seed)
    n = int(rng.integers(2, 12))
    d = np.column_stack([rng.uniform(0, 15, (n, 2)), rng.uniform(0.5, 2.5, n)])
    s = free_point(rng, d, 15.0, 0.01)
    g = free_point(rng, d, 15.0, 0.01)
    ref = reference_length(s, g, d)
    for prune in (True, False):
        res = plan(s, g, d, prune=prune)
        if np.isfinite(ref):
            assert res.length == pytest.approx(ref, rel=1e-9)
        else:
            assert not res.reachable


def test_enclosure_is_found_without_search():
    d = ring(16, 5.0, 1.2)
    res = plan([-10, 0], [0, 0], d)
    assert not res.reachable and res.enclosing_cluster == 0
    assert res.stats.n_expanded == 0
    # start and goal in two different holes of one conglomerate (a figure eight)
    eight = np.concatenate([ring(16, 5.0, 1.2), ring(16, 5.0, 1.2, centre=(9.0, 0.0))])
    res = plan([-1, 0], [10, 0], eight)
    assert not res.reachable and res.stats.n_expanded == 0
    assert plan([-1, 0], [-0.5, 1], eight).reachable
    # nested rings: the goal inside the inner ring, the start between the rings
    nested = np.concatenate([ring(30, 10.0, 1.5), ring(12, 3.0, 1.0)])
    assert not plan([0, 6.5], [0, 0], nested).reachable
    assert not plan([20, 0], [0, 6.5], nested).reachable
    assert plan([0, 6.5], [6.5, 0], nested).reachable


@pytest.mark.parametrize("seed", range(8))
def test_winding_shortcut_agrees_with_search(seed, monkeypatch):
    """Random mazes of rings with gaps: the shortcut never contradicts the search."""
    import swarmshaper.planning.api as api

    rng = np.random.default_rng(9000 + seed)
    parts = []
    centres = rng.uniform(0, 30, (3, 2))
    for c in centres:
        k = int(rng.integers(10, 18))
        r_ring = rng.uniform(3, 6)
        keep = rng.random(k) > (0.15 if seed % 2 else 0.0)
        parts.append(ring(k, r_ring, 1.1 * np.pi * r_ring / k + 0.2, centre=c)[keep])
    d = np.concatenate(parts)
    s = free_point(rng, d, 30.0, 0.01)
    g = centres[0] if seed % 4 < 2 else free_point(rng, d, 30.0, 0.01)
    if np.any(np.hypot(*(d[:, :2] - g).T) <= d[:, 2] + 0.01):
        g = free_point(rng, d, 30.0, 0.01)
    res = plan(s, g, d)
    monkeypatch.setattr(api, "separating_component", lambda *a, **k: None)
    ref = plan(s, g, d)  # the search alone
    assert res.reachable == ref.reachable
    if ref.reachable:
        assert res.length == pytest.approx(ref.length, rel=1e-12)


def _dense_scene(seed: int, n: int):
    """Random overlapping discs as in benchmarks/bench_ch6.py (area fraction about 0.85)."""
    rng = np.random.default_rng(seed)
    side = 4.0 * np.sqrt(n)
    d = np.column_stack([rng.uniform(0.0, side, (n, 2)), rng.uniform(1.0, 3.0, n)])
    s, g = np.array([-1.0, -1.0]), np.array([side + 1.0, side + 1.0])
    keep = np.all([np.hypot(*(d[:, :2] - p).T) - d[:, 2] > 1e-6 for p in (s, g)], axis=0)
    return d[keep], s, g


def _no_proofs(self, own, arcs):
    """A horizon that proves nothing: every candidate is tested."""
    return [], False, (np.zeros((0, 2)), np.zeros((0, 2)))


@pytest.mark.parametrize(
    ("seed", "n", "spread"),
    [(1, 300, 1.0), (2, 300, 1.0), (3, 150, 3.0), (4, 60, 1.0), (5, 400, 1.5)],
)
def test_horizon_proofs_do_not_change_the_graph(seed, n, spread, monkeypatch):
    """Skipping candidates proved blocked gives the same graph, path and length."""
    import swarmshaper.planning.tangent_graph as tg

    d, s, g = _dense_scene(seed, n)
    d[:, :2] *= spread  # spread > 1: open space, where the proofs often fail
    for prune in (True, False):
        fast = plan(s * spread, g * spread, d, prune=prune)
        with monkeypatch.context() as m:
            m.setattr(tg._Horizon, "proofs", _no_proofs)
            slow = plan(s * spread, g * spread, d, prune=prune)
        assert fast.reachable == slow.reachable
        if slow.reachable:
            assert fast.length == slow.length
            assert fast.stats.n_nodes == slow.stats.n_nodes
            assert fast.stats.n_expanded == slow.stats.n_expanded
            assert fast.stats.n_segment_tests <= slow.stats.n_segment_tests


def test_progress_is_reported():
    d, s, g = _dense_scene(7, 200)
    calls = []
    res = plan(s, g, d, progress=lambda done, total: calls.append((done, total)))
    assert calls and calls[-1][0] == res.stats.n_circles
    assert all(total == calls[0][1] for _, total in calls)


def test_long_paths_have_a_bounded_polyline():
    from swarmshaper.limits import MAX_PATH_SAMPLES

    res = plan([-9e5, 0], [9e5, 0], [[0.0, 0.0, 10.0]])
    assert len(res.path.polyline) <= MAX_PATH_SAMPLES + 10
    short = plan([-9, 0], [9, 0], [[0.0, 0.0, 1.0]])
    assert short.path.spacing == 0.05


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"start": [0, 2e6], "goal": [5, 0], "discs": [[2, 2, 1]]}, "start"),
        ({"start": [0, 0], "goal": [5, 0], "discs": [[2, 2, 1], [-2e6, 0, 1]]}, "obstacles[1].x"),
        ({"start": [0, 0], "goal": [5, 0], "discs": [[2, 2, 2e6]]}, "obstacles[0].r"),
    ],
)
def test_coordinate_limit(kwargs, field):
    with pytest.raises(InputError) as err:
        plan(kwargs["start"], kwargs["goal"], kwargs["discs"])
    assert err.value.field == field


def test_obstacle_limit(monkeypatch):
    monkeypatch.setenv("SWARMSHAPER_MAX_OBSTACLES", "2")
    with pytest.raises(InputError) as err:
        plan([0, 0], [9, 0], [[3, 3, 1], [5, 5, 1], [7, 7, 1]])
    assert err.value.field == "obstacles" and "SWARMSHAPER_MAX_OBSTACLES" in err.value.problem
