"""Command adapters: velocity commands on robots that take wheel speeds.

A brain written for velocity commands (Chapters 2-4) runs on two-wheeled
robots through the near-identity map that the Robotarium also uses: the
robot steers a point ``lookahead`` metres ahead of its axle, whose velocity
is a diffeomorphic image of the wheel speeds, so a planar velocity ``u`` for
that point gives

``v = u_x cos psi + u_y sin psi`` (forward speed) and
``omega = (-u_x sin psi + u_y cos psi) / lookahead`` (turn rate, CCW),

and, with wheel base ``b``, ``v_l = v - omega b / 2`` and
``v_r = v + omega b / 2`` (in (6.1) a faster right wheel turns the robot
counter-clockwise).  When a wheel would exceed ``max_wheel_speed`` both are
scaled by one factor, so the commanded direction is kept.  The robots' sensed
position stays the axle centre; only the steered point moves ahead.  This is
beyond the thesis (Chapters 2-4 assume ``x' = u``); docs/design.md measures
what it changes.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from swarmshaper.options import Positive, StrictModel
from swarmshaper.registry import Registry

__all__ = ["ADAPTERS", "Adapter", "NearIdentity"]


class Adapter:
    """Base: maps ``(n, 2)`` velocity commands to ``(n, 2)`` wheel speeds."""

    name: ClassVar[str] = ""
    Options: ClassVar[type[StrictModel]]

    def __init__(self, options: StrictModel, wheel_base: float, max_wheel_speed: float | None):
        self.options = options
        self.wheel_base = float(wheel_base)
        self.max_wheel_speed = max_wheel_speed

    def __call__(self, u: np.ndarray, heading: np.ndarray) -> np.ndarray:
        raise NotImplementedError


ADAPTERS: Registry[type[Adapter]] = Registry("command adapter", "dynamics.adapter")


class NearIdentityOptions(StrictModel):
    lookahead: Positive | None = None


@ADAPTERS.register("near-identity")
class NearIdentity(Adapter):
    """Options: ``lookahead`` (m, default half the wheel base)."""

    name = "near-identity"
    Options = NearIdentityOptions

    @property
    def lookahead(self) -> float:
        la = self.options.lookahead
        return 0.5 * self.wheel_base if la is None else float(la)

    def __call__(self, u, heading):
        c, s = np.cos(heading), np.sin(heading)
        v = u[:, 0] * c + u[:, 1] * s
        omega = (-u[:, 0] * s + u[:, 1] * c) / self.lookahead
        half = 0.5 * self.wheel_base * omega
        wheels = np.stack([v - half, v + half], axis=1)
        if self.max_wheel_speed is not None:
            peak = np.abs(wheels).max(axis=1)
            over = peak > self.max_wheel_speed
            if over.any():
                wheels[over] *= (self.max_wheel_speed / peak[over])[:, None]
        return wheels
