"""The objective interface: what a run's team is asked to become, as a plug-in.

A protocol names the kind of objective it serves (``Brain.objective``); the
module of that kind, found in :data:`OBJECTIVES`, owns everything specific to
the task, so that the scenario loader, the builder, the stepper, the stop
rules, the runner and the environment never branch on the kind:

=====================  =============================================================
scenario tables        :attr:`Objective.tables`, validated by :meth:`Objective.resolve`
brain context          :attr:`Objective.brain_facts` (``BrainContext.objective``)
team                   :meth:`Objective.draw_start`, :meth:`Objective.team` (extra roles)
measures               :attr:`Objective.measures` (names in ``MEASURES``); the judge
                       decides ``converged``
metrics                :meth:`Objective.metrics`: its JSON keys; a key that does not
                       apply is absent
summary and figure     :meth:`Objective.summary_line`, :meth:`Objective.figure`
reward                 :meth:`Objective.reward` (the PettingZoo environment)
=====================  =============================================================

A resolved objective is a frozen dataclass: the facts the scenario gave,
validated, plus the behaviour above.  A new kind of task is one new module
that subclasses :class:`Objective` and registers it (docs/design.md shows a
worked example).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from swarmshaper.errors import InputError
from swarmshaper.registry import Registry

__all__ = ["OBJECTIVES", "Objective", "ResolveInput", "Team", "fmt", "round_time", "verdict"]


@dataclass(frozen=True)
class ResolveInput:
    """What an objective's :meth:`Objective.resolve` gets from the scenario loader.

    Attributes
    ----------
    tables
        The objective's own top-level tables (those of :attr:`Objective.tables`
        the file gives), raw, by name.
    model
        The whole validated scenario model (read-only: the robots, the
        sensing range, the dynamics' tables), for checks that involve them.
    protocol
        The protocol's name and class (its ``claims``, ``fixed_team``, ...).
    n_robots
        ``robots.count`` or the number of ``robots.positions``, or None.
    sensing_range
        R (m).
    rng
        The formation's generator (the first child of ``SeedSequence(seed)``):
        random formations and perturbations are drawn from it.
    base
        The folder relative paths in the file are read from.
    limits
        The size bounds in force (``[limits]``).
    """

    tables: dict[str, Any]
    model: Any
    protocol: str
    protocol_cls: Any
    n_robots: int | None
    sensing_range: float
    rng: np.random.Generator
    base: Path
    limits: Any


@dataclass(frozen=True)
class Team:
    """The team a run starts with, when an objective brings roles of its own.

    Attributes
    ----------
    start
        ``(n, 2)`` every robot's start, extra roles first.
    headings
        ``(n,)`` initial headings, or None (the dynamics' default).
    role
        ``(n,)`` role names, or None (all ``"robot"``).
    role_brains
        Brains for the extra roles, by role name.
    """

    start: np.ndarray
    headings: np.ndarray | None = None
    role: list[str] | None = None
    role_brains: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Objective:
    """Base of the objectives (a resolved objective is an instance).

    Class attributes
    ----------------
    kind
        The name protocols give in ``Brain.objective``.
    tables
        The top-level scenario tables this objective reads (``"formation"``,
        ``"leaders"``, ``"avoidance"``); another objective's table in a file
        is refused with a line naming the protocol.
    measures
        Names in :data:`~swarmshaper.engine.measure.MEASURES` of its own
        measures, placed after the standard ``control`` and ``connectivity``;
        one of them judges the objective (``Measure.judges``).
    late_measures
        Its measures placed after the standard ones (where their series sit
        in a recording).
    keys
        The keys its :meth:`metrics` adds to a run's summary (``converged``
        and ``outcome`` are every run's).
    offers
        Other kinds it can also serve: a scenario names it (``objective =
        "<kind>"``) for a protocol whose ``Brain.objective`` is one of these,
        and its :meth:`resolve` hands that protocol the facts it reads (a
        ``region`` offers a ``map``: n points sampled in the shape).
    """

    kind: ClassVar[str] = ""
    offers: ClassVar[tuple[str, ...]] = ()
    tables: ClassVar[tuple[str, ...]] = ()
    measures: ClassVar[tuple[str, ...]] = ()
    late_measures: ClassVar[tuple[str, ...]] = ()
    #: the JSON summary keys it adds to every run's (docs/scenarios.md lists them)
    keys: ClassVar[tuple[str, ...]] = ()

    # -- the scenario -------------------------------------------------------------------
    @classmethod
    def resolve(cls, inp: ResolveInput) -> Objective:
        """Validate the objective's tables; raises :class:`InputError` naming the field."""
        raise NotImplementedError

    @property
    def points(self) -> np.ndarray:
        """``(m, 2)`` the objective's points, for the recording and its viewers
        (the map of a ``map`` objective), ``(0, 2)`` for the others."""
        return np.empty((0, 2))

    @property
    def size(self) -> int | None:
        """The team size the objective implies when the file gives none, or None."""
        return None

    @property
    def brain_facts(self) -> Any:
        """What every robot stores of the objective (``BrainContext.objective``)."""
        return None

    @property
    def extra_robots(self) -> int:
        """How many robots of its own roles :meth:`team` adds (Chapter 5's leaders)."""
        return 0

    def default_init(self, has_positions: bool) -> str:
        """``robots.init`` when the file gives none."""
        return "positions" if has_positions else "random-connected"

    @property
    def start_inits(self) -> tuple[str, ...]:
        """The ``robots.init`` values this objective's teams may use."""
        return ("random-connected", "random-connected-repair", "positions")

    def initial_claims(self, points: list[int] | None, n: int) -> np.ndarray | None:
        """``robots.points``: each robot's first claim; refused by default."""
        if points is not None:
            raise InputError("robots.points", f"a '{self.kind}' objective has no map points")
        return None

    def check_team(
        self, inp: ResolveInput, start: np.ndarray | None, arena: Any, safety: Any, fields: Any
    ) -> Objective:
        """Checks of the whole team once its start, arena and safety stages are known;
        returns the objective, completed (Chapter 5: the leaders and their path)."""
        return self

    def sensors(self, arena: Any) -> tuple[str, ...]:
        """Sensors every robot of such a run carries besides those the file names."""
        return ()

    def safety(self, inp: ResolveInput, safety: tuple, fields: list[str]) -> tuple[tuple, list]:
        """The objective's own shorthand for safety stages (Chapter 5's ``[avoidance]``)."""
        return safety, fields

    # -- the run ------------------------------------------------------------------------
    def draw_start(self, scenario: Any, rng: np.random.Generator) -> np.ndarray | None:
        """A random start of the objective's own kind, or None (the default draw)."""
        return None

    def team(
        self, start: np.ndarray, headings: np.ndarray | None, dynamics: Any, context: Any
    ) -> Team | None:
        """Extra roles the objective brings (Chapter 5's leaders), or None."""
        return None

    def meta(self) -> dict[str, Any]:
        """Facts stored with the recording (``meta["objective"]`` and any scene to draw)."""
        return {"objective": {"kind": self.kind}}

    # -- the result ---------------------------------------------------------------------
    def metrics(self, scenario: Any, sim: Any, out: Any, summary: dict[str, Any]) -> dict[str, Any]:
        """Its end-of-run keys (an omniscient observer's: the centralised reference,
        errors), plus ``converged`` and ``outcome``.

        ``summary`` merges every measure's ``summary()``; ``out`` is the
        :class:`~swarmshaper.engine.simulation.SimulationOutput`.
        """
        raise NotImplementedError

    def summary_line(self, m: dict[str, Any]) -> str:
        """The one-line plain-text result ``swarmshaper simulate`` prints."""
        return verdict(m) + f"sim_time={m['sim_time']} s"

    def figure(self, recording: Any, metrics: dict[str, Any], path: Any) -> None:
        """Write the run's ``trajectories.png`` (a path or binary file)."""
        raise NotImplementedError

    def reward(self, sim: Any) -> float:
        """The team's objective error now (>= 0; the environment's reward is minus it)."""
        return 0.0

    def blocked_by(self, sim: Any, stopped: np.ndarray) -> str | None:
        """Why no motion of the other robots can reach the objective once the
        robots ``stopped`` (uids, alive, motors failed for good) stay where they
        are now, or None when it may still be reached.

        An omniscient check for the fault study (docs/RELIABILITY.md), which
        counts such runs apart.  Only a proven impossibility is reported:
        ``map`` and ``lattice`` objectives, whose formation may sit anywhere,
        can form around a stopped robot, so the default is None.
        """
        return None

    def reached_by_others(self, sim: Any, stopped: np.ndarray) -> bool | None:
        """Whether every robot but ``stopped`` (uids) has done its part of the
        objective now (Chapter 6: reached the goal; Chapter 5: stands at its
        desired position), or None when the parts are not separable (a
        formation, which is the whole team's).  For the fault study's runs
        that :meth:`blocked_by` counts apart."""
        return None


#: kind -> objective class
OBJECTIVES: Registry[type[Objective]] = Registry("objective", "protocol")


def round_time(t: float | None) -> float | None:
    """A time for the summary (s), rounded to 1e-10 s against float noise; None stays."""
    return None if t is None else round(float(t), 10)


def verdict(m: dict[str, Any], yes: str = "converged", no: str = "NOT converged") -> str:
    """The start of a summary line: whether the objective was reached, and the outcome."""
    return f"{yes if m['converged'] else no} ({m['outcome']}); "


def fmt(value: Any, spec: str) -> str:
    """``format(value, spec)``, or ``-`` for a value the run could not define (None)."""
    return "-" if value is None else format(value, spec)


def judge_error(sim: Any, name: str) -> float:
    """The ``formation_error`` of measure ``name`` now, 0 when undefined."""
    if not sim.has_measure(name):
        return 0.0
    v = getattr(sim.measure(name), "formation_error", None)
    return float(v) if v is not None and np.isfinite(v) else 0.0
