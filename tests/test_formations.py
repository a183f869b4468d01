"""Tests for swarmshaper.formations."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image, ImageDraw
from scipy.spatial.distance import pdist, squareform

from swarmshaper.errors import InputError
from swarmshaper.formations import (
    from_image,
    grow_connected_points,
    hexagonal_lattice,
    ink_pixel_centres,
    is_connected,
    random_connected_points,
    random_formation,
    ring,
    square_lattice,
    validate_formation,
)


def sorted_rows(a: np.ndarray) -> np.ndarray:
    a = np.round(np.asarray(a, dtype=float), 9) + 0.0
    return a[np.lexsort((a[:, 1], a[:, 0]))]


def connected_nx(points: np.ndarray, r: float) -> bool:
    """Independent connectivity check with networkx."""
    g = nx.Graph()
    g.add_nodes_from(range(len(points)))
    d = squareform(pdist(points)) if len(points) > 1 else np.zeros((1, 1))
    i, j = np.nonzero(np.triu(d <= r, k=1))
    g.add_edges_from(zip(i.tolist(), j.tolist(), strict=True))
    return nx.is_connected(g)


# --------------------------------------------------------------------- lattices


def test_square_lattice_of_four_is_unit_square():
    pts = square_lattice(4, 2.0)
    expected = np.array([[-1.0, -1.0], [-1.0, 1.0], [1.0, -1.0], [1.0, 1.0]])
    np.testing.assert_allclose(sorted_rows(pts), expected, atol=1e-12)


def test_square_lattice_of_nine_is_three_by_three():
    pts = square_lattice(9, 1.5)
    g = np.array([-1.5, 0.0, 1.5])
    expected = np.array([[x, y] for x in g for y in g])
    np.testing.assert_allclose(sorted_rows(pts), sorted_rows(expected), atol=1e-12)


def test_hexagonal_lattice_of_seven_is_centre_and_hexagon():
    s = 3.0
    pts = hexagonal_lattice(7, s)
    r = np.hypot(pts[:, 0], pts[:, 1])
    assert np.sum(r < 1e-9) == 1
    ring_pts = pts[r > 1e-9]
    np.testing.assert_allclose(np.hypot(ring_pts[:, 0], ring_pts[:, 1]), s, rtol=1e-12)
    ang = np.sort(np.mod(np.degrees(np.arctan2(ring_pts[:, 1], ring_pts[:, 0])), 360.0))
    np.testing.assert_allclose(np.diff(ang), 60.0, atol=1e-9)
    # the hexagon's sides have length s too
    d = pdist(pts)
    assert np.isclose(d.min(), s)
    assert np.sum(np.isclose(d, s)) == 12


def test_hexagonal_lattice_of_three_is_triangle():
    pts = hexagonal_lattice(3, 2.0)
    np.testing.assert_allclose(pdist(pts), [2.0, 2.0, 2.0], rtol=1e-12)


@pytest.mark.parametrize("builder", [square_lattice, hexagonal_lattice])
@pytest.mark.parametrize("n", [1, 2, 3, 5, 6, 8, 12, 19, 30, 100])
def test_lattice_invariants(builder, n):
    pts = builder(n, 2.5)
    assert pts.shape == (n, 2) and pts.dtype == np.float64
    np.testing.assert_allclose(pts.mean(axis=0), 0.0, atol=1e-12)
    if n > 1:
        d = squareform(pdist(pts))
        np.fill_diagonal(d, np.inf)
        # every point has a neighbour at exactly the spacing; nothing is closer
        np.testing.assert_allclose(d.min(axis=1), 2.5, rtol=1e-9)
        # compact: the blob fits in a disc not much larger than n cells
        cell = 2.5**2 if builder is square_lattice else 2.5**2 * math.sqrt(3) / 2
        radius = np.hypot(pts[:, 0], pts[:, 1]).max()
        assert math.pi * radius**2 <= 3.0 * n * cell + 4 * 2.5**2
    # deterministic
    np.testing.assert_array_equal(pts, builder(n, 2.5))


@pytest.mark.parametrize("builder", [square_lattice, hexagonal_lattice])
def test_lattice_bad_arguments(builder):
    with pytest.raises(InputError, match="formation.n"):
        builder(0, 1.0)
    with pytest.raises(InputError, match="formation.spacing"):
        builder(4, -1.0)
    with pytest.raises(InputError, match="formation.n"):
        builder(2.5, 1.0)


# --------------------------------------------------------------------- rings


@pytest.mark.parametrize("n", [2, 3, 4, 7, 12])
def test_ring_by_radius(n):
    pts = ring(n, radius=5.0)
    assert pts.shape == (n, 2)
    np.testing.assert_allclose(np.hypot(pts[:, 0], pts[:, 1]), 5.0, rtol=1e-12)
    np.testing.assert_allclose(pts.mean(axis=0), 0.0, atol=1e-12)
    side = np.hypot(*(np.roll(pts, -1, axis=0) - pts).T)
    np.testing.assert_allclose(side, 2 * 5.0 * math.sin(math.pi / n), rtol=1e-12)


@pytest.mark.parametrize("n", [2, 3, 4, 6, 10])
def test_ring_by_spacing(n):
    pts = ring(n, spacing=4.0)
    side = np.hypot(*(np.roll(pts, -1, axis=0) - pts).T)
    np.testing.assert_allclose(side, 4.0, rtol=1e-12)
    if n > 3:
        assert pdist(pts).min() == pytest.approx(4.0)


def test_ring_hand_checked():
    np.testing.assert_allclose(ring(4, radius=1.0), [[1, 0], [0, 1], [-1, 0], [0, -1]], atol=1e-15)
    np.testing.assert_allclose(ring(6, spacing=2.0)[0], [2.0, 0.0])  # hexagon: side = radius
    np.testing.assert_allclose(ring(2, spacing=3.0), [[1.5, 0.0], [-1.5, 0.0]], atol=1e-15)


def test_ring_bad_arguments():
    with pytest.raises(InputError, match="exactly one"):
        ring(4)
    with pytest.raises(InputError, match="exactly one"):
        ring(4, radius=1.0, spacing=1.0)
    with pytest.raises(InputError, match="formation.n"):
        ring(1, radius=1.0)
    with pytest.raises(InputError, match="formation.radius"):
        ring(3, radius=0.0)


# --------------------------------------------------------------------- validator

coords = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False, allow_infinity=False)


@st.composite
def distinct_points(draw, min_size=1, max_size=30):
    n = draw(st.integers(min_size, max_size))
    ints = draw(
        st.lists(
            st.tuples(st.integers(-500, 500), st.integers(-500, 500)),
            min_size=n,
            max_size=n,
            unique=True,
        )
    )
    scale = draw(st.sampled_from([1.0, 0.01, 7.5]))
    return np.array(ints, dtype=float) * scale


@settings(max_examples=60, deadline=None)
@given(distinct_points())
def test_validate_round_trip(pts):
    out = validate_formation(pts.tolist(), n_robots=len(pts))
    assert out.dtype == np.float64 and out.shape == pts.shape
    np.testing.assert_array_equal(out, pts)
    out2 = validate_formation(pts)
    assert not np.shares_memory(out2, pts)


@settings(max_examples=60, deadline=None)
@given(distinct_points(min_size=2), st.data())
def test_validate_rejects_duplicates(pts, data):
    n = len(pts)
    i = data.draw(st.integers(0, n - 1))
    j = data.draw(st.integers(0, n - 1).filter(lambda k: k != i))
    pts = pts.copy()
    pts[j] = pts[i] + data.draw(st.sampled_from([0.0, 1e-12]))
    lo, hi = min(i, j), max(i, j)
    with pytest.raises(InputError) as info:
        validate_formation(pts)
    assert info.value.field == "formation.points"
    assert "duplicate points" in info.value.problem
    # the other points are >= 0.01 apart, so the injected pair is the only duplicate
    assert info.value.problem.startswith(f"duplicate points {lo} and {hi} at (")


@settings(max_examples=60, deadline=None)
@given(distinct_points(), st.data())
def test_validate_rejects_non_finite(pts, data):
    i = data.draw(st.integers(0, len(pts) - 1))
    k = data.draw(st.integers(0, 1))
    bad = data.draw(st.sampled_from([np.nan, np.inf, -np.inf]))
    pts = pts.copy()
    pts[i, k] = bad
    with pytest.raises(InputError, match=f"point {i} is not finite"):
        validate_formation(pts, field="formation.custom")


@settings(max_examples=40, deadline=None)
@given(distinct_points(max_size=10), st.integers(0, 20))
def test_validate_count(pts, n_robots):
    m = len(pts)
    if n_robots <= m:
        validate_formation(pts, n_robots=n_robots)
    else:
        with pytest.raises(InputError) as info:
            validate_formation(pts, n_robots=n_robots)
        assert info.value.problem == f"formation has {m} points but the team has {n_robots} robots"


def test_validate_exact_messages():
    with pytest.raises(InputError) as info:
        validate_formation([[0, 0], [1, 2], [3, 3], [4, 4], [5, 5], [1, 2]])
    assert str(info.value) == "formation.points: duplicate points 1 and 5 at (1, 2)"
    with pytest.raises(InputError, match="shape"):
        validate_formation([[0, 0, 0], [1, 1, 1]])
    with pytest.raises(InputError, match="shape"):
        validate_formation([1.0, 2.0])
    with pytest.raises(InputError, match="no points"):
        validate_formation([])
    with pytest.raises(InputError, match="number pairs"):
        validate_formation([[0, 0], [1]])
    with pytest.raises(InputError, match="number pairs"):
        validate_formation([["a", "b"]])
    # tol controls what counts as a duplicate
    validate_formation([[0, 0], [0, 1e-6]])
    with pytest.raises(InputError, match="duplicate"):
        validate_formation([[0, 0], [0, 1e-6]], tol=1e-5)


# --------------------------------------------------------------------- random sets


@settings(max_examples=25, deadline=None)
@given(
    n=st.integers(1, 60),
    seed=st.integers(0, 2**32 - 1),
    spacing=st.sampled_from([0.0, 0.5, 1.0]),
)
def test_random_connected_points_properties(n, seed, spacing):
    region, r = 12.0, 4.0
    pts = random_connected_points(
        n, region=region, connect_range=r, min_spacing=spacing, rng=np.random.default_rng(seed)
    )
    assert pts.shape == (n, 2) and pts.dtype == np.float64
    assert np.all(np.abs(pts) <= region / 2)
    assert connected_nx(pts, r)
    if n > 1:
        assert pdist(pts).min() >= spacing
    again = random_connected_points(
        n, region=region, connect_range=r, min_spacing=spacing, rng=np.random.default_rng(seed)
    )
    np.testing.assert_array_equal(pts, again)


@settings(max_examples=25, deadline=None)
@given(
    n=st.integers(1, 80),
    seed=st.integers(0, 2**32 - 1),
    ratio=st.sampled_from([0.0, 0.3, 0.7, 0.95]),
)
def test_grow_connected_points_properties(n, seed, ratio):
    r = 3.0
    pts = grow_connected_points(
        n, connect_range=r, min_spacing=ratio * r, rng=np.random.default_rng(seed)
    )
    assert pts.shape == (n, 2)
    np.testing.assert_allclose(pts.mean(axis=0), 0.0, atol=1e-9)
    assert connected_nx(pts, r)
    if n > 1:
        assert pdist(pts).min() >= ratio * r
    again = grow_connected_points(
        n, connect_range=r, min_spacing=ratio * r, rng=np.random.default_rng(seed)
    )
    np.testing.assert_array_equal(pts, again)


@settings(max_examples=20, deadline=None)
@given(n=st.integers(1, 60), seed=st.integers(0, 2**32 - 1))
def test_random_formation_properties(n, seed):
    pts = random_formation(n, spacing=2.0, connect_range=3.0, rng=np.random.default_rng(seed))
    assert pts.shape == (n, 2)
    np.testing.assert_allclose(pts.mean(axis=0), 0.0, atol=1e-9)
    assert connected_nx(pts, 3.0)
    if n > 1:
        assert pdist(pts).min() >= 2.0
    validate_formation(pts, n_robots=n)


def test_random_generators_large_and_fast():
    rng = np.random.default_rng(7)
    pts = random_connected_points(1000, region=100.0, connect_range=8.0, min_spacing=1.0, rng=rng)
    assert pts.shape == (1000, 2) and is_connected(pts, 8.0)
    assert pdist(pts).min() >= 1.0
    big = random_formation(1000, spacing=1.0, connect_range=1.5, rng=rng)
    assert big.shape == (1000, 2) and is_connected(big, 1.5)
    assert pdist(big).min() >= 1.0


def test_different_seeds_differ():
    a = random_formation(20, spacing=1.0, connect_range=2.0, rng=np.random.default_rng(1))
    b = random_formation(20, spacing=1.0, connect_range=2.0, rng=np.random.default_rng(2))
    assert not np.allclose(a, b)


def test_is_connected():
    assert is_connected(np.zeros((1, 2)), 1.0)
    assert is_connected(np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]), 1.0)
    assert not is_connected(np.array([[0.0, 0.0], [1.0, 0.0], [2.5, 0.0]]), 1.0)


def test_random_connected_points_gives_up():
    with pytest.raises(InputError) as info:
        random_connected_points(
            50, region=1000.0, connect_range=1.0, rng=np.random.default_rng(0), max_tries=20
        )
    assert info.value.field == "robots.region"
    assert info.value.problem == (
        "could not draw 50 points connected under range 1 in the region of side 1000 within "
        "20 tries; enlarge the range or shrink the region"
    )
    with pytest.raises(InputError) as info:
        random_connected_points(
            200,
            region=5.0,
            connect_range=2.0,
            min_spacing=1.0,
            rng=np.random.default_rng(0),
            field="start.region",
        )
    assert info.value.field == "start.min_spacing"


def test_random_bad_arguments():
    rng = np.random.default_rng(0)
    with pytest.raises(InputError, match="robots.region"):
        random_connected_points(5, region=-1.0, connect_range=1.0, rng=rng)
    with pytest.raises(InputError, match="robots.connect_range"):
        random_connected_points(5, region=1.0, connect_range=0.0, rng=rng)
    with pytest.raises(InputError, match="smaller than the connection range"):
        grow_connected_points(5, connect_range=1.0, min_spacing=1.0, rng=rng)
    with pytest.raises(InputError, match="formation.spacing"):
        random_formation(5, spacing=0.0, connect_range=1.0, rng=rng)


# --------------------------------------------------------------------- images


def draw_l(path, *, size=(60, 80), ink=0, paper=255, mode="L"):
    """An upright letter L: a vertical bar and a foot at the bottom."""
    img = Image.new(mode, size, paper if mode == "L" else (paper,) * 3)
    d = ImageDraw.Draw(img)
    fill = ink if mode == "L" else (ink,) * 3
    d.rectangle([10, 10, 21, 69], fill=fill)  # columns 10..21, rows 10..69
    d.rectangle([10, 58, 49, 69], fill=fill)  # foot: columns 10..49, rows 58..69
    img.save(path)
    return path


def ink_set(path, invert=False):
    centres, _ = ink_pixel_centres(path, invert=invert)
    return {(float(x), float(y)) for x, y in centres}, centres


def test_from_image_points_lie_on_ink(tmp_path):
    path = draw_l(tmp_path / "L.png")
    ink, centres = ink_set(path)
    n, width = 30, 80.0
    pts = from_image(path, n, width=width, rng=np.random.default_rng(3))
    assert pts.shape == (n, 2)
    np.testing.assert_allclose(pts.mean(axis=0), 0.0, atol=1e-9)
    box_px = centres[:, 0].max() - centres[:, 0].min() + 1.0
    assert box_px == 40.0
    scale = width / box_px
    q = pts / scale  # pixel units, up to an unknown shift
    # find a shift that maps the first point onto an ink pixel centre and check all others
    found = False
    for c in centres:
        shifted = q + (c - q[0])
        keys = {(round(x * 2) / 2, round(y * 2) / 2) for x, y in shifted}
        if np.allclose(shifted * 2, np.round(shifted * 2), atol=1e-6) and keys <= ink:
            found = True
            break
    assert found, "sampled points are not ink pixel centres"
    assert len({tuple(p) for p in np.round(pts, 9)}) == n  # distinct
    # inside the ink bounding box, and spread over it (farthest-point sampling reaches ends)
    assert np.ptp(pts[:, 0]) <= width
    assert np.ptp(pts[:, 0]) >= 0.8 * width
    ys = q[:, 1] - q[:, 1].min()
    assert ys.max() == pytest.approx(59.0)  # the bar's full height, 60 rows of pixel centres


def test_from_image_is_upright(tmp_path):
    path = draw_l(tmp_path / "L.png")
    pts = from_image(path, 40, rng=np.random.default_rng(0))
    # the foot of the L extends to the right at the *bottom*: the widest row is the lowest
    low = pts[pts[:, 1] < pts[:, 1].min() + 0.15 * np.ptp(pts[:, 1])]
    high = pts[pts[:, 1] > pts[:, 1].max() - 0.15 * np.ptp(pts[:, 1])]
    assert low[:, 0].max() > high[:, 0].max() + 0.3 * np.ptp(pts[:, 0])


def test_from_image_spacing_and_default(tmp_path):
    path = draw_l(tmp_path / "L.png", mode="RGB")
    pts = from_image(path, 25, spacing=2.0, rng=np.random.default_rng(1))
    assert pdist(pts).min() == pytest.approx(2.0)
    default = from_image(path, 25, rng=np.random.default_rng(1))
    assert pdist(default).min() == pytest.approx(10.0)
    np.testing.assert_allclose(default, pts * 5.0)
    one = from_image(path, 1, rng=np.random.default_rng(1))
    np.testing.assert_array_equal(one, [[0.0, 0.0]])


def test_from_image_invert_and_determinism(tmp_path):
    dark = draw_l(tmp_path / "dark.png")
    light = draw_l(tmp_path / "light.png", ink=255, paper=0)
    a = from_image(dark, 20, rng=np.random.default_rng(5))
    b = from_image(light, 20, invert=True, rng=np.random.default_rng(5))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, from_image(dark, 20, rng=np.random.default_rng(5)))


def test_from_image_errors(tmp_path):
    bad = tmp_path / "x.png"
    bad.write_bytes(b"this is not a png")
    with pytest.raises(InputError) as info:
        from_image(bad, 5, rng=np.random.default_rng(0))
    assert info.value.field == "formation.image"
    assert info.value.problem.startswith(f"cannot read image '{bad}': ")
    with pytest.raises(InputError, match="cannot read image") as info:
        from_image(tmp_path / "missing.png", 5, rng=np.random.default_rng(0))
    assert info.value.field == "formation.image"
    tiny = tmp_path / "tiny.png"
    img = Image.new("L", (10, 10), 255)
    img.putpixel((3, 3), 0)
    img.putpixel((5, 6), 0)
    img.save(tiny)
    with pytest.raises(InputError, match="has 2 ink pixels but the formation needs 3 points"):
        from_image(tiny, 3, rng=np.random.default_rng(0))
    assert from_image(tiny, 2, rng=np.random.default_rng(0)).shape == (2, 2)
    path = draw_l(tmp_path / "L.png")
    with pytest.raises(InputError, match="at most one"):
        from_image(path, 5, spacing=1.0, width=3.0, rng=np.random.default_rng(0))
    with pytest.raises(InputError, match="formation.threshold"):
        from_image(path, 5, threshold=1.5, rng=np.random.default_rng(0))
