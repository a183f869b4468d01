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

Section 5.3 describes the same robot in words: wheel speeds changed
incrementally, ``v(k + 1) = v(k) + f(k)``, held for one sampling period, the
robot driving an arc.  The plug-in :class:`TwoWheeled` runs (6.1) with that
reading: the brain's command is the next wheel speeds (a brain that thinks in
increments adds ``f(k)`` to the wheel speeds it feels), and the options add
what Section 5.3 and a real motor add to (6.1): an increment limit, a speed
limit, a static-friction dead zone and a command delay.  With every option at
its default the plug-in is exactly (6.1).
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from swarmshaper.engine.dynamics import DYNAMICS, Dynamics
from swarmshaper.options import Finite, NonNegative, Positive, StrictModel

__all__ = [
    "TwoWheeled",
    "arc_radius",
    "deviation_angle",
    "heading_vectors",
    "rotation_matrix",
    "step",
]

#: longest command delay accepted (steps); each step of delay is two state columns
MAX_DELAY_STEPS = 1000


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


class TwoWheeledOptions(StrictModel):
    wheel_base: Positive = 6.0
    max_wheel_speed: Positive | None = None
    max_wheel_change: Positive | None = None
    dead_zone: NonNegative = 0.0
    delay_steps: int = Field(0, ge=0, le=MAX_DELAY_STEPS)
    initial_heading: Finite = 0.0
    motor_failure: float = Field(0.0, ge=0, lt=1)


@DYNAMICS.register("two-wheeled")
class TwoWheeled(Dynamics):
    """Differential drive (6.1): state ``[x, y, heading, v_l, v_r]`` (+ queued commands).

    The command is the wheel speeds ``[v_l, v_r]`` (m/s) wanted for the next
    period.  Each step, in order:

    1. **delay**: the command joins a queue and the one sent ``delay_steps``
       steps ago comes out (the queue is kept in the state, after column 4,
       so robots that join or leave carry their own);
    2. **increment limit** (``max_wheel_change``): each wheel moves at most
       this much (m/s) from its current speed, Section 5.3's ``|f(k)|``;
    3. **speed limit** (``max_wheel_speed``): if a wheel exceeds it, both are
       scaled by the same factor, so the arc's curvature is kept;
    4. **dead zone** (``dead_zone``, static friction): a wheel commanded below
       this speed (m/s) in magnitude does not turn;
    5. **motor failure** (``motor_failure``, Chapter 5's "occasional motor
       failure"): each wheel's motor independently fails to turn for the
       period with this probability (drawn from the plant's stream); the
       robot feels the wheel at rest;
    6. (6.1) with the resulting speeds held for the period.

    ``wheel_base`` is ``2 R`` of (6.1) (m); ``initial_heading`` (rad) is the
    heading robots start and join with.
    """

    name = "two-wheeled"
    Options = TwoWheeledOptions
    command = "wheels"

    def __init__(self, options: StrictModel | None = None) -> None:
        super().__init__(options)
        self.delay = int(self.options.delay_steps)
        self.state_dim = 5 + 2 * self.delay  # type: ignore[misc]

    @property
    def half_base(self) -> float:
        """R of (6.1), half the wheel base (m)."""
        return 0.5 * float(self.options.wheel_base)

    def initial_state(self, positions, headings):
        p = np.array(positions, dtype=float).reshape(-1, 2)
        s = np.zeros((p.shape[0], self.state_dim))
        s[:, :2] = p
        s[:, 2] = self.options.initial_heading if headings is None else headings
        return s

    def heading(self, state):
        return state[:, 2]

    def wheels(self, state):
        return state[:, 3:5]

    def at_rest(self, state: np.ndarray) -> np.ndarray:
        """The same poses with the wheels (and any queued commands) at zero."""
        out = np.array(state, dtype=float, copy=True)
        out[:, 3:] = 0.0
        return out

    def applied_wheels(self, state: np.ndarray, command: np.ndarray) -> np.ndarray:
        """Steps 1-4: the ``(n, 2)`` wheel speeds the motors run this period."""
        o = self.options
        target = np.asarray(command, dtype=float)
        if self.delay:
            queue = state[:, 5:].reshape(-1, self.delay, 2)
            target = queue[:, 0].copy()
        current = state[:, 3:5]
        if o.max_wheel_change is not None:
            target = np.clip(target, current - o.max_wheel_change, current + o.max_wheel_change)
        if o.max_wheel_speed is not None:
            peak = np.abs(target).max(axis=1)
            over = peak > o.max_wheel_speed
            if over.any():
                target = target.copy()
                target[over] *= (o.max_wheel_speed / peak[over])[:, None]
        if o.dead_zone > 0.0:
            target = np.where(np.abs(target) < o.dead_zone, 0.0, target)
        return target

    def step(self, state, command, dt, rng):
        wheels = self.applied_wheels(state, command)
        p = self.options.motor_failure
        if p > 0.0:
            wheels = np.where(rng.random(wheels.shape) < p, 0.0, wheels)
        out = np.empty_like(state)
        out[:, :3] = step(state[:, :3], wheels, self.half_base, dt)  # (6.1)
        out[:, 3:5] = wheels
        if self.delay:
            queue = state[:, 5:].reshape(-1, self.delay, 2)
            out[:, 5:] = np.concatenate([queue[:, 1:], command[:, None, :]], axis=1).reshape(
                state.shape[0], -1
            )
        return out
