"""Chapter 4 local structures: groups (4.2), division (4.6), Definition 4.3.1, (4.8)."""

import json
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmshaper.errors import InputError
from swarmshaper.protocols.ch4_groups import (
    assumption_4_3_1_violations,
    ch4_control,
    check_assumption_4_3_1,
    divide_formation,
    formation_division,
    local_points,
    maximal_cliques,
    minimal_local_topology,
    mutual_neighbour_groups,
    own_control_partners,
    perturb_formation,
)

THESIS_JSON = Path("/work/shared/thesis-data/thesis.json")


def _as_lists(groups):
    return [g.tolist() for g in groups]


def _world_displacements(X, i, R):
    """Robot i's sensed displacements and the world ids of its neighbours."""
    d = X - X[i]
    dist = np.hypot(d[:, 0], d[:, 1])
    ids = np.flatnonzero((dist <= R) & (np.arange(len(X)) != i))
    return d[ids], ids


def _world_groups(X, i, R):
    """Robot i's groups from its own view, expressed as sorted world-id tuples."""
    disp, ids = _world_displacements(X, i, R)
    world = np.concatenate([[i], ids])
    return sorted(tuple(sorted(world[g].tolist())) for g in mutual_neighbour_groups(disp, R))


def _random_graph(rng, n, p):
    upper = np.triu(rng.random((n, n)) < p, k=1)
    return upper | upper.T


# ---------------------------------------------------------------------------
# maximal cliques
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(12))
def test_maximal_cliques_match_networkx(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 16))
    adj = _random_graph(rng, n, float(rng.uniform(0.1, 0.9)))
    ours = maximal_cliques(adj)
    ref = {frozenset(c) for c in nx.find_cliques(nx.from_numpy_array(adj.astype(int)))}
    assert {frozenset(c) for c in ours} == ref
    assert len(ours) == len(ref)
    assert ours == sorted(ours, key=lambda c: (-len(c), c))
    assert all(list(c) == sorted(c) for c in ours)


@settings(max_examples=60, deadline=None)
@given(
    st.integers(0, 10).flatmap(lambda n: st.lists(st.booleans(), min_size=n * n, max_size=n * n))
)
def test_maximal_cliques_property(bits):
    n = int(round(len(bits) ** 0.5))
    raw = np.array(bits, dtype=bool).reshape(n, n)
    adj = raw | raw.T
    graph = nx.Graph()
    graph.add_nodes_from(range(n))
    graph.add_edges_from((a, b) for a, b in zip(*np.nonzero(np.triu(adj, k=1)), strict=True))
    ref = {frozenset(c) for c in nx.find_cliques(graph)} if n else set()
    assert {frozenset(c) for c in maximal_cliques(adj)} == ref


def test_maximal_cliques_small_cases():
    assert maximal_cliques(np.zeros((0, 0), dtype=bool)) == []
    assert maximal_cliques(np.zeros((3, 3), dtype=bool)) == [(0,), (1,), (2,)]
    path = np.array([[0, 1, 0], [1, 0, 1], [0, 1, 0]], dtype=bool)
    assert maximal_cliques(path) == [(0, 1), (1, 2)]
    with pytest.raises(InputError):
        maximal_cliques(np.array([[0, 1], [0, 0]], dtype=bool))


# ---------------------------------------------------------------------------
# (4.2) exclusive mutual neighbour groups
# ---------------------------------------------------------------------------


def test_groups_hand_checked_three_neighbours():
    # neighbours 1 and 2 are 2 m apart (> R); both see neighbour 3 (1.80 m).
    disp = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.5]])
    groups = mutual_neighbour_groups(disp, 1.9)
    assert _as_lists(groups) == [[0, 1, 3], [0, 2, 3]]
    # with a larger range everyone is a mutual neighbour
    assert _as_lists(mutual_neighbour_groups(disp, 2.0)) == [[0, 1, 2, 3]]


def test_groups_hand_checked_four_neighbours_order():
    # only 1 and 3 are mutual neighbours (0.71 m); every other pair is > 1.2 m apart
    disp = np.array([[1.0, 0.0], [-1.0, 0.0], [0.5, 0.5], [0.0, -1.1]])
    groups = mutual_neighbour_groups(disp, 1.2)
    assert _as_lists(groups) == [[0, 1, 3], [0, 2], [0, 4]]  # largest first, then lexicographic


def test_groups_edge_cases_and_errors():
    assert _as_lists(mutual_neighbour_groups(np.zeros((0, 2)), 5.0)) == [[0]]
    assert _as_lists(mutual_neighbour_groups([[3.0, 4.0]], 5.0)) == [[0, 1]]
    with pytest.raises(InputError) as e:
        mutual_neighbour_groups([[3.0, 4.1]], 5.0)
    assert e.value.field == "displacements"
    with pytest.raises(InputError):
        mutual_neighbour_groups([[1.0, 0.0]], 0.0)
    with pytest.raises(InputError):
        mutual_neighbour_groups([[1.0, np.nan]], 2.0)


@pytest.mark.parametrize("seed", range(6))
def test_groups_definition_properties(seed):
    rng = np.random.default_rng(seed)
    R = 10.0
    X = rng.uniform(0, 25, size=(25, 2))
    for i in range(len(X)):
        disp, _ = _world_displacements(X, i, R)
        pts = local_points(disp)
        groups = mutual_neighbour_groups(disp, R)
        covered = set()
        for g in groups:
            assert g[0] == 0 and np.all(np.diff(g) > 0)
            sub = pts[g]
            assert np.all(np.hypot(*(sub[:, None] - sub[None]).transpose(2, 0, 1)) <= R)  # i)
            for j in set(range(1, len(pts))) - set(g.tolist()):  # ii) maximality
                assert np.any(np.hypot(*(pts[g] - pts[j]).T) > R)
            covered.update(g.tolist())
        assert covered == set(range(len(pts)))  # (4.4)


@pytest.mark.parametrize("seed", range(6))
def test_groups_equal_world_cliques_containing_robot(seed):
    # the remark after (4.5): gathering from the whole team gives the same G^i
    rng = np.random.default_rng(100 + seed)
    R = 8.0
    X = rng.uniform(0, 30, size=(30, 2))
    dist = np.hypot(*(X[:, None] - X[None]).transpose(2, 0, 1))
    graph = nx.from_numpy_array(((dist <= R) & ~np.eye(len(X), dtype=bool)).astype(int))
    cliques = [tuple(sorted(c)) for c in nx.find_cliques(graph)]
    for i in range(len(X)):
        assert _world_groups(X, i, R) == sorted(c for c in cliques if i in c)


@pytest.mark.parametrize("seed", range(5))
def test_groups_ignore_robots_outside_range(seed):
    rng = np.random.default_rng(200 + seed)
    R = 10.0
    X = rng.uniform(-10, 10, size=(12, 2))
    before = _world_groups(X, 0, R)
    # extra robots beyond robot 0's range but inside its neighbours' ranges
    angle = rng.uniform(0, 2 * np.pi, 15)
    radius = rng.uniform(1.05 * R, 1.9 * R, 15)
    extra = X[0] + np.c_[np.cos(angle), np.sin(angle)] * radius[:, None]
    after = _world_groups(np.vstack([X, extra]), 0, R)
    assert after == before


@pytest.mark.parametrize("seed", range(5))
def test_groups_translation_and_quarter_turn_invariant(seed):
    rng = np.random.default_rng(300 + seed)
    R = 9.0
    X = rng.uniform(0, 25, size=(20, 2))
    moved = X + np.array([1234.5, -987.25])
    turned = np.c_[-X[:, 1], X[:, 0]]  # exact in floating point
    for i in range(len(X)):
        ref = _world_groups(X, i, R)
        assert _world_groups(moved, i, R) == ref
        assert _world_groups(turned, i, R) == ref


# ---------------------------------------------------------------------------
# Definition 4.3.1 minimal local topology
# ---------------------------------------------------------------------------


def test_minimal_topology_small_groups():
    assert minimal_local_topology(np.zeros((0, 2))) == []
    assert minimal_local_topology([[1.0, 2.0]]) == []
    assert minimal_local_topology([[0.0, 0.0], [5.0, 0.0]]) == [(0, 1)]
    # three points: the longest pair (0, 2) is split, the two shorter sides remain
    assert minimal_local_topology([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]]) == [(0, 1), (1, 2)]
    assert minimal_local_topology([[0.0, 0.0], [4.0, 0.0], [0.0, 3.0]]) == [(0, 1), (0, 2)]


def test_minimal_topology_four_points_hand_checked():
    # |01| = 2, |02| = 1, |03| = 5.83, |12| = 2.24, |13| = 4.24, |23| = 5.39
    pts = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 1.0], [5.0, 3.0]])
    # split (0,3): {0,1,2} splits at (1,2) -> {0,1},{0,2}; {1,2,3} splits at (2,3) -> {1,2},{1,3}
    assert minimal_local_topology(pts) == [(0, 1), (0, 2), (1, 2), (1, 3)]
    # four collinear points: the path
    line = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0], [6.0, 0.0]])
    assert minimal_local_topology(line) == [(0, 1), (1, 2), (2, 3)]
    # a unit-ish square: the diagonals are the longest pairs, the sides remain
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.1], [0.0, 1.05]])
    edges = minimal_local_topology(square)
    assert (0, 2) not in edges and (1, 3) not in edges


points_strategy = st.integers(2, 8).flatmap(
    lambda g: st.lists(
        st.tuples(
            st.floats(-50, 50, allow_nan=False, allow_infinity=False),
            st.floats(-50, 50, allow_nan=False, allow_infinity=False),
        ),
        min_size=g,
        max_size=g,
    )
)


@settings(max_examples=150, deadline=None)
@given(points_strategy)
def test_minimal_topology_connects_the_group(raw):
    pts = np.array(raw, dtype=float)
    g = len(pts)
    edges = minimal_local_topology(pts)
    assert edges == minimal_local_topology(pts.copy())  # deterministic
    assert edges == sorted(set(edges))
    assert all(0 <= p < q < g for p, q in edges)
    graph = nx.Graph()
    graph.add_nodes_from(range(g))
    graph.add_edges_from(edges)
    assert nx.is_connected(graph)
    assert len(edges) <= max(1, g * (g - 1) // 2 - 1)


@pytest.mark.parametrize("seed", range(10))
def test_minimal_topology_invariances(seed):
    rng = np.random.default_rng(400 + seed)
    g = int(rng.integers(3, 9))
    pts = rng.uniform(-20, 20, size=(g, 2))
    edges = minimal_local_topology(pts)
    assert minimal_local_topology(pts + np.array([-3456.0, 789.5])) == edges
    perm = rng.permutation(g)
    permuted = minimal_local_topology(pts[perm])
    assert sorted(tuple(sorted((perm[p], perm[q]))) for p, q in permuted) == edges
    # the group's longest pair is never a control edge
    dist = np.hypot(*(pts[:, None] - pts[None]).transpose(2, 0, 1))
    a, b = np.unravel_index(np.argmax(np.triu(dist)), dist.shape)
    assert (min(a, b), max(a, b)) not in edges


def test_own_control_partners():
    disp = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.5]])
    groups = mutual_neighbour_groups(disp, 1.9)
    # in [0, 1, 3] the longest pair is (1, 3): the robot keeps both edges
    assert _as_lists(own_control_partners(disp, groups)) == [[1, 3], [2, 3]]
    # on a line the robot at the end keeps only its nearer neighbour
    line = np.array([[1.0, 0.0], [3.0, 0.0]])
    assert _as_lists(own_control_partners(line, mutual_neighbour_groups(line, 3.0))) == [[1]]
    with pytest.raises(InputError):
        own_control_partners(disp, [np.array([1, 3])])


# ---------------------------------------------------------------------------
# (4.6) division and Assumption 4.3.1
# ---------------------------------------------------------------------------

LINE = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0], [7.0, 0.0]])


def test_division_hand_checked_line():
    assert formation_division(LINE, 1) == [(0,), (1,), (2,), (3,)]
    assert formation_division(LINE, 2) == [(0, 1), (1, 2), (2, 3)]
    assert formation_division(LINE, 3) == [(0, 1, 2), (1, 2, 3)]
    assert formation_division(LINE, 4) == [(0, 1, 2, 3)]
    assert formation_division(LINE, 2, rule="mutual") == [(0, 1)]
    assert formation_division(LINE, 3, rule="mutual") == [(0, 1, 2)]
    assert divide_formation(LINE)[3] == [(0, 1, 2), (1, 2, 3)]


def test_division_tie_gives_no_group_for_that_anchor():
    D = np.array([[0.0, 0.0], [1.0, 0.0], [-1.0, 0.0]])
    assert formation_division(D, 2) == [(0, 1), (0, 2)]


def test_division_errors():
    with pytest.raises(InputError):
        formation_division(LINE, 0)
    with pytest.raises(InputError):
        formation_division(LINE, 5)
    with pytest.raises(InputError):
        formation_division(LINE, 2, rule="nearest")
    with pytest.raises(InputError):
        formation_division(np.zeros((0, 2)), 1)


@pytest.mark.parametrize("seed", range(6))
def test_division_covers_every_point_and_is_translation_invariant(seed):
    rng = np.random.default_rng(500 + seed)
    D = rng.uniform(-30, 30, size=(9, 2))
    check_assumption_4_3_1(D)
    ud = divide_formation(D)
    moved = divide_formation(D + np.array([500.0, -250.0]))
    assert moved == ud
    for size, groups in ud.items():
        assert all(len(g) == size for g in groups)
        assert set().union(*map(set, groups)) == set(range(len(D)))  # each point anchors one
        assert len(groups) <= len(D)


def test_thesis_formations_satisfy_assumption():
    if not THESIS_JSON.exists():
        pytest.skip("thesis data not available")
    ch4 = json.loads(THESIS_JSON.read_text())["ch4"]
    for key in ("formation_1", "formation_2"):
        D = np.array(ch4[key], dtype=float)
        check_assumption_4_3_1(D)
        assert all(divide_formation(D).values())


def test_check_assumption_names_the_points():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    assert (0, 1, 3) in assumption_4_3_1_violations(square)
    with pytest.raises(InputError) as e:
        check_assumption_4_3_1(square)
    assert e.value.field == "formation"
    assert "point 0" in e.value.problem and "points 1 and 3" in e.value.problem
    with pytest.raises(InputError, match="coincide"):
        check_assumption_4_3_1([[0.0, 0.0], [0.0, 0.0]])
    near = np.array([[0.0, 0.0], [1.0, 0.0], [-1.0 - 1e-6, 0.0]])
    check_assumption_4_3_1(near, tol=1e-9)
    with pytest.raises(InputError):
        check_assumption_4_3_1(near, tol=1e-5)
    check_assumption_4_3_1(LINE)
    check_assumption_4_3_1([[1.0, 2.0]])


def test_perturb_formation_makes_assumption_hold():
    grid = np.array([[x, y] for x in range(3) for y in range(3)], dtype=float) * 10.0
    with pytest.raises(InputError):
        check_assumption_4_3_1(grid)
    out = perturb_formation(grid, np.random.default_rng(1))
    check_assumption_4_3_1(out)
    assert np.max(np.abs(out - grid)) <= 1e-6 * 10.0
    again = perturb_formation(grid, np.random.default_rng(1))
    assert np.array_equal(out, again)


def test_perturb_formation_leaves_valid_formations_alone():
    rng = np.random.default_rng(7)
    state = rng.bit_generator.state
    out = perturb_formation(LINE, rng)
    assert np.array_equal(out, LINE) and out is not LINE
    assert rng.bit_generator.state == state
    with pytest.raises(InputError, match="coincide"):
        perturb_formation([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0]], rng)
    with pytest.raises(InputError):
        perturb_formation([[0.0, 0.0], [1.0, 0.0], [-1.0, 0.0]], rng, scale=0.0)


# ---------------------------------------------------------------------------
# (4.8) control law
# ---------------------------------------------------------------------------


def test_control_hand_checked():
    u = ch4_control([[2.0, 0.0]], [[1.0, 0.0]])
    assert np.allclose(u, [1.0, 0.0])
    u = ch4_control([[2.0, 0.0], [0.0, -3.0]], [[1.0, 0.0], [0.0, -1.0]])
    assert np.allclose(u, [1.0, -1.0])
    # opposite errors cancel; an edge with zero error contributes 0
    assert np.allclose(ch4_control([[1.0, 0.0], [-1.0, 0.0]], [[0.0, 0.0], [0.0, 0.0]]), 0.0)
    u = ch4_control([[1.0, 1.0], [3.0, 0.0]], [[1.0, 1.0], [0.0, 0.0]])
    assert np.all(np.isfinite(u)) and np.allclose(u, [1.0, 0.0])
    assert np.array_equal(ch4_control(np.zeros((0, 2)), np.zeros((0, 2))), np.zeros(2))
    with pytest.raises(InputError):
        ch4_control([[1.0, 0.0]], np.zeros((2, 2)))


@pytest.mark.parametrize("seed", range(5))
def test_control_from_world_is_translation_invariant(seed):
    rng = np.random.default_rng(600 + seed)
    X = rng.uniform(-10, 10, size=(6, 2))
    D = rng.uniform(-10, 10, size=(6, 2))
    j = np.arange(1, 6)

    def command(pos):
        return ch4_control(pos[j] - pos[0], D[j] - D[0])

    u = command(X)
    assert np.linalg.norm(u) <= len(j) + 1e-12
    assert np.allclose(command(X + np.array([777.0, -333.0])), u, atol=1e-9)
