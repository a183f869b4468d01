"""The measure interface: omniscient observers of a run that never steer it.

A measure sees the world (true positions, every claim, every command) once per
step through a :class:`Frame`, keeps what it needs, reports per-step values
for the recording (:meth:`Measure.series`) and end-of-run values for the
summary (:meth:`Measure.summary`).  Stop rules read measures by name.  The
implementations live in :mod:`swarmshaper.measures`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from swarmshaper.engine.sensors.neighbours import Links
from swarmshaper.engine.world import World

__all__ = ["Frame", "Measure"]


@dataclass
class Frame:
    """What the measures see at one step.

    Attributes
    ----------
    t, step
        Time (s) and step index.
    world
        The world (alive robots only).
    links
        This step's sensing links (true and sensed displacements).
    command
        ``(n, 2)`` the commands sent to the plant (velocities, or wheel
        speeds for wheeled dynamics).
    velocity
        ``(n, 2)`` the velocity commands after the safety stages, or None when
        the brains command wheels directly.
    claims
        ``(n,)`` each robot's claim (map point), -1 none.
    reports
        Scalars the brains reported this step (e.g. ``edge_norm_sum``).
    """

    t: float
    step: int
    world: World
    links: Links
    command: np.ndarray
    velocity: np.ndarray | None
    claims: np.ndarray
    reports: dict[str, float] = field(default_factory=dict)


class Measure:
    """Base of the measures."""

    name: ClassVar[str] = ""

    def observe(self, frame: Frame) -> None:
        """Called once per step, after the commands are known, before the plant."""

    def moved(self, world: World, old_positions: np.ndarray) -> None:
        """Called after the plant moved the robots (same rows as before)."""

    def on_remove(self, uids: np.ndarray, rows: np.ndarray, world: World) -> None:
        """Called just before robots leave (their rows are still in ``world``)."""

    def series(self) -> dict[str, float]:
        """This step's values for the recording."""
        return {}

    def summary(self) -> dict[str, Any]:
        """End-of-run values for the JSON summary."""
        return {}
