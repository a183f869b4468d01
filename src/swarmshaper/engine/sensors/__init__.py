"""Sensors: what a robot can measure, registered by name (``[sensing] extra``).

The neighbour sensor (:mod:`.neighbours`) is always present: displacements to
the robots within the sensing range R.  Other sensors are plug-ins a brain
asks for (:attr:`~swarmshaper.engine.brain.Brain.sensors`) or a scenario adds:

``leaders``
    displacement to every leader, at any range (Chapter 5);
``borders``
    displacement to the nearest point of each arena wall within range;
``motion``
    how each tracked neighbour's displacement changed since the previous
    sample (a robot that cannot communicate still sees who moves; the
    Chapter 3 seeded variant tells a settled neighbour by its stillness);
``localisation``
    the robot's own pose in the arena frame, from an overhead camera or a
    similar localisation system (Chapter 6's path follower and the lab).  It
    is the one sensor that reports an absolute pose; only brains that declare
    it receive it, in a :class:`~swarmshaper.engine.localview.LocalisedView`.

Each sensor fills its part of the stacked views; none gives a brain the world.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import ClassVar

import numpy as np

from swarmshaper.engine.localview import Layout
from swarmshaper.options import NoOptions, StrictModel
from swarmshaper.registry import Registry

__all__ = ["SENSORS", "Sensor", "SensorContext"]


class SensorContext:
    """What a sensor may read: the world's true state, this step.

    Attributes
    ----------
    positions
        ``(n, 2)``.
    heading
        ``(n,)`` or None.
    role
        ``(n,)`` role codes.
    arena
        ``(xmin, ymin, xmax, ymax)`` or None.
    links
        This step's sensing links
        (:class:`~swarmshaper.engine.sensors.neighbours.Links`), or None.
    """

    __slots__ = ("positions", "heading", "role", "arena", "links")

    def __init__(self, positions, heading, role, arena, links=None) -> None:
        self.positions = positions
        self.heading = heading
        self.role = role
        self.arena = arena
        self.links = links


class Sensor:
    """Base of the optional sensors.

    ``read`` returns a dict of arrays that the view builder stores on the
    stacked views (:attr:`ViewBatch.extra
    <swarmshaper.engine.localview.ViewBatch.extra>`) under the same names.
    Each array's :class:`~swarmshaper.engine.localview.Layout` is declared in
    :attr:`provides`, so that the views can be cut into teams (one brain per
    role) without the engine knowing the sensor.
    """

    name: ClassVar[str] = ""
    Options: ClassVar[type[StrictModel]] = NoOptions
    #: the arrays :meth:`read` fills, by name, each with its layout
    #: (:data:`~swarmshaper.engine.localview.PER_LINK`, ``PER_ROBOT``,
    #: ``OFFSETS`` or ``Layout.ragged(offsets name)``)
    provides: ClassVar[Mapping[str, Layout]] = {}

    def __init_subclass__(cls, **kw) -> None:
        super().__init_subclass__(**kw)
        if not isinstance(cls.provides, Mapping) or not all(
            isinstance(v, Layout) for v in cls.provides.values()
        ):
            raise TypeError(f"sensor {cls.__name__}: provides maps each array's name to its Layout")

    def __init__(self, options: StrictModel | None = None, sensing_range: float = np.inf) -> None:
        self.options = options if options is not None else self.Options()
        self.sensing_range = sensing_range

    def read(self, ctx: SensorContext, rng: np.random.Generator) -> dict[str, np.ndarray]:
        raise NotImplementedError

    def reset(self) -> None:
        """Forget what earlier steps left (a sensor with memory; the run restarts)."""


SENSORS: Registry[type[Sensor]] = Registry("sensor", "sensing.extra")

from swarmshaper.engine.sensors import borders, leaders, localisation, motion  # noqa: E402, F401
