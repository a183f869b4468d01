"""The measure interface: omniscient observers of a run that never steer it.

A measure sees the world (true positions, every claim, every command) once per
step through a :class:`Frame`, keeps what it needs, reports per-step values
for the recording (:meth:`Measure.series`) and end-of-run values for the
summary (:meth:`Measure.summary`).  Stop rules read measures by name.

Measures are plug-ins: :data:`MEASURES` maps a name to a factory that builds
the measure for a run from a :class:`MeasureSetup`.  The implementations
register themselves in :mod:`swarmshaper.measures`; the engine imports none
of them.  A run's measures are chosen by its builder
(:func:`swarmshaper.build.build_simulation`: the standard set, the
objective's, the brain's) and handed to the stepper as factories, so that
:meth:`~swarmshaper.engine.simulation.Simulation.reset` builds them afresh.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from swarmshaper.engine.sensors.neighbours import Links
from swarmshaper.engine.stop import StopParams
from swarmshaper.engine.world import World
from swarmshaper.registry import Registry

__all__ = ["DEFAULT_MEASURES", "MEASURES", "Frame", "Measure", "MeasureFactory", "MeasureSetup"]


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
    #: True for a measure that judges the run's objective: its ``converged``
    #: says the objective is reached (the ``converged`` stop rule reads it)
    judges: ClassVar[bool] = False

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


@dataclass(frozen=True)
class MeasureSetup:
    """What a measure factory gets when a run (re)starts.

    Attributes
    ----------
    world
        The world at t0 (a measure may add its own row-aligned columns).
    stop
        The stop parameters (tolerances and thresholds).
    objective
        The run's resolved objective (a :class:`swarmshaper.objectives.Objective`),
        or None for a stepper built by hand.
    sensing_range
        R (m).
    arena
        ``(xmin, ymin, xmax, ymax)`` or None.
    before
        The measures built before this one, by name (a measure that reads
        another, such as ``recovery`` reading the judge, finds it here).
    """

    world: World
    stop: StopParams
    objective: Any = None
    sensing_range: float = 0.0
    arena: tuple[float, float, float, float] | None = None
    before: Mapping[str, Measure] = field(default_factory=dict)


MeasureFactory = Callable[[MeasureSetup], Measure]

#: the measures of a stepper built by hand with no ``measures`` (by name; a
#: scenario's builder adds its objective's to these)
DEFAULT_MEASURES = ("control", "connectivity", "bodies", "control_edges")

#: name -> factory building that measure for a run
MEASURES: Registry[MeasureFactory] = Registry("measure", "measures")
