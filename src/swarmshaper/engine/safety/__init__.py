"""Safety stages: filters every command passes through, in order, before the plant.

A stage is part of each robot's onboard stack, so it sees only the robot's
own view (the stacked :class:`~swarmshaper.engine.localview.ViewBatch`, one
row per robot) and the command its brain produced; it returns the command it
lets through and which robots it changed.  Stages are registered by the names
``[[safety]] stage = ...`` uses, each with its own validated options; a brain
may declare stages it always needs (``default_safety``), which run first.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from swarmshaper.engine.localview import ViewBatch
from swarmshaper.options import NoOptions, StrictModel
from swarmshaper.registry import Registry

__all__ = ["SAFETY", "SafetyContext", "SafetyStage"]


@dataclass(frozen=True)
class SafetyContext:
    """What every robot's safety stage knows of the set-up.

    Attributes
    ----------
    sensing_range
        R (m).
    dt
        Step (s).
    objective
        What the robots store of the objective (as in
        :class:`~swarmshaper.engine.brain.BrainContext`): the ``(m, 2)`` map
        for map-point brains, whose ``anchor-guard`` reads it.
    radius
        The robots' body radius (m), 0 for points.
    wheel_base
        Two-wheeled robots: the distance between the wheels (m), else None.
    max_wheel_speed
        Two-wheeled robots: the wheel speed limit (m/s), None for none.
    """

    sensing_range: float
    dt: float
    objective: Any = None
    radius: float = 0.0
    wheel_base: float | None = None
    max_wheel_speed: float | None = None


class SafetyStage:
    """Base of the safety stages.

    Parameters
    ----------
    context
        Set-up facts.
    options
        An instance of :attr:`Options`.
    """

    name: ClassVar[str] = ""
    Options: ClassVar[type[StrictModel]] = NoOptions
    #: the command kind the stage filters: ``"velocity"`` or ``"wheels"``
    acts_on: ClassVar[str] = "velocity"
    #: True: :meth:`apply` also receives ``reports``, what the robots' brain
    #: reported this step (row-aligned arrays such as each robot's own ``goal``)
    reads_reports: ClassVar[bool] = False

    def __init__(self, context: SafetyContext, options: StrictModel | None = None) -> None:
        self.context = context
        self.options = options if options is not None else self.Options()

    @classmethod
    def check_setup(cls, options: StrictModel, context: SafetyContext) -> None:
        """Refuse, when the scenario loads, a set-up this stage could not run.

        The scenario loader calls it for every stage with the run's context
        (``objective`` None), so that a problem is one line naming the field,
        not a failure once the run is under way.  The default accepts all.

        Parameters
        ----------
        options
            The stage's validated options.
        context
            The run's sensing range, step, body radius and wheels.

        Raises
        ------
        InputError
            Naming the option, relative to the stage's table (``"range"``).
        """

    def apply(
        self, batch: ViewBatch, command: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(n, 2)`` filtered commands and ``(n,)`` bool: which rows were changed.

        Stages with :attr:`reads_reports` are called with a keyword
        ``reports`` (a dict) as well.
        """
        raise NotImplementedError


SAFETY: Registry[type[SafetyStage]] = Registry("safety stage", "safety.stage")

from swarmshaper.engine.safety import (  # noqa: E402, F401
    anchor_guard,
    barrier,
    heading_cones,
    separation,
)
