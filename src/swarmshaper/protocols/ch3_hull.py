"""Convex hulls for the exclusiveness tests of Protocol 3.5.1 (Chapter 3).

Definition 3.5.1 calls a group exclusive when no other point lies in its
closed convex hull.  :func:`lattice_hull_count` counts the lattice points of
the hull of lattice points exactly (Pick's theorem), for exclusiveness in F;
:func:`hull_holds_any` tests sensed (float) points, for exclusiveness in a
reference m_j^i.  Both serve :class:`~swarmshaper.protocols.ch3_mapper.ScalableMapper`.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["hull_holds_any", "lattice_hull_count"]


def _hull_int(points: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """Convex hull of integer points (monotone chain, counter-clockwise, no collinear)."""
    pts = sorted(set(points))
    if len(pts) <= 2:
        return pts

    def cross(o, a, b) -> int:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[int, int]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[tuple[int, int]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return lower[:-1] + upper[:-1]


def lattice_hull_count(coords: np.ndarray) -> int:
    """Number of lattice points in the closed convex hull of integer points.

    Pick's theorem: a lattice polygon of area A with B lattice points on its
    boundary holds ``A + B / 2 + 1`` lattice points (inside or on it); a
    segment holds ``gcd(dx, dy) + 1``.  Exact integer arithmetic.

    Parameters
    ----------
    coords
        ``(p, 2)`` integer lattice coordinates, ``p >= 1``.
    """
    hull = _hull_int([(int(a), int(b)) for a, b in coords])
    if len(hull) == 1:
        return 1
    if len(hull) == 2:
        (x0, y0), (x1, y1) = hull
        return math.gcd(abs(x1 - x0), abs(y1 - y0)) + 1
    area2 = 0
    boundary = 0
    for (x0, y0), (x1, y1) in zip(hull, hull[1:] + hull[:1], strict=True):
        area2 += x0 * y1 - x1 * y0
        boundary += math.gcd(abs(x1 - x0), abs(y1 - y0))
    return (abs(area2) + boundary) // 2 + 1


def _hull_float(points: np.ndarray) -> np.ndarray:
    """Convex hull vertices (counter-clockwise) of a small float point set."""
    order = np.lexsort((points[:, 1], points[:, 0]))
    pts = points[order].tolist()
    if len(pts) <= 2:
        return np.array(pts).reshape(-1, 2)

    def cross(o, a, b) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[list[float]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0.0:
            lower.pop()
        lower.append(p)
    upper: list[list[float]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0.0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1]).reshape(-1, 2)


def hull_holds_any(group: np.ndarray, others: np.ndarray, eps: float) -> bool:
    """Whether a point of ``others`` lies in the closed convex hull of ``group``.

    The negation of Definition 3.5.1 under the ``"closed"`` reading
    (:func:`~swarmshaper.formations.scalable.is_exclusive`): a point within
    ``eps`` of the hull counts as in it.
    """
    if others.shape[0] == 0:
        return False
    hull = _hull_float(group)
    if hull.shape[0] >= 3:
        edge = np.roll(hull, -1, axis=0) - hull
        length = np.hypot(edge[:, 0], edge[:, 1])
        rel = others[None, :, :] - hull[:, None, :]
        signed = (edge[:, None, 0] * rel[..., 1] - edge[:, None, 1] * rel[..., 0]) / length[:, None]
        return bool(np.any(np.all(signed >= -eps, axis=0)))
    a = hull[0]
    b = hull[-1]
    ab = b - a
    span = math.hypot(*ab)
    if span <= eps:
        return bool(np.any(np.hypot(*(others - a).T) <= eps))
    t = (others - a) @ ab / span
    height = np.abs(ab[0] * (others[:, 1] - a[1]) - ab[1] * (others[:, 0] - a[0])) / span
    return bool(np.any((height <= eps) & (t >= -eps) & (t <= span + eps)))
