"""Two-wheeled (differential-drive) disc robot, the discrete model (6.1).

State of a robot: pose ``[x, y, psi]`` (position in m, heading angle in rad,
counter-clockwise from the x axis) and wheel speeds ``[v_l, v_r]`` (m/s).  The
wheels sit on the rim of a disc of radius ``R``, so the wheel base is ``2 R``.
Wheel speeds change instantly at each sample and stay constant for one sampling
period ``tau`` (the thesis assumes little inertia and strong motors).

Reading of (6.1).  The thesis writes

* ``v_c = (v_l + v_r) / 2`` and arc radius ``r_c = R (v_l + v_r) / (v_l - v_r)``;
* deviation angle ``theta = v_c tau / r_c``, which simplifies to
  ``theta = tau (v_l - v_r) / (2 R)`` and stays finite when ``v_l + v_r = 0``;
* ``e_r(k+1) = e_r(k) M(theta)`` with the rotation matrix printed as
  ``[[cos, sin], [sin, cos]]``, which is not a rotation.  We read it as
  ``M = [[cos, -sin], [sin, cos]]`` (:func:`rotation_matrix`).  The thesis treats
  direction vectors as rows (it writes ``e_r(k) e(k)'`` and ``e(k) [[0, 1], [-1, 0]]``),
  so ``e_r(k) M(theta)`` turns the heading *clockwise* by ``theta``: a faster left
  wheel turns the robot right, as it must;
* ``x(k+1) = x(k) + 2 r_c sin(theta / 2) (e_r(k) + e_r(k+1)) / |e_r(k) + e_r(k+1)|``:
  the chord of the circular arc driven during the period, along the mean heading.
  ``2 r_c sin(theta / 2) = v_c tau sinc(theta / 2)``, which is used so that straight
  motion (``v_l = v_r``, infinite ``r_c``) needs no special case.

The same model serves Chapter 5 (:func:`step` is vectorised over robots).
"""

from __future__ import annotations

import numpy as np

__all__ = ["arc_radius", "deviation_angle", "heading_vectors", "rotation_matrix", "step"]


def rotation_matrix(theta: float) -> np.ndarray:
    """The corrected rotation matrix of (6.1), ``[[cos, -sin], [sin, cos]]``, ``(2, 2)``.

    Acting on a column vector it turns counter-clockwise by ``theta``; acting on a
    row vector from the right (the thesis's ``e_r(k) M``) it turns clockwise.
    """
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def heading_vectors(psi: np.ndarray) -> np.ndarray:
    """Unit heading vectors ``e_r`` ``(n, 2)`` of heading angles ``psi`` ``(n,)``."""
    psi = np.asarray(psi, dtype=float)
    return np.stack([np.cos(psi), np.sin(psi)], axis=-1)


def deviation_angle(wheels: np.ndarray, radius: float, tau: float) -> np.ndarray:
    """(6.1) ``theta = v_c tau / r_c = tau (v_l - v_r) / (2 R)`` for ``wheels`` ``(n, 2)``.

    Positive ``theta`` is a clockwise turn.
    """
    wheels = np.asarray(wheels, dtype=float)
    return tau * (wheels[..., 0] - wheels[..., 1]) / (2.0 * radius)


def arc_radius(wheels: np.ndarray, radius: float) -> np.ndarray:
    """(6.1) ``r_c = R (v_l + v_r) / (v_l - v_r)`` (``inf`` when driving straight)."""
    wheels = np.asarray(wheels, dtype=float)
    vl, vr = wheels[..., 0], wheels[..., 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(vl == vr, np.inf, radius * (vl + vr) / (vl - vr))


def step(pose: np.ndarray, wheels: np.ndarray, radius: float, tau: float) -> np.ndarray:
    """One sampling period of (6.1).

    Parameters
    ----------
    pose
        ``(n, 3)`` or ``(3,)`` poses ``[x, y, psi]``.
    wheels
        ``(n, 2)`` or ``(2,)`` wheel speeds ``[v_l, v_r]`` held during the period.
    radius
        Robot radius ``R`` (half the wheel base), m.
    tau
        Sampling period, s.

    Returns
    -------
    np.ndarray
        New poses, same shape as ``pose``; headings are wrapped to ``(-pi, pi]``.
    """
    pose = np.asarray(pose, dtype=float)
    wheels = np.asarray(wheels, dtype=float)
    vc = 0.5 * (wheels[..., 0] + wheels[..., 1])
    theta = deviation_angle(wheels, radius, tau)
    psi = pose[..., 2]
    mid = psi - 0.5 * theta  # direction of e_r(k) + e_r(k+1)
    chord = vc * tau * np.sinc(theta / (2.0 * np.pi))  # 2 r_c sin(theta / 2)
    out = np.empty_like(pose)
    out[..., 0] = pose[..., 0] + chord * np.cos(mid)
    out[..., 1] = pose[..., 1] + chord * np.sin(mid)
    out[..., 2] = np.angle(np.exp(1j * (psi - theta)))
    return out
