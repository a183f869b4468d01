"""Scenario files: TOML -> validated, frozen parameters.

A scenario is parsed with :mod:`tomllib`, validated by strict pydantic models
that reject unknown keys and never coerce (``"20"`` is not a number, ``true``
is not ``1``), and resolved into a frozen :class:`Scenario` holding plain
parameter dataclasses and arrays.  Each plug-in (protocol, dynamics model,
command adapter, safety stage) validates its own table with its own options
model, and the protocol's objective (:mod:`swarmshaper.objectives`) validates
the objective's tables (``[formation]``, ``[leaders]``, ``[avoidance]``), so
this module knows no plug-in and no kind of objective by name.  Every problem is raised as
one :class:`~swarmshaper.errors.InputError` naming the file, the field and the
problem.  Sizes a run could never finish or hold are refused up front
(``[limits]``).  The keys are documented in ``docs/scenarios.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import AliasChoices, Field, ValidationError

from swarmshaper.engine.adapters import ADAPTERS
from swarmshaper.engine.comms import CommsParams
from swarmshaper.engine.dynamics import DYNAMICS
from swarmshaper.engine.events import Join, Leave, TeamEvent
from swarmshaper.engine.faults import FAULTS
from swarmshaper.engine.safety import SAFETY, SafetyContext
from swarmshaper.engine.sensors import SENSORS
from swarmshaper.engine.sensors.neighbours import SensingParams
from swarmshaper.engine.simulation import EngineParams
from swarmshaper.engine.stop import STOP_RULES, StopParams
from swarmshaper.errors import InputError
from swarmshaper.objectives import OBJECTIVES, ResolveInput
from swarmshaper.objectives.tables import Bounds, Gap, Length, Point, check_coords
from swarmshaper.options import Finite, NonNegative, Positive, StrictModel, validate_options
from swarmshaper.protocols import PROTOCOLS
from swarmshaper.registry import Registry
from swarmshaper.tomlfile import input_error, read_toml

__all__ = [
    "Limits",
    "PluginSpec",
    "Scenario",
    "load_scenario",
    "scenario_from_dict",
]


class SensingModel(StrictModel):
    range: Length = 20.0
    noise_std: Gap = 0.0
    extra: list[str] = []
    filter: dict[str, Any] | None = None


class CommsModel(StrictModel):
    range: Length | None = None
    loss: float = Field(0.0, ge=0, lt=1)
    delay: int = Field(0, ge=0)


class ControlModel(StrictModel):
    range: Length = 18.0
    dt: float = Field(0.01, gt=0, le=1.0)
    tau: float | None = Field(None, gt=0, le=10.0)
    schedule: Literal["sequential", "synchronous"] = "sequential"


class RobotsModel(StrictModel):
    count: int | None = Field(None, ge=1)
    init: Literal["random-connected", "random-connected-repair", "positions", "random"] | None = (
        None
    )
    positions: list[Point] | None = None
    region: Length = 40.0
    min_spacing: Gap = 0.0
    max_tries: int = Field(1000, ge=1, le=100_000)
    radius: Gap = 0.0
    points: list[Annotated[int, Field(ge=0)]] | None = None
    headings: list[Finite] | Literal["random"] | None = None


class StopModel(StrictModel):
    rule: str = "converged"
    t_max: Positive = 60.0
    tolerance: Positive = 0.1
    rest_speed: Positive = 0.05
    force_threshold: Positive = 10.0
    edge_threshold: Positive = 0.1


class RecordModel(StrictModel):
    every: int = Field(0, ge=0)


class ArenaModel(StrictModel):
    # ``border`` is the Chapter 5 spelling of the same walls (one of the two, not both)
    bounds: Bounds = Field(validation_alias=AliasChoices("bounds", "border"))


class JoinModel(StrictModel):
    positions: list[Point] | None = Field(None, min_length=1)
    count: int | None = Field(None, ge=1, le=200_000)
    near: Length | None = None
    gap: Gap | None = None
    radius: Gap | None = None
    heading: Finite | None = None


class LeaveModel(StrictModel):
    robots: list[Annotated[int, Field(ge=0)]] | None = None
    fraction: float | None = Field(None, gt=0, le=1)


class EventModel(StrictModel):
    t: NonNegative
    join: JoinModel | None = None
    leave: LeaveModel | None = None


class LimitsModel(StrictModel):
    max_steps: int = Field(10_000_000, ge=1)
    max_robots: int = Field(200_000, ge=1)
    max_points: int = Field(200_000, ge=1)
    max_memory_mb: int = Field(8_192, ge=1)
    max_delay: int = Field(10_000, ge=0)


#: the top-level tables that belong to an objective (validated by it)
OBJECTIVE_TABLES = ("formation", "leaders", "avoidance")


class ScenarioModel(StrictModel):
    name: str = "scenario"
    protocol: str
    #: the task, when it is not the protocol's own kind (an objective that offers it)
    objective: str | None = None
    seed: int = Field(0, ge=0, lt=2**63)
    activation_probability: float | None = Field(None, gt=0, le=1)
    sensing: SensingModel = SensingModel()
    comms: CommsModel = CommsModel()
    control: ControlModel = ControlModel()
    dynamics: dict[str, Any] = {}
    #: the objective's tables, validated by the protocol's objective
    formation: dict[str, Any] | None = None
    robots: RobotsModel = RobotsModel()
    leaders: dict[str, Any] | None = None
    arena: ArenaModel | None = None
    events: list[EventModel] = []
    safety: list[dict[str, Any]] = []
    faults: list[dict[str, Any]] = []
    avoidance: dict[str, Any] | None = None
    stop: StopModel = StopModel()
    protocol_options: dict[str, Any] = {}
    record: RecordModel = RecordModel()
    limits: LimitsModel = LimitsModel()


@dataclass(frozen=True)
class PluginSpec:
    """A plug-in chosen by name, with its validated options."""

    name: str
    options: Any


@dataclass(frozen=True)
class Limits:
    """Bounds on what one run may need (``[limits]``); raise them in the file."""

    max_steps: int = 10_000_000
    max_robots: int = 200_000
    max_points: int = 200_000
    max_memory_mb: int = 8_192
    max_delay: int = 10_000


@dataclass(frozen=True)
class Scenario:
    """A validated scenario, ready to run.

    Attributes
    ----------
    name, protocol, seed
        As in the file.
    objective
        The resolved objective of the protocol's kind (a
        :class:`~swarmshaper.objectives.Objective`: the map, the lattice, the
        corners with their leaders, or a goal); :attr:`formation` is its
        points.
    n_robots
        Team size at the start.
    start
        ``(n, 2)`` explicit start positions, or ``None`` for a random
        connected start drawn from the seed.
    region, min_spacing, max_tries
        Random start parameters.
    sensing, comms, engine, stop
        Parameter dataclasses.
    protocol_options
        The protocol's validated options model instance.
    control_range
        r (m) of (2.6) and (2.17).
    dynamics, adapter
        The dynamics model and the command adapter (or None).
    safety
        The ``[[safety]]`` stages, in order.
    events
        Team events in time order.
    faults
        The ``[[faults]]`` plug-ins (:mod:`swarmshaper.engine.faults`), in order.
    sensing_filter
        ``[sensing] filter`` (:mod:`swarmshaper.engine.filters`), else the
        protocol's own default (``Brain.sensing_filter``), else None.
    robot_radius
        Body radius of every robot (m).
    initial_points
        Each robot's initial map point, or None (brains decide on arrival).
    headings
        ``(n,)`` the robots' initial headings (rad), ``"random"`` (drawn with
        the start), or None (the dynamics' ``initial_heading``).
    arena
        ``(xmin, ymin, xmax, ymax)`` or None.
    sensors
        Extra sensors by name.
    limits
        The size bounds in force.
    source
        The file it came from, if any.
    """

    name: str
    protocol: str
    seed: int
    objective: Any
    n_robots: int
    start: np.ndarray | None
    region: float
    min_spacing: float
    max_tries: int
    sensing: SensingParams
    comms: CommsParams
    engine: EngineParams
    stop: StopParams
    protocol_options: Any
    control_range: float = 18.0
    init: str = "random-connected"
    dynamics: PluginSpec = PluginSpec("single-integrator", None)
    adapter: PluginSpec | None = None
    safety: tuple[PluginSpec, ...] = ()
    events: tuple[TeamEvent, ...] = ()
    faults: tuple[PluginSpec, ...] = ()
    sensing_filter: PluginSpec | None = None
    robot_radius: float = 0.0
    initial_points: np.ndarray | None = None
    arena: tuple[float, float, float, float] | None = None
    sensors: tuple[str, ...] = ()
    limits: Limits = Limits()
    headings: np.ndarray | str | None = None
    source: str | None = None
    raw: dict[str, Any] = field(default_factory=dict, repr=False)
    base_dir: str = "."

    @property
    def formation(self) -> np.ndarray:
        """``(m, 2)`` the objective's points (its map; ``(0, 2)`` for other kinds)."""
        return self.objective.points

    def with_seed(self, seed: int) -> Scenario:
        """The same scenario with another seed (a random formation is drawn anew)."""
        data = dict(self.raw, seed=int(seed))
        return scenario_from_dict(data, file=self.source, base_dir=Path(self.base_dir))


def scenario_from_dict(
    data: dict[str, Any], *, file: str | None = None, base_dir: Path | None = None
) -> Scenario:
    """Validate a scenario given as a dict (the parsed TOML).

    Raises
    ------
    InputError
        On any problem, attributed to ``file``.
    """
    try:
        return _resolve(data, base_dir or Path("."), file)
    except InputError as e:
        raise e.in_file(file) if file else e from None


def _plugin_options(registry: Registry, table: dict[str, Any], key: str, field: str) -> PluginSpec:
    """Split ``table`` into the plug-in's name (under ``key``) and its validated options."""
    table = dict(table)
    name = table.pop(key, None)
    if not isinstance(name, str):
        raise InputError(f"{field}.{key}", "required: the name of a registered plug-in")
    cls = registry.get(name)
    return PluginSpec(name, validate_options(cls.Options, table, field))


def _protocol_options(m: ScenarioModel, proto_cls: Any) -> Any:
    opts = dict(m.protocol_options)
    if m.activation_probability is not None:
        if "activation_probability" in opts:
            raise InputError(
                "activation_probability",
                "give it at the top level or in [protocol_options], not both",
            )
        if "activation_probability" not in proto_cls.Options.model_fields:
            raise InputError(
                "activation_probability", f"protocol '{m.protocol}' has no activation probability"
            )
        opts["activation_probability"] = m.activation_probability
    return validate_options(proto_cls.Options, opts, "protocol_options")


def _objective_class(kind: str | None, protocol: str, needs: str) -> Any:
    """The objective class of a run: the protocol's own kind (``needs``), or the
    file's ``objective`` when that kind offers what the protocol needs."""
    if kind is None or kind == needs:
        return OBJECTIVES.get(needs)
    try:
        cls = OBJECTIVES.get(kind)
    except InputError as e:
        raise InputError("objective", e.problem) from None
    if needs not in cls.offers:
        offered = f" (it offers {', '.join(cls.offers)})" if cls.offers else ""
        raise InputError(
            "objective",
            f"protocol '{protocol}' serves a {needs} objective; a {kind} objective "
            f"cannot give it one{offered}",
        )
    return cls


def _dynamics(m: ScenarioModel, proto_cls: Any) -> tuple[PluginSpec, PluginSpec | None]:
    table = dict(m.dynamics)
    if m.control.tau is not None:
        # [control] tau: the sampling period of the discrete model (3.7)
        table.setdefault("model", "discrete")
        if table["model"] != "discrete":
            raise InputError(
                "control.tau", f"is the period of the discrete model, not '{table['model']}'"
            )
        if "tau" in table:
            raise InputError("control.tau", "give tau once: here or in [dynamics]")
        table["tau"] = m.control.tau
    table.setdefault("model", "single-integrator")
    adapter_name = table.pop("adapter", "none")
    adapter_opts = {k: table.pop(k) for k in ("lookahead",) if k in table}
    dyn = _plugin_options(DYNAMICS, table, "model", "dynamics")
    dyn_cls = DYNAMICS.get(dyn.name)
    if not isinstance(adapter_name, str):
        raise InputError("dynamics.adapter", "must be a string")
    adapter = None
    if adapter_name != "none":
        adapter = PluginSpec(
            adapter_name,
            validate_options(ADAPTERS.get(adapter_name).Options, adapter_opts, "dynamics"),
        )
    elif adapter_opts:
        raise InputError("dynamics.lookahead", 'needs dynamics.adapter = "near-identity"')
    if proto_cls.command == "velocity" and dyn_cls.command == "wheels" and adapter is None:
        raise InputError(
            "dynamics.adapter",
            f"protocol '{m.protocol}' commands velocities but '{dyn.name}' takes wheel "
            'speeds: set adapter = "near-identity" (or choose a velocity model)',
        )
    if proto_cls.command == "wheels" and dyn_cls.command != "wheels":
        raise InputError(
            "dynamics.model",
            f"protocol '{m.protocol}' commands wheel speeds; '{dyn.name}' takes velocities "
            '(use model = "two-wheeled")',
        )
    if adapter is not None and dyn_cls.command != "wheels":
        raise InputError("dynamics.adapter", f"'{dyn.name}' takes velocities: no adapter needed")
    return dyn, adapter


def _events(
    m: ScenarioModel, n0: int, t_max: float, fixed_team: bool, radius: float
) -> tuple[TeamEvent, ...]:
    out: list[TeamEvent] = []
    if m.events and fixed_team:
        raise InputError(
            "events",
            f"protocol '{m.protocol}' needs a fixed team (one robot per formation point): "
            "robots cannot join or leave",
        )
    order = sorted(range(len(m.events)), key=lambda k: m.events[k].t)
    next_uid = n0
    gone: set[int] = set()
    for k in order:
        ev = m.events[k]
        f = f"events[{k}]"
        if ev.t > t_max:
            raise InputError(f"{f}.t", f"{ev.t:g} s is after stop.t_max = {t_max:g} s")
        if (ev.join is None) == (ev.leave is None):
            raise InputError(f, "give exactly one of 'join' or 'leave'")
        if ev.join is not None and ev.join.positions is None:
            jm = ev.join
            if jm.count is None or jm.near is None:
                raise InputError(f"{f}.join", "give positions, or count and near")
            if jm.near <= 0:
                raise InputError(f"{f}.join.near", "must be > 0")
            gap = jm.near / 2 if jm.gap is None else jm.gap
            if gap >= jm.near:
                raise InputError(f"{f}.join.gap", f"must be below near = {jm.near:g} m")
            out.append(
                Join(ev.t, None, jm.radius, jm.heading, count=jm.count, near=jm.near, gap=gap)
            )
            next_uid += jm.count
            continue
        if ev.join is not None:
            if ev.join.count is not None or ev.join.near is not None or ev.join.gap is not None:
                raise InputError(f"{f}.join", "give positions, or count and near, not both")
            pos = np.asarray(ev.join.positions, dtype=float)
            check_coords(pos, f"{f}.join.positions")
            r = radius if ev.join.radius is None else ev.join.radius
            if r > 0 and pos.shape[0] > 1:
                i, j, gap = _closest_pair(pos)
                if gap < 2 * r:
                    raise InputError(
                        f"{f}.join.positions[{max(i, j)}]",
                        f"lies on another joining robot ({gap:.3g} m apart, bodies need "
                        f"{2 * r:.3g} m)",
                    )
            out.append(Join(ev.t, pos, ev.join.radius, ev.join.heading))
            next_uid += pos.shape[0]
            continue
        lv = ev.leave
        assert lv is not None
        if (lv.robots is None) == (lv.fraction is None):
            raise InputError(f"{f}.leave", "give exactly one of 'robots' or 'fraction'")
        if lv.robots is not None:
            if not lv.robots:
                raise InputError(f"{f}.leave.robots", "must name at least one robot")
            for j, u in enumerate(lv.robots):
                if u >= next_uid:
                    raise InputError(
                        f"{f}.leave.robots[{j}]",
                        f"robot {u} does not exist at t = {ev.t:g} s (robots 0..{next_uid - 1})",
                    )
                if u in gone:
                    raise InputError(f"{f}.leave.robots[{j}]", f"robot {u} has already left")
                gone.add(u)
            out.append(Leave(ev.t, tuple(sorted(set(lv.robots)))))
        else:
            out.append(Leave(ev.t, (), float(lv.fraction)))
    return tuple(out)


def _check_stages(
    safety: tuple[PluginSpec, ...], fields: list[str], m: ScenarioModel, dyn: PluginSpec, dt: float
) -> None:
    """Each safety stage's own load-time check (``SafetyStage.check_setup``), its field
    named as the scenario spells it (``safety[k].range``, ``avoidance.solver``)."""
    ctx = SafetyContext(
        float(m.sensing.range),
        dt,
        None,
        float(m.robots.radius),
        wheel_base=getattr(dyn.options, "wheel_base", None),
        max_wheel_speed=getattr(dyn.options, "max_wheel_speed", None),
    )
    for spec, f in zip(safety, fields, strict=True):
        try:
            SAFETY.get(spec.name).check_setup(spec.options, ctx)
        except InputError as e:
            raise InputError(f"{f}.{e.field}", e.problem) from None


def _faults(m: ScenarioModel, t_max: float) -> tuple[PluginSpec, ...]:
    """The ``[[faults]]`` tables: each fault's options validated by its plug-in, then
    its load-time check (``Fault.check_setup``), the field named ``faults[k].<key>``."""
    out = []
    for k, table in enumerate(m.faults):
        f = f"faults[{k}]"
        spec = _plugin_options(FAULTS, table, "kind", f)
        try:
            FAULTS.get(spec.name).check_setup(spec.options, t_max)
        except InputError as e:
            raise InputError(f"{f}.{e.field}", e.problem) from None
        out.append(spec)
    return tuple(out)


def _sensing_filter(m: ScenarioModel, proto_cls: Any) -> PluginSpec | None:
    """``[sensing] filter`` validated by its plug-in, else the protocol's default."""
    from swarmshaper.engine.filters import FILTERS

    table = m.sensing.filter
    if table is None:
        table = proto_cls.sensing_filter
    if table is None:
        return None
    spec = _plugin_options(FILTERS, table, "kind", "sensing.filter")
    FILTERS.get(spec.name).check(spec.options)
    return spec


def _check_sizes(m: ScenarioModel, lim: Limits, n: int, n_joins: int, dt: float) -> None:
    """Refuse runs that could never finish or fit, naming the limit and how to raise it."""
    steps = m.stop.t_max / dt
    if steps > lim.max_steps:
        raise InputError(
            "stop.t_max",
            f"{m.stop.t_max:g} s at dt = {dt:g} s is {steps:.3g} steps, above the limit of "
            f"{lim.max_steps} (raise [limits] max_steps, or a larger control.dt)",
        )
    total = n + n_joins
    if total > lim.max_robots:
        raise InputError(
            "robots.count",
            f"{total} robots exceed the limit of {lim.max_robots} (raise [limits] max_robots)",
        )
    if m.comms.delay > lim.max_delay:
        raise InputError(
            "comms.delay",
            f"{m.comms.delay} steps exceed the limit of {lim.max_delay} (raise [limits] max_delay)",
        )
    every = m.record.every or max(1, n // 50)
    samples = steps / every + 2
    mb = (samples * total * 56 + steps * 12 * 8 + (m.comms.delay + 1) * total * 16) / 2**20
    if mb > lim.max_memory_mb:
        raise InputError(
            "record.every",
            f"the recording would need about {mb:,.0f} MB, above the limit of "
            f"{lim.max_memory_mb} MB (sample less often with a larger record.every, "
            "shorten stop.t_max, or raise [limits] max_memory_mb)",
        )


def _resolve(data: dict[str, Any], base: Path, file: str | None) -> Scenario:
    try:
        m = ScenarioModel.model_validate(data)
    except ValidationError as err:
        raise input_error(err, ScenarioModel) from None
    lim = Limits(**m.limits.model_dump())
    proto_cls = PROTOCOLS.get(m.protocol)
    STOP_RULES.get(m.stop.rule)
    for k, name in enumerate(m.sensing.extra):
        try:
            SENSORS.get(name)
        except InputError as e:
            raise InputError(f"sensing.extra[{k}]", e.problem) from None
    popts = _protocol_options(m, proto_cls)
    dyn, adapter = _dynamics(m, proto_cls)
    dyn_obj = DYNAMICS.get(dyn.name)(dyn.options)
    dt = dyn_obj.step_period(m.control.dt)
    safety = tuple(
        _plugin_options(SAFETY, t, "stage", f"safety[{k}]") for k, t in enumerate(m.safety)
    )
    safety_fields = [f"safety[{k}]" for k in range(len(safety))]
    seq = np.random.SeedSequence(m.seed)
    f_rng = np.random.default_rng(seq.spawn(1)[0])
    r = m.robots
    n_robots = r.count
    if r.positions is not None and n_robots is None:
        n_robots = len(r.positions)
    if n_robots is not None and n_robots > lim.max_robots:
        raise InputError(
            "robots.count",
            f"{n_robots} robots exceed the limit of {lim.max_robots} (raise [limits] max_robots)",
        )
    # the protocol's objective validates its own tables; another kind's are refused
    obj_cls = _objective_class(m.objective, m.protocol, proto_cls.objective)
    for table in OBJECTIVE_TABLES:
        if getattr(m, table) is not None and table not in obj_cls.tables:
            raise InputError(table, f"protocol '{m.protocol}' has no {table}")
    inp = ResolveInput(
        tables={t: getattr(m, t) for t in obj_cls.tables if getattr(m, t) is not None},
        model=m,
        protocol=m.protocol,
        protocol_cls=proto_cls,
        n_robots=n_robots,
        sensing_range=float(m.sensing.range),
        rng=f_rng,
        base=base,
        limits=lim,
    )
    objective = obj_cls.resolve(inp)
    safety, safety_fields = objective.safety(inp, safety, safety_fields)
    _check_stages(safety, safety_fields, m, dyn, dt)
    n = n_robots if n_robots is not None else objective.size
    if n is None:
        raise InputError("robots.count", "required when there is no formation")
    init = r.init or objective.default_init(r.positions is not None)
    if init not in objective.start_inits:
        allowed = " or ".join(f"'{k}'" for k in objective.start_inits)
        raise InputError(
            "robots.init",
            f"'{init}' is not a start of protocol '{m.protocol}' (a {objective.kind} "
            f"objective takes {allowed})",
        )
    start = None
    if init == "positions":
        if r.positions is None:
            raise InputError("robots.positions", "required when robots.init = 'positions'")
        start = np.asarray(r.positions, dtype=float)
        if start.shape[0] != n:
            raise InputError(
                "robots.positions", f"has {start.shape[0]} positions but the team has {n} robots"
            )
        check_coords(start, "robots.positions")
    elif r.positions is not None:
        raise InputError("robots.positions", f"given but robots.init is '{init}'")
    if r.points is not None and proto_cls.claims != "map point":
        raise InputError("robots.points", f"protocol '{m.protocol}' claims no map points")
    points = objective.initial_claims(r.points, n)
    t_max = m.stop.t_max
    events = _events(m, n, t_max, proto_cls.fixed_team, r.radius)
    faults = _faults(m, t_max)
    sensing_filter = _sensing_filter(m, proto_cls)
    n_joins = sum(e.size for e in events if isinstance(e, Join))
    _check_sizes(m, lim, n, n_joins, dt)
    arena = None
    if m.arena is not None:
        b = m.arena.bounds
        if not (b[0] < b[2] and b[1] < b[3]):
            raise InputError("arena.bounds", "must be [xmin, ymin, xmax, ymax] with min < max")
        check_coords(np.asarray(b), "arena.bounds")
        arena = (b[0], b[1], b[2], b[3])
    if "borders" in m.sensing.extra and arena is None:
        raise InputError("sensing.extra", "the borders sensor needs [arena] bounds")
    if not math.isfinite(m.sensing.range):
        raise InputError("sensing.range", "must be finite")
    objective = objective.check_team(inp, start, arena, safety, safety_fields)
    proto_cls.check_team(popts, objective.extra_robots + n + n_joins)
    sensors = tuple(m.sensing.extra)
    sensors += tuple(k for k in objective.sensors(arena) if k not in sensors)
    headings: np.ndarray | str | None = None
    if r.headings is not None:
        if isinstance(r.headings, str):
            headings = r.headings
        else:
            headings = np.asarray(r.headings, dtype=float)
            if headings.shape[0] != n:
                raise InputError(
                    "robots.headings", f"has {headings.shape[0]} entries for {n} robots"
                )
    return Scenario(
        name=m.name,
        protocol=m.protocol,
        seed=m.seed,
        objective=objective,
        n_robots=n,
        start=start,
        region=r.region,
        min_spacing=r.min_spacing,
        max_tries=r.max_tries,
        init=init,
        sensing=SensingParams(m.sensing.range, m.sensing.noise_std),
        comms=CommsParams(m.comms.range, m.comms.loss, m.comms.delay),
        engine=EngineParams(
            dt=m.control.dt, schedule=m.control.schedule, record_every=m.record.every
        ),
        stop=StopParams(
            rule=m.stop.rule,
            t_max=m.stop.t_max,
            tolerance=m.stop.tolerance,
            rest_speed=m.stop.rest_speed,
            force_threshold=m.stop.force_threshold,
            edge_threshold=m.stop.edge_threshold,
        ),
        protocol_options=popts,
        control_range=float(m.control.range),
        dynamics=dyn,
        adapter=adapter,
        safety=safety,
        events=events,
        faults=faults,
        sensing_filter=sensing_filter,
        robot_radius=float(r.radius),
        initial_points=points,
        arena=arena,
        sensors=sensors,
        limits=lim,
        headings=headings,
        source=file,
        raw=dict(data),
        base_dir=str(base),
    )


def _closest_pair(p: np.ndarray) -> tuple[int, int, float]:
    """The closest two of the points ``p`` (``(m, 2)``, m >= 2): rows and distance."""
    d = np.hypot(*(p[:, None] - p[None]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    i, j = np.unravel_index(int(np.argmin(d)), d.shape)
    return int(i), int(j), float(d[i, j])


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file.

    Raises
    ------
    InputError
        Unreadable or malformed TOML, or any invalid field.
    """
    path = Path(path)
    return scenario_from_dict(read_toml(path), file=str(path), base_dir=path.parent)
