"""The plant: what turns commands into motion.

The stepper hands the plant the world and this step's commands; the plant
advances the world's state.  :class:`SimulatedPlant` integrates the dynamics
plug-in.  A real-robot bridge is a plant too: it sends the commands over the
radio, waits one period and writes the poses its camera measured into the
world, so the same brains run on robots and in simulation.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from swarmshaper.engine.dynamics import Dynamics
from swarmshaper.engine.world import World

__all__ = ["Plant", "SimulatedPlant"]


class Plant(Protocol):
    """Anything that can apply one step of commands to the world."""

    def apply(self, world: World, command: np.ndarray, dt: float) -> None:
        """Advance ``world.state`` by one step under ``command`` ``(n, 2)``."""


class SimulatedPlant:
    """The dynamics plug-in integrated in simulation.

    Parameters
    ----------
    dynamics
        The model.
    rng
        Randomness of the model (motor noise, failures).
    """

    def __init__(self, dynamics: Dynamics, rng: np.random.Generator) -> None:
        self.dynamics = dynamics
        self.rng = rng

    def apply(self, world: World, command: np.ndarray, dt: float) -> None:
        world.state = self.dynamics.step(world.state, command, dt, self.rng)
