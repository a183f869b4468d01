"""Fault plug-ins: what goes wrong with the robots, applied inside the engine.

A fault is declared in a scenario as a ``[[faults]]`` table with ``kind =
...`` and its own strictly validated options, like ``[[safety]]``; it is
registered in :data:`FAULTS` by that name, so a new fault is one module.
Faults act where the failure is physical, never in a brain:

* on the **sensor** (:meth:`Fault.sensed`): after the neighbour sensor has
  found (and, with ``[sensing] noise_std``, blurred) every link, a fault may
  remove links from what the robots see this step.  The measures still see
  the true links (they judge the world, not the robots' belief);
* on the **plant** (:meth:`Fault.moved`): after the plant has moved the
  world, a fault may undo the motion of some robots.  Their brains still
  run, broadcast and command: only the motors ignore them.

Each fault draws from its own child of the run's seed (spawned after every
stream the engine had before faults existed), so the same seed gives the
same run, a run without faults is exactly the run it was before, and adding
one fault does not change another's draws.

Faults that already have keys of their own are not repeated here: sensing
noise is ``[sensing] noise_std``, message loss ``[comms] loss``, robots
removed ``[[events]] leave = { fraction = f }`` at a time ``t``.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from swarmshaper.engine.sensors.neighbours import Links
from swarmshaper.engine.world import World
from swarmshaper.options import NoOptions, StrictModel
from swarmshaper.registry import Registry

__all__ = ["FAULTS", "Fault", "FaultSetup"]


class FaultSetup:
    """What a fault knows of the run when it (re)starts.

    Parameters
    ----------
    world
        The world at t0 (after the events due at t0), for the team's uids.
    t_max
        The run's last time (s), ``[stop] t_max``.
    dynamics
        The dynamics plug-in (a fault that stops robots asks it for their
        state at rest).
    """

    __slots__ = ("world", "t_max", "dynamics")

    def __init__(self, world: World, t_max: float, dynamics: Any) -> None:
        self.world = world
        self.t_max = float(t_max)
        self.dynamics = dynamics


class Fault:
    """Base of the fault plug-ins.

    Parameters
    ----------
    options
        An instance of the plug-in's :attr:`Options`.
    """

    name: ClassVar[str] = ""
    #: pydantic model of the plug-in's ``[[faults]]`` keys (besides ``kind``)
    Options: ClassVar[type[StrictModel]] = NoOptions
    #: True: :meth:`sensed` may drop links (the engine calls it every step)
    acts_on_sensing: ClassVar[bool] = False
    #: True: :meth:`moved` may undo motion (the engine keeps the state before the plant)
    acts_on_plant: ClassVar[bool] = False

    def __init__(self, options: StrictModel | None = None) -> None:
        self.options = options if options is not None else self.Options()
        self.rng = np.random.default_rng(0)

    @classmethod
    def check_setup(cls, options: StrictModel, t_max: float) -> None:
        """Refuse, when the scenario loads, options that do not fit the run.

        Raises
        ------
        InputError
            Naming the option (its field without the ``faults[k].`` prefix).
        """
        return None

    def reset(self, setup: FaultSetup, rng: np.random.Generator) -> None:
        """The run (re)starts: draw what is drawn once, from ``rng`` (the fault's own)."""
        self.rng = rng

    def sensed(self, links: Links, world: World, t: float) -> Links:
        """The links the robots see this step, given those the sensor found."""
        return links

    def moved(self, world: World, before: np.ndarray, t: float) -> None:
        """The plant has moved ``world`` during the step that started at ``t``
        from the states ``before`` ``(n, state_dim)``; undo what must not move."""
        return None

    def summary(self) -> dict[str, Any]:
        """JSON-able facts of the run so far (the run summary's ``faults`` list)."""
        return {"kind": self.name, **self.options.model_dump()}


FAULTS: Registry[type[Fault]] = Registry("fault", "faults.kind")

# importing registers the plug-ins
from swarmshaper.engine.faults import failed_motors, missed_neighbours  # noqa: E402, F401
