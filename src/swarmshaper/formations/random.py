"""Random point sets: connected starting positions and random formations.

Two generators, both driven only by the ``rng`` they are given:

:func:`random_connected_points`
    ``n`` points uniform in the square ``[-region/2, region/2]^2``, pairwise at
    least ``min_spacing`` apart, whose unit-disk graph of radius
    ``connect_range`` is connected.  Whole sets are redrawn (rejection
    sampling) until one is connected, up to ``max_tries`` times.

    With ``min_spacing > 0`` each set is a *random sequential adsorption*
    (dart throwing) sample: conceptually, uniform darts are thrown one after
    another and a dart is kept when it is at least ``min_spacing`` from every
    dart kept before it.  This is vectorised by throwing darts in batches:
    a batch is first checked against the kept points with a KD-tree, then the
    few conflicts *inside* the batch are resolved in throwing order, so the
    result has exactly the distribution of the one-at-a-time process.  If
    the square is too crowded for the darts to fit (``100 n + 10000`` darts
    without completing), the set fails; three failures in a row end the call
    with an error about the spacing.

:func:`grow_connected_points`
    Incremental growth: each new point is drawn uniformly (by area) in the
    annulus ``min_spacing <= |p - q| <= connect_range`` around an existing
    point ``q`` chosen uniformly at random, and kept only when it is at least
    ``min_spacing`` from *all* points (otherwise it is redrawn, parent
    included).  The result is connected by construction, so it suits large
    random formations.  Each step tests a small vector of candidates at once
    against a KD-tree of the older points plus a brute-force check against
    the most recent ones (the tree is rebuilt every few hundred points), and
    keeps the first valid candidate -- the same distribution as testing them
    one by one.

Spacings are enforced with a relative safety margin of 1e-9 (points are kept
at least ``min_spacing * (1 + 1e-9)`` apart and, in the growth, placed at most
``connect_range * (1 - 1e-9)`` from their parent), so that the guarantees
survive the rounding of later arithmetic such as centring.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from swarmshaper.errors import InputError
from swarmshaper.formations._checks import (
    check_count,
    check_nonnegative,
    check_positive,
    fmt,
    parent,
)

__all__ = [
    "grow_connected_points",
    "is_connected",
    "random_connected_points",
    "random_formation",
    "repaired_connected_points",
]

_MARGIN = 1e-9
_DART_FAILURES = 3


def is_connected(points: np.ndarray, connect_range: float) -> bool:
    """Whether the unit-disk graph of ``points`` with radius ``connect_range`` is connected.

    Two points are adjacent when their distance is at most ``connect_range``.

    Parameters
    ----------
    points
        Shape (n, 2).
    connect_range
        Connection radius, >= 0.

    Returns
    -------
    bool
        ``True`` for ``n <= 1``.
    """
    pts = np.asarray(points, dtype=np.float64)
    n = len(pts)
    if n <= 1:
        return True
    pairs = cKDTree(pts).query_pairs(r=connect_range, output_type="ndarray")
    if len(pairs) < n - 1:
        return False
    ones = np.ones(len(pairs), dtype=np.int8)
    graph = coo_matrix((ones, (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    n_comp, _ = connected_components(graph, directed=False)
    return n_comp == 1


def _keep_in_order(cands: np.ndarray, old: cKDTree | None, thr: float) -> np.ndarray:
    """Indices of the darts kept by sequential adsorption, in throwing order.

    A dart is kept when it is at least ``thr`` from every point of ``old`` and
    from every dart kept before it in ``cands``.

    Parameters
    ----------
    cands
        Darts in throwing order, shape (b, 2).
    old
        KD-tree of the points kept in earlier batches, or ``None``.
    thr
        Minimum distance, > 0.

    Returns
    -------
    numpy.ndarray
        Increasing int indices into ``cands``.
    """
    ok = np.ones(len(cands), dtype=bool)
    if old is not None and old.n > 0:
        d, _ = old.query(cands, k=1, distance_upper_bound=thr)
        ok = d >= thr
    idx = np.flatnonzero(ok)
    if len(idx) <= 1:
        return idx
    pairs = cKDTree(cands[idx]).query_pairs(r=thr, output_type="ndarray")
    if len(pairs) == 0:
        return idx
    pairs = np.sort(pairs, axis=1)  # (earlier, later)
    pairs = pairs[np.lexsort((pairs[:, 0], pairs[:, 1]))]
    kept = np.ones(len(idx), dtype=bool)
    for earlier, later in pairs:  # only the rare in-batch conflicts are looped over
        if kept[earlier]:
            kept[later] = False
    return idx[kept]


def _dart_throw(n: int, half: float, thr: float, rng: np.random.Generator) -> np.ndarray | None:
    """``n`` darts in ``[-half, half]^2`` pairwise >= ``thr`` apart, or ``None`` if stuck."""
    if thr <= 0.0:
        return rng.uniform(-half, half, size=(n, 2))
    pts = np.empty((n, 2))
    count = 0
    thrown = 0
    budget = 100 * n + 10_000
    while count < n:
        if thrown >= budget:
            return None
        batch = min(max(64, 2 * (n - count)), budget - thrown)
        cands = rng.uniform(-half, half, size=(batch, 2))
        thrown += batch
        tree = cKDTree(pts[:count]) if count else None
        keep = _keep_in_order(cands, tree, thr)[: n - count]
        pts[count : count + len(keep)] = cands[keep]
        count += len(keep)
    return pts


def _repair(
    pts: np.ndarray,
    half: float,
    thr: float,
    connect_range: float,
    rng: np.random.Generator,
    rounds: int,
    field: str,
) -> np.ndarray:
    """Redraw the points outside the largest component until the set is connected."""
    n = len(pts)
    for _ in range(rounds):
        if n <= 1:
            return pts
        pairs = cKDTree(pts).query_pairs(r=connect_range, output_type="ndarray")
        ones = np.ones(len(pairs), dtype=np.int8)
        graph = coo_matrix((ones, (pairs[:, 0], pairs[:, 1])), shape=(n, n))
        n_comp, label = connected_components(graph, directed=False)
        if n_comp == 1:
            return pts
        big = np.argmax(np.bincount(label))
        kept = cKDTree(pts[label == big])
        for i in np.flatnonzero(label != big).tolist():
            for _try in range(1000):
                c = rng.uniform(-half, half, size=2)
                if thr == 0.0 or kept.query(c, k=1)[0] >= thr:
                    break
            pts[i] = c
    raise InputError(
        field,
        f"could not repair {n} points into a set connected under range {fmt(connect_range)} in "
        f"the region of side {fmt(2 * half)} within {rounds} rounds; enlarge the range or "
        "shrink the region",
    )


def random_connected_points(
    n: int,
    *,
    region: float,
    connect_range: float,
    rng: np.random.Generator,
    min_spacing: float = 0.0,
    max_tries: int = 1000,
    field: str = "robots.region",
    repair: bool = False,
) -> np.ndarray:
    """Uniform random points in a square whose disk graph is connected.

    See the module docstring for the sampling method.  With ``repair``
    (``robots.init = "random-connected-repair"``, for large teams: a whole
    uniform set of 10,000 points at the Chapter 3 density is almost never
    connected, a few points being isolated), one set is drawn and then,
    round after round, the points outside its largest component are drawn
    again uniformly (each at least ``min_spacing`` from the points kept)
    until the set is connected; ``max_tries`` bounds the rounds.  The result
    is nearly uniform: the redrawn points are a small fraction.

    Parameters
    ----------
    n
        Number of points, >= 1.
    region
        Side of the square ``[-region/2, region/2]^2``, > 0.
    connect_range
        Two points are connected when at most this far apart, > 0.
    rng
        Source of randomness.
    min_spacing
        Minimum pairwise distance, >= 0.
    max_tries
        Number of whole sets drawn before giving up, >= 1.
    field
        Dotted scenario path of the region, used in error messages; the other
        parameters are reported as its siblings (``robots.n``,
        ``robots.connect_range``, ``robots.min_spacing``, ``robots.max_tries``).

    Returns
    -------
    numpy.ndarray
        Shape (n, 2), float64, not centred (uniform in the square).

    Raises
    ------
    InputError
        On a bad parameter, when the points cannot be spaced ``min_spacing``
        apart in the square, or when no connected set was drawn in
        ``max_tries`` tries.
    """
    base = parent(field)
    n = check_count(n, f"{base}.n")
    region = check_positive(region, field)
    connect_range = check_positive(connect_range, f"{base}.connect_range")
    min_spacing = check_nonnegative(min_spacing, f"{base}.min_spacing")
    max_tries = check_count(max_tries, f"{base}.max_tries")
    thr = min_spacing * (1.0 + _MARGIN)
    half = region / 2.0
    failures = 0
    for _ in range(max_tries):
        pts = _dart_throw(n, half, thr, rng)
        if repair and pts is not None:
            return _repair(pts, half, thr, connect_range, rng, max_tries, field)
        if pts is None:
            failures += 1
            if failures >= _DART_FAILURES:
                raise InputError(
                    f"{base}.min_spacing",
                    f"could not place {n} points at least {fmt(min_spacing)} apart in the "
                    f"region of side {fmt(region)}; reduce the spacing or enlarge the region",
                )
            continue
        failures = 0
        if is_connected(pts, connect_range):
            return pts
    raise InputError(
        field,
        f"could not draw {n} points connected under range {fmt(connect_range)} in the region "
        f"of side {fmt(region)} within {max_tries} tries; enlarge the range or shrink the region",
    )


def repaired_connected_points(n: int, **kwargs: Any) -> np.ndarray:
    """:func:`random_connected_points` with ``repair=True`` (large teams)."""
    return random_connected_points(n, repair=True, **kwargs)


def grow_connected_points(
    n: int,
    *,
    connect_range: float,
    min_spacing: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """Grow a connected random point set one point at a time, centred at its mean.

    See the module docstring for the method.  Every point is within
    ``connect_range`` of an earlier one, so the disk graph of radius
    ``connect_range`` is connected; all pairwise distances are at least
    ``min_spacing``.

    Parameters
    ----------
    n
        Number of points, >= 1.
    connect_range
        Maximum distance from a new point to its parent, > 0.
    min_spacing
        Minimum pairwise distance, >= 0 and < ``connect_range``.
    rng
        Source of randomness.

    Returns
    -------
    numpy.ndarray
        Shape (n, 2), float64, mean (0, 0).
    """
    n = check_count(n, "formation.n")
    connect_range = check_positive(connect_range, "formation.connect_range")
    min_spacing = check_nonnegative(min_spacing, "formation.spacing")
    r_max = connect_range * (1.0 - _MARGIN)
    thr = min_spacing * (1.0 + _MARGIN)
    if thr >= r_max:
        raise InputError(
            "formation.spacing",
            f"spacing {fmt(min_spacing)} must be smaller than the connection range "
            f"{fmt(connect_range)}",
        )
    pts = np.zeros((n, 2))
    if thr == 0.0:
        # No spacing test: every candidate is accepted, so only the parents are sequential.
        for count in range(1, n):
            q = pts[rng.integers(0, count)]
            r = r_max * math.sqrt(rng.uniform())
            t = rng.uniform(0.0, 2.0 * math.pi)
            pts[count] = q + r * np.array([math.cos(t), math.sin(t)])
        return pts - pts.mean(axis=0)

    batch = 16
    rebuild = 256
    tree = cKDTree(pts[:1])
    in_tree = 1
    thr2 = thr * thr
    r2_lo, r2_hi = thr * thr, r_max * r_max
    count = 1
    while count < n:
        parents = rng.integers(0, count, size=batch)
        r = np.sqrt(rng.uniform(r2_lo, r2_hi, size=batch))
        t = rng.uniform(0.0, 2.0 * math.pi, size=batch)
        cands = pts[parents] + np.column_stack([r * np.cos(t), r * np.sin(t)])
        d, _ = tree.query(cands, k=1, distance_upper_bound=thr)
        ok = d >= thr
        if count > in_tree:
            diff = cands[:, None, :] - pts[None, in_tree:count, :]
            ok &= (np.einsum("ijk,ijk->ij", diff, diff) >= thr2).all(axis=1)
        good = np.flatnonzero(ok)
        if len(good) == 0:
            continue
        pts[count] = cands[good[0]]
        count += 1
        if count - in_tree >= rebuild:
            tree = cKDTree(pts[:count])
            in_tree = count
    return pts - pts.mean(axis=0)


def random_formation(
    n: int,
    *,
    spacing: float,
    connect_range: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """A random formation: ``n`` points at least ``spacing`` apart, connected, centred.

    Built with :func:`grow_connected_points`.

    Parameters
    ----------
    n
        Number of points, >= 1.
    spacing
        Minimum pairwise distance, > 0 and < ``connect_range``.
    connect_range
        The disk graph of this radius is connected, > 0.
    rng
        Source of randomness.

    Returns
    -------
    numpy.ndarray
        Shape (n, 2), float64, mean (0, 0).
    """
    spacing = check_positive(spacing, "formation.spacing")
    return grow_connected_points(n, connect_range=connect_range, min_spacing=spacing, rng=rng)
