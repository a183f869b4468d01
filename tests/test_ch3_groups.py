"""Chapter 3 local structures: (3.4) groups, Definitions 3.5.1 and 3.5.3, (3.17), (3.18)/(3.23)."""

import itertools
import math

import networkx as nx
import numpy as np
import pytest
from scipy.spatial import Delaunay
from shapely.geometry import Point, Polygon

from swarmshaper.errors import InputError
from swarmshaper.formations.scalable import ScalableFormation
from swarmshaper.protocols.ch3_groups import (
    best_group_mapping,
    ch3_local_groups,
    communal_group_references,
    communal_pairs,
    communal_triples,
    is_compatible,
    is_exclusive,
    reference_sets,
    residue_energy,
)

A = np.array([6.0, -9.0])
B = np.array([12.0, 9.0])


def _view(X, i, R):
    """Robot i's sensed displacements and the world ids of local indices 0..k."""
    d = X - X[i]
    dist = np.hypot(d[:, 0], d[:, 1])
    ids = np.flatnonzero((dist <= R) & (np.arange(len(X)) != i))
    return d[ids], np.concatenate([[i], ids])


def _ref_triples(disp, R, compactness):
    """Brute force of (3.4) i)-ii) with shapely (empty) or plain distances (spread)."""
    pts = np.vstack([[0.0, 0.0], disp])
    n = len(pts)
    out = []
    for tri in itertools.combinations(range(n), 3):
        P = pts[list(tri)]
        if any(math.dist(p, q) > R for p, q in itertools.combinations(P, 2)):
            continue
        u, v = P[1] - P[0], P[2] - P[0]
        if abs(u[0] * v[1] - u[1] * v[0]) < 1e-9:
            continue
        rest = [pts[j] for j in range(n) if j not in tri]
        if compactness == "empty":
            poly = Polygon(P)
            ok = not any(poly.intersects(Point(*r)) for r in rest)
        else:
            longest = max(math.dist(p, q) for p, q in itertools.combinations(P, 2))
            ok = all(max(math.dist(r, p) for p in P) >= longest for r in rest)
        if ok:
            out.append(tri)
    return out


# ---------------------------------------------------------------------------
# (3.4) hand-built point sets
# ---------------------------------------------------------------------------


def test_triples_on_a_thesis_cell():
    # the robot and three neighbours on one cell of the (3.26) lattice
    disp = np.array([A, B, A + B])
    assert communal_triples(disp, 21.0) == [(0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)]
    # "spread" drops the two triangles across the long diagonal b - a (18.97 m)
    assert communal_triples(disp, 21.0, compactness="spread") == [(0, 1, 3), (0, 2, 3)]
    assert communal_triples(disp, 21.0, own_only=True) == [(0, 1, 2), (0, 1, 3), (0, 2, 3)]
    # the long diagonal out of range: only the short-diagonal triangles remain
    assert communal_triples(disp, 18.5) == [(0, 1, 3), (0, 2, 3)]
    assert communal_pairs(disp, 18.5) == []


def test_triples_pairs_references_square_with_centre():
    # 1 (2,0), 2 (0,2), 3 (2,2), 4 the centre (1,1): it sits on both diagonals
    disp = np.array([[2.0, 0.0], [0.0, 2.0], [2.0, 2.0], [1.0, 1.0]])
    expected = [(0, 1, 4), (0, 2, 4), (1, 3, 4), (2, 3, 4)]
    for compactness in ("empty", "spread"):
        assert communal_triples(disp, 3.0, compactness=compactness) == expected
    # the diagonals are in range but in no triple: two-robot groups
    assert communal_pairs(disp, 3.0) == [(0, 3), (1, 2)]
    assert communal_pairs(disp, 3.0, own_only=True) == [(0, 3)]
    groups = ch3_local_groups(disp, 3.0)
    assert groups.triples == expected
    assert groups.pairs == [(0, 3), (1, 2)]
    assert groups.references == [(0, 1, 2, 3, 4)]
    assert groups.sets == [expected + [(0, 3), (1, 2)]]


def test_two_references_and_their_sets():
    # two clusters 10 m apart, both within R = 6 m of the robot
    disp = np.array([[-5.0, 0.0], [-5.0, 3.0], [5.0, 0.0], [5.0, 3.0]])
    groups = ch3_local_groups(disp, 6.0)
    assert groups.triples == [(0, 1, 2), (0, 3, 4)]
    assert groups.pairs == []
    assert groups.references == [(0, 1, 2), (0, 3, 4)]
    assert groups.sets == [[(0, 1, 2)], [(0, 3, 4)]]


def test_pairs_on_chains_and_lone_robots():
    assert communal_triples([[5.0, 0.0], [10.0, 0.0]], 11.0) == []  # collinear
    assert communal_pairs([[5.0, 0.0], [10.0, 0.0]], 11.0) == [(0, 1), (0, 2), (1, 2)]
    assert communal_pairs([[5.0, 0.0], [-5.0, 0.0]], 6.0) == [(0, 1), (0, 2)]
    empty = ch3_local_groups(np.zeros((0, 2)), 5.0)
    assert empty == ([], [], [(0,)], [[]])
    one = ch3_local_groups([[3.0, 4.0]], 5.0)
    assert one.pairs == [(0, 1)] and one.references == [(0, 1)] and one.sets == [[(0, 1)]]


def test_reference_sets_membership():
    sets = reference_sets([(0, 1, 2), (2, 3, 0), (1, 3)], [(0, 1, 2, 3), (0, 1, 2), (0, 3)])
    assert sets == [[(0, 1, 2), (0, 2, 3), (1, 3)], [(0, 1, 2)], []]
    with pytest.raises(InputError):
        reference_sets([(0, 0, 1)], [(0, 1)])
    with pytest.raises(InputError):
        reference_sets([(0, 1)], [("a", 1)])


def test_range_checks_and_noisy_readings():
    with pytest.raises(InputError) as e:
        communal_triples([[21.5, 0.0]], 21.0)
    assert e.value.field == "displacements"
    # a noisy reading beyond R is still a neighbour the robot is in range of
    disp = [[21.000001, 0.0], [10.0, 10.0]]
    assert communal_triples(disp, 21.0, check_range=False) == [(0, 1, 2)]
    assert communal_pairs([[21.5, 0.0]], 21.0, check_range=False) == [(0, 1)]
    assert communal_group_references([[21.5, 0.0]], 21.0, check_range=False) == [(0, 1)]
    groups = ch3_local_groups([[21.5, 0.0]], 21.0, check_range=False)
    assert groups.pairs == [(0, 1)]
    for bad in ([[np.nan, 0.0]], [[1.0, 2.0, 3.0]]):
        with pytest.raises(InputError):
            communal_triples(bad, 5.0)
    for R in (0.0, -1.0, np.inf, True, "5"):
        with pytest.raises(InputError) as e:
            communal_triples([[1.0, 0.0]], R)
        assert e.value.field == "R"
    with pytest.raises(InputError):
        communal_triples([[1.0, 0.0]], 5.0, compactness="tight")
    with pytest.raises(InputError):
        communal_pairs([[1.0, 0.0]], 5.0, compactness="tight")


# ---------------------------------------------------------------------------
# (3.4) against brute force
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(6))
def test_groups_match_brute_force(seed):
    rng = np.random.default_rng(seed)
    R = 10.0
    X = rng.uniform(0, 24, size=(14, 2))
    for i in range(len(X)):
        disp, _ = _view(X, i, R)
        pts = np.vstack([[0.0, 0.0], disp])
        for compactness in ("empty", "spread"):
            got = communal_triples(disp, R, compactness=compactness)
            assert got == _ref_triples(disp, R, compactness)
        triples = communal_triples(disp, R)
        # references: the maximal cliques of the local in-range graph
        dist = np.hypot(*(pts[:, None] - pts[None]).transpose(2, 0, 1))
        graph = nx.from_numpy_array(((dist <= R) & ~np.eye(len(pts), dtype=bool)).astype(int))
        refs = communal_group_references(disp, R)
        assert sorted(refs) == sorted(tuple(sorted(c)) for c in nx.find_cliques(graph))
        assert all(r[0] == 0 for r in refs)
        # pairs: in range, in no triple; every in-range pair lies in some group
        pairs = communal_pairs(disp, R)
        in_range = [
            (p, q) for p, q in itertools.combinations(range(len(pts)), 2) if dist[p, q] <= R
        ]
        covered = {pq for t in triples for pq in itertools.combinations(t, 2)}
        assert pairs == [pq for pq in in_range if pq not in covered]
        # w sets: subsets of each reference; every group in at least one
        sets = reference_sets(triples + pairs, refs)
        for m, w in zip(refs, sets, strict=True):
            assert w == [g for g in triples + pairs if set(g) <= set(m)]
        assert {g for w in sets for g in w} == set(triples + pairs)


@pytest.mark.parametrize("seed", range(4))
def test_robot_relative_results_are_translation_and_quarter_turn_invariant(seed):
    rng = np.random.default_rng(100 + seed)
    R = 11.0
    X = rng.uniform(0, 30, size=(16, 2))
    moved = X + np.array([1234.5, -987.25])
    turned = np.c_[-X[:, 1], X[:, 0]]  # exact in floating point
    for i in range(len(X)):
        ref = ch3_local_groups(_view(X, i, R)[0], R)
        spread = communal_triples(_view(X, i, R)[0], R, compactness="spread")
        for Y in (moved, turned):
            disp = _view(Y, i, R)[0]
            assert ch3_local_groups(disp, R) == ref
            assert communal_triples(disp, R, compactness="spread") == spread


def test_lattice_team_triples_are_delta_pi_triangles():
    # nine robots on the (3.26) lattice: every own communal triple is a Delta-Pi triangle
    f = ScalableFormation.thesis_3_26()
    X = np.array([(i, j) for i in range(3) for j in range(3)], dtype=float) @ f.generators
    cands = f.group_candidates(3)
    seen = 0
    for i in range(len(X)):
        disp, _ = _view(X, i, f.R)
        pts = np.vstack([[0.0, 0.0], disp])
        for tri in communal_triples(disp, f.R, own_only=True):
            energy, _, _ = best_group_mapping(pts[list(tri)], cands)
            assert energy == pytest.approx(0.0, abs=1e-9)
            seen += 1
    assert seen > 0


# ---------------------------------------------------------------------------
# Definition 3.5.1 exclusiveness
# ---------------------------------------------------------------------------


def test_exclusive_hand_cases():
    tri = [[0.0, 0.0], [4.0, 0.0], [0.0, 4.0]]
    cases = {  # point: (closed, open)
        (1.0, 1.0): (False, False),  # inside
        (5.0, 5.0): (True, True),  # outside
        (2.0, 0.0): (False, True),  # on a side
        (2.0, 2.0): (False, True),  # on the hypotenuse
        (6.0, 0.0): (True, True),  # on a side's line, beyond the vertex
        (0.0, 0.0): (False, True),  # on a vertex
    }
    for point, (closed, open_) in cases.items():
        assert is_exclusive(tri, [point]) is closed, point
        assert is_exclusive(tri, [point], boundary="open") is open_, point
    assert is_exclusive(tri, np.zeros((0, 2)))
    assert not is_exclusive(tri, [[5.0, 5.0], [1.0, 1.0]])
    # the centre of a square lies on both diagonals: the printed "<= 0" would pass it
    square = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]]
    assert not is_exclusive(square, [[1.0, 1.0]], boundary="open")
    assert not is_exclusive(square, [[1.0, 1.0]])
    assert is_exclusive(square, [[3.0, 1.0], [1.0, -0.5]])
    # collinear groups and pairs: a segment
    line = [[0.0, 0.0], [2.0, 0.0], [4.0, 0.0]]
    assert not is_exclusive(line, [[1.0, 0.0]])
    assert is_exclusive(line, [[1.0, 0.0]], boundary="open")
    assert is_exclusive(line, [[5.0, 0.0], [1.0, 1.0]])
    assert not is_exclusive([[0.0, 0.0], [2.0, 0.0]], [[1.0, 0.0]])
    assert is_exclusive([[0.0, 0.0], [2.0, 0.0]], [[3.0, 0.0]])
    assert not is_exclusive([[1.0, 1.0]], [[1.0, 1.0]])
    assert is_exclusive([[1.0, 1.0]], [[1.0, 2.0]])
    with pytest.raises(InputError):
        is_exclusive(tri, [[1.0, 1.0]], boundary="half")
    with pytest.raises(InputError):
        is_exclusive(np.zeros((0, 2)), [[1.0, 1.0]])


@pytest.mark.parametrize("seed", range(8))
def test_exclusive_matches_convex_hull(seed):
    rng = np.random.default_rng(200 + seed)
    group = rng.uniform(-5, 5, size=(int(rng.integers(3, 7)), 2))
    others = rng.uniform(-7, 7, size=(40, 2))
    inside = Delaunay(group).find_simplex(others) >= 0
    for o, ins in zip(others, inside, strict=True):
        assert is_exclusive(group, [o]) is (not ins)
        assert is_exclusive(group, [o], boundary="open") is (not ins)
    assert is_exclusive(group, others) is (not inside.any())
    shift = np.array([500.25, -300.5])
    assert is_exclusive(group + shift, others + shift) is is_exclusive(group, others)


# ---------------------------------------------------------------------------
# Definition 3.5.3, (3.17), (3.18)/(3.23)
# ---------------------------------------------------------------------------


def _compatible_brute(ma, mb, tol=1e-9):
    shared = sorted(set(ma) & set(mb))
    return all(
        np.allclose(np.subtract(ma[p], ma[q]), np.subtract(mb[p], mb[q]), atol=tol)
        for p, q in itertools.combinations(shared, 2)
    )


def test_compatibility_hand_cases():
    a = {1: (0.0, 0.0), 2: (1.0, 0.0), 3: (0.0, 1.0)}
    b = {2: (5.0, 5.0), 3: (4.0, 6.0), 4: (0.0, 0.0)}
    assert is_compatible(a, b) and is_compatible(b, a)
    assert not is_compatible(a, {**b, 3: (4.0, 7.0)})
    assert is_compatible(a, {2: (9.0, 9.0), 7: (0.0, 0.0)})  # one shared member
    assert is_compatible(a, {})
    with pytest.raises(InputError):
        is_compatible(a, {1: (0.0, np.nan), 2: (1.0, 0.0)})


@pytest.mark.parametrize("seed", range(6))
def test_compatibility_matches_pairwise_definition(seed):
    rng = np.random.default_rng(300 + seed)
    keys = list(range(8))
    ma = {k: rng.integers(-5, 5, 2).astype(float) for k in rng.choice(keys, 5, replace=False)}
    offset = rng.uniform(-20, 20, 2)
    mb = {k: v + offset for k, v in ma.items() if rng.random() < 0.7}
    mb.update({k: rng.uniform(-9, 9, 2) for k in keys if k not in ma and rng.random() < 0.5})
    assert is_compatible(ma, mb) and _compatible_brute(ma, mb)
    shared = sorted(set(ma) & set(mb))
    if len(shared) >= 2:
        mb[shared[0]] = mb[shared[0]] + np.array([0.5, 0.0])
        assert not is_compatible(ma, mb) and not _compatible_brute(ma, mb)
    # invariant under translating either group's maps
    assert is_compatible(ma, {k: v + 3.0 for k, v in mb.items()}) is is_compatible(ma, mb)


def test_residue_energy_values():
    # r = x - d = (0, 0), (1, 0): |r0 - r1|^2 counted for both ordered pairs
    assert residue_energy([[0.0, 0.0], [1.0, 0.0]], [[0.0, 0.0], [0.0, 0.0]]) == 2.0
    rng = np.random.default_rng(1)
    x, d = rng.normal(size=(4, 2)), rng.normal(size=(4, 2))
    r = x - d
    ref = sum(float(np.sum((r[p] - r[q]) ** 2)) for p in range(4) for q in range(4))
    assert residue_energy(x, d) == pytest.approx(ref)
    assert residue_energy(x, d) == pytest.approx(2 * 4 * np.sum((r - r.mean(0)) ** 2))
    assert residue_energy(x + [7.0, -3.0], d - [1.0, 2.0]) == pytest.approx(ref)
    assert residue_energy(x, x + [4.0, 4.0]) == pytest.approx(0.0)
    with pytest.raises(InputError):
        residue_energy(x, d[:3])


def _brute_best(points, cands):
    best = (math.inf, None, None)
    for c, cand in enumerate(cands):
        for perm in itertools.permutations(range(len(points))):
            e = residue_energy(points, cand[list(perm)])
            if e < best[0] - 1e-9:
                best = (e, c, perm)
    return best


def test_best_mapping_onto_delta_pi_and_pi():
    f = ScalableFormation.thesis_3_26()
    cands = f.group_candidates(3)
    # a triple that is triangle 2 of Delta-Pi, reordered and translated
    pts = cands[2][[2, 0, 1]] + np.array([100.0, -50.0])
    energy, index, assignment = best_group_mapping(pts, cands)
    assert energy == pytest.approx(0.0, abs=1e-9)
    offset = pts - cands[index][list(assignment)]
    np.testing.assert_allclose(offset, offset[0] + np.zeros_like(offset), atol=1e-9)
    # a pair mapped through Pi (3.23)
    energy, index, assignment = best_group_mapping(
        [[3.0, 3.0], [15.0, 12.0]], f.group_candidates(2)
    )
    assert energy == pytest.approx(0.0, abs=1e-9)
    d = f.group_candidates(2)[index][list(assignment)]
    np.testing.assert_allclose(d[1] - d[0], [12.0, 9.0])


@pytest.mark.parametrize("seed", range(5))
def test_best_mapping_matches_brute_force_and_is_translation_invariant(seed):
    rng = np.random.default_rng(500 + seed)
    f = ScalableFormation.thesis_3_26()
    cands = f.group_candidates(3)
    pts = rng.uniform(-15, 15, size=(3, 2))
    energy, index, assignment = best_group_mapping(pts, cands)
    ref = _brute_best(pts, cands)
    assert energy == pytest.approx(ref[0])
    assert residue_energy(pts, cands[index][list(assignment)]) == pytest.approx(energy)
    assert best_group_mapping(pts + [321.5, -77.25], cands)[1:] == (index, assignment)


def test_best_mapping_refuses_bad_input():
    cands = ScalableFormation.thesis_3_26().group_candidates(3)
    with pytest.raises(InputError):
        best_group_mapping(np.zeros((2, 2)), cands)  # sizes differ
    with pytest.raises(InputError):
        best_group_mapping(np.zeros((7, 2)), np.zeros((1, 7, 2)))
    with pytest.raises(InputError):
        best_group_mapping(np.zeros((3, 2)), np.zeros((0, 3, 2)))
    with pytest.raises(InputError):
        best_group_mapping([[0.0, 0.0], [1.0, np.inf], [2.0, 0.0]], cands)
