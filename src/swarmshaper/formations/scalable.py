"""Scalable objective formations of Chapter 3 (Sections 3.2-3.3).

A scalable objective formation F (3.2) is an infinite regular pattern.  The
robots never store F; they store the finite displacement sets that F yields
under the sensing range R.  Here F is a two-dimensional lattice
``{i a + j b : i, j integers}``; the thesis's only example, the table (3.26),
spans the lattice with ``a = (6, -9)``, ``b = (12, 9)`` (metres).

Derived sets, and how the text is read (Section 3.2.2, (3.5)-(3.6))
--------------------------------------------------------------------
Upsilon, Pi (3.5)
    Upsilon holds every displacement ``v = d' - d''`` between two points of F
    with ``0 < |v| <= R`` (both ``v`` and ``-v``; the zero displacement
    ``d' = d''`` is left out).  Pi holds the pairs ``pi = {d', d''}``.  On a
    lattice every such pair is a lattice translate of ``{v, 0}``, so Pi is
    stored as the ordered pairs ``[v, 0]`` (row 0 is d', row 1 is d''), one
    per element of Upsilon and in the same order.
Delta-Upsilon, Delta-Pi (3.6)
    A triangle ``Delta_j Upsilon`` is three displacements ``e1, e2, e3`` of
    Upsilon and ``Delta_j Pi`` its three points; we anchor them as
    ``p0 = 0, p1 = e1, p2 = e1 + e2``, so ``e1 = p1 - p0``, ``e2 = p2 - p1``,
    ``e3 = p0 - p2`` (``Delta_l^j Upsilon = d' - d''``).  The conditions:

    * i) *coverage*: every displacement of Upsilon is a side of some entry;
    * ii) *completeness*: every triple of Upsilon that satisfies (a)-(d) is an
      entry (the "if" of ii) read as the definition of the whole set);
    * (a) the three displacements sum to zero (the triangle closes);
    * (b), (c) the three side pairs share no common point and the union has
      exactly three points: the sides of one triangle.  Three distinct points
      on one line satisfy the letter of (b)-(c); we refuse them (read (c) as
      "three points spanning a triangle"), since no two-dimensional group of
      three robots can match them;
    * (d) *compactness*, behind the option ``compactness``:

      ``"empty"`` (default)
          The closed triangle holds no other point of F: ``Delta_j Pi`` is
          exclusive in F (Definition 3.5.1, :func:`is_exclusive`), a point on
          a side counting as inside.  On a lattice this means the triangle's
          area is half a cell.  It is the only reading found under which the
          text's claim after (3.26) holds ("Delta Upsilon given in (3.26)
          satisfies its definition in (3.6)", Section 3.6): (3.26) is exactly
          the set of empty triangles of its lattice within R = 21 m, in both
          orientations, plus one two-robot pair per displacement +-v.
      ``"spread"``
          The printed distance test taken literally: every other point of F
          is, from at least one vertex, at least the triangle's longest side
          away (``|d_bar - d'| >= max |d'' - d'''|``; equality passes).
          Delta_1 and Delta_4 of (3.26), the triangles ``{0, a, b}`` whose
          longest side ``b - a`` is 18.97 m, fail it: the point ``a + b`` is
          18, 15 and 10.8 m from their vertices.

      A point of a closed triangle other than a vertex is strictly nearer
      than the longest side to every vertex, so every ``"spread"`` triangle
      is also ``"empty"``.
    * Degenerate triples ``{v, -v, 0}`` break (b) and (c) (they have two
      points).  The thesis's table lists them (Delta_5..Delta_8 of (3.26)) to
      stand for two-robot groups, which Protocol 3.5.1 (B) maps through Pi
      (3.23).  They are accepted when ``v`` is in Upsilon, are exempt from
      (d), and completeness does not ask for them.

Everything else here (:meth:`ScalableFormation.nearest_sites`,
:meth:`ScalableFormation.sites_in_box`, :func:`fit_lattice`) works on absolute
positions: it is omniscient measure code for analysis, never robot code.
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass
from fractions import Fraction
from importlib import resources
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from swarmshaper.errors import InputError
from swarmshaper.formations._checks import check_positive, fmt

__all__ = [
    "BOUNDARIES",
    "COMPACTNESS",
    "ScalableFormation",
    "compactness_violation",
    "fit_lattice",
    "is_collinear",
    "is_exclusive",
]

#: Readings of condition (d) of (3.6) and of condition ii) of (3.4).
COMPACTNESS = ("empty", "spread")
Compactness = Literal["empty", "spread"]

#: Readings of the boundary case of Definition 3.5.1; see :func:`is_exclusive`.
BOUNDARIES = ("closed", "open")
Boundary = Literal["closed", "open"]

#: Relative slack when comparing a length with the sensing range R.
_RANGE_SLACK = 1e-9
#: Relative tolerance of the geometric tests (scaled by the size of the set).
_TOL = 1e-9
#: Largest denominator accepted when recognising a table's lattice coordinates.
_MAX_DENOMINATOR = 1000
#: Most displacements Upsilon may hold (the triangle search is quadratic in it).
_MAX_UPSILON = 400
#: Most sites :meth:`ScalableFormation.sites_in_box` enumerates.
_MAX_BOX_SITES = 1_000_000


# ---------------------------------------------------------------------------
# small geometry shared with protocols.ch3_groups
# ---------------------------------------------------------------------------


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def _points(value: object, field: str) -> np.ndarray:
    """``value`` as a finite float ``(n, 2)`` array (``n`` may be 0), or InputError."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(field, "must be an array of [x, y] rows") from None
    if arr.size == 0:
        return np.zeros((0, 2))
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise InputError(field, f"must have shape (n, 2), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(field, "must be finite")
    return arr


def _scale(*sets: np.ndarray) -> float:
    """A length that sizes the tolerances of one test: the spread of all points."""
    pts = np.vstack([s for s in sets if s.size] or [np.zeros((1, 2))])
    return max(float(np.max(np.ptp(pts, axis=0))), 1e-300)


def is_collinear(points: ArrayLike, *, tol: float = _TOL) -> bool:
    """Whether the points lie on one line (fewer than three points always do).

    Parameters
    ----------
    points
        ``(n, 2)``.
    tol
        Relative tolerance: a point nearer than ``tol`` times the set's extent to
        the line through the two farthest-apart points counts as on it.

    Returns
    -------
    bool
    """
    pts = _points(points, "points")
    if pts.shape[0] < 3:
        return True
    diff = pts[:, None, :] - pts[None, :, :]
    d2 = np.einsum("ijk,ijk->ij", diff, diff)
    p, q = np.unravel_index(int(np.argmax(d2)), d2.shape)
    span = math.sqrt(float(d2[p, q]))
    if span == 0.0:
        return True
    heights = np.abs(_cross(pts[q] - pts[p], pts - pts[p])) / span
    return bool(np.all(heights <= tol * span))


def is_exclusive(
    group: ArrayLike, others: ArrayLike, *, boundary: Boundary = "closed", tol: float = _TOL
) -> bool:
    """Definition 3.5.1: whether ``group`` (g') is exclusive in ``group + others`` (g).

    The printed condition (Definition 3.5.1, Section 3.5) is garbled; read as: for every
    outside point ``x_bar`` there are two members ``x', x''`` and the normal
    ``x_perp`` of the line through them with
    ``x_perp.(x' - x_bar) * x_perp.(x' - x''') <= 0`` for every other member
    ``x'''``: the line through two members separates ``x_bar`` from the rest
    of the group.  The note after the definition says what is meant:
    some convex polygon encloses g' and leaves every point of ``g - g'``
    outside, i.e. no outside point lies in the convex hull of g'.  Two readings
    of the points on the hull's boundary:

    ``"closed"`` (default)
        An outside point on the hull's boundary (on a side of the polygon)
        breaks exclusiveness: the separation must be strict.  This is the
        reading that matches the distance tests of (3.4) ii) and (3.6) (d): a
        point on a side of a triangle is nearer than the longest side to every
        vertex.
    ``"open"``
        The printed ``<= 0``: a point on the boundary does not break it.

    Literally, ``<= 0`` also holds when ``x_bar`` lies on the line through two
    members that have other members on *both* sides of it (a diagonal of the
    group), which would let an interior point pass; both readings therefore
    require the separating line to be a supporting line (all members on one
    side of it), as the remark implies.  A group of fewer than three points, or
    of collinear points, has an empty interior: under ``"open"`` it is always
    exclusive, under ``"closed"`` unless an outside point lies on its segment.

    Parameters
    ----------
    group
        ``(p, 2)`` the members of g'.
    others
        ``(q, 2)`` the points of ``g - g'``.
    boundary
        ``"closed"`` or ``"open"``.
    tol
        Relative tolerance (times the extent of all the points) within which a
        point counts as on a line.

    Returns
    -------
    bool
        True when no outside point breaks exclusiveness (always for ``q = 0``).
    """
    if boundary not in BOUNDARIES:
        raise InputError("boundary", f"must be one of {', '.join(BOUNDARIES)}")
    g = _points(group, "group")
    o = _points(others, "others")
    if o.shape[0] == 0:
        return True
    if g.shape[0] == 0:
        raise InputError("group", "must hold at least one point")
    return bool(np.all(_separated(g, o, boundary, tol)))


def _separated(g: np.ndarray, o: np.ndarray, boundary: str, tol: float) -> np.ndarray:
    """Per outside point, whether it keeps ``g`` exclusive (Definition 3.5.1)."""
    eps = tol * _scale(g, o)
    if is_collinear(g, tol=tol):
        if boundary == "open":
            return np.ones(o.shape[0], dtype=bool)
        return ~_on_hull_of_collinear(g, o, eps)
    separated = np.zeros(o.shape[0], dtype=bool)
    for p, q in itertools.combinations(range(g.shape[0]), 2):
        edge = g[q] - g[p]
        length = math.hypot(*edge)
        if length <= eps:
            continue
        normal = np.array([-edge[1], edge[0]]) / length
        s_in = (g - g[p]) @ normal
        if np.any(s_in > eps) and np.any(s_in < -eps):
            continue  # members on both sides: not a supporting line
        side = 1.0 if np.any(s_in > eps) else -1.0
        s_out = ((o - g[p]) @ normal) * side  # > 0: on the members' side
        separated |= s_out < -eps if boundary == "closed" else s_out <= eps
    return separated


def _on_hull_of_collinear(g: np.ndarray, o: np.ndarray, eps: float) -> np.ndarray:
    """For collinear members, which outside points lie on their closed segment."""
    diff = g[:, None, :] - g[None, :, :]
    d2 = np.einsum("ijk,ijk->ij", diff, diff)
    p, q = np.unravel_index(int(np.argmax(d2)), d2.shape)
    a, b = g[p], g[q]
    ab = b - a
    span = math.hypot(*ab)
    if span <= eps:
        return np.hypot(*(o - a).T) <= eps
    t = (o - a) @ ab / span
    height = np.abs(_cross(ab, o - a)) / span
    return (height <= eps) & (t >= -eps) & (t <= span + eps)


def compactness_violation(
    triangle: ArrayLike, others: ArrayLike, compactness: Compactness = "empty", *, tol: float = _TOL
) -> int | None:
    """The first outside point that breaks the compactness of a triangle, if any.

    Condition (d) of (3.6) for points of F and condition ii) of (3.4) for
    robots have the same form; see the module docstring for the two readings.

    Parameters
    ----------
    triangle
        ``(3, 2)`` the triangle's points, not collinear (check with
        :func:`is_collinear` first).
    others
        ``(q, 2)`` the other points of the surrounding set.
    compactness
        ``"empty"``: a point in the closed triangle breaks it.  ``"spread"``: a
        point nearer than the longest side to all three vertices breaks it
        (relative tolerance ``tol``; equality passes).
    tol
        Relative tolerance.

    Returns
    -------
    int or None
        Row index into ``others`` of the first offending point, or None.
    """
    if compactness not in COMPACTNESS:
        raise InputError("compactness", f"must be one of {', '.join(COMPACTNESS)}")
    tri = _points(triangle, "triangle")
    if tri.shape != (3, 2):
        raise InputError("triangle", f"must have shape (3, 2), got {tri.shape}")
    o = _points(others, "others")
    if o.shape[0] == 0:
        return None
    if compactness == "spread":
        sides = np.hypot(*(tri[:, None, :] - tri[None, :, :]).transpose(2, 0, 1))
        longest = float(sides.max())
        far = np.hypot(*(o[:, None, :] - tri[None, :, :]).transpose(2, 0, 1)).max(axis=1)
        bad = np.flatnonzero(far < longest * (1.0 - tol))
    else:
        # Definition 3.5.1, "closed": the triangle is exclusive of each point separately.
        bad = np.flatnonzero(~_separated(tri, o, "closed", tol))
    return int(bad[0]) if len(bad) else None


# ---------------------------------------------------------------------------
# lattice arithmetic
# ---------------------------------------------------------------------------


def _gauss_reduce(basis: np.ndarray) -> np.ndarray:
    """Lagrange-Gauss reduction: rows ``a`` (shortest vector), ``b`` (shortest not along a).

    Signs are fixed so that ``a`` points into the half-plane ``angle in (-90, 90]``
    degrees and ``a x b > 0`` (counter-clockwise).
    """
    a, b = basis[0].astype(float), basis[1].astype(float)
    if a @ a > b @ b:
        a, b = b, a
    for _ in range(200):  # converges in O(log) steps; the bound only guards round-off
        mu = round(float(a @ b) / float(a @ a))
        b = b - mu * a
        if b @ b >= a @ a * (1.0 - 1e-12):
            break
        a, b = b, a
    if a[0] < 0 or (a[0] == 0 and a[1] < 0):
        a = -a
    if _cross(a, b) < 0:
        b = -b
    return np.array([a, b])


def _check_generators(a: object, b: object) -> np.ndarray:
    rows = []
    for name, v in (("a", a), ("b", b)):
        try:
            arr = np.array(v, dtype=float)
        except (TypeError, ValueError):
            raise InputError(name, "must be a vector [x, y]") from None
        if arr.shape != (2,):
            raise InputError(name, f"must be a vector [x, y], got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise InputError(name, "must be finite")
        if not np.any(arr):
            raise InputError(name, "must not be the zero vector")
        rows.append(arr)
    va, vb = rows
    if abs(_cross(va, vb)) <= _TOL * math.hypot(*va) * math.hypot(*vb):
        raise InputError(
            "b",
            f"is collinear with a: ({fmt(va[0])}, {fmt(va[1])}) and ({fmt(vb[0])}, {fmt(vb[1])}) "
            "span a line, not a lattice",
        )
    return _gauss_reduce(np.array(rows))


def _lattice_of(vectors: np.ndarray, field: str) -> np.ndarray:
    """A reduced basis of the lattice (discrete Z-span) of ``vectors``, or InputError."""
    lengths = np.hypot(vectors[:, 0], vectors[:, 1])
    scale = float(lengths.max())
    nonzero = vectors[lengths > _TOL * scale]
    order = np.argsort(np.hypot(nonzero[:, 0], nonzero[:, 1]), kind="stable")
    nonzero = nonzero[order]
    first = nonzero[0]
    crosses = np.abs(_cross(first, nonzero))
    off = np.flatnonzero(crosses > _TOL * math.hypot(*first) * np.hypot(*nonzero.T))
    if off.size == 0:
        raise InputError(field, "the displacements all lie on one line: they span no lattice")
    base = np.array([first, nonzero[off[0]]])
    coords = vectors @ np.linalg.inv(base)
    # Commensurable displacements have rational coordinates in any basis drawn from them.
    fracs = []
    for c in coords.ravel():
        f = Fraction(float(c)).limit_denominator(_MAX_DENOMINATOR)
        if abs(float(f) - c) > 1e-9 * max(1.0, abs(c)):
            raise InputError(field, "the displacements are not commensurable: they span no lattice")
        fracs.append(f)
    q = math.lcm(*(f.denominator for f in fracs))
    ints = [[int(f * q) for f in fracs[k : k + 2]] for k in range(0, len(fracs), 2)]
    hnf = _integer_row_basis(ints)
    return _gauss_reduce(np.array(hnf, dtype=float) @ (base / q))


def _integer_row_basis(rows: list[list[int]]) -> list[list[int]]:
    """A basis ``[[g, x], [0, h]]`` of the integer span of 2-vectors (full rank assumed)."""
    active = [r for r in rows if r[0] != 0]
    rest = [r for r in rows if r[0] == 0]
    while len(active) > 1:  # Euclid on the first coordinate
        active.sort(key=lambda r: abs(r[0]))
        p = active[0]
        keep = [p]
        for r in active[1:]:
            k = r[0] // p[0]
            r2 = [r[0] - k * p[0], r[1] - k * p[1]]
            (keep if r2[0] != 0 else rest).append(r2)
        active = keep
    h = math.gcd(*(abs(r[1]) for r in rest)) if rest else 0
    return [active[0], [0, h]]


def _vectors_within(basis: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Lattice vectors ``c @ basis`` with ``|.| <= radius``: ``(coords int (m, 2), vectors)``."""
    inv = np.linalg.inv(basis)
    bound = [int(math.floor(radius * math.hypot(*inv[:, k]))) + 1 for k in range(2)]
    ii, jj = np.meshgrid(
        np.arange(-bound[0], bound[0] + 1), np.arange(-bound[1], bound[1] + 1), indexing="ij"
    )
    coords = np.column_stack([ii.ravel(), jj.ravel()])
    vecs = coords @ basis
    keep = np.hypot(vecs[:, 0], vecs[:, 1]) <= radius
    return coords[keep], vecs[keep]


def _upsilon(basis: np.ndarray, R: float) -> tuple[np.ndarray, np.ndarray]:
    """(3.5) the nonzero lattice vectors within R, by length then angle in [0, 360)."""
    estimate = math.pi * R * R / abs(float(_cross(basis[0], basis[1])))
    if estimate > _MAX_UPSILON:
        raise InputError(
            "R",
            f"R = {fmt(R)} m holds about {estimate:.0f} displacements of the lattice (at most "
            f"{_MAX_UPSILON} are supported): use a smaller R or a coarser lattice",
        )
    coords, vecs = _vectors_within(basis, R * (1.0 + _RANGE_SLACK))
    lengths = np.hypot(vecs[:, 0], vecs[:, 1])
    keep = np.any(coords != 0, axis=1)
    coords, vecs, lengths = coords[keep], vecs[keep], lengths[keep]
    angle = np.mod(np.arctan2(vecs[:, 1], vecs[:, 0]), 2 * np.pi)
    order = np.lexsort((np.round(angle, 9), np.round(lengths / max(R, 1e-300), 9)))
    return coords[order], vecs[order]


def _tri_key(cs: np.ndarray) -> tuple[tuple[int, int], ...]:
    """Order-free key of a triple of integer lattice vectors."""
    return tuple(sorted((int(c[0]), int(c[1])) for c in cs))


def _tri_points(edges: np.ndarray) -> np.ndarray:
    """``Delta_j Pi`` anchored at its first point: ``0, e1, e1 + e2``."""
    return np.array([np.zeros(2), edges[0], edges[0] + edges[1]])


def _lattice_violation(
    basis: np.ndarray, pts: np.ndarray, compactness: Compactness
) -> np.ndarray | None:
    """(3.6) (d) for a triangle of lattice points: the first offending site, or None."""
    # Both readings only look within the longest side of the first vertex (at 0).
    longest = float(np.max(np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))))
    _, sites = _vectors_within(basis, longest * (1.0 + 1e-6))
    near = np.hypot(*(sites[:, None, :] - pts[None, :, :]).transpose(2, 0, 1)).min(axis=1)
    others = sites[near > _TOL * longest]
    k = compactness_violation(pts, others, compactness)
    return None if k is None else others[k]


def _derive_triangles(
    basis: np.ndarray, up_coords: np.ndarray, compactness: Compactness
) -> list[tuple[tuple[int, int], ...]]:
    """(3.6) ii): every compact, non-collinear triangle of Upsilon, as sorted keys.

    Under ``"empty"`` the test is exact integer arithmetic: by Pick's theorem a
    lattice triangle holds no lattice point but its vertices (inside or on a
    side) exactly when its area is half a cell, ``|e1 x e2| = 1`` in lattice
    coordinates.  (The tests check this against the geometric test.)
    """
    if len(up_coords) == 0:  # no displacement within R: no triangle
        return []
    off = 2 * int(np.abs(up_coords).max())  # |c1 + c2| <= off per coordinate
    span = 2 * off + 1

    def code(c: np.ndarray) -> np.ndarray:
        return (c[:, 0] + off) * span + (c[:, 1] + off)

    c1 = np.repeat(up_coords, len(up_coords), axis=0)
    c2 = np.tile(up_coords, (len(up_coords), 1))
    c3 = -(c1 + c2)
    det = c1[:, 0] * c2[:, 1] - c1[:, 1] * c2[:, 0]
    ok = np.isin(code(c3), code(up_coords)) & (det != 0)
    if compactness == "empty":
        ok &= np.abs(det) == 1
    keys = {_tri_key(np.array(t)) for t in zip(c1[ok], c2[ok], c3[ok], strict=True)}
    out = []
    for key in sorted(keys):
        if compactness == "spread":
            pts = _tri_points(np.array(key, dtype=float) @ basis)
            if _lattice_violation(basis, pts, compactness) is not None:
                continue
        out.append(key)
    return out


def _perimeter(key: tuple[tuple[int, int], ...], basis: np.ndarray) -> float:
    vecs = np.array(key, dtype=float) @ basis
    return float(np.hypot(vecs[:, 0], vecs[:, 1]).sum())


def _frozen(arr: np.ndarray) -> np.ndarray:
    arr = np.array(arr)
    arr.setflags(write=False)
    return arr


# ---------------------------------------------------------------------------
# the formation
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class ScalableFormation:
    """A scalable objective formation F (3.2): a lattice with its sets (3.5)-(3.6).

    Build it with :meth:`from_generators`, :meth:`from_delta_upsilon`,
    :meth:`triangular`, :meth:`square` or :meth:`thesis_3_26`.  Every array is
    read-only.

    Attributes
    ----------
    generators
        ``(2, 2)`` rows ``a, b``: a reduced basis of F = {i a + j b} (``a`` a
        shortest vector, ``b`` a shortest one not along ``a``, ``a x b > 0``).
        Lattice coordinates (site indices) refer to this basis.
    R
        Sensing range (m).
    compactness
        The reading of (3.6) (d) used: ``"empty"`` or ``"spread"``.
    upsilon
        ``(m, 2)`` Upsilon of (3.5), by length then angle.
    pi
        ``(m, 2, 2)`` Pi of (3.5): ``pi[k] = [d', d''] = [upsilon[k], 0]``.
    delta_upsilon
        ``(t, 3, 2)`` Delta-Upsilon of (3.6): each entry three displacements
        summing to zero; two-robot entries are ``{v, -v, 0}``.
    is_pair
        ``(t,)`` bool, True for the two-robot entries ``{v, -v, 0}``.
    delta_pi
        Delta-Pi of (3.6), one read-only array per entry: ``(3, 2)`` points
        ``0, e1, e1 + e2`` of a triangle, ``(2, 2)`` points ``0, v`` of a pair.
    """

    generators: np.ndarray
    R: float
    compactness: str
    upsilon: np.ndarray
    pi: np.ndarray
    delta_upsilon: np.ndarray
    is_pair: np.ndarray
    delta_pi: tuple[np.ndarray, ...]

    # -- construction -------------------------------------------------------

    @classmethod
    def _build(
        cls,
        basis: np.ndarray,
        R: float,
        entries: np.ndarray,
        is_pair: np.ndarray,
        compactness: str,
    ) -> ScalableFormation:
        _, ups = _upsilon(basis, R)
        pi = np.stack([ups, np.zeros_like(ups)], axis=1)
        lengths = np.hypot(entries[..., 0], entries[..., 1])
        delta_pi = tuple(
            _frozen(np.array([np.zeros(2), e[np.argmax(le)]]) if p else _tri_points(e))
            for e, le, p in zip(entries, lengths, is_pair, strict=True)
        )
        return cls(
            generators=_frozen(basis),
            R=float(R),
            compactness=compactness,
            upsilon=_frozen(ups),
            pi=_frozen(pi),
            delta_upsilon=_frozen(entries),
            is_pair=_frozen(is_pair),
            delta_pi=delta_pi,
        )

    @classmethod
    def from_generators(
        cls,
        a: ArrayLike,
        b: ArrayLike,
        R: float,
        *,
        compactness: Compactness = "empty",
        pairs: bool = True,
    ) -> ScalableFormation:
        """The lattice ``{i a + j b}`` with its sets derived under R.

        Delta-Upsilon holds every compact triangle (both orientations, sorted by
        perimeter), then, with ``pairs``, one two-robot entry ``{v, -v, 0}`` per
        displacement pair +-v of Upsilon (sorted by length), as (3.26) does.

        Parameters
        ----------
        a, b
            ``(2,)`` generators, finite, nonzero, not collinear.
        R
            Sensing range (m), ``> 0``.
        compactness
            Reading of (3.6) (d); see the module docstring.
        pairs
            Append the two-robot entries.

        Raises
        ------
        InputError
            On bad generators or R, or when no triangle of the lattice fits
            within R (field ``"a"`` or ``"b"`` when that generator is longer
            than R, else ``"R"``).
        """
        if compactness not in COMPACTNESS:
            raise InputError("compactness", f"must be one of {', '.join(COMPACTNESS)}")
        basis = _check_generators(a, b)
        R = check_positive(R, "R")
        up_coords, ups = _upsilon(basis, R)
        keys = _derive_triangles(basis, up_coords, compactness)
        if not keys:
            shortest = math.hypot(*basis[0])
            # a generator longer than R is the likely mistake: name it
            given = [(k, math.hypot(*np.asarray(v, dtype=float))) for k, v in (("a", a), ("b", b))]
            long = [(k, n) for k, n in given if n > R * (1.0 + _RANGE_SLACK)]
            field, what = (long[0][0], f"is {fmt(long[0][1])} m long: ") if long else ("R", "")
            raise InputError(
                field,
                f"{what}no triangle of the lattice fits within R = {fmt(R)} m (shortest "
                f"displacement {fmt(shortest)} m, {len(ups)} displacements in range)",
            )
        keys.sort(key=lambda k: (round(_perimeter(k, basis), 9), k))
        entries = [np.array(k, dtype=float) @ basis + 0.0 for k in keys]
        n_triangles = len(entries)
        if pairs:
            eps = _TOL * R
            for v in ups:
                if v[0] > eps or (abs(v[0]) <= eps and v[1] > 0):  # one of +-v
                    entries.append(np.array([v, -v, np.zeros(2)]) + 0.0)  # + 0.0: no -0.0
        is_pair = np.arange(len(entries)) >= n_triangles
        return cls._build(basis, R, np.array(entries), is_pair, compactness)

    @classmethod
    def triangular(cls, spacing: float, R: float, **kwargs: object) -> ScalableFormation:
        """The triangular (hexagonal-packing) lattice with nearest-neighbour ``spacing``.

        Generators ``(s, 0)`` and ``(s / 2, s sqrt(3) / 2)``.  With ``R`` below
        ``s sqrt(3)`` Delta-Upsilon holds the two equilateral triangles (one per
        orientation); from ``s sqrt(3)`` on, the empty 120-degree triangles
        join them.  Keyword arguments go to :meth:`from_generators`.

        Raises
        ------
        InputError
            On field ``"spacing"`` when the spacing exceeds R.
        """
        s = check_positive(spacing, "spacing")
        R = check_positive(R, "R")
        if s > R * (1.0 + _RANGE_SLACK):
            raise InputError("spacing", f"{fmt(s)} m exceeds R = {fmt(R)} m: no triangle fits")
        return cls.from_generators([s, 0.0], [s / 2.0, s * math.sqrt(3.0) / 2.0], R, **kwargs)

    @classmethod
    def square(cls, spacing: float, R: float, **kwargs: object) -> ScalableFormation:
        """The square lattice with side ``spacing``; triangles need ``R >= spacing sqrt(2)``.

        Keyword arguments go to :meth:`from_generators`.

        Raises
        ------
        InputError
            On field ``"spacing"`` when the cell's diagonal exceeds R.
        """
        s = check_positive(spacing, "spacing")
        R = check_positive(R, "R")
        if s * math.sqrt(2.0) > R * (1.0 + _RANGE_SLACK):
            raise InputError(
                "spacing",
                f"{fmt(s)} m is too large for R = {fmt(R)} m: a triangle needs the cell's "
                f"diagonal {fmt(s * math.sqrt(2.0))} m within range",
            )
        return cls.from_generators([s, 0.0], [0.0, s], R, **kwargs)

    @classmethod
    def from_delta_upsilon(
        cls,
        triangles: ArrayLike,
        R: float,
        *,
        compactness: Compactness = "empty",
        require_complete: bool = True,
        field: str = "triangles",
    ) -> ScalableFormation:
        """A formation from a Delta-Upsilon table as in (3.26), validated against (3.6).

        F is the lattice spanned by the table's displacements.  The table is
        kept in the given order (entry ``j`` is ``delta_upsilon[j]``).

        Parameters
        ----------
        triangles
            ``(t, 3, 2)``: each entry three displacements ``[x, y]``.
        R
            Sensing range (m), ``> 0``.
        compactness
            Reading of (3.6) (d); see the module docstring.
        require_complete
            Enforce condition ii): every compact triangle of F within R is listed.
        field
            Name used in error messages; entry ``j`` is ``f"{field}[{j}]"``.

        Raises
        ------
        InputError
            Naming the entry and the condition: the shape or a non-finite number;
            (a) not closing; a displacement beyond R (``Delta_j Upsilon`` is a
            subset of Upsilon); (b)-(c) fewer than three distinct points other
            than a pair ``{v, -v, 0}``, or three collinear points; a duplicate
            entry; (d) compactness.  On ``field`` itself: no entries, no triangle,
            displacements that span no lattice, i) coverage, ii) completeness.
        """
        if compactness not in COMPACTNESS:
            raise InputError("compactness", f"must be one of {', '.join(COMPACTNESS)}")
        R = check_positive(R, "R")
        try:
            table = np.array(triangles, dtype=float)
        except (TypeError, ValueError):
            raise InputError(
                field, "must be a list of triangles [[x, y], [x, y], [x, y]]"
            ) from None
        if table.size == 0:
            raise InputError(field, "has no entries")
        if table.ndim != 3 or table.shape[1:] != (3, 2):
            raise InputError(field, f"must have shape (t, 3, 2), got {table.shape}")
        for j, tri in enumerate(table):
            if not np.all(np.isfinite(tri)):
                raise InputError(f"{field}[{j}]", "must be finite")
        eps = _TOL * max(R, float(np.max(np.abs(table))))
        is_pair = np.zeros(table.shape[0], dtype=bool)
        for j, tri in enumerate(table):
            name = f"{field}[{j}]"
            total = tri.sum(axis=0)
            if math.hypot(*total) > eps:
                raise InputError(
                    name,
                    f"breaks condition (a) of (3.6): the displacements sum to "
                    f"({fmt(total[0])}, {fmt(total[1])}), not 0 (the triangle does not close)",
                )
            lengths = np.hypot(tri[:, 0], tri[:, 1])
            zero = lengths <= eps
            if zero.sum() >= 2:
                raise InputError(
                    name,
                    "breaks conditions (b)-(c) of (3.6): it has a single point (two zero "
                    "displacements)",
                )
            is_pair[j] = bool(zero.any())  # (a) then makes it {v, -v, 0}
            far = np.flatnonzero(lengths > R * (1.0 + _RANGE_SLACK))
            if far.size:
                v = tri[far[0]]
                raise InputError(
                    name,
                    f"displacement {int(far[0])} ({fmt(v[0])}, {fmt(v[1])}) is "
                    f"{fmt(lengths[far[0]])} m long, beyond R = {fmt(R)} m "
                    "(Delta_j Upsilon must lie in Upsilon (3.5)-(3.6))",
                )
            if not is_pair[j] and is_collinear(_tri_points(tri)):
                raise InputError(
                    name, "breaks condition (c) of (3.6): its three points are collinear"
                )
        if is_pair.all():
            raise InputError(field, "holds only two-robot entries {v, -v, 0}: no triangle")
        basis = _lattice_of(table.reshape(-1, 2), field)
        inv = np.linalg.inv(basis)
        coords = np.rint(table @ inv).astype(np.int64)
        seen: dict[tuple[tuple[int, int], ...], int] = {}
        for j, (tri, cs) in enumerate(zip(table, coords, strict=True)):
            key = _tri_key(cs)
            if key in seen:
                raise InputError(f"{field}[{j}]", f"duplicates entry {seen[key]}")
            seen[key] = j
            if is_pair[j]:
                continue
            bad = _lattice_violation(basis, _tri_points(tri), compactness)
            if bad is not None:
                raise InputError(
                    f"{field}[{j}]",
                    f"breaks condition (d) of (3.6) (compactness {compactness!r}): the "
                    f"formation point ({fmt(bad[0])}, {fmt(bad[1])}), relative to the "
                    f"triangle's first point, lies "
                    + (
                        "in the closed triangle"
                        if compactness == "empty"
                        else "nearer than its longest side to all three vertices"
                    ),
                )
        up_coords, ups = _upsilon(basis, R)
        sides = {(int(c[0]), int(c[1])) for c in coords.reshape(-1, 2)}
        for c, v in zip(up_coords, ups, strict=True):
            if (int(c[0]), int(c[1])) not in sides:
                raise InputError(
                    field,
                    f"breaks condition i) of (3.6): the displacement ({fmt(v[0])}, "
                    f"{fmt(v[1])}) of F is within R = {fmt(R)} m but in no entry",
                )
        if require_complete:
            for key in _derive_triangles(basis, up_coords, compactness):
                if key not in seen:
                    vecs = np.array(key, dtype=float) @ basis
                    shown = ", ".join(f"({fmt(x)}, {fmt(y)})" for x, y in vecs)
                    raise InputError(
                        field,
                        f"breaks condition ii) of (3.6): the compact triangle {{{shown}}} "
                        "of F is missing",
                    )
        return cls._build(basis, R, table, is_pair, compactness)

    @classmethod
    def thesis_3_26(cls, *, compactness: Compactness = "empty") -> ScalableFormation:
        """The Section 3.6 formation: Delta-Upsilon (3.26) with R = 21 m.

        The numbers are read from ``thesis_ch3.json`` next to this module.
        Under ``compactness="spread"`` the table is refused (see the module
        docstring).
        """
        data = json.loads(
            resources.files("swarmshaper.formations").joinpath("thesis_ch3.json").read_text()
        )
        return cls.from_delta_upsilon(
            data["delta_upsilon_3_26"],
            float(data["sensing_range"]),
            compactness=compactness,
            field="delta_upsilon_3_26",
        )

    # -- queries ------------------------------------------------------------

    @property
    def cell_area(self) -> float:
        """Area of one lattice cell (m^2)."""
        return float(abs(_cross(self.generators[0], self.generators[1])))

    def group_candidates(self, size: int) -> np.ndarray:
        """The point sets a group of ``size`` robots may be mapped to.

        ``size = 3``: the triangles of Delta-Pi, ``(c, 3, 2)`` (for (3.18));
        ``size = 2``: Pi, ``(m, 2, 2)`` (for (3.23)).
        """
        if size == 3:
            return np.array(
                [p for p, pair in zip(self.delta_pi, self.is_pair, strict=True) if not pair]
            )
        if size == 2:
            return np.array(self.pi)
        raise InputError("size", f"must be 2 or 3, got {size!r}")

    def lattice_coords(self, points: ArrayLike) -> np.ndarray:
        """``(n, 2)`` real coordinates of points in the basis ``generators``."""
        return _points(points, "points") @ np.linalg.inv(self.generators)

    def nearest_sites(
        self, points: ArrayLike, translation: ArrayLike = (0.0, 0.0)
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The site of ``F + translation`` nearest each point (omniscient measure code).

        Parameters
        ----------
        points
            ``(n, 2)`` absolute positions.
        translation
            ``(2,)`` offset of the lattice.

        Returns
        -------
        sites : np.ndarray
            ``(n, 2)`` the nearest sites (translation included).
        coords : np.ndarray
            ``(n, 2)`` int, their lattice coordinates: ``sites = coords @ generators
            + translation``.
        distances : np.ndarray
            ``(n,)``.
        """
        pts = _points(points, "points")
        t = _vector(translation, "translation")
        return _nearest(self.generators, pts - t, t)

    def sites_in_box(
        self, lower: ArrayLike, upper: ArrayLike, translation: ArrayLike = (0.0, 0.0)
    ) -> tuple[np.ndarray, np.ndarray]:
        """The sites of ``F + translation`` in the closed box ``[lower, upper]``.

        Returns
        -------
        sites : np.ndarray
            ``(n, 2)``, ordered by lattice coordinates.
        coords : np.ndarray
            ``(n, 2)`` int, with ``sites = coords @ generators + translation``.
        """
        lo = _vector(lower, "lower")
        hi = _vector(upper, "upper")
        if np.any(hi < lo):
            raise InputError("upper", "must not be below lower")
        t = _vector(translation, "translation")
        centre = (lo + hi) / 2.0
        half = math.hypot(*(hi - lo)) / 2.0
        base = np.rint(self.lattice_coords([centre - t])[0]).astype(np.int64)
        reach = half + math.hypot(*(base @ self.generators + t - centre))
        if math.pi * reach * reach / self.cell_area > _MAX_BOX_SITES:
            raise InputError("upper", f"the box holds more than {_MAX_BOX_SITES} sites")
        coords, vecs = _vectors_within(self.generators, reach)
        coords = coords + base
        sites = vecs + base @ self.generators + t
        slack = _TOL * max(half, 1.0)
        keep = np.all((sites >= lo - slack) & (sites <= hi + slack), axis=1)
        coords, sites = coords[keep], sites[keep]
        order = np.lexsort((coords[:, 1], coords[:, 0]))
        return sites[order], coords[order]


def _vector(value: object, field: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(field, "must be a vector [x, y]") from None
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise InputError(field, "must be a finite vector [x, y]")
    return arr


def _nearest(
    basis: np.ndarray, rel: np.ndarray, t: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closest lattice vectors to the rows of ``rel`` (basis reduced)."""
    frac = rel @ np.linalg.inv(basis)
    base = np.floor(frac).astype(np.int64)
    # For a reduced basis the closest vector is a corner of the cell holding the point;
    # the 4 x 4 block of corners around it leaves room for round-off.
    offs = np.array(list(itertools.product(range(-1, 3), repeat=2)), dtype=np.int64)
    cand = base[:, None, :] + offs[None, :, :]
    diff = rel[:, None, :] - cand @ basis
    d2 = np.einsum("nkj,nkj->nk", diff, diff)
    best = np.argmin(d2, axis=1)
    coords = cand[np.arange(rel.shape[0]), best]
    dist = np.sqrt(d2[np.arange(rel.shape[0]), best])
    return coords @ basis + t, coords, dist


def fit_lattice(
    points: ArrayLike, formation: ScalableFormation, *, grid: int = 4, max_starts: int = 64
) -> tuple[np.ndarray, float, np.ndarray]:
    """The translation of F that best fits a set of points (omniscient measure code).

    The shape error of a scalable formation: the RMS distance from each robot to
    the nearest site of the best-fitting translate ``F + t``.  The objective
    ``f(t) = mean_k min_site |p_k - t - site|^2`` is periodic in ``t`` (one unit
    cell) and piecewise quadratic.  From several starts -- every point put
    exactly on a site (up to ``max_starts`` of them, evenly spread) and a
    ``grid x grid`` lattice of offsets in the unit cell -- it alternates
    "assign each point its nearest site" and "set t to the mean offset of the
    points from their sites" (each step lowers f) until the assignment stops
    changing, and keeps the best.  This works on absolute positions: it is for
    measuring, never for a robot.

    Parameters
    ----------
    points
        ``(n, 2)`` absolute positions, ``n >= 1``.
    formation
        The scalable formation.
    grid
        Offsets per cell side among the starts, ``>= 1``.
    max_starts
        Cap on the point-aligned starts, ``>= 1``.

    Returns
    -------
    translation : np.ndarray
        ``(2,)``, reduced into the unit cell ``{u a + v b : 0 <= u, v < 1}``.
    rms : float
        ``sqrt(mean_k |p_k - site_k|^2)`` (m).
    site_index : np.ndarray
        ``(n, 2)`` int lattice coordinates of each point's site:
        ``site_k = site_index[k] @ formation.generators + translation``.
    """
    if not isinstance(formation, ScalableFormation):
        raise InputError("formation", "must be a ScalableFormation")
    pts = _points(points, "points")
    if pts.shape[0] == 0:
        raise InputError("points", "must hold at least one point")
    for name, v in (("grid", grid), ("max_starts", max_starts)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise InputError(name, "must be an integer >= 1")
    basis = formation.generators
    n = pts.shape[0]
    picks = np.unique(np.linspace(0, n - 1, min(n, max_starts)).round().astype(int))
    cell = (np.array(list(itertools.product(range(grid), repeat=2))) + 0.5) / grid
    starts = np.vstack([pts[picks], cell @ basis])

    best_t, best_f = np.zeros(2), math.inf
    for t in starts:
        assigned = None
        for _ in range(100):
            _, coords, _ = _nearest(basis, pts - t, np.zeros(2))
            if assigned is not None and np.array_equal(coords, assigned):
                break
            assigned = coords
            t = np.mean(pts - coords @ basis, axis=0)  # optimal t for this assignment
        _, _, dist = _nearest(basis, pts - t, np.zeros(2))
        f = float(np.mean(dist**2))
        if f < best_f * (1.0 - 1e-12):  # the first of equal optima wins
            best_t, best_f = t, f
    shift = np.floor(best_t @ np.linalg.inv(basis) + 1e-12).astype(np.int64)
    t = best_t - shift @ basis
    _, coords, dist = _nearest(basis, pts - t, np.zeros(2))
    return t, float(math.sqrt(np.mean(dist**2))), coords
