"""(2.1) ``x' = u``: the first-order model of Chapters 2 and 4, by forward Euler."""

from __future__ import annotations

from swarmshaper.engine.dynamics import DYNAMICS, Dynamics

__all__ = ["SingleIntegrator"]


@DYNAMICS.register("single-integrator")
class SingleIntegrator(Dynamics):
    """State ``[x, y]``; command a velocity ``(n, 2)``; ``x(t + dt) = x(t) + dt u``."""

    name = "single-integrator"

    def step(self, state, command, dt, rng):
        return state + dt * command
