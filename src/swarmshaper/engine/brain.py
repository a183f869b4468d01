"""The brain interface: what every robot's decision code implements.

A brain is one object that serves every robot of a role; per-robot state lives
in the memory object the engine keeps for each robot and hands back with that
robot's view.  The engine calls, for robot i:

* :meth:`Brain.arrive` once, with i's view, when i appears (at t0 or when it
  joins): its first claim (for map-point brains, Initialisation (2.9));
* :meth:`Brain.init_memory` once, with i's view after the first broadcasts;
* every step, :meth:`Brain.triggered` on the stacked views, then
  :meth:`Brain.decide` (or :meth:`Brain.decide_batch`) for the triggered rows,
  then :meth:`Brain.control` for all rows.

Robot i's outputs must depend only on its own view and memory.  The engine
may evaluate many robots at once (``decide_batch``, ``control`` on a
:class:`~swarmshaper.engine.localview.ViewBatch`), because every row of a
batch is one robot's view.  Team-wide caches (a vectorised controller's
stacked edges, say) live in the engine-owned :class:`Workspace`, never as
hidden state on the brain.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from swarmshaper.engine.localview import LocalView, ViewBatch
from swarmshaper.options import NoOptions, StrictModel

__all__ = ["Brain", "BrainContext", "Decision", "Workspace"]


@dataclass(frozen=True)
class BrainContext:
    """Facts of the robots' hardware and set-up that every robot knows.

    Attributes
    ----------
    sensing_range
        R (m).
    control_range
        r (m), the control range of Chapter 2 (unused elsewhere).
    dt
        The step (s) a command is held for.
    objective
        What every robot stores of the run's objective, as its objective
        module hands it (:mod:`swarmshaper.objectives`): the ``(m, 2)`` map D
        (``map``, Chapters 2 and 4), the
        :class:`~swarmshaper.formations.scalable.ScalableFormation` (``lattice``,
        Chapter 3: its Upsilon, Pi and Delta-Upsilon), the
        :class:`~swarmshaper.protocols.ch5_desired.CornerFormation` (``corners``,
        Chapter 5: corner range and desired-position form), or None (``goal``:
        a follower's path is its own memory).
    radius
        The robot's own body radius (m), 0 for points.
    wheel_base
        The robot's own wheel base (m) for wheeled dynamics, or None.
    """

    sensing_range: float
    control_range: float = 0.0
    dt: float = 0.01
    objective: Any = None
    radius: float = 0.0
    wheel_base: float | None = None


@dataclass(frozen=True, slots=True)
class Decision:
    """A robot's protocol outcome for one activation.

    Attributes
    ----------
    point
        The new claim (map point), or ``None`` to keep the current one.
    event
        Short name of what happened (``"remap"``, ``"kept"``, ``"valid"``, ...).
    memory_exhausted
        True when the memory set left no admissible point.
    """

    point: int | None
    event: str
    memory_exhausted: bool = False


class Workspace:
    """Engine-owned scratch space for team-wide caches and brain reports.

    Attributes
    ----------
    changed
        ``(c,)`` rows whose memory the last decision phase changed (a decision
        other than ``"none"``); brains update their caches for these rows only.
    reports
        Values a brain reports for the measures this step (e.g. the scalar
        ``edge_norm_sum``, or a path follower's target points).
    """

    def __init__(self) -> None:
        self._caches: dict[str, Any] = {}
        self.changed = np.empty(0, dtype=np.intp)
        self.reports: dict[str, Any] = {}

    def get(self, name: str, factory) -> Any:
        """The cache ``name``, created by ``factory()`` on first use."""
        if name not in self._caches:
            self._caches[name] = factory()
        return self._caches[name]

    def clear(self) -> None:
        """Forget every cache (after robots joined or left)."""
        self._caches.clear()


class Brain(ABC):
    """Base class of the robots' brains.

    Parameters
    ----------
    context
        What every robot knows of its set-up.
    options
        An instance of :attr:`Options`.
    """

    name: ClassVar[str] = ""
    #: pydantic model of the brain's ``[protocol_options]``
    Options: ClassVar[type[StrictModel]] = NoOptions
    #: ``"velocity"`` (m/s) or ``"wheels"`` (next wheel speeds, m/s)
    command: ClassVar[str] = "velocity"
    #: meaning of the integer payload each robot broadcasts, or None: no comms
    payload: ClassVar[str | None] = None
    #: how many floats each robot also broadcasts after its control phase (its
    #: :meth:`values`; heard by its neighbours at the next step as the views'
    #: ``heard`` array, NaN where unknown); 0: none.  Needs ``payload``.
    broadcast_values: ClassVar[int] = 0
    #: what the robot's claim is (``"map point"``), or None
    claims: ClassVar[str | None] = None
    #: the kind of objective the brain serves, a name in
    #: :data:`swarmshaper.objectives.OBJECTIVES`: ``"map"`` (a finite objective
    #: map D, Chapters 2 and 4), ``"lattice"`` (a scalable formation, Chapter 3),
    #: ``"corners"`` (Chapter 5) or ``"goal"`` (a path to follow, Chapter 6)
    objective: ClassVar[str] = "goal"
    #: extra sensors the brain needs besides the neighbour sensor
    sensors: ClassVar[tuple[str, ...]] = ()
    #: the ``[sensing] filter`` table the variant runs with when the scenario
    #: gives none (:mod:`swarmshaper.engine.filters`); None: raw readings
    sensing_filter: ClassVar[dict[str, Any] | None] = None
    #: safety stages always run after this brain (before the scenario's own)
    default_safety: ClassVar[tuple[str, ...]] = ()
    #: False: the scenario's ``[[safety]]`` stages do not filter this brain's
    #: commands (a guide on its path that the others give way to)
    scenario_safety: ClassVar[bool] = True
    #: True when the team must keep one robot per formation point (no events)
    fixed_team: ClassVar[bool] = False
    #: True only for baselines handed the world at t0 (never a robot's brain)
    omniscient: ClassVar[bool] = False

    def __init__(self, context: BrainContext, options: StrictModel | None = None) -> None:
        self.context = context
        self.options = options if options is not None else self.Options()

    @classmethod
    def check_team(cls, options: StrictModel, n_uids: int) -> None:
        """Refuse, when the scenario loads, options that do not fit the team.

        The default accepts all.  A protocol whose options name robots (a
        seed robot) checks them here.

        Parameters
        ----------
        options
            The validated ``[protocol_options]``.
        n_uids
            How many uids the run gives out: its robots are ``0 .. n_uids - 1``
            (an objective's extra roles first, then the scenario's robots,
            then the joiners in order).

        Raises
        ------
        InputError
            Naming the option (``protocol_options.<key>``).
        """
        return None

    @property
    def uses_comms(self) -> bool:
        return self.payload is not None

    def arrive(self, view: LocalView) -> int:
        """A robot's first claim, from its view when it appears (-1: none)."""
        return -1

    def init_memory(self, view: LocalView) -> Any:
        """A robot's memory, from its view after the first broadcasts."""
        return None

    def deploy(self, uids: np.ndarray, rng: np.random.Generator) -> None:
        """Set-up facts given to robots before the run, drawn once per run.

        Called when the run (re)starts, before any robot arrives, with the
        starting team's ``(n,)`` uids and a generator of the run's seed of its
        own (the same draws on every reset).  What a brain keeps from it is
        what each robot is told before deployment (mean-shift exploration:
        which robots know the target pose); robot i's code reads only its own
        entry.  The default draws nothing.
        """
        return None

    def values(self, memories: list[Any]) -> np.ndarray:
        """``(n, broadcast_values)`` what each robot broadcasts after its control
        phase, row i from ``memories[i]`` alone (NaN for a robot with no memory
        yet).  Only for brains with :attr:`broadcast_values` > 0."""
        raise NotImplementedError

    def triggered(self, batch: ViewBatch, rng: np.random.Generator) -> np.ndarray:
        """``(n,)`` which rows run their protocol this step (each from its own row).

        ``rng`` serves protocols that trigger at random (Protocol 4.4.1).
        """
        return np.zeros(batch.n, dtype=bool)

    def decide(self, view: LocalView, memory: Any) -> Decision:
        """One activation of robot ``view.own_id``; may update its ``memory``."""
        return Decision(None, "none")

    def decide_batch(
        self, batch: ViewBatch, rows: np.ndarray, memories: list[Any], workspace: Workspace
    ) -> list[Decision] | None:
        """Optional vectorised :meth:`decide` of many rows at once, all from the
        same messages (the synchronous schedule); ``None``: not provided."""
        return None

    @abstractmethod
    def control(self, batch: ViewBatch, memories: list[Any], workspace: Workspace) -> np.ndarray:
        """``(n, 2)`` every row's command; row i uses only its own rows of
        ``batch`` and ``memories[i]``.  A controller with state of its own (a
        path follower's progress) keeps it in the robot's memory and may
        update it here."""

    def assign(self, positions: np.ndarray) -> np.ndarray:
        """Omniscient baselines only: claims from the world at t0."""
        raise NotImplementedError

    def extra_measures(self) -> list[Any]:
        """Measures this brain's runs need besides the standard ones (e.g. a goal)."""
        return []
