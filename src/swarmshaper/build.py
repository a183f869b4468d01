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
    """The scenario's explicit start, or a random start connected under R.

    For a leader-follower team (``[leaders]``) the followers' start only:
    explicit, or drawn at random (:func:`random_followers`).
    """
    if scenario.start is not None:
        return np.array(scenario.start, dtype=float)
    if scenario.leaders is not None:
        return random_followers(scenario, rng)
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


def random_followers(scenario: Scenario, rng: np.random.Generator) -> np.ndarray:
    """``(n, 2)`` followers drawn uniformly, no body on another or on a leader.

    Inside ``[arena] bounds`` (bodies whole) when there is an arena (and, when
    ``robots.region`` is given, within the square of that side centred on the
    leaders' centroid), else in that square (default side 40 m); bodies
    keep ``robots.min_spacing`` between them.  Each robot gets
    ``robots.max_tries`` draws.

    Raises
    ------
    InputError
        When a robot finds no free place.
    """
    from swarmshaper.errors import InputError

    r = scenario.robot_radius
    lead = np.asarray(scenario.leaders, dtype=float)
    c = lead.mean(axis=0)
    if scenario.arena is not None:
        xmin, ymin, xmax, ymax = scenario.arena
        lo, hi = np.array([xmin + r, ymin + r]), np.array([xmax - r, ymax - r])
        if scenario.follower_region is not None:  # near the leaders, within the arena
            lo = np.maximum(lo, c - scenario.follower_region / 2)
            hi = np.minimum(hi, c + scenario.follower_region / 2)
    else:
        lo, hi = c - scenario.region / 2, c + scenario.region / 2
    if np.any(hi < lo):
        raise InputError("robots.radius", "the bodies do not fit in the arena")
    gap = 2 * r + scenario.min_spacing
    placed = [p for p in lead]
    out = []
    for k in range(scenario.n_robots):
        for _ in range(scenario.max_tries):
            p = lo + (hi - lo) * rng.random(2)
            if all(np.hypot(*(p - q)) >= gap for q in placed):
                break
        else:
            raise InputError(
                "robots.count",
                f"robot {k} found no free place in {scenario.max_tries} tries "
                "(fewer robots, a larger arena or region, or more robots.max_tries)",
            )
        placed.append(p)
        out.append(p)
    return np.array(out).reshape(-1, 2)


def make_brain(scenario: Scenario) -> Brain:
    """The scenario's protocol, constructed as a run constructs it."""
    dynamics = DYNAMICS.get(scenario.dynamics.name)(scenario.dynamics.options)
    ctx = BrainContext(
        sensing_range=scenario.sensing.range,
        control_range=scenario.control_range,
        dt=dynamics.step_period(scenario.engine.dt),
        objective=scenario.corners if scenario.corners is not None else (
            scenario.lattice if scenario.lattice is not None else scenario.formation
        ),
        radius=scenario.robot_radius,
        wheel_base=getattr(dynamics.options, "wheel_base", None),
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
    sctx = SafetyContext(
        sc.sensing.range,
        dt,
        sc.formation,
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
    if sc.leader_motion is not None:  # the escort's scene, for animate and replay
        meta["obstacles"] = np.round(sc.leader_motion.obstacles, 9).tolist()
        meta["paths"] = [np.round(sc.leader_motion.path, 9).tolist()]
    meta.update(overrides.pop("meta", {}))
    headings = None
    if isinstance(sc.headings, str):  # "random": drawn with the start
        headings = start_rng.uniform(-np.pi, np.pi, x0.shape[0])
    elif sc.headings is not None:
        headings = np.asarray(sc.headings, dtype=float)
    if sc.leaders is not None:
        team = _team(sc, x0, headings, dynamics, brain.context)
        x0, headings = team.pop("start"), team.pop("headings")
        overrides["measures"] = [*overrides.get("measures", ()), team.pop("measure")]
        overrides.update(team)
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
        headings=headings,
        meta=meta,
        **overrides,
    )


def _team(sc: Scenario, followers: np.ndarray, headings, dynamics, context) -> dict[str, Any]:
    """Leaders (uids 0..M-1, standing still or on their path) and followers (after
    them) of Chapter 5."""
    from swarmshaper.measures.leader_follower import LeaderFollowerMeasure
    from swarmshaper.protocols.ch5_leader_follower import StationaryLeader
    from swarmshaper.protocols.ch5_leaders import PathLeader

    motion = sc.leader_motion
    if motion is None:
        leader: Brain = StationaryLeader(context)
    else:
        leader = PathLeader(context, motion, getattr(dynamics.options, "max_wheel_speed", None))
    lead = np.asarray(sc.leaders, dtype=float)
    m = lead.shape[0]
    h0 = float(getattr(dynamics.options, "initial_heading", 0.0))
    fh = np.full(followers.shape[0], h0) if headings is None else headings
    return {
        "start": np.vstack([lead, followers]),
        "headings": np.concatenate([np.full(m, h0), fh]),
        "role": ["leader"] * m + ["follower"] * followers.shape[0],
        "role_brains": {"leader": leader},
        "measure": LeaderFollowerMeasure(
            sc.corners,
            sc.sensing.range,
            sc.arena,
            goal=None if motion is None else motion.goal,
            goal_tolerance=0.0 if motion is None else motion.goal_tolerance,
        ),
    }
