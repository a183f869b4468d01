"""The stepper: one loop, ``Simulation.step()``, drives every run.

Data path of one step (files in :mod:`swarmshaper.engine`):

1. the views prepared at the end of the previous step (``sensors/``,
   ``comms.py`` or ``tracking.py`` -> ``localview.py``) are decided from:
   triggered robots run their brain's protocol (one at a time in a random
   order with ``schedule = "sequential"``, the thesis's "mapping decisions are
   made once at a time"; or all from the same messages with
   ``"synchronous"``), then every robot broadcasts its payload;
2. every brain computes its robots' commands from the stacked views
   (``brain.py``);
3. the safety stages filter them, in order (``safety/``); velocity commands
   for wheeled robots pass the adapter (``adapters.py``);
4. the measures observe the step (``measure.py``; the run's builder chooses
   them by name, the engine imports none), the recorder records it
   (``recorder.py``) and the stop rule is checked (``stop.py``);
5. the plant moves the robots (``plant.py``, ``dynamics/``), team events due
   by the new time are applied (``events.py``, ``world.py``), and the next
   step's views are sensed.

``run()``, the runner, the CLI and the experiments are thin drivers of this
stepper; anything else (a Python user, a learning environment, a lab bridge)
can drive it too, and can replace the plant or override commands (before
the safety stages and the adapter, like a brain's own).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from swarmshaper.engine.adapters import Adapter
from swarmshaper.engine.brain import Brain, Workspace
from swarmshaper.engine.comms import Channel, CommsParams
from swarmshaper.engine.dynamics import Dynamics
from swarmshaper.engine.dynamics.single_integrator import SingleIntegrator
from swarmshaper.engine.events import Join, Leave, TeamEvent
from swarmshaper.engine.faults import Fault, FaultSetup
from swarmshaper.engine.filters import SensingFilter
from swarmshaper.engine.localview import PER_LINK, LocalView, ViewBatch
from swarmshaper.engine.measure import (
    DEFAULT_MEASURES,
    MEASURES,
    Frame,
    Measure,
    MeasureFactory,
    MeasureSetup,
)
from swarmshaper.engine.plant import Plant, SimulatedPlant
from swarmshaper.engine.recorder import Recorder, Recording
from swarmshaper.engine.safety import SafetyStage
from swarmshaper.engine.sensors import Sensor, SensorContext
from swarmshaper.engine.sensors.neighbours import Links, SensingParams, sense
from swarmshaper.engine.stop import STOP_RULES, StopParams
from swarmshaper.engine.tracking import Tracker
from swarmshaper.engine.world import ROLES, World, role_code

__all__ = ["EngineParams", "Simulation", "SimulationOutput", "StepInfo"]

SCHEDULES = ("sequential", "synchronous")

Progress = Callable[[str, float, float], None]


@dataclass(frozen=True)
class EngineParams:
    """Integration and bookkeeping.

    Attributes
    ----------
    dt
        Step (s); sampled dynamics replace it by their sampling period.
    schedule
        ``"sequential"`` or ``"synchronous"`` protocol decisions.
    record_every
        Trajectory sample interval in steps (0: choose from the team size).
    """

    dt: float = 0.01
    schedule: str = "sequential"
    record_every: int = 0


@dataclass(frozen=True)
class StepInfo:
    """What one :meth:`Simulation.step` did."""

    t: float
    step: int
    n_robots: int
    activations: int
    remaps: int
    done: bool


@dataclass
class SimulationOutput:
    """What a run returns: the measures, the recording and the counters."""

    measures: dict[str, Measure]
    recording: Recording
    steps: int
    sim_time: float
    activations: int
    remaps: int
    memory_exhausted: int
    safety_interventions: dict[str, int]
    events_applied: int
    n_robots_start: int
    wall_time_s: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)


class _Group:
    """The robots of some roles and the brain, stages and workspace they run."""

    def __init__(
        self,
        brain: Brain,
        roles: tuple[int, ...],
        stages: list[SafetyStage],
        keys: frozenset[str] = frozenset(),
    ) -> None:
        self.brain = brain
        self.roles = roles
        self.stages = stages
        self.workspace = Workspace()
        #: the optional sensors' arrays these robots receive
        self.keys = keys
        #: the group's rows, and the (world, version) they were found for
        self.rows: np.ndarray | None = None
        self.rows_key: tuple[int, int] | None = None


class Simulation:
    """A steppable run.

    Parameters
    ----------
    start
        ``(n, 2)`` start positions.
    brain
        The brain of every robot (of every role not in ``role_brains``).
    sensing
        Neighbour sensor parameters.
    rng
        Source of all randomness (a Generator; its seed sequence is kept so
        that :meth:`reset` replays the run exactly).
    comms, engine, stop
        Parameters.
    formation
        ``(m, 2)`` the objective's points, stored with the recording for its
        viewers (a map of points; ``(0, 2)`` for other objectives).
    dynamics
        The dynamics plug-in (default: single integrator (2.1)).
    plant
        What moves the robots (default: the dynamics, simulated).
    adapter
        Velocity-to-wheels adapter for velocity brains on wheeled dynamics.
    safety
        Stages applied after each brain's own ``default_safety`` stages.
    events
        Team events (joins and leaves).
    faults
        Fault plug-ins (:mod:`swarmshaper.engine.faults`): links the sensor
        misses, motors that fail.  None: the run is exactly the fault-free run.
    sensing_filter
        Every robot's smoothing of its own sensed displacements
        (:mod:`swarmshaper.engine.filters`), or None: the brains see the raw
        readings.
    role, radius, headings
        ``(n,)`` role names or codes, body radii (m) and initial headings.
    arena
        ``(xmin, ymin, xmax, ymax)`` for the ``borders`` sensor.
    sensors
        Extra sensors (besides those the brains declare).
    measures
        The run's measures, in order: names in
        :data:`~swarmshaper.engine.measure.MEASURES` or factories, each
        called with a :class:`~swarmshaper.engine.measure.MeasureSetup`
        whenever the run (re)starts; None:
        :data:`~swarmshaper.engine.measure.DEFAULT_MEASURES`.  The scenario
        builder passes the standard set with the objective's; the brains'
        ``extra_measures`` follow.
    role_brains
        Brains for particular roles, by role name.
    stage_factory
        Builds a brain's ``default_safety`` stage by name (the scenario
        builder passes the registry's).
    initial_claims
        ``(n,)`` each starting robot's first claim, instead of its brain's
        :meth:`~swarmshaper.engine.brain.Brain.arrive` (robots deployed with a
        known assignment).
    objective
        The run's resolved objective (opaque to the engine; the measures'
        factories read it from their setup).
    meta
        Facts stored with the recording.
    progress
        Called as ``progress("init", done, total)`` while the robots' first
        claims are made (the Initialisation (2.9) of a large team takes a
        while).

    The run is set up (every robot's first claim, its memory) once, here;
    :meth:`reset` restarts it.
    """

    def __init__(
        self,
        start: np.ndarray,
        brain: Brain,
        *,
        sensing: SensingParams,
        rng: np.random.Generator,
        comms: CommsParams | None = None,
        engine: EngineParams | None = None,
        stop: StopParams | None = None,
        formation: np.ndarray | None = None,
        dynamics: Dynamics | None = None,
        plant: Plant | None = None,
        adapter: Adapter | None = None,
        safety: Sequence[SafetyStage] = (),
        events: Sequence[TeamEvent] = (),
        faults: Sequence[Fault] = (),
        sensing_filter: SensingFilter | None = None,
        role: Sequence[str | int] | np.ndarray | None = None,
        radius: np.ndarray | float | None = None,
        headings: np.ndarray | None = None,
        arena: tuple[float, float, float, float] | None = None,
        sensors: Sequence[Sensor] = (),
        measures: Sequence[MeasureFactory | str] | None = None,
        role_brains: Mapping[str, Brain] | None = None,
        stage_factory: Callable[[str], SafetyStage] | None = None,
        initial_claims: np.ndarray | None = None,
        objective: Any = None,
        meta: dict[str, Any] | None = None,
        progress: Progress | None = None,
    ) -> None:
        self.start = np.array(start, dtype=float).reshape(-1, 2)
        self.sensing = sensing
        self.comms = comms or CommsParams()
        self.engine = engine or EngineParams()
        self.stop_params = stop or StopParams()
        self.formation = np.empty((0, 2)) if formation is None else np.asarray(formation, float)
        self.objective = objective
        self.dynamics = dynamics or SingleIntegrator()
        self._plant_given = plant
        self.adapter = adapter
        self.safety = list(safety)
        self.events = sorted(events, key=lambda e: e.t)
        self.faults = list(faults)
        self.sensing_filter = sensing_filter
        n = self.start.shape[0]
        codes = (
            np.zeros(n, np.int8)
            if role is None
            else np.array([r if isinstance(r, int | np.integer) else role_code(r) for r in role])
        ).astype(np.int8)
        self._role0 = codes
        self._radius0 = np.broadcast_to(np.asarray(0.0 if radius is None else radius, float), (n,))
        self._headings0 = headings
        self._initial_claims = (
            None if initial_claims is None else np.asarray(initial_claims, dtype=np.int64)
        )
        self.arena = arena
        self.meta = dict(meta or {})
        self._measure_factories = [
            MEASURES.get(m) if isinstance(m, str) else m
            for m in (DEFAULT_MEASURES if measures is None else measures)
        ]
        self._stage_factory = stage_factory
        role_brains = dict(role_brains or {})
        self._brains_by_role = {role_code(k): v for k, v in role_brains.items()}
        self._default_brain = brain
        brains = [brain, *role_brains.values()]
        kinds = {b.uses_comms for b in brains}
        if len(kinds) > 1:
            raise ValueError("brains that communicate and brains that do not cannot share a run")
        self.uses_comms = kinds.pop()
        #: floats each robot broadcasts after its control (Brain.values), heard as "heard"
        self._value_width = max(int(b.broadcast_values) for b in brains)
        if self._value_width and not self.uses_comms:
            raise ValueError("a brain that broadcasts values must declare its payload")
        self.stop_rule = STOP_RULES.get(self.stop_params.rule)
        if self.engine.schedule not in SCHEDULES:
            raise ValueError(f"schedule must be one of {SCHEDULES}")
        for b in brains:
            if b.command == "velocity" and self.dynamics.command == "wheels" and adapter is None:
                raise ValueError(
                    f"protocol '{b.name}' commands velocities but '{self.dynamics.name}' "
                    "takes wheel speeds: give a command adapter"
                )
            if b.command == "wheels" and self.dynamics.command != "wheels":
                raise ValueError(
                    f"protocol '{b.name}' commands wheel speeds but '{self.dynamics.name}' "
                    "takes velocities"
                )
        sensor_names = {s.name for s in sensors}
        self._sensors = list(sensors)
        # the scenario's sensors reach every robot; a brain's own, only its robots
        self._common_keys = frozenset(k for s in sensors for k in s.provides)
        needed = {name for b in brains for name in b.sensors} - sensor_names
        if needed:
            from swarmshaper.engine.sensors import SENSORS

            for name in sorted(needed):
                self._sensors.append(SENSORS.get(name)(None, sensing.range))
        self.dt = self.dynamics.step_period(self.engine.dt)
        seq = rng.bit_generator.seed_seq
        self._bitgen = type(rng.bit_generator)
        self._seed = (seq.entropy, seq.spawn_key, seq.pool_size)
        self.reset(progress)

    # -- construction from a scenario ------------------------------------------------
    @classmethod
    def from_scenario(cls, scenario: Any, seed: int | None = None, **kw: Any) -> Simulation:
        """Build from a scenario file path or a :class:`~swarmshaper.scenario.Scenario`.

        The scenario's formation, start, plug-ins and events are resolved as
        ``swarmshaper simulate`` does (:func:`swarmshaper.build.build_simulation`).
        """
        from swarmshaper.build import build_simulation

        return build_simulation(scenario, seed=seed, **kw)

    # -- randomness --------------------------------------------------------------------
    def _generator(self, ss: np.random.SeedSequence) -> np.random.Generator:
        return np.random.Generator(self._bitgen(ss))

    # -- reset -------------------------------------------------------------------------
    def reset(self, progress: Progress | None = None) -> None:
        """Restart the run from the start (same seed: the same run).

        The constructor has already set the run up: a driver steps a new
        :class:`Simulation` straight away, and calls ``reset()`` only to run
        it again (each call redoes the Initialisation (2.9)).
        """
        ent, key, pool = self._seed
        root = np.random.SeedSequence(ent, spawn_key=key, pool_size=pool)
        # the first three streams keep the order of swarmshaper 0.1 (same runs)
        s_sense, s_comms, s_order = root.spawn(3)
        s_events, s_plant, s_safety, s_sensors = root.spawn(4)
        self._rng_sense = self._generator(s_sense)
        self._rng_sensors = self._generator(s_sensors)
        self._rng_comms = self._generator(s_comms)
        self._rng_order = self._generator(s_order)
        self._rng_events = self._generator(s_events)
        self._rng_safety = self._generator(s_safety)
        self.plant = self._plant_given or SimulatedPlant(self.dynamics, self._generator(s_plant))
        state = self.dynamics.initial_state(self.start, self._headings0)
        self.world = World(state, self._role0, self._radius0)
        self._claims = self.world.add_column("claim", -1, np.int64)
        self.world.add_objects("memory", _no_memory)
        self.world.add_column("needs_memory", False, bool)
        self.world.add_column("arrived", False, bool)
        self.world.add_column("path_length", 0.0)
        self._start_of: dict[int, np.ndarray] = {}
        self.channel = Channel(self.comms, self.sensing.range)
        self.tracker = None if self.uses_comms else Tracker()
        if self.sensing_filter is not None:
            self.sensing_filter.reset()
        for sensor in self._sensors:
            sensor.reset()
        n0 = self.start.shape[0]
        self.recorder = Recorder(self.engine.record_every or max(1, n0 // 50))
        self._build_groups()
        self._build_measures()
        self.step_index = 0
        self.t = 0.0
        self.done = False
        self.activations = 0
        self.remaps = 0
        self.events_applied = 0
        self._exhausted_left = 0
        self._valid_left = 0
        self.interventions = {s.name: 0 for g in self._groups for s in g.stages}
        self._pending = list(self.events)
        self._arriving = np.empty(0, dtype=np.intp)
        #: the commands of the last step: to the plant, and the velocities after safety
        self.last_command: np.ndarray | None = None
        self.last_velocity: np.ndarray | None = None
        self.last_brain_command: np.ndarray | None = None
        self.n_robots_start = n0
        self._wall0 = time.perf_counter()
        self._apply_events(0.0)
        # the faults' streams come after every earlier stream: fault-free runs are unchanged
        setup = FaultSetup(self.world, self.stop_params.t_max, self.dynamics)
        for f, ss in zip(self.faults, root.spawn(1)[0].spawn(len(self.faults)), strict=True):
            f.reset(setup, self._generator(ss))
        # what robots are told before deployment (Brain.deploy): a stream of its own,
        # spawned after every earlier one, so that other runs are unchanged
        rng_deploy = self._generator(root.spawn(1)[0])
        for g in self._groups:
            rows = self._group_rows(g)
            g.brain.deploy(self.world.uid if rows is None else self.world.uid[rows], rng_deploy)
        for u, p in zip(self.world.uid.tolist(), self.world.positions, strict=True):
            self._start_of.setdefault(int(u), p.copy())
        self.n_robots_start = self.world.n
        # t0: each robot's first claim from its own view (Initialisation (2.9))
        self._links, self._batch = self._sense()
        self._rng_trigger = self._rng_order.spawn(1)[0]
        self._arrive_all(progress)
        claims = self._claims
        for r in range(self.world.n):
            self.recorder.event(0, int(self.world.uid[r]), "init", -1, int(claims[r]))
        self._broadcast()
        if self.uses_comms and self.comms.delay == 0:
            # the first broadcasts arrive at t0 (memory M(t0))
            self._links, self._batch = self._sense()
        memories = self.world.objects("memory")
        for r in range(self.world.n):
            memories[r] = self._brain_of_row(r).init_memory(self._view_of_row(r))
        if self._value_width:
            # the first values (from the first memories) are heard at t0, as the payloads
            self._post_values()
            self._batch.extra["heard"] = self.channel.heard(
                self._links, self.world.uid, self._value_width, self.world.version
            )
        for g in self._groups:
            g.workspace.changed = np.arange(self.world.n)
        self.world.column("arrived")[:] = False

    def _build_groups(self) -> None:
        role_sets: dict[int, list[int]] = {}
        for code in range(len(ROLES)):
            b = self._brains_by_role.get(code, self._default_brain)
            role_sets.setdefault(id(b), []).append(code)
        brains = {id(self._default_brain): self._default_brain}
        brains.update({id(b): b for b in self._brains_by_role.values()})
        self._groups = []
        self._keys: dict[int, frozenset[str]] = {}
        for bid, codes in role_sets.items():
            b = brains[bid]
            stages = [self._make_stage(name) for name in b.default_safety] + [
                s for s in self.safety if s.acts_on in ("velocity", "wheels") and b.scenario_safety
            ]
            own = {
                k for sensor in self._sensors if sensor.name in b.sensors for k in sensor.provides
            }
            keys = self._common_keys | own | ({"heard"} if b.broadcast_values else set())
            self._groups.append(_Group(b, tuple(codes), stages, frozenset(keys)))
            self._keys[id(b)] = frozenset(keys)
        self._single = len(self._groups) == 1

    def _make_stage(self, name: str) -> SafetyStage:
        if self._stage_factory is not None:
            return self._stage_factory(name)
        from swarmshaper.engine.safety import SAFETY, SafetyContext

        ctx = SafetyContext(self.sensing.range, self.dt, self.formation)
        return SAFETY.get(name)(ctx)

    def _build_measures(self) -> None:
        setup = MeasureSetup(
            world=self.world,
            stop=self.stop_params,
            objective=self.objective,
            sensing_range=float(self.sensing.range),
            arena=self.arena,
            before={},
        )
        built: dict[str, Measure] = {}
        for factory in self._measure_factories:
            m = factory(dataclasses.replace(setup, before=dict(built)))
            built[m.name] = m
        for g in self._groups:
            for m in g.brain.extra_measures():
                built[m.name] = m
        self._measures = built

    def _view_of_row(self, r: int, brain: Brain | None = None) -> LocalView:
        """Row r's view of the prepared batch, with the sensors its brain receives."""
        b = self._brain_of_row(r) if brain is None else brain
        return self._batch.restricted(self._keys[id(b)]).view(r)

    def _brain_of_row(self, r: int) -> Brain:
        if self._single:
            return self._default_brain
        return self._brains_by_role.get(int(self.world.role[r]), self._default_brain)

    def _group_rows(self, g: _Group) -> np.ndarray | None:
        """Rows of group g, or None when it covers every robot (kept until the team
        changes: the world's version, or a new world after a reset)."""
        if self._single:
            return None
        key = (id(self.world), self.world.version)
        if g.rows_key != key:
            g.rows = np.flatnonzero(np.isin(self.world.role, g.roles))
            g.rows_key = key
        return g.rows

    # -- sensing -----------------------------------------------------------------------
    def _sense(self) -> tuple[Links, ViewBatch]:
        w = self.world
        links = sense(w.positions, self.sensing, self._rng_sense, w.uid)
        #: the true links, for the measures; the robots see them after the faults
        self._true_links = links
        for f in self.faults:
            if f.acts_on_sensing:
                links = f.sensed(links, w, self.t)
        if self.tracker is None:
            ids, held = self.channel.receive(links, w.uid, self._rng_comms, w.version)
        else:
            ids, held = self.tracker.labels(links), np.full(links.n_links, -1, dtype=np.int64)
        disp = links.displacement
        if self.sensing_filter is not None:
            # each robot's own smoothing of its own links (engine/filters.py)
            disp = self.sensing_filter.apply(w.uid[links.observer], ids, disp, self.t)
        heading = self.dynamics.heading(w.state)
        wheels = self.dynamics.wheels(w.state)
        extra: dict[str, np.ndarray] = {}
        if self._sensors:
            ctx = SensorContext(w.positions, heading, w.role, self.arena, links)
            for s in self._sensors:
                extra.update(s.read(ctx, self._rng_sensors))
        layout = {k: v for s in self._sensors for k, v in s.provides.items()}
        if self._value_width:
            extra["heard"] = self.channel.heard(links, w.uid, self._value_width, w.version)
            layout["heard"] = PER_LINK
        batch = ViewBatch(
            uid=w.uid,
            offsets=links.offsets,
            observer=links.observer,
            displacements=disp,
            neighbour_ids=ids,
            messages=held,
            own_claims=self._claims,
            neighbour_roles=w.role[links.target] if w.role.any() else None,
            heading=heading,
            wheels=wheels,
            extra=extra,
            layout=layout,
        )
        return links, batch

    def _broadcast(self) -> None:
        if self.uses_comms:
            self.channel.broadcast(self.world.uid, self._claims, self.world.version)

    def _post_values(self) -> None:
        """Every robot's values after its control phase (Brain.values) onto the channel."""
        w = self.world
        vals = np.full((w.n, self._value_width), np.nan)
        memories = w.objects("memory")
        for g in self._groups:
            if not g.brain.broadcast_values:
                continue
            rows = self._group_rows(g)
            mems = memories if rows is None else [memories[r] for r in rows.tolist()]
            v = np.asarray(g.brain.values(mems), dtype=float).reshape(len(mems), -1)
            vals[slice(None) if rows is None else rows, : v.shape[1]] = v
        self.channel.post(w.uid, vals, w.version)

    def _arrive_all(self, progress: Progress | None) -> None:
        """First claims of every robot at t0."""
        w = self.world
        n = w.n
        if self._initial_claims is not None:
            n0 = self._initial_claims.shape[0]
            self._claims[:n0] = self._initial_claims
        for g in self._groups:
            rows = self._group_rows(g)
            rows_a = np.arange(n) if rows is None else rows
            if self._initial_claims is not None:
                rows_a = rows_a[w.uid[rows_a] >= self._initial_claims.shape[0]]
            if g.brain.omniscient:
                self._claims[rows_a] = g.brain.assign(w.positions[rows_a])
                continue
            tick = max(1, rows_a.size // 100)
            for k, r in enumerate(rows_a.tolist()):
                self._claims[r] = g.brain.arrive(self._view_of_row(r, g.brain))
                if progress is not None and (k + 1) % tick == 0:
                    progress("init", k + 1, rows_a.size)

    # -- the team ----------------------------------------------------------------------
    def add_robots(
        self,
        positions: np.ndarray,
        role: str = "robot",
        radius: float | None = None,
        heading: float | None = None,
    ) -> np.ndarray:
        """Robots join now (between steps); returns their fresh uids.

        Each new robot's brain :meth:`~swarmshaper.engine.brain.Brain.arrive`
        runs on its first view, and its memory is set up on the step after.

        Raises
        ------
        ValueError
            ``positions`` not ``(k, 2)`` or beyond
            :data:`~swarmshaper.limits.COORD_LIMIT`, or NaN or inf in
            ``positions``, ``radius`` or ``heading`` (each named).
        """
        pos = np.atleast_2d(np.asarray(positions, dtype=float))
        if pos.ndim != 2 or pos.shape[1] != 2 or pos.shape[0] == 0:
            raise ValueError("positions must be (k, 2)")
        from swarmshaper.limits import COORD_LIMIT

        _check_finite(pos, "positions", COORD_LIMIT)
        if radius is not None:
            _check_finite(radius, "radius")
        if heading is not None:
            _check_finite(heading, "heading")
        rad = float(self._radius0.max(initial=0.0) if radius is None else radius)
        heads = None if heading is None else np.full(pos.shape[0], heading)
        state = self.dynamics.initial_state(pos, heads)
        uids = self.world.add(state, role_code(role), rad)
        self._claims = self.world.column("claim")
        self.world.column("arrived")[-pos.shape[0] :] = True
        for g in self._groups:
            g.workspace.clear()
        for u, p in zip(uids.tolist(), pos, strict=True):
            self._start_of[int(u)] = p.copy()
            self.recorder.event(self.step_index, int(u), "join", -1, -1)
        self._batch = None  # the next step senses the new team
        return uids

    def remove_robots(self, uids: Sequence[int] | np.ndarray) -> None:
        """Robots leave now: gone from sensing, the channel and the team.

        Raises
        ------
        ValueError
            For a uid that is not in the team (never was, or has left).
        """
        uids = np.unique(np.asarray(uids).reshape(-1))
        if uids.size == 0:
            return
        rows = self.world.rows_of(uids, "uids")
        for m in self._measures.values():
            m.on_remove(uids, rows, self.world)
        mems = self.world.objects("memory")
        for r in rows.tolist():
            self._exhausted_left += getattr(mems[r], "exhausted", 0)
            self._valid_left += getattr(mems[r], "valid", 0)
        self.world.remove(uids, "uids")
        self._claims = self.world.column("claim")
        for g in self._groups:
            g.workspace.clear()
        for u in uids.tolist():
            self.recorder.event(self.step_index, int(u), "leave", -1, -1)
        self._batch = None

    def _apply_events(self, t: float) -> None:
        eps = 1e-9 * self.dt
        while self._pending and self._pending[0].t <= t + eps:
            ev = self._pending.pop(0)
            if isinstance(ev, Join):
                if ev.positions is None:
                    if self.world.n == 0:
                        from swarmshaper.errors import InputError

                        raise InputError(
                            "events.join.near", f"no robot left to join near at t = {ev.t:g} s"
                        )
                    ev = dataclasses.replace(
                        ev, positions=ev.place(self.world.positions, self._rng_events)
                    )
                self._check_join(ev)
                self.add_robots(ev.positions, ev.role, ev.radius, ev.heading)
            elif isinstance(ev, Leave):
                protected = {u for e in self._pending if isinstance(e, Leave) for u in e.robots}
                gone = ev.pick(self.world.uid, protected, self._rng_events)
                missing = gone[~self.world.alive(gone)]
                if missing.size:
                    from swarmshaper.errors import InputError

                    raise InputError(
                        "events.leave.robots",
                        f"robot {int(missing[0])} is not in the team at t = {ev.t:g} s",
                    )
                self.remove_robots(gone)
            self.events_applied += 1

    def _check_join(self, ev: Join) -> None:
        radius = float(self._radius0.max(initial=0.0) if ev.radius is None else ev.radius)
        if radius <= 0 or self.world.n == 0:
            return
        from scipy.spatial import cKDTree

        from swarmshaper.errors import InputError

        tree = cKDTree(self.world.positions)
        reach = radius + float(self.world.radius.max(initial=0.0))
        d, j = tree.query(ev.positions, k=1)
        bad = np.flatnonzero(d < reach)
        if bad.size:
            k = int(bad[0])
            raise InputError(
                f"events.join.positions[{k}]",
                f"lies on robot {int(self.world.uid[j[k]])} at t = {ev.t:g} s "
                f"({d[k]:.3g} m apart, bodies need {reach:.3g} m)",
            )

    def _prepare(self) -> None:
        """Sense the next step's views; new robots arrive, last step's get a memory."""
        self._links, self._batch = self._sense()
        w = self.world
        memories = w.objects("memory")
        need = np.flatnonzero(w.column("needs_memory"))
        for r in need.tolist():
            memories[r] = self._brain_of_row(r).init_memory(self._view_of_row(r))
        w.column("needs_memory")[need] = False
        arrived = np.flatnonzero(w.column("arrived"))
        for r in arrived.tolist():
            brain = self._brain_of_row(r)
            self._claims[r] = brain.arrive(self._view_of_row(r, brain))
            self.recorder.event(self.step_index, int(w.uid[r]), "init", -1, int(self._claims[r]))
        w.column("needs_memory")[arrived] = True
        self._arriving = arrived
        w.column("arrived")[:] = False
        if need.size:
            for g in self._groups:
                g.workspace.changed = np.union1d(g.workspace.changed, need)

    # -- one step ----------------------------------------------------------------------
    def step(
        self, commands: Mapping[int, np.ndarray] | None = None, *, bypass_safety: bool = False
    ) -> StepInfo:
        """Advance the run by one step.

        Parameters
        ----------
        commands
            Optional commands by uid that replace the brains' commands for
            those robots this step, for policies driven from outside.  They
            are in the robot's brain's command space (velocities, or wheel
            speeds for a wheel brain) and take the brain's place: the safety
            stages filter them and the adapter turns velocities into wheel
            speeds, as for the brain's own commands.
        bypass_safety
            True: the given commands skip the safety stages (they still pass
            the adapter).  For a caller that does its own safety, explicitly.

        Raises
        ------
        TypeError
            ``commands`` is not a mapping.
        ValueError
            A key that is not the uid of a robot in the team, or a command that
            is not ``(2,)`` finite numbers; nothing has moved then.
        """
        if self.done:
            raise RuntimeError("the run has ended; reset() to run it again")
        # checked before anything moves: a refused call leaves the run as it was
        override = None
        if commands is not None and not isinstance(commands, Mapping):
            raise TypeError(
                f"commands: must be a mapping {{uid: (2,) command}}, not {type(commands).__name__}"
            )
        if commands:
            uids, vals = _command_table(commands)
            rows = self.world.rows_of(uids, "commands")
            order = np.argsort(rows)
            override = (rows[order], vals[order], bool(bypass_safety))
        if self._batch is None:
            self._arriving = np.empty(0, dtype=np.intp)
            self._prepare()
        k = self.step_index
        links, batch = self._links, self._batch
        w = self.world
        act0, remap0 = self.activations, self.remaps
        if k > 0:
            self._decide(links, batch)
            self._broadcast()
        velocity, command, reports = self._control(batch, override)
        if self._value_width:
            self._post_values()
        self.last_command, self.last_velocity = command, velocity
        frame = Frame(self.t, k, w, self._true_links, command, velocity, self._claims, reports)
        series: dict[str, float] = {"step_times": self.t, "n_alive": w.n}
        for m in self._measures.values():
            m.observe(frame)
            series.update(m.series())
        heading = self.dynamics.heading(w.state)
        wheels = self.dynamics.wheels(w.state)
        self.recorder.sample(k, self.t, w.uid, w.positions, self._claims, heading, wheels)
        self.recorder.series(series)
        n_steps = int(round(self.stop_params.t_max / self.dt))
        if self.stop_rule(self._measures, self.stop_params) or k >= n_steps:
            self.done = True
        else:
            old = w.positions.copy()
            before = w.state.copy() if any(f.acts_on_plant for f in self.faults) else None
            self.plant.apply(w, command, self.dt)
            if before is not None:
                for f in self.faults:
                    if f.acts_on_plant:
                        f.moved(w, before, self.t)
            d = w.positions - old
            w.column("path_length")[:] += np.sqrt(np.einsum("ij,ij->i", d, d))
            for m in self._measures.values():
                m.moved(w, old)
            self.step_index = k + 1
            self.t = self.step_index * self.dt
            self._apply_events(self.t)
            self._arriving = np.empty(0, dtype=np.intp)
            self._prepare()
        return StepInfo(
            self.t,
            k,
            w.n,
            self.activations - act0,
            self.remaps - remap0,
            self.done,
        )

    def _decide(self, links: Links, batch: ViewBatch) -> None:
        seq = self.engine.schedule == "sequential"
        memories = self.world.objects("memory")
        claims = self._claims
        uid = self.world.uid
        rec = self.recorder
        k = self.step_index
        full = batch
        for g in self._groups:
            batch = full.restricted(g.keys)
            rows = self._group_rows(g)
            sub = batch if rows is None else batch.subset(rows)
            trig = np.flatnonzero(g.brain.triggered(sub, self._rng_trigger))
            if rows is not None:
                trig = rows[trig]
            if self._arriving.size:
                trig = np.setdiff1d(trig, self._arriving)
            changed: list[int] = []
            # the order of decisions matters only where a decision is a claim others
            # hear within the step; brains without claims take the batch path
            seq_g = seq and g.brain.claims is not None
            if trig.size:
                if seq_g:
                    trig = self._rng_order.permutation(trig)
                    decisions = None
                else:
                    decisions = g.brain.decide_batch(batch, trig, memories, g.workspace)
                pending: list[tuple[int, int]] = []
                for idx, i in enumerate(trig.tolist()):
                    if decisions is not None:
                        dec = decisions[idx]
                    else:
                        dec = g.brain.decide(batch.view(i), memories[i])
                    self.activations += 1
                    if dec.event != "none":
                        changed.append(i)
                    if dec.point is not None and dec.point != claims[i]:
                        if seq_g:
                            rec.event(k, int(uid[i]), "remap", int(claims[i]), dec.point)
                            claims[i] = dec.point
                            if self.uses_comms:
                                self.channel.deliver_now(
                                    links,
                                    i,
                                    dec.point,
                                    batch.messages,
                                    batch.neighbour_ids,
                                    int(uid[i]),
                                )
                        else:
                            pending.append((i, dec.point))
                        self.remaps += 1
                    elif dec.event in ("kept", "memory-exhausted-stay"):
                        rec.event(k, int(uid[i]), dec.event, int(claims[i]), int(claims[i]))
                for i, p in pending:
                    rec.event(k, int(uid[i]), "remap", int(claims[i]), p)
                    claims[i] = p
            if changed:
                g.workspace.changed = np.union1d(g.workspace.changed, changed).astype(np.intp)

    def _control(self, batch: ViewBatch, override=None):
        """Every robot's command: brain, external override, safety stages, adapter.

        ``override``: ``(rows, commands, bypass)`` from :meth:`step`, rows sorted.
        """
        w = self.world
        n = w.n
        memories = w.objects("memory")
        wheeled = self.dynamics.command == "wheels"
        velocity = (
            np.zeros((n, 2)) if any(g.brain.command == "velocity" for g in self._groups) else None
        )
        command = np.zeros((n, 2))
        #: the brains' own commands this step, before any external override
        self.last_brain_command = np.zeros((n, 2))
        reports: dict[str, float] = {}
        for g in self._groups:
            rows = self._group_rows(g)
            gb = batch.restricted(g.keys)
            sub = gb if rows is None else gb.subset(rows)
            mems = memories if rows is None else [memories[r] for r in rows.tolist()]
            if rows is not None:
                ws_changed = g.workspace.changed
                g.workspace.changed = np.flatnonzero(np.isin(rows, ws_changed))
            g.workspace.reports = {}
            u = np.asarray(g.brain.control(sub, mems, g.workspace), dtype=float).reshape(-1, 2)
            g.workspace.changed = np.empty(0, dtype=np.intp)
            reports.update(g.workspace.reports)
            self.last_brain_command[slice(None) if rows is None else rows] = u
            mine = given = None
            if override is not None:  # an external policy takes the brain's place
                o_rows, o_vals, bypass = override
                if rows is None:
                    mine, given = o_rows, o_vals
                else:
                    hit = np.isin(o_rows, rows)
                    mine, given = np.searchsorted(rows, o_rows[hit]), o_vals[hit]
                u = u.copy()
                u[mine] = given
                if not bypass:
                    mine = None
            kind = g.brain.command
            for s in g.stages:
                if s.acts_on == kind:
                    u = self._apply_stage(s, sub, u, g.workspace.reports)
            if mine is not None:  # bypass_safety: the given commands as given
                u[mine] = given
            sel = slice(None) if rows is None else rows
            if kind == "velocity":
                velocity[sel] = u
                if wheeled:
                    head = self.dynamics.heading(w.state)
                    u = self.adapter(u, head if rows is None else head[rows])
                    adapted = u[mine].copy() if mine is not None else None
                    for s in g.stages:
                        if s.acts_on == "wheels":
                            u = self._apply_stage(s, sub, u, g.workspace.reports)
                    if mine is not None:
                        u[mine] = adapted
            command[sel] = u
        return velocity, command, reports

    def _apply_stage(
        self, s: SafetyStage, sub: ViewBatch, u: np.ndarray, reports: dict[str, Any]
    ) -> np.ndarray:
        """One safety stage on a group's commands; counts the rows it changed."""
        if s.reads_reports:
            u, hit = s.apply(sub, u, self._rng_safety, reports=reports)
        else:
            u, hit = s.apply(sub, u, self._rng_safety)
        self.interventions[s.name] += int(np.count_nonzero(hit))
        return u

    # -- driving and reading -----------------------------------------------------------
    def run(self, progress: Progress | None = None) -> SimulationOutput:
        """Step until the stop rule holds or ``t_max``; return the output."""
        t_max = self.stop_params.t_max
        while not self.done:
            self.step()
            if progress is not None and self.step_index % 100 == 0:
                progress("run", self.t, t_max)
        return self.output()

    def views(self) -> dict[int, LocalView]:
        """Each alive robot's local view for the next step, keyed by uid."""
        if self._batch is None:
            self._arriving = np.empty(0, dtype=np.intp)
            self._prepare()
        b = self._batch
        return {int(b.uid[r]): self._view_of_row(r) for r in range(b.n)}

    @property
    def brains(self) -> dict[str, Brain]:
        """The brain each role's robots run, by role name (read-only; one brain
        may serve several roles), for studies and tests that observe them."""
        return {r: self._brains_by_role.get(c, self._default_brain) for c, r in enumerate(ROLES)}

    def resolve_labels(self) -> dict[int, dict[int, int]]:
        """For analysis only: ``{observer uid: {neighbour label: neighbour uid}}``.

        What the labels in the current views stand for (track labels, or the
        IDs of Chapter 2's messages).  A robot never sees this; a study uses
        it to name the neighbours a robot's memory refers to.
        """
        self.views()  # make sure the next step's views exist
        links, b = self._links, self._batch
        uid = self.world.uid
        out: dict[int, dict[int, int]] = {int(u): {} for u in uid.tolist()}
        for o, lab, t in zip(
            links.observer.tolist(), b.neighbour_ids.tolist(), links.target.tolist(), strict=True
        ):
            out[int(uid[o])][int(lab)] = int(uid[t])
        return out

    def measures(self) -> dict[str, Any]:
        """The current value of every measure, flattened into one dict."""
        out: dict[str, Any] = {}
        for m in self._measures.values():
            out.update(m.series())
            out.update(m.summary())
        return out

    def measure(self, name: str) -> Measure:
        """One measure object by name."""
        return self._measures[name]

    def has_measure(self, name: str) -> bool:
        """Whether the run has a measure of that name."""
        return name in self._measures

    def rule_holds(self) -> bool:
        """Whether the stop rule holds now (a run can also end at ``t_max``)."""
        return bool(self.stop_rule(self._measures, self.stop_params))

    def start_positions(self, uids: np.ndarray) -> np.ndarray:
        """``(k, 2)`` where each robot started (its join position for joiners)."""
        return np.array([self._start_of[int(u)] for u in uids]).reshape(-1, 2)

    def output(self) -> SimulationOutput:
        """The run's output so far (the recording ends at the current state)."""
        w = self.world
        self.recorder.force_sample(
            self.t,
            w.uid,
            w.positions,
            self._claims,
            self.dynamics.heading(w.state),
            self.dynamics.wheels(w.state),
        )
        mems = w.objects("memory")
        exhausted = self._exhausted_left + sum(getattr(m, "exhausted", 0) for m in mems)
        valid = self._valid_left + sum(getattr(m, "valid", 0) for m in mems)
        recording = self.recorder.finish(
            self.dt, self.formation, dict(self.meta), w.ever_role, w.ever_radius
        )
        return SimulationOutput(
            measures=self._measures,
            recording=recording,
            steps=self.step_index,
            sim_time=self.t,
            activations=self.activations,
            remaps=self.remaps,
            memory_exhausted=exhausted,
            safety_interventions=dict(self.interventions),
            events_applied=self.events_applied,
            n_robots_start=self.n_robots_start,
            wall_time_s=time.perf_counter() - self._wall0,
            extra={
                "final_positions": w.positions.copy(),
                "final_points": self._claims.copy(),
                "final_uids": w.uid.copy(),
                "valid_activations": valid,
                "start_positions": self.start_positions(w.uid),
                "path_lengths": w.column("path_length").copy(),
            },
        )


def _check_finite(value: Any, name: str, limit: float = np.inf) -> None:
    """Refuse NaN, inf and (with ``limit``) larger magnitudes in an argument, naming it
    and the row of a ``(k, 2)`` table (``ValueError``)."""
    arr = np.asarray(value, dtype=float)
    flat = arr.reshape(-1)
    bad = ~np.isfinite(flat) | (np.abs(flat) > limit)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        where = f"[{k // 2}]" if arr.ndim == 2 else ""
        v = flat[k]
        why = "must be finite" if not np.isfinite(v) else f"beyond the limit of {limit:g} m"
        raise ValueError(f"{name}{where}: {why}, got {v}")


def _command_table(commands: Mapping[Any, Any]) -> tuple[np.ndarray, np.ndarray]:
    """``(k,)`` uids and ``(k, 2)`` commands of ``step(commands=...)``, each checked.

    Raises
    ------
    ValueError
        A key that is not an integer uid, or a command that is not finite
        ``(2,)`` numbers (a scalar is not broadcast).
    """
    uids = np.empty(len(commands), dtype=np.int64)
    vals = np.empty((len(commands), 2))
    for k, (u, c) in enumerate(commands.items()):
        if isinstance(u, bool) or not isinstance(u, int | np.integer):
            raise ValueError(f"commands: keys are robot uids (integers), got {u!r}")
        try:
            arr = np.asarray(c, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(
                f"commands[{int(u)}]: must be 2 numbers, got {type(c).__name__}"
            ) from None
        if arr.shape != (2,):
            raise ValueError(f"commands[{int(u)}]: must have shape (2,), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"commands[{int(u)}]: every command must be finite, got {arr}")
        uids[k], vals[k] = int(u), arr
    return uids, vals


def _no_memory() -> None:
    """A new robot's memory slot before its brain fills it (a module function,
    so that a run pickles)."""
    return None
