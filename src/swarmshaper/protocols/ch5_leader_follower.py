"""Chapter 5's follower: two-wheeled robots cornering a group of leaders.

``ch5-leader-follower`` is the brain of every follower.  From its own view
only (the displacements to the neighbouring followers it senses, the
``leaders`` sensor, its own heading and wheel speeds) a follower

1. finds its desired position kappa by (5.1)-(5.3)
   (:func:`~swarmshaper.protocols.ch5_desired.desired_point`);
2. finds the desired arc of Section 5.4: the circle tangent to its direction
   of motion that passes through kappa, of radius (5.4)
   ``r_d = |AA'| / (2 sqrt(1 - (e^T AA' / |AA'|)^2))``;
3. changes its wheel speeds incrementally, ``v(k + 1) = v(k) + f(k)``
   (Section 5.3), with ``f = f_c + f_b``: the centre-speed control (5.7)
   ``f_c`` (the same on both wheels) and the wheel-balance correction
   ``f_b`` (opposite on the two wheels) of Section 5.5.

The brain reports each follower's kappa (as a displacement from itself) under
``goal``, which the ``heading-cones`` safety stage reads for its escape
direction gamma* (Section 5.5's collision avoidance and the mode switch
iv)-vii), :mod:`swarmshaper.engine.safety.heading_cones`).  Leaders run
:class:`StationaryLeader` (the leaders of Section 5.7 stand still).

Readings of (5.7) and of the balance correction (docs/ch5.md): as printed,
(5.7) has no speed at which a robot stops at kappa (its fixed point is radii
growing by ``1/sigma`` per period) and its sign term drives away from kappa
with the usual wheel convention.  We keep its parts (gains ``alpha``, the
constant ``sigma < 1``, a sign that drives forward when kappa is ahead and
backward when it is behind, Figures 5.6-5.7) and read ``sigma`` as the
fraction of the remaining arc to kappa left after one period at the desired
speed: the desired centre speed is ``(1 - sigma) L / tau`` (L the arc
length to kappa), capped at ``max_speed``, and ``f_c = alpha (v_d - v)``.  The
balance correction moves the wheel-speed difference toward that of the
desired arc, ``f_b = +-epsilon (Delta_d - Delta) / 2``; its sign is the
printed ``sign((kappa - x)^T A e) sign((kappa - x)^T e)`` for a robot at rest.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from pydantic import Field

from swarmshaper.engine.brain import Brain, BrainContext, Decision, Workspace
from swarmshaper.engine.localview import LocalView, ViewBatch
from swarmshaper.engine.world import role_code
from swarmshaper.options import NonNegative, Positive, StrictModel
from swarmshaper.protocols.base import PROTOCOLS, ROLE_BRAINS
from swarmshaper.protocols.ch5_desired import CornerFormation, desired_point, right_of

__all__ = ["Ch5Options", "FollowerMemory", "LeaderFollower", "StationaryLeader", "wheel_command"]


class Ch5Options(StrictModel):
    """Gains of the Chapter 5 follower (``[protocol_options]``).

    Attributes
    ----------
    alpha
        Centre-speed gain of (5.7) (``alpha_l = alpha_r``), in (0, 1]: the
        fraction of the centre-speed error removed per period.
    epsilon
        Wheel-balance gain, in (0, 1]: the fraction of the wheel-speed
        difference error removed per period.
    sigma
        The constant ``sigma < 1`` of (5.7): the fraction of the remaining arc
        to kappa left after one period at the desired speed.
    max_speed
        Largest desired wheel speed (m/s).
    stop_distance
        A follower this close to kappa (m) brakes to rest (Section 5.7.2: the
        followers stop near their desired positions).
    update
        ``"synchronous"``: every follower changes its wheel speeds at every
        step; ``"one-at-a-time"``: Section 5.6's unsynchronised control, one
        follower (drawn at random from the run's stream each step) changes
        them and the others hold theirs.  The safety stages act on every
        follower at every step either way.
    """

    alpha: float = Field(0.5, gt=0, le=1)
    epsilon: float = Field(0.5, gt=0, le=1)
    sigma: float = Field(0.9, gt=0, lt=1)
    max_speed: Positive = 1.0
    stop_distance: NonNegative = 0.02
    update: Literal["synchronous", "one-at-a-time"] = "synchronous"


def wheel_command(
    kappa: np.ndarray,
    heading: float,
    wheels: np.ndarray,
    *,
    wheel_base: float,
    tau: float,
    options: Ch5Options,
) -> np.ndarray:
    """One follower's next wheel speeds ``v(k + 1) = v(k) + f_c(k) + f_b(k)``.

    Parameters
    ----------
    kappa
        ``(2,)`` the desired position as a displacement from the robot.
    heading
        Own heading (rad, counter-clockwise from the x axis of its frame).
    wheels
        ``(2,)`` own wheel speeds ``[v_l, v_r]`` (m/s).
    wheel_base
        Distance between the wheels (m), ``2 R`` of Section 5.3.
    tau
        Sampling period (s).
    options
        The gains.

    Returns
    -------
    np.ndarray
        ``(2,)`` the wheel speeds for the next period.
    """
    o = options
    vl, vr = float(wheels[0]), float(wheels[1])
    vc, diff = 0.5 * (vl + vr), vl - vr
    c = float(np.hypot(kappa[0], kappa[1]))
    if c <= o.stop_distance:
        v_d, diff_d = 0.0, 0.0
    else:
        u = np.asarray(kappa, dtype=float) / c
        e = np.array([np.cos(heading), np.sin(heading)])
        cos_phi = float(e @ u)
        ahead = 1.0 if cos_phi >= 0.0 else -1.0  # forward or backward (Figures 5.6-5.7)
        phi = float(np.arccos(min(1.0, abs(cos_phi))))  # angle between motion and chord
        sin_phi = float(np.sin(phi))
        # (5.4): r_d = c / (2 sin phi); the arc to kappa subtends 2 phi
        arc = c * phi / sin_phi if sin_phi > 1e-12 else c
        side = 1.0 if float(u @ right_of(e)) >= 0.0 else -1.0  # kappa to the right: clockwise
        curvature = side * 2.0 * sin_phi / c  # 1 / r_d, signed (clockwise positive)
        v_d = ahead * min(o.max_speed, (1.0 - o.sigma) * arc / tau)
        # (5.5): on the arc, v_l - v_r = 2R v / r_d (the wheels' radii r_d +- R)
        diff_d = wheel_base * v_d * curvature
        peak = abs(v_d) + 0.5 * abs(diff_d)
        if peak > o.max_speed:  # keep the arc, slow down
            v_d *= o.max_speed / peak
            diff_d *= o.max_speed / peak
    f_c = o.alpha * (v_d - vc)  # centre-speed control (5.7)
    f_b = 0.5 * o.epsilon * (diff_d - diff)  # wheel-balance correction
    return np.array([vl + f_c + f_b, vr + f_c - f_b])


@dataclass
class FollowerMemory:
    """A follower's own memory: whether it acts this step (``one-at-a-time``)."""

    act: bool = False


@PROTOCOLS.register("ch5-leader-follower")
class LeaderFollower(Brain):
    """Section 5.5's follower on the two-wheeled model (see the module docstring)."""

    name = "ch5-leader-follower"
    Options = Ch5Options
    command = "wheels"
    objective = "corners"
    sensors = ("leaders",)

    def __init__(self, context: BrainContext, options: Ch5Options | None = None) -> None:
        super().__init__(context, options)
        if not isinstance(context.objective, CornerFormation):
            raise ValueError("ch5-leader-follower needs context.objective (a CornerFormation)")
        if context.wheel_base is None:
            raise ValueError("ch5-leader-follower needs context.wheel_base (two-wheeled robots)")
        self.corners: CornerFormation = context.objective

    def init_memory(self, view: LocalView) -> FollowerMemory:
        return FollowerMemory()

    def triggered(self, batch: ViewBatch, rng: np.random.Generator) -> np.ndarray:
        """``one-at-a-time``: one follower acts this step (Section 5.6)."""
        out = np.zeros(batch.n, dtype=bool)
        if self.options.update == "one-at-a-time" and batch.n:
            out[int(rng.integers(batch.n))] = True
        return out

    def decide(self, view: LocalView, memory: FollowerMemory) -> Decision:
        memory.act = True
        return Decision(None, "act")

    def control(self, batch: ViewBatch, memories: list[Any], workspace: Workspace) -> np.ndarray:
        n = batch.n
        out = np.zeros((n, 2))
        goal = np.full((n, 2), np.nan)
        if batch.wheels is None or batch.heading is None:
            raise ValueError("ch5-leader-follower needs its own heading and wheel speeds")
        off = batch.extra.get("leader_offsets")
        lead = batch.extra.get("leaders")
        follower = role_code("follower")
        o: Ch5Options = self.options  # type: ignore[assignment]
        R = self.corners.corner_range
        hold = o.update == "one-at-a-time"
        for i in range(n):
            acts = True
            if hold:
                mem = memories[i]
                acts = mem is not None and mem.act
                if mem is not None:
                    mem.act = False
            a, b = int(batch.offsets[i]), int(batch.offsets[i + 1])
            z = lead[off[i] : off[i + 1]] if off is not None else np.empty((0, 2))
            if z.shape[0] == 0:  # no leader seen: brake
                out[i] = batch.wheels[i] + (o.alpha * (0.0 - batch.wheels[i]) if acts else 0.0)
                continue
            roles = batch.neighbour_roles[a:b]
            nb = batch.displacements[a:b][roles == follower]
            kappa = desired_point(z, nb, R, self.corners.form)
            goal[i] = kappa
            if not acts:  # not this follower's instant (Section 5.6): hold the wheel speeds
                out[i] = batch.wheels[i]
                continue
            out[i] = wheel_command(
                kappa,
                float(batch.heading[i]),
                batch.wheels[i],
                wheel_base=float(self.context.wheel_base),
                tau=self.context.dt,
                options=o,
            )
        workspace.reports["goal"] = goal
        return out


@ROLE_BRAINS.register("ch5-stationary-leader")
class StationaryLeader(Brain):
    """A leader that stands still (Section 5.7: the leaders remain stationary)."""

    name = "ch5-stationary-leader"
    command = "wheels"

    def control(self, batch: ViewBatch, memories: list[Any], workspace: Workspace) -> np.ndarray:
        return np.zeros((batch.n, 2))
