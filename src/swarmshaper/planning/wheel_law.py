"""The wheel-speed law (6.2) and its parameters (Section 6.5).

Reading of (6.2).  With ``e(k)`` the unit vector from the robot to the current
target ``Q_1(k)`` and ``e_r(k)`` the heading (rows, as in the thesis):

* ``omega(k) = [e_r(k-1), 0] x [e_r(k), 0]``: the measured rotation during the
  last period (its z component, ``sin`` of the turn, counter-clockwise positive);
* ``omega_d(k) = omega_0 sign(e_r . e) [e_r, 0] x [e, 0]``: the desired rotation,
  ``omega_0 sin`` of the heading error, flipped when the target is behind so that
  the robot then turns its back towards the target and reverses;
* ``phi(k) = [e, 0] x [e J, 0]`` with ``J = [[0, 1], [-1, 0]]`` is always the unit
  z vector, so ``phi (omega_d - omega)'`` is the z component of ``omega_d - omega``;
* ``epsilon(k) = 1`` while ``|v_l + v_r| < v_up``, else 0.

The printed update is garbled (unbalanced parentheses, ``sigma_r^2`` printed for
both terms of ``v_r``).  We read it as two separate bang-bang terms added to the
wheel speeds, a rotation term that moves the wheels apart and a speed term that
moves them together:

``v_l(k+1) = v_l(k) - s_rot sign(omega_d - omega) + s_speed epsilon sign(e_r . e)``

``v_r(k+1) = v_r(k) + s_rot sign(omega_d - omega) + s_speed epsilon sign(e_r . e)``

Which sigma is which?  The prose calls ``sigma^1`` the "minimal shift change"
and ``sigma^2`` the "minimal rotation change", while the garbled formula prints
``sigma^1`` in front of the rotation term.  The default
``sigma_reading="prose"`` follows the prose (``s_speed = sigma^1 = 0.5``,
``s_rot = sigma^2 = 1``); ``"printed"`` follows the symbol positions
(``s_rot = sigma^1``, ``s_speed = sigma^2``).  With the prose reading the robot
reached the goal on every random test path we tried and stayed within a few
centimetres of the path; with the printed reading (coarser speed steps, slower
turning) it sometimes circles a goal it approaches too fast.  Hence the default.

Speed gate.  Read literally, ``epsilon = 0`` at ``|v_l + v_r| >= v_up`` also
blocks *braking*: a robot that passes its target at full speed keeps going and
turns its back to the target, driving away for ever.  With ``brake=True`` (the
default) the speed term is gated only when it would raise ``|v_l + v_r|``
further; ``brake=False`` is the literal reading.
A sign of zero is zero, so the speed holds when the target is exactly abeam.

The robot that runs the law is :class:`~swarmshaper.planning.follower.PathFollower`;
:func:`~swarmshaper.planning.follow.follow_path` runs it along a planned path.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from swarmshaper.errors import InputError
from swarmshaper.options import StrictModel

__all__ = ["FollowGains", "FollowParams", "wheel_law"]


class FollowGains(StrictModel):
    """The wheel-law (6.2) keys shared by ``plan``'s ``[follow]`` table and the
    ``ch6-path-follower`` protocol's options (defaults: Section 6.5's values;
    :class:`FollowParams` validates the values)."""

    omega_0: float = 0.1
    v_up: float = 20.0
    sigma_l_1: float = 0.5
    sigma_r_1: float = 0.5
    sigma_l_2: float = 1.0
    sigma_r_2: float = 1.0
    sigma_reading: Literal["prose", "printed"] = "prose"
    brake: bool = True
    lookahead: float = 1.0
    goal_tolerance: float = 0.5


@dataclass(frozen=True)
class FollowParams:
    """Parameters of (6.1)-(6.2); defaults are the thesis's values (Section 6.5).

    Attributes
    ----------
    radius
        Robot radius ``R`` (m), half the wheel base.
    tau
        Sampling period (s).
    omega_0
        Desired rotation gain ``omega_0`` (per period).
    v_up
        Bound on ``|v_l + v_r|`` (m/s) above which the speed is not increased.
    sigma_l_1, sigma_r_1
        ``sigma^1`` wheel-speed steps (m/s per period): the speed ("shift") term
        under the default prose reading, the rotation term under the printed one.
    sigma_l_2, sigma_r_2
        ``sigma^2`` wheel-speed steps (m/s per period): the rotation term under the
        prose reading, the speed term under the printed one.
    sigma_reading
        ``"prose"`` (default) or ``"printed"``: which sigma multiplies which term
        (see the module docstring).
    brake
        Let the speed term brake above ``v_up`` (see the module docstring).
    lookahead
        Arc-length distance (m) from the robot's projection on the path to the
        target point ``Q_1``.
    goal_tolerance
        Distance (m) to the goal counted as reached.
    max_time
        Time limit (s); ``None`` gives ``20 + 5 L / (v_up / 2)`` for path length ``L``.
    """

    radius: float = 3.0
    tau: float = 0.01
    omega_0: float = 0.1
    v_up: float = 20.0
    sigma_l_1: float = 0.5
    sigma_r_1: float = 0.5
    sigma_l_2: float = 1.0
    sigma_r_2: float = 1.0
    sigma_reading: str = "prose"
    brake: bool = True
    lookahead: float = 1.0
    goal_tolerance: float = 0.5
    max_time: float | None = None

    def __post_init__(self) -> None:
        # every number finite (TOML allows inf and nan); steps and gains not negative
        positive = ("radius", "tau", "v_up", "lookahead", "goal_tolerance")
        gains = ("omega_0", "sigma_l_1", "sigma_r_1", "sigma_l_2", "sigma_r_2")
        for name in positive + gains + (() if self.max_time is None else ("max_time",)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise InputError(f"follow.{name}", "must be a number")
            if not np.isfinite(v):
                raise InputError(f"follow.{name}", "must be finite")
            if name in gains and v < 0:
                raise InputError(f"follow.{name}", "must be >= 0")
            if name not in gains and v <= 0:
                raise InputError(f"follow.{name}", "must be positive")
        if self.sigma_reading not in ("prose", "printed"):
            raise InputError("follow.sigma_reading", "must be 'prose' or 'printed'")
        if not isinstance(self.brake, (bool, np.bool_)):
            raise InputError("follow.brake", "must be true or false")
        if self.max_time is not None:
            self.check_steps(self.max_time, "follow.max_time")

    def check_steps(self, max_time: float, field: str, *, default: bool = False) -> None:
        """Refuse a time limit of more than :data:`~swarmshaper.limits.MAX_FOLLOW_STEPS` periods.

        ``default``: ``max_time`` is the default for the path, not the user's.
        """
        from swarmshaper.limits import MAX_FOLLOW_STEPS

        steps = float(np.ceil(max_time / self.tau))
        what = "the default time limit for this path, " if default else "a time limit of "
        MAX_FOLLOW_STEPS.check(
            int(min(steps, 2**62)),
            field,
            f"{what}{max_time:g} s at tau = {self.tau:g} s, is {steps:.0f} steps",
        )

    def gains(self) -> tuple[float, float, float, float]:
        """``(rot_l, rot_r, speed_l, speed_r)`` steps under :attr:`sigma_reading`."""
        if self.sigma_reading == "printed":
            return self.sigma_l_1, self.sigma_r_1, self.sigma_l_2, self.sigma_r_2
        return self.sigma_l_2, self.sigma_r_2, self.sigma_l_1, self.sigma_r_1


def wheel_law(
    wheels: np.ndarray,
    e_r_prev: np.ndarray,
    e_r: np.ndarray,
    e: np.ndarray,
    params: FollowParams,
) -> np.ndarray:
    """(6.2) next wheel speeds ``[v_l, v_r]`` from the current ones.

    Parameters
    ----------
    wheels
        ``(2,)`` current ``[v_l, v_r]``.
    e_r_prev, e_r
        ``(2,)`` headings at ``k - 1`` and ``k``.
    e
        ``(2,)`` unit vector towards ``Q_1(k)``.
    params
        Gains.
    """
    omega = e_r_prev[0] * e_r[1] - e_r_prev[1] * e_r[0]  # (6.2) z of e_r(k-1) x e_r(k)
    ahead = np.sign(e_r @ e)  # sign(e_r(k) e(k)')
    omega_d = params.omega_0 * ahead * (e_r[0] * e[1] - e_r[1] * e[0])  # (6.2) desired
    rot = np.sign(omega_d - omega)  # phi (omega_d - omega)' with phi = z
    total = wheels[0] + wheels[1]
    eps = 1.0 if abs(total) < params.v_up else 0.0  # (6.2) epsilon(k)
    if params.brake and ahead * total < 0:
        eps = 1.0  # braking is always allowed
    rot_l, rot_r, sp_l, sp_r = params.gains()
    vl = wheels[0] - rot_l * rot + sp_l * eps * ahead  # (6.2) left wheel
    vr = wheels[1] + rot_r * rot + sp_r * eps * ahead  # (6.2) right wheel
    return np.array([vl, vr])
