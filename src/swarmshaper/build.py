"""Scenario -> Simulation: resolve every plug-in a scenario names and wire the stepper.

This is the one place where protocols, objectives, dynamics, adapters,
safety stages, sensors, measures and events meet;
:meth:`swarmshaper.engine.simulation.Simulation.from_scenario`, the runner and
the CLI all build runs through :func:`build_simulation`.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import numpy as np

import swarmshaper.measures  # noqa: F401  (registers the measures by name)
from swarmshaper import formations as fm
from swarmshaper.engine.adapters import ADAPTERS
from swarmshaper.engine.brain import Brain, BrainContext
from swarmshaper.engine.dynamics import DYNAMICS
from swarmshaper.engine.faults import FAULTS
from swarmshaper.engine.filters import make_filter
from swarmshaper.engine.measure import MEASURES
from swarmshaper.engine.safety import SAFETY, SafetyContext
from swarmshaper.engine.sensors import SENSORS
from swarmshaper.engine.simulation import Simulation
from swarmshaper.protocols import PROTOCOLS
from swarmshaper.scenario import Scenario, load_scenario

__all__ = [
    "STANDARD_MEASURES",
    "build_simulation",
    "make_brain",
    "measure_factories",
    "seeds",
    "start_positions",
]


def seeds(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """Generators for the start and for the run, spawned from ``seed``.

    The formation's generator is the first child of ``SeedSequence(seed)``
    (see :mod:`swarmshaper.scenario`); these are the second and third.
    """
    children = np.random.SeedSequence(seed).spawn(3)
    return np.random.default_rng(children[1]), np.random.default_rng(children[2])


def start_positions(scenario: Scenario, rng: np.random.Generator) -> np.ndarray:
    """The scenario's explicit start, or a random start: the objective's own draw
    (Chapter 5: followers around the leaders), else a start connected under R.

    For an objective with extra roles (Chapter 5's leaders), the start of the
    scenario's robots only (:meth:`~swarmshaper.objectives.Objective.team`
    adds the others).
    """
    if scenario.start is not None:
        return np.array(scenario.start, dtype=float)
    own = scenario.objective.draw_start(scenario, rng)
    if own is not None:
        return own
    draw = (
        fm.repaired_connected_points
        if scenario.init == "random-connected-repair"
        else fm.random_connected_points
    )
    return draw(
        scenario.n_robots,
        region=scenario.region,
        connect_range=scenario.sensing.range,
        rng=rng,
        min_spacing=scenario.min_spacing,
        max_tries=scenario.max_tries,
    )


def make_brain(scenario: Scenario) -> Brain:
    """The scenario's protocol, constructed as a run constructs it."""
    dynamics = DYNAMICS.get(scenario.dynamics.name)(scenario.dynamics.options)
    return PROTOCOLS.get(scenario.protocol)(_context(scenario, dynamics), scenario.protocol_options)


def _context(scenario: Scenario, dynamics: Any) -> BrainContext:
    return BrainContext(
        sensing_range=scenario.sensing.range,
        control_range=scenario.control_range,
        dt=dynamics.step_period(scenario.engine.dt),
        objective=scenario.objective.brain_facts,
        radius=scenario.robot_radius,
        wheel_base=getattr(dynamics.options, "wheel_base", None),
    )


#: the measures every run has, in order: before the objective's own ...
STANDARD_MEASURES = ("control", "connectivity")
#: ... and after them (then the brains' own, then the objective's late ones)
STANDARD_MEASURES_AFTER = ("bodies", "control_edges")


def measure_factories(scenario: Scenario) -> list[Any]:
    """The run's measures by name (:data:`~swarmshaper.engine.measure.MEASURES`):
    the standard set with the objective's in its place."""
    o = scenario.objective
    names = (*STANDARD_MEASURES, *o.measures, *STANDARD_MEASURES_AFTER, *o.late_measures)
    return [MEASURES.get(name) for name in names]


def build_simulation(
    scenario: Scenario | str | Path,
    *,
    seed: int | None = None,
    start: np.ndarray | None = None,
    team_start: np.ndarray | None = None,
    team_headings: np.ndarray | None = None,
    progress: Any = None,
    **overrides: Any,
) -> Simulation:
    """A ready-to-step :class:`Simulation` for a scenario.

    Parameters
    ----------
    scenario
        A validated scenario or the path of a scenario file.
    seed
        Overrides the scenario's seed.
    start
        ``(n, 2)`` start positions instead of the scenario's (its robots'
        only: an objective's extra roles, such as Chapter 5's leaders, start
        where the objective places them).
    team_start, team_headings
        ``(N, 2)`` and ``(N,)``: the whole team's start and headings (every
        uid in order, extra roles included), replacing what the scenario and
        its objective would give; the lab starts a run from measured poses.
    progress
        Called as ``progress("init", done, total)`` during the Initialisation.
    overrides
        Keyword arguments passed on to :class:`Simulation` (``plant``,
        ``meta``, ...; ``measures`` adds measure factories after the run's own).
    """
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    if seed is not None and seed != sc.seed:
        sc = sc.with_seed(seed)
    start_rng, run_rng = seeds(sc.seed)
    x0 = start_positions(sc, start_rng) if start is None else np.asarray(start, dtype=float)
    dyn_cls = DYNAMICS.get(sc.dynamics.name)
    dynamics = dyn_cls(sc.dynamics.options)
    dt = dynamics.step_period(sc.engine.dt)
    context = _context(sc, dynamics)
    brain = PROTOCOLS.get(sc.protocol)(context, sc.protocol_options)
    objective = sc.objective
    sctx = SafetyContext(
        sc.sensing.range,
        dt,
        objective.brain_facts,
        sc.robot_radius,
        wheel_base=getattr(dynamics.options, "wheel_base", None),
        max_wheel_speed=getattr(dynamics.options, "max_wheel_speed", None),
    )
    safety = [SAFETY.get(s.name)(sctx, s.options) for s in sc.safety]
    adapter = None
    if sc.adapter is not None:
        o = dynamics.options
        adapter = ADAPTERS.get(sc.adapter.name)(
            sc.adapter.options, o.wheel_base, getattr(o, "max_wheel_speed", None)
        )
    sensors = [SENSORS.get(name)(None, sc.sensing.range) for name in sc.sensors]
    meta = {
        "scenario": sc.name,
        "protocol": sc.protocol,
        "seed": sc.seed,
        "sensing_range": float(sc.sensing.range),
    }
    meta.update(objective.meta())
    meta.update(overrides.pop("meta", {}))
    headings = None
    if isinstance(sc.headings, str):  # "random": drawn with the start
        headings = start_rng.uniform(-np.pi, np.pi, x0.shape[0])
    elif sc.headings is not None:
        headings = np.asarray(sc.headings, dtype=float)
    team = objective.team(x0, headings, dynamics, context)
    if team is not None:  # extra roles (Chapter 5's leaders) before the scenario's robots
        x0, headings = team.start, team.headings
        overrides.setdefault("role", team.role)
        overrides.setdefault("role_brains", team.role_brains)
    if team_start is not None:
        team_start = np.asarray(team_start, dtype=float).reshape(-1, 2)
        if team_start.shape != x0.shape:
            raise ValueError(
                f"team_start: {team_start.shape[0]} rows for a team of {x0.shape[0]} robots"
            )
        x0 = team_start
        if team_headings is not None:
            headings = np.asarray(team_headings, dtype=float).reshape(-1)
    measures = [*measure_factories(sc), *overrides.pop("measures", ())]
    return Simulation(
        x0,
        brain,
        sensing=sc.sensing,
        rng=run_rng,
        comms=sc.comms,
        engine=sc.engine,
        stop=sc.stop,
        formation=objective.points,
        dynamics=dynamics,
        adapter=adapter,
        safety=safety,
        events=sc.events,
        faults=[FAULTS.get(f.name)(f.options) for f in sc.faults],
        sensing_filter=make_filter(
            sc.sensing_filter, dynamics.step_period(sc.engine.dt), sc.sensing.noise_std
        ),
        radius=sc.robot_radius,
        arena=sc.arena,
        sensors=sensors,
        measures=measures,
        stage_factory=functools.partial(_safety_stage, sctx),
        initial_claims=sc.initial_points,
        objective=objective,
        headings=headings,
        meta=meta,
        progress=progress,
        **overrides,
    )


def _safety_stage(context: Any, name: str) -> Any:
    """A safety stage by registry name (a module function: a run pickles)."""
    return SAFETY.get(name)(context)
