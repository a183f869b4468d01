"""(3.7) the sampled model of Chapter 3: ``x(k + 1) = x(k) + u(k)``.

``u(k)`` of (3.7) is the displacement over one sampling period ``tau``; the
Chapter 3 controller (3.8) already carries the factor ``tau``.  Brains issue
velocity commands, so the displacement is ``tau`` times the command and a run
advances ``tau`` seconds per step (the scenario's ``dt`` is replaced by
``tau``).  Optionally the displacement per sample is capped (a robot's top
speed), which (3.7) leaves unbounded.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from swarmshaper.engine.dynamics import DYNAMICS, Dynamics
from swarmshaper.options import Positive, StrictModel

__all__ = ["Discrete"]


class DiscreteOptions(StrictModel):
    tau: Positive = Field(0.1, le=10.0)
    max_step: Positive | None = None


@DYNAMICS.register("discrete")
class Discrete(Dynamics):
    """State ``[x, y]``; ``x(k + 1) = x(k) + tau u(k)`` with ``u`` the commanded velocity.

    Options: ``tau`` (s, the sampling period), ``max_step`` (m, optional cap on
    ``|x(k + 1) - x(k)|``, applied by scaling so the direction is kept).
    """

    name = "discrete"
    Options = DiscreteOptions

    def step_period(self, dt: float) -> float:
        return float(self.options.tau)

    def step(self, state, command, dt, rng):
        move = self.options.tau * command  # (3.7) u(k)
        cap = self.options.max_step
        if cap is not None:
            length = np.sqrt(np.einsum("ij,ij->i", move, move))
            over = length > cap
            if over.any():
                move = move.copy()
                move[over] *= (cap / length[over])[:, None]
        return state + move
