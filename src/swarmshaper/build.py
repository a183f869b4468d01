"""Scenario -> Simulation: resolve every plug-in a scenario names and wire the stepper.

This is the one place where protocols, dynamics, adapters, safety stages,
sensors and events meet; :meth:`swarmshaper.engine.simulation.Simulation.from_scenario`,
the runner and the CLI all build runs through :func:`build_simulation`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from swarmshaper import formations as fm
from swarmshaper.engine.adapters import ADAPTERS
from swarmshaper.engine.brain import Brain, BrainContext
from swarmshaper.engine.dynamics import DYNAMICS
from swarmshaper.engine.safety import SAFETY, SafetyContext
from swarmshaper.engine.sensors import SENSORS
from swarmshaper.engine.simulation import Simulation
from swarmshaper.protocols import PROTOCOLS
from swarmshaper.scenario import Scenario, load_scenario

__all__ = ["build_simulation", "make_brain", "seeds", "start_positions"]


def seeds(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """Generators for the start and for the run, spawned from ``seed``.

    The formation's generator is the first child of ``SeedSequence(seed)``
    (see :mod:`swarmshaper.scenario`); these are the second and third.
    """
    children = np.random.SeedSequence(seed).spawn(3)
    return np.random.default_rng(children[1]), np.random.default_rng(children[2])


def start_positions(scenario: Scenario, rng: np.random.Generator) -> np.ndarray:
    """The scenario's explicit start, or a random start connected under R."""
    if scenario.start is not None:
        return np.array(scenario.start, dtype=float)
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
    ctx = BrainContext(
        sensing_range=scenario.sensing.range,
        control_range=scenario.control_range,
        dt=dynamics.step_period(scenario.engine.dt),
        formation=scenario.formation,
        lattice=scenario.lattice,
    )
    return PROTOCOLS.get(scenario.protocol)(ctx, scenario.protocol_options)


def build_simulation(
    scenario: Scenario | str | Path,
    *,
    seed: int | None = None,
    start: np.ndarray | None = None,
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
        ``(n, 2)`` start positions instead of the scenario's.
    overrides
        Keyword arguments passed on to :class:`Simulation` (``plant``,
        ``measures``, ``meta``, ...).
    """
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    if seed is not None and seed != sc.seed:
        sc = sc.with_seed(seed)
    start_rng, run_rng = seeds(sc.seed)
    x0 = start_positions(sc, start_rng) if start is None else np.asarray(start, dtype=float)
    dyn_cls = DYNAMICS.get(sc.dynamics.name)
    dynamics = dyn_cls(sc.dynamics.options)
    dt = dynamics.step_period(sc.engine.dt)
    brain = make_brain(sc)
    sctx = SafetyContext(sc.sensing.range, dt, sc.formation, sc.robot_radius)
    safety = [SAFETY.get(s.name)(sctx, s.options) for s in sc.safety]
    adapter = None
    if sc.adapter is not None:
        o = dynamics.options
        adapter = ADAPTERS.get(sc.adapter.name)(
            sc.adapter.options, o.wheel_base, getattr(o, "max_wheel_speed", None)
        )
    sensors = [SENSORS.get(name)(None, sc.sensing.range) for name in sc.sensors]
    meta = {"scenario": sc.name, "protocol": sc.protocol, "seed": sc.seed}
    meta.update(overrides.pop("meta", {}))
    return Simulation(
        x0,
        brain,
        sensing=sc.sensing,
        rng=run_rng,
        comms=sc.comms,
        engine=sc.engine,
        stop=sc.stop,
        formation=sc.formation,
        dynamics=dynamics,
        adapter=adapter,
        safety=safety,
        events=sc.events,
        radius=sc.robot_radius,
        arena=sc.arena,
        sensors=sensors,
        stage_factory=lambda name: SAFETY.get(name)(sctx),
        initial_claims=sc.initial_points,
        lattice=sc.lattice,
        meta=meta,
        **overrides,
    )
