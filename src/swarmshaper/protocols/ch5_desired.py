"""Desired positions of Chapter 5 (5.1)-(5.3): cornering leaders in a regular polygon.

A follower x_i looks at the other followers from a centre (the leader
centroid z-bar for (5.2), each leader z_j for (5.3)), finds its left and right
neighbours by view angle (5.1), and wants to stand on the bisector of their
view directions at the corner range R from the centre.  When every follower
stands on the bisector of its neighbours the angular gaps are all equal: the
followers form a regular polygon around the centre.

Readings (docs/ch5.md):

* (5.1) prints ``x_l = argmin W`` and ``x_r = argmax W`` over the signed view
  angles ``W = s y``.  Taken literally these are the followers furthest round
  on each side (nearly opposite x_i), whose bisector is not a fixed point of a
  regular polygon.  We read them as the *nearest* follower in view angle on
  each side, the "left and right neighbouring followers" of the text.
* (5.2) bisects the two unit view directions.  When the angular gap that
  contains x_i exceeds pi (a follower with one neighbour, or a gap wider than
  a half turn) the sum of the unit vectors points into the other gap, away
  from x_i.  We take the bisector of the gap that contains x_i; where the gap
  is below pi this is (5.2) exactly.  A follower that senses no other follower
  keeps its own view direction (its desired point is at range R on its ray).
* Angles are measured counter-clockwise; "left" is counter-clockwise seen
  from the centre.  The matrix A of Section 5.2 (pointing to the right) is
  the clockwise quarter turn :func:`right_of`.

Everything here is a pure function of displacements, so a robot evaluates it
in its own frame (itself at the origin) and a measure in the arena frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

__all__ = [
    "CornerFormation",
    "DESIRED_FORMS",
    "desired_about",
    "desired_point",
    "desired_point_printed",
    "right_of",
    "view_angle_error",
]

#: the two named forms of the desired position: (5.2) and (5.3)
DESIRED_FORMS = ("centroid", "per-leader")

_TWO_PI = 2.0 * np.pi


@dataclass(frozen=True)
class CornerFormation:
    """The objective of Chapter 5, which every follower stores.

    Attributes
    ----------
    corner_range
        R of Section 5.2 (m): the distance from the centre to a follower's
        desired position.
    form
        ``"centroid"`` for (5.2) or ``"per-leader"`` for (5.3).
    tolerance
        A follower has reached kappa within this distance (m); None: its body
        radius (Section 5.7).
    angle_tolerance
        Largest view-angle error (rad) of a converged formation; None:
        ``4 asin(tolerance / corner_range)``, the error of a follower whose
        two neighbours are each displaced by the tolerance along the circle
        in opposite senses.
    """

    corner_range: float
    form: Literal["centroid", "per-leader"] = "centroid"
    tolerance: float | None = None
    angle_tolerance: float | None = None

    def tolerances(self, radius: float) -> tuple[float, float]:
        """``(distance, angle)`` tolerances for robots of body radius ``radius``."""
        tol = float(radius) if self.tolerance is None else float(self.tolerance)
        if self.angle_tolerance is not None:
            return tol, float(self.angle_tolerance)
        return tol, 4.0 * float(np.arcsin(min(1.0, tol / self.corner_range)))


def right_of(v: np.ndarray) -> np.ndarray:
    """``A v`` of Section 5.2: ``v`` turned a quarter turn clockwise (to its right)."""
    v = np.asarray(v, dtype=float)
    return np.stack([v[..., 1], -v[..., 0]], axis=-1)


def _gaps(own: np.ndarray, others: np.ndarray) -> tuple[float, float, float]:
    """Own view angle and the counter-clockwise (left) and clockwise (right)
    view angles to the nearest other follower on each side, seen from the
    centre (both ``pi`` when there is none, ``2 pi`` minus the other when there
    is one)."""
    r0 = float(np.hypot(own[0], own[1]))
    theta0 = float(np.arctan2(own[1], own[0])) if r0 > 0.0 else 0.0
    if others.shape[0] == 0:
        return theta0, np.pi, np.pi
    rk = np.hypot(others[:, 0], others[:, 1])
    ok = rk > 0.0
    ang = np.mod(np.arctan2(others[ok, 1], others[ok, 0]) - theta0, _TWO_PI)
    ang = ang[(ang > 0.0) & (ang < _TWO_PI)]  # a follower on x_i's own ray has no side
    if ang.size == 0:
        return theta0, np.pi, np.pi
    return theta0, float(ang.min()), float(_TWO_PI - ang.max())


def desired_about(own: np.ndarray, others: np.ndarray, corner_range: float) -> np.ndarray:
    """(5.1)-(5.2) about one centre, relative to that centre.

    Parameters
    ----------
    own
        ``(2,)`` ``x_i - c``: the follower seen from the centre c.
    others
        ``(k, 2)`` ``x_k - c`` of the other followers it senses.
    corner_range
        R (m).

    Returns
    -------
    np.ndarray
        ``(2,)`` ``kappa - c``: on the bisector of the angular gap between the
        left and right neighbours that contains x_i, at distance R.
    """
    own = np.asarray(own, dtype=float)
    others = np.asarray(others, dtype=float).reshape(-1, 2)
    theta0, a_left, a_right = _gaps(own, others)
    phi = theta0 + 0.5 * (a_left - a_right)
    return corner_range * np.array([np.cos(phi), np.sin(phi)])


def view_angle_error(own: np.ndarray, others: np.ndarray) -> float:
    """The view-angle error of Section 5.7: ``|angle(x_i c x_r) - angle(x_i c x_l)|``.

    The difference between the follower's view angles to its right and left
    neighbours, seen from the centre c; zero exactly when it stands on the
    bisector (the printed ``angle(kappa z x_3) - angle(kappa z x_1)`` is zero by
    construction of kappa, so we read x_i for kappa, docs/ch5.md).  ``own`` and
    ``others`` are relative to the centre as in :func:`desired_about`.
    """
    own = np.asarray(own, dtype=float)
    others = np.asarray(others, dtype=float).reshape(-1, 2)
    _, a_left, a_right = _gaps(own, others)
    return abs(a_left - a_right)


def desired_point(
    leaders: np.ndarray,
    neighbours: np.ndarray,
    corner_range: float,
    form: Literal["centroid", "per-leader"] = "centroid",
) -> np.ndarray:
    """A follower's desired position kappa, as a displacement from itself.

    Parameters
    ----------
    leaders
        ``(M, 2)`` sensed displacements ``z_j - x_i`` to the leaders (M >= 1).
    neighbours
        ``(k, 2)`` sensed displacements ``x_k - x_i`` to the neighbouring
        followers.
    corner_range
        R (m).
    form
        ``"centroid"``: (5.2) about the leader centroid z-bar; ``"per-leader"``:
        (5.3), the mean over leaders of (5.2) about each leader.

    Returns
    -------
    np.ndarray
        ``(2,)`` ``kappa - x_i``.
    """
    z = np.asarray(leaders, dtype=float).reshape(-1, 2)
    nb = np.asarray(neighbours, dtype=float).reshape(-1, 2)
    if z.shape[0] == 0:
        raise ValueError("a desired position needs at least one leader")
    if form == "centroid":
        c = z.mean(axis=0)  # z-bar of (5.2)
        return c + desired_about(-c, nb - c, corner_range)
    if form == "per-leader":
        # (5.3): kappa = (1/M) sum_j kappa_{z_j}
        acc = np.zeros(2)
        for zj in z:
            acc += zj + desired_about(-zj, nb - zj, corner_range)
        return acc / z.shape[0]
    raise ValueError(f"form must be one of {DESIRED_FORMS}")


def desired_point_printed(
    own: np.ndarray, left: np.ndarray, right: np.ndarray, centre: np.ndarray, corner_range: float
) -> np.ndarray:
    """(5.2) exactly as printed, for given left and right neighbours (tests).

    ``kappa = c + R (u_l + u_r) / |u_l + u_r|`` with ``u`` the unit directions
    from the centre c to the neighbours; ``own`` is unused by the formula and
    kept for the signature.
    """
    c = np.asarray(centre, dtype=float)
    ul = (np.asarray(left, float) - c) / np.linalg.norm(np.asarray(left, float) - c)
    ur = (np.asarray(right, float) - c) / np.linalg.norm(np.asarray(right, float) - c)
    s = ul + ur
    return c + corner_range * s / np.linalg.norm(s)
