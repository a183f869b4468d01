"""Chapter 3 scalable objective formations: (3.5), (3.6), the table (3.26), fit_lattice."""

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from swarmshaper.errors import InputError
from swarmshaper.formations.scalable import (
    ScalableFormation,
    _lattice_of,
    compactness_violation,
    fit_lattice,
    is_exclusive,
)

THESIS_JSON = Path("/work/shared/thesis-data/thesis.json")

# (3.26) as printed (Section 3.6), typed independently of the package data.
TABLE_3_26 = [
    [[-6, -18], [-6, 9], [12, 9]],
    [[-12, -9], [-6, 9], [18, 0]],
    [[6, -9], [-18, 0], [12, 9]],
    [[-12, -9], [6, 18], [6, -9]],
    [[12, 9], [-12, -9], [0, 0]],
    [[18, 0], [-18, 0], [0, 0]],
    [[6, 18], [-6, -18], [0, 0]],
    [[6, -9], [-6, 9], [0, 0]],
]
A_3_26 = np.array([6.0, -9.0])
B_3_26 = np.array([12.0, 9.0])


def _key(tri):
    """Order-free key of one Delta-Upsilon entry."""
    return tuple(sorted((round(float(x), 6) + 0.0, round(float(y), 6) + 0.0) for x, y in tri))


def _keys(table):
    return sorted(_key(t) for t in table)


def _vec_set(vs):
    return {(round(float(x), 6) + 0.0, round(float(y), 6) + 0.0) for x, y in vs}


def _cross_int(u, v):
    return u[0] * v[1] - u[1] * v[0]


def _brute_triangles(a, b, R, compactness):
    """Every compact triangle of the lattice, by exhaustive search in lattice coordinates.

    Membership of a lattice point in a closed triangle is decided exactly with
    integer cross products; distances for "spread" use the real vectors.
    """
    basis = np.array([a, b], dtype=float)
    n = 12
    coords = [(i, j) for i in range(-n, n + 1) for j in range(-n, n + 1)]
    vec = {c: np.array(c) @ basis for c in coords}
    ups = [c for c in coords if c != (0, 0) and math.hypot(*vec[c]) <= R * (1 + 1e-9)]
    near = [c for c in coords if math.hypot(*vec[c]) <= R * 1.01]  # all a test can involve
    found = set()
    for c1, c2 in itertools.product(ups, repeat=2):
        c3 = (-c1[0] - c2[0], -c1[1] - c2[1])
        if c3 not in ups or _cross_int(c1, c2) == 0:
            continue
        P = [(0, 0), c1, (c1[0] + c2[0], c1[1] + c2[1])]
        ok = True
        for s in near:
            if s in P:
                continue
            if compactness == "empty":
                sides = [
                    _cross_int(np.subtract(P[(k + 1) % 3], P[k]), np.subtract(s, P[k]))
                    for k in range(3)
                ]
                inside = all(x >= 0 for x in sides) or all(x <= 0 for x in sides)
                if inside:
                    ok = False
                    break
            else:
                pts = [np.array(p) @ basis for p in P]
                longest = max(math.dist(p, q) for p, q in itertools.combinations(pts, 2))
                if max(math.dist(vec[s], p) for p in pts) < longest * (1 - 1e-9):
                    ok = False
                    break
        if ok:
            found.add(_key([vec[c1], vec[c2], vec[c3]]))
    return sorted(found)


# ---------------------------------------------------------------------------
# the thesis's table (3.26)
# ---------------------------------------------------------------------------


def test_thesis_3_26_loads_and_validates():
    f = ScalableFormation.thesis_3_26()
    assert f.R == 21.0
    assert f.compactness == "empty"
    np.testing.assert_array_equal(f.delta_upsilon, np.array(TABLE_3_26, dtype=float))
    assert f.is_pair.tolist() == [False] * 4 + [True] * 4
    np.testing.assert_array_equal(f.generators, [A_3_26, B_3_26])
    assert f.cell_area == pytest.approx(162.0)
    # (3.5): the in-range displacements are +-a, +-b, +-(a + b), +-(b - a)
    a, b = A_3_26, B_3_26
    assert _vec_set(f.upsilon) == _vec_set([s * v for v in (a, b, a + b, b - a) for s in (1, -1)])
    assert len(f.upsilon) == 8
    np.testing.assert_allclose(f.pi[:, 0] - f.pi[:, 1], f.upsilon)
    # Delta-Pi anchored at the first point: 0, e1, e1 + e2
    np.testing.assert_array_equal(f.delta_pi[0], [[0, 0], [-6, -18], [-12, -9]])
    np.testing.assert_array_equal(f.delta_pi[4], [[0, 0], [12, 9]])
    for tri, pts, pair in zip(f.delta_upsilon, f.delta_pi, f.is_pair, strict=True):
        if not pair:
            np.testing.assert_allclose(pts[1] - pts[0], tri[0])
            np.testing.assert_allclose(pts[2] - pts[1], tri[1])
            np.testing.assert_allclose(pts[0] - pts[2], tri[2])
    assert f.group_candidates(3).shape == (4, 3, 2)
    assert f.group_candidates(2).shape == (8, 2, 2)
    with pytest.raises(InputError):
        f.group_candidates(4)


def test_package_data_matches_shared_transcription():
    if not THESIS_JSON.exists():
        pytest.skip("shared thesis data not present")
    ch3 = json.loads(THESIS_JSON.read_text())["ch3"]
    f = ScalableFormation.thesis_3_26()
    np.testing.assert_array_equal(f.delta_upsilon, np.array(ch3["delta_upsilon_3_26"], float))
    assert f.R == ch3["sensing_range"]
    assert TABLE_3_26 == ch3["delta_upsilon_3_26"]


def test_thesis_lattice_derives_exactly_the_table():
    derived = ScalableFormation.from_generators(A_3_26, B_3_26, 21.0)
    assert _keys(derived.delta_upsilon) == _keys(TABLE_3_26)
    # a basis given in another form is reduced to the same lattice
    other = ScalableFormation.from_generators(A_3_26 + 3 * B_3_26, -2 * A_3_26 - 7 * B_3_26, 21)
    np.testing.assert_allclose(other.generators, derived.generators)
    assert _keys(other.delta_upsilon) == _keys(TABLE_3_26)


def test_thesis_table_fails_the_literal_spread_reading():
    with pytest.raises(InputError) as e:
        ScalableFormation.thesis_3_26(compactness="spread")
    assert e.value.field == "delta_upsilon_3_26[0]"
    assert "condition (d)" in e.value.problem
    # Delta_4 (index 3) is the other triangle {0, a, b}; without Delta_1 it is named
    rest = [t for j, t in enumerate(TABLE_3_26) if j != 0]
    with pytest.raises(InputError) as e:
        ScalableFormation.from_delta_upsilon(rest, 21, compactness="spread")
    assert e.value.field == "triangles[2]" and "(d)" in e.value.problem
    # the spread triangles of the lattice are the two short-diagonal ones
    spread = ScalableFormation.from_generators(A_3_26, B_3_26, 21, compactness="spread")
    assert _keys(spread.delta_upsilon[~spread.is_pair]) == _keys([TABLE_3_26[1], TABLE_3_26[2]])


# ---------------------------------------------------------------------------
# derivation against brute force
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(6))
def test_derived_sets_match_brute_force(seed):
    rng = np.random.default_rng(seed)
    a = np.array([1.0, 0.0]) * rng.uniform(0.8, 1.5)
    b = np.array([rng.uniform(-0.4, 0.4), rng.uniform(0.9, 1.6)])
    R = rng.uniform(1.9, 3.2)
    for compactness in ("empty", "spread"):
        ref = _brute_triangles(a, b, R, compactness)
        try:
            f = ScalableFormation.from_generators(a, b, R, compactness=compactness)
        except InputError as e:
            assert e.field == "R" and "no triangle" in e.problem
            assert ref == []
            continue
        assert _keys(f.delta_upsilon[~f.is_pair]) == ref
    # (3.5) Upsilon by brute force (a range that surely holds a triangle)
    R = 1.5 * R
    f = ScalableFormation.from_generators(a, b, R)
    grid = np.array([(i, j) for i in range(-15, 16) for j in range(-15, 16)]) @ np.array([a, b])
    lengths = np.hypot(*grid.T)
    assert _vec_set(f.upsilon) == _vec_set(grid[(lengths > 0) & (lengths <= R)])
    assert np.all(np.diff(np.hypot(*f.upsilon.T)) >= -1e-12)  # by length
    # one pair per +-v
    pairs = f.delta_upsilon[f.is_pair]
    assert len(pairs) == len(f.upsilon) // 2
    assert _vec_set(np.vstack([pairs[:, 0], pairs[:, 1]])) == _vec_set(f.upsilon)


@pytest.mark.parametrize("seed", range(4))
def test_spread_triangles_are_empty_triangles(seed):
    rng = np.random.default_rng(50 + seed)
    a, b = [1.0, 0.0], [rng.uniform(-0.5, 0.5), rng.uniform(0.8, 1.5)]
    R = rng.uniform(1.5, 3.0)
    try:
        spread = ScalableFormation.from_generators(a, b, R, compactness="spread", pairs=False)
    except InputError:
        return  # no spread triangle in range
    empty = ScalableFormation.from_generators(a, b, R, pairs=False)
    assert set(_keys(spread.delta_upsilon)) <= set(_keys(empty.delta_upsilon))


def test_named_lattices():
    s = 10.0
    tri = ScalableFormation.triangular(s, 15.0)
    h = s * math.sqrt(3) / 2
    assert len(tri.upsilon) == 6
    assert tri.is_pair.tolist() == [False, False, True, True, True]
    for t in tri.delta_upsilon[:2]:
        assert np.allclose(np.hypot(*t.T), s)  # equilateral
    assert _keys(tri.delta_upsilon[:2]) == sorted(
        [_key([[s, 0], [-s / 2, h], [-s / 2, -h]]), _key([[-s, 0], [s / 2, -h], [s / 2, h]])]
    )
    wide = ScalableFormation.triangular(s, 18.0)  # sqrt(3) s = 17.3 m now in range
    assert (~wide.is_pair).sum() == 8  # + the six empty 120-degree triangles
    assert (~ScalableFormation.triangular(s, 18.0, compactness="spread").is_pair).sum() == 2
    sq = ScalableFormation.square(s, 15.0)
    assert len(sq.upsilon) == 8 and (~sq.is_pair).sum() == 4 and sq.is_pair.sum() == 4
    # in the square lattice the two readings agree (the ties pass "spread")
    sq_spread = ScalableFormation.square(s, 15.0, compactness="spread")
    assert _keys(sq_spread.delta_upsilon) == _keys(sq.delta_upsilon)
    assert sq.cell_area == pytest.approx(100.0)
    assert ScalableFormation.from_generators([s, 0], [0, s], 15, pairs=False).is_pair.sum() == 0


def test_arrays_are_read_only():
    f = ScalableFormation.thesis_3_26()
    for arr in (f.generators, f.upsilon, f.pi, f.delta_upsilon, f.is_pair, f.delta_pi[0]):
        with pytest.raises(ValueError):
            arr[0] = 0


# ---------------------------------------------------------------------------
# validation of a given table: each condition names its entry
# ---------------------------------------------------------------------------


def _err(table, R=21.0, **kw):
    with pytest.raises(InputError) as e:
        ScalableFormation.from_delta_upsilon(table, R, **kw)
    return e.value


def test_condition_a_triangle_must_close():
    table = [list(map(list, t)) for t in TABLE_3_26]
    table[2][0] = [6, -8]
    e = _err(table)
    assert e.field == "triangles[2]" and "condition (a)" in e.problem and "(0, 1)" in e.problem


def test_displacements_must_be_within_range():
    e = _err(TABLE_3_26, R=18.5)  # |(6, 18)| = 18.97 m
    assert e.field == "triangles[0]" and "beyond R = 18.5" in e.problem


def test_conditions_b_c_points():
    e = _err(TABLE_3_26 + [[[0, 0], [0, 0], [0, 0]]])
    assert e.field == "triangles[8]" and "(b)-(c)" in e.problem
    square = ScalableFormation.square(1.0, 2.5).delta_upsilon.tolist()
    e = _err(square + [[[1, 0], [1, 0], [-2, 0]]], R=2.5)
    assert e.field == f"triangles[{len(square)}]" and "condition (c)" in e.problem
    assert "collinear" in e.problem


def test_condition_d_empty_names_the_point():
    square = ScalableFormation.square(1.0, 2.1).delta_upsilon.tolist()
    e = _err(square + [[[2, 0], [-1, 1], [-1, -1]]], R=2.1)  # (1, 0) lies on its side
    assert e.field == f"triangles[{len(square)}]" and "condition (d)" in e.problem
    assert "(1, 0)" in e.problem


def test_condition_i_coverage_and_ii_completeness():
    only_one_diagonal = [[[1, 0], [0, 1], [-1, -1]], [[-1, 0], [0, -1], [1, 1]]]
    e = _err(only_one_diagonal, R=1.5, require_complete=False)
    assert e.field == "triangles" and "condition i)" in e.problem and "(-1, 1)" in e.problem
    # with the other diagonal as a pair everything is covered, but two triangles are missing
    covered = only_one_diagonal + [[[1, -1], [-1, 1], [0, 0]]]
    e = _err(covered, R=1.5)
    assert e.field == "triangles" and "condition ii)" in e.problem
    assert len(ScalableFormation.from_delta_upsilon(covered, 1.5, require_complete=False).pi) == 8
    f = ScalableFormation.from_delta_upsilon(
        only_one_diagonal + [[[1, -1], [-1, 0], [0, 1]], [[-1, 1], [1, 0], [0, -1]]], 1.5
    )
    assert len(f.delta_upsilon) == 4
    e = _err(TABLE_3_26[:3] + TABLE_3_26[4:])
    assert "condition ii)" in e.problem
    # pairs are optional: the triangles alone cover every displacement here
    assert len(ScalableFormation.from_delta_upsilon(TABLE_3_26[:4], 21).delta_upsilon) == 4


def test_duplicates_shapes_and_numbers_refused():
    e = _err(TABLE_3_26 + [[[12, 9], [-6, -18], [-6, 9]]])
    assert e.field == "triangles[8]" and "duplicates entry 0" in e.problem
    bad = [list(map(list, t)) for t in TABLE_3_26]
    bad[5][1] = [float("nan"), 0]
    assert _err(bad).field == "triangles[5]"
    assert _err([]).field == "triangles"
    assert "shape" in _err([[1, 2], [3, 4]]).problem
    assert "two-robot" in _err(TABLE_3_26[4:]).problem
    irrational = [[[1, 0], [0, 1], [-1, -1]], [[math.sqrt(2), 0], [-math.sqrt(2), 0], [0, 0]]]
    assert "commensurable" in _err(irrational, R=2.0).problem
    assert _err(TABLE_3_26, R=0.0).field == "R"
    assert _err(TABLE_3_26, compactness="loose").field == "compactness"
    with pytest.raises(InputError):
        _lattice_of(np.array([[1.0, 0.0], [2.0, 0.0]]), "v")  # one line


def test_lattice_of_finds_the_finest_lattice():
    # (2, 0), (0, 2), (1, 1) span the checkerboard lattice, cell area 2
    basis = _lattice_of(np.array([[2.0, 0], [0, 2], [1, 1], [0, 0]]), "v")
    assert abs(np.linalg.det(basis)) == pytest.approx(2.0)
    frac = np.array([[0.5, 0.25], [1.0, 0.0], [0.0, 1.0]])
    assert abs(np.linalg.det(_lattice_of(frac, "v"))) == pytest.approx(0.25)


def test_generators_and_spacing_refused():
    with pytest.raises(InputError) as e:
        ScalableFormation.from_generators([0, 0], [1, 0], 5)
    assert e.value.field == "a" and "zero" in e.value.problem
    with pytest.raises(InputError) as e:
        ScalableFormation.from_generators([1, 0], [-2, 0], 5)
    assert e.value.field == "b" and "collinear" in e.value.problem
    for a in ([np.inf, 0], [np.nan, 1], [1, 2, 3], "ab"):
        with pytest.raises(InputError) as e:
            ScalableFormation.from_generators(a, [0, 1], 5)
        assert e.value.field == "a"
    for R in (0, -1, np.nan, np.inf, "21"):
        with pytest.raises(InputError) as e:
            ScalableFormation.from_generators([1, 0], [0, 1], R)
        assert e.value.field == "R"
    with pytest.raises(InputError) as e:
        ScalableFormation.triangular(10.0, 9.0)
    assert e.value.field == "spacing"
    with pytest.raises(InputError) as e:
        ScalableFormation.square(10.0, 12.0)  # diagonal 14.1 m > R
    assert e.value.field == "spacing"
    with pytest.raises(InputError) as e:
        ScalableFormation.from_generators([10, 0], [0, 10], 12.0)
    assert e.value.field == "R" and "no triangle" in e.value.problem
    with pytest.raises(InputError) as e:
        ScalableFormation.from_generators([0.01, 0], [0, 0.01], 21.0)
    assert e.value.field == "R" and "displacements" in e.value.problem
    with pytest.raises(InputError):
        ScalableFormation.triangular(float("nan"), 21)
    with pytest.raises(InputError):
        ScalableFormation.from_generators([1, 0], [0, 1], 2, compactness="tight")


# ---------------------------------------------------------------------------
# geometry used by (d)
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(5))
def test_compactness_violation_matches_exclusiveness(seed):
    rng = np.random.default_rng(400 + seed)
    tri = rng.uniform(-5, 5, (3, 2))
    others = rng.uniform(-6, 6, (30, 2))
    k = compactness_violation(tri, others, "empty")
    flags = [not is_exclusive(tri, others[j : j + 1]) for j in range(len(others))]
    assert k == (flags.index(True) if any(flags) else None)
    longest = max(math.dist(p, q) for p, q in itertools.combinations(tri, 2))
    far = [max(math.dist(o, p) for p in tri) for o in others]
    bad = [j for j, d in enumerate(far) if d < longest]
    assert compactness_violation(tri, others, "spread") == (bad[0] if bad else None)
    assert compactness_violation(tri, np.zeros((0, 2))) is None


# ---------------------------------------------------------------------------
# sites and fit_lattice (omniscient measures)
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("maker", ["thesis", "triangular"])
def test_nearest_sites_and_box_match_brute_force(maker):
    rng = np.random.default_rng(7)
    f = (
        ScalableFormation.thesis_3_26()
        if maker == "thesis"
        else ScalableFormation.triangular(10.0, 15.0)
    )
    t = np.array([2.5, -1.25])
    grid = np.array([(i, j) for i in range(-30, 31) for j in range(-30, 31)])
    sites = grid @ f.generators + t
    pts = rng.uniform(-150, 150, (200, 2))
    got, coords, dist = f.nearest_sites(pts, t)
    d = np.hypot(*(pts[:, None, :] - sites[None]).transpose(2, 0, 1))
    np.testing.assert_allclose(dist, d.min(axis=1))
    np.testing.assert_allclose(got, coords @ f.generators + t)
    np.testing.assert_allclose(np.hypot(*(pts - got).T), dist)
    lo, hi = np.array([-40.0, -25.0]), np.array([55.0, 30.0])
    box, box_coords = f.sites_in_box(lo, hi, t)
    inside = np.all((sites >= lo) & (sites <= hi), axis=1)
    assert _vec_set(box) == _vec_set(sites[inside])
    np.testing.assert_allclose(box, box_coords @ f.generators + t)
    with pytest.raises(InputError):
        f.sites_in_box(hi, lo)
    with pytest.raises(InputError):
        f.sites_in_box([-1e6, -1e6], [1e6, 1e6])


@pytest.mark.parametrize("maker", ["thesis", "triangular", "square"])
def test_fit_lattice_recovers_translation_exactly(maker):
    f = {
        "thesis": ScalableFormation.thesis_3_26,
        "triangular": lambda: ScalableFormation.triangular(10.0, 15.0),
        "square": lambda: ScalableFormation.square(8.0, 12.0),
    }[maker]()
    rng = np.random.default_rng(11)
    coords = rng.integers(-4, 5, (9, 2))
    t_true = np.array([3.3, -1.7]) + 5 * f.generators[0] - 2 * f.generators[1]
    pts = coords @ f.generators + t_true
    t, rms, idx = fit_lattice(pts, f)
    assert rms < 1e-9
    shift = (t - t_true) @ np.linalg.inv(f.generators)
    np.testing.assert_allclose(shift, np.round(shift), atol=1e-9)  # same lattice translate
    np.testing.assert_allclose(idx @ f.generators + t, pts, atol=1e-9)
    u = t @ np.linalg.inv(f.generators)
    assert np.all(u > -1e-9) and np.all(u < 1 + 1e-9)  # inside the unit cell


def test_fit_lattice_rms_of_perturbed_points():
    f = ScalableFormation.thesis_3_26()
    rng = np.random.default_rng(3)
    coords = np.array([(i, j) for i in range(3) for j in range(3)])
    noise = rng.uniform(-0.6, 0.6, (9, 2))
    t_true = np.array([1.0, 2.0])
    pts = coords @ f.generators + t_true + noise
    t, rms, idx = fit_lattice(pts, f)
    expected_t = t_true + noise.mean(axis=0)
    shift = (t - expected_t) @ np.linalg.inv(f.generators)
    np.testing.assert_allclose(shift, np.round(shift), atol=1e-9)
    centred = noise - noise.mean(axis=0)
    assert rms == pytest.approx(math.sqrt(np.mean(np.sum(centred**2, axis=1))), rel=1e-9)
    np.testing.assert_array_equal(idx - idx[0], coords - coords[0])  # the true sites
    # rms is the RMS distance to the nearest sites of the fitted translate
    _, _, dist = f.nearest_sites(pts, t)
    assert rms == pytest.approx(math.sqrt(np.mean(dist**2)))


def test_fit_lattice_is_no_worse_than_a_fine_scan():
    f = ScalableFormation.triangular(10.0, 15.0)
    rng = np.random.default_rng(5)
    pts = rng.uniform(0, 40, (12, 2))  # nothing like a lattice
    _, rms, _ = fit_lattice(pts, f)
    u = (np.array(list(itertools.product(range(60), repeat=2))) + 0.5) / 60
    scan = min(math.sqrt(np.mean(f.nearest_sites(pts, t)[2] ** 2)) for t in u @ f.generators)
    assert rms <= scan + 1e-9


def test_fit_lattice_edge_cases():
    f = ScalableFormation.square(5.0, 8.0)
    t, rms, idx = fit_lattice([[12.0, -3.0]], f)
    assert rms == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(t, [2.0, 2.0])
    np.testing.assert_allclose(idx @ f.generators + t, [[12.0, -3.0]])
    with pytest.raises(InputError):
        fit_lattice(np.zeros((0, 2)), f)
    with pytest.raises(InputError):
        fit_lattice([[0.0, 0.0]], "not a formation")
    with pytest.raises(InputError):
        fit_lattice([[np.nan, 0.0]], f)
    with pytest.raises(InputError):
        fit_lattice([[0.0, 0.0]], f, grid=0)
