"""Scenario files: TOML -> validated, frozen parameters.

A scenario is parsed with :mod:`tomllib`, validated by strict pydantic models
that reject unknown keys and never coerce (``"20"`` is not a number, ``true``
is not ``1``), and resolved into a frozen :class:`Scenario` holding plain
parameter dataclasses and arrays.  Each plug-in (protocol, dynamics model,
command adapter, safety stage) validates its own table with its own options
model, so this module knows no plug-in by name.  Every problem is raised as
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

from swarmshaper import formations as fm
from swarmshaper.engine.adapters import ADAPTERS
from swarmshaper.engine.comms import CommsParams
from swarmshaper.engine.dynamics import DYNAMICS
from swarmshaper.engine.events import Join, Leave, TeamEvent
from swarmshaper.engine.safety import SAFETY
from swarmshaper.engine.sensors import SENSORS
from swarmshaper.engine.sensors.neighbours import SensingParams
from swarmshaper.engine.simulation import EngineParams
from swarmshaper.engine.stop import STOP_RULES, StopParams
from swarmshaper.errors import InputError
from swarmshaper.limits import COORD_LIMIT
from swarmshaper.options import Finite, NonNegative, Positive, StrictModel, validate_options
from swarmshaper.protocols import PROTOCOLS
from swarmshaper.registry import Registry
from swarmshaper.tomlfile import input_error, read_toml

__all__ = [
    "FORMATIONS",
    "Limits",
    "PluginSpec",
    "Scenario",
    "load_scenario",
    "scenario_from_dict",
]

#: lengths (ranges, spacings, radii, noise) share the coordinates' bound
Length = Annotated[Positive, Field(le=COORD_LIMIT)]
Gap = Annotated[NonNegative, Field(le=COORD_LIMIT)]
Point = Annotated[list[Finite], Field(min_length=2, max_length=2)]
Bounds = Annotated[list[Finite], Field(min_length=4, max_length=4)]


class SensingModel(StrictModel):
    range: Length = 20.0
    noise_std: Gap = 0.0
    extra: list[str] = []


class CommsModel(StrictModel):
    range: Length | None = None
    loss: float = Field(0.0, ge=0, lt=1)
    delay: int = Field(0, ge=0)


class ControlModel(StrictModel):
    range: Length = 18.0
    dt: float = Field(0.01, gt=0, le=1.0)
    tau: float | None = Field(None, gt=0, le=10.0)
    schedule: Literal["sequential", "synchronous"] = "sequential"


class FormationModel(StrictModel):
    points: list[Point] | None = None
    shape: str | None = None
    n: int | None = Field(None, ge=1)
    spacing: Length = 10.0
    radius: Length | None = None
    image: str | None = None
    width: Length | None = None
    threshold: float = Field(0.5, gt=0, lt=1)
    invert: bool = False
    connect_range: Length | None = None
    perturb: bool = False
    # scalable (Chapter 3): a named lattice, generators a and b, or a Delta-Upsilon table
    lattice: Literal["triangular", "square", "thesis-3-26"] | None = None
    a: Point | None = None
    b: Point | None = None
    delta_upsilon: list[Annotated[list[Point], Field(min_length=3, max_length=3)]] | None = None
    compactness: Literal["empty", "spread"] = "empty"
    # leader cornering (Chapter 5): the corner range R and the form of kappa
    corner_range: Length | None = None
    desired: Literal["centroid", "per-leader"] | None = None
    tolerance: Length | None = None
    angle_tolerance: float | None = Field(None, gt=0, le=math.pi)


#: the keys of [formation] that describe a scalable formation
_LATTICE_KEYS = ("lattice", "a", "b", "delta_upsilon")
#: the keys of [formation] that describe the leader-cornering objective (Chapter 5)
_CORNER_KEYS = ("corner_range", "desired", "tolerance", "angle_tolerance")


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


class LeadersModel(StrictModel):
    positions: list[Point] = Field(min_length=1)
    #: the path of the leaders' centroid (after its start): waypoints, or a plan file
    waypoints: list[Point] | None = Field(None, min_length=1, max_length=100_000)
    plan: str | None = None
    speed: Positive | None = None
    depart: Annotated[NonNegative, Field(le=1e7)] = 0.0
    lookahead: Positive = 1.0
    goal_tolerance: Positive = 0.05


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


class ScenarioModel(StrictModel):
    name: str = "scenario"
    protocol: str
    seed: int = Field(0, ge=0, lt=2**63)
    activation_probability: float | None = Field(None, gt=0, le=1)
    sensing: SensingModel = SensingModel()
    comms: CommsModel = CommsModel()
    control: ControlModel = ControlModel()
    dynamics: dict[str, Any] = {}
    formation: FormationModel | None = None
    robots: RobotsModel = RobotsModel()
    leaders: LeadersModel | None = None
    arena: ArenaModel | None = None
    events: list[EventModel] = []
    safety: list[dict[str, Any]] = []
    avoidance: dict[str, Any] | None = None
    stop: StopModel = StopModel()
    protocol_options: dict[str, Any] = {}
    record: RecordModel = RecordModel()
    limits: LimitsModel = LimitsModel()


# --- formation builders, by the names `[formation] shape` uses ----------------------

FORMATIONS: Registry = Registry("formation shape", "formation.shape")


@FORMATIONS.register("square")
def _square(f: FormationModel, n: int, R: float, rng: np.random.Generator) -> np.ndarray:
    return fm.square_lattice(n, f.spacing)


@FORMATIONS.register("hexagonal")
def _hex(f: FormationModel, n: int, R: float, rng: np.random.Generator) -> np.ndarray:
    return fm.hexagonal_lattice(n, f.spacing)


@FORMATIONS.register("ring")
def _ring(f: FormationModel, n: int, R: float, rng: np.random.Generator) -> np.ndarray:
    if f.radius is not None:
        return fm.ring(n, radius=f.radius)
    return fm.ring(n, spacing=f.spacing)


@FORMATIONS.register("random")
def _random(f: FormationModel, n: int, R: float, rng: np.random.Generator) -> np.ndarray:
    return fm.random_formation(n, spacing=f.spacing, connect_range=f.connect_range or R, rng=rng)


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
    formation
        ``(m, 2)`` the objective map (``(0, 2)`` for a scalable formation).
    lattice
        The scalable formation (Chapter 3), or None.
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
    robot_radius
        Body radius of every robot (m).
    initial_points
        Each robot's initial map point, or None (brains decide on arrival).
    leaders
        ``(M, 2)`` the leaders' positions (Chapter 5), or None.
    follower_region
        With ``[leaders]`` and ``robots.region`` given: random followers start
        in the square of that side around the leaders' centroid (within the
        arena); None: anywhere in the arena.
    leader_motion
        How the leaders move (a
        :class:`~swarmshaper.protocols.ch5_leaders.LeaderMotion`), or None
        (they stand still).
    headings
        ``(n,)`` the robots' initial headings (rad), ``"random"`` (drawn with
        the start), or None (the dynamics' ``initial_heading``).
    corners
        The leader-cornering objective (a
        :class:`~swarmshaper.protocols.ch5_desired.CornerFormation`), or None.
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
    formation: np.ndarray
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
    lattice: Any = None
    dynamics: PluginSpec = PluginSpec("single-integrator", None)
    adapter: PluginSpec | None = None
    safety: tuple[PluginSpec, ...] = ()
    events: tuple[TeamEvent, ...] = ()
    robot_radius: float = 0.0
    initial_points: np.ndarray | None = None
    arena: tuple[float, float, float, float] | None = None
    sensors: tuple[str, ...] = ()
    limits: Limits = Limits()
    leaders: np.ndarray | None = None
    headings: np.ndarray | str | None = None
    corners: Any = None
    leader_motion: Any = None
    follower_region: float | None = None
    source: str | None = None
    raw: dict[str, Any] = field(default_factory=dict, repr=False)
    base_dir: str = "."

    def with_seed(self, seed: int) -> Scenario:
        """The same scenario with another seed (a random formation is drawn anew)."""
        data = dict(self.raw, seed=int(seed))
        return scenario_from_dict(data, file=self.source, base_dir=Path(self.base_dir))


def _check_coords(arr: np.ndarray, field: str) -> None:
    """Refuse coordinates beyond :data:`~swarmshaper.limits.COORD_LIMIT` (precision)."""
    if arr.size and float(np.max(np.abs(arr))) > COORD_LIMIT:
        k = int(np.argmax(np.abs(arr).max(axis=-1))) if arr.ndim > 1 else 0
        raise InputError(
            f"{field}[{k}]",
            f"coordinate beyond the supported bound of {COORD_LIMIT:g} m "
            "(distances would lose the precision the geometry needs; use a local frame)",
        )


def _build_formation(
    f: FormationModel,
    n_robots: int | None,
    R: float,
    rng: np.random.Generator,
    base: Path,
    max_points: int,
) -> np.ndarray:
    given = [k for k in ("points", "shape", "image") if getattr(f, k) is not None]
    if len(given) != 1:
        raise InputError("formation", "give exactly one of 'points', 'shape' or 'image'")
    if f.points is not None:
        if len(f.points) > max_points:
            raise InputError(
                "formation.points",
                f"{len(f.points)} points exceed the limit of {max_points} "
                "(raise [limits] max_points)",
            )
        D = fm.validate_formation(f.points, n_robots=n_robots, field="formation.points")
        _check_coords(D, "formation.points")
        return D
    n = f.n if f.n is not None else n_robots
    if n is None:
        raise InputError("formation.n", "required with 'shape' or 'image' (or give robots.count)")
    if n > max_points:
        raise InputError(
            "formation.n",
            f"{n} points exceed the limit of {max_points} (raise [limits] max_points)",
        )
    if f.image is not None:
        path = Path(f.image)
        if not path.is_absolute():
            path = base / path
        pts = fm.from_image(
            path,
            n,
            spacing=None if f.width is not None else f.spacing,
            width=f.width,
            threshold=f.threshold,
            invert=f.invert,
            rng=rng,
        )
        D = fm.validate_formation(pts, n_robots=n_robots, field="formation.image")
    else:
        builder = FORMATIONS.get(f.shape)
        D = fm.validate_formation(builder(f, n, R, rng), n_robots=n_robots, field="formation.shape")
    _check_coords(D, "formation")
    return D


def _build_lattice(f: FormationModel, R: float) -> Any:
    """The scalable formation a [formation] table describes (Chapter 3)."""
    from swarmshaper.formations.scalable import ScalableFormation

    kinds = [
        k
        for k, given in (
            ("lattice", f.lattice is not None),
            ("a and b", f.a is not None or f.b is not None),
            ("delta_upsilon", f.delta_upsilon is not None),
        )
        if given
    ]
    if len(kinds) != 1:
        raise InputError("formation", "give exactly one of lattice, a and b, or delta_upsilon")
    others = [k for k in ("points", "shape", "image") if getattr(f, k) is not None]
    if others:
        raise InputError(f"formation.{others[0]}", "cannot be combined with a scalable formation")
    opts = {"compactness": f.compactness}
    try:
        if f.lattice == "thesis-3-26":
            return ScalableFormation.thesis_3_26(**opts)
        if f.lattice == "triangular":
            return ScalableFormation.triangular(f.spacing, R, **opts)
        if f.lattice == "square":
            return ScalableFormation.square(f.spacing, R, **opts)
        if f.delta_upsilon is not None:
            return ScalableFormation.from_delta_upsilon(
                f.delta_upsilon, R, field="formation.delta_upsilon", **opts
            )
        if f.a is None or f.b is None:
            raise InputError("formation.b" if f.a is not None else "formation.a", "required")
        return ScalableFormation.from_generators(f.a, f.b, R, **opts)
    except InputError as e:
        field = e.field if e.field.startswith("formation") else f"formation.{e.field}"
        field = field.replace("formation.R", "sensing.range")
        raise InputError(field, e.problem) from None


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
            _check_coords(pos, f"{f}.join.positions")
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
    if m.avoidance is not None:
        safety, safety_fields = _avoidance(m, safety, safety_fields)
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
    lattice = None
    scalable = m.formation is not None and any(
        getattr(m.formation, k) is not None for k in _LATTICE_KEYS
    )
    objective = getattr(proto_cls, "objective", "none")
    corners = _corners(m, objective)
    if objective == "lattice" and not scalable:
        raise InputError(
            "formation",
            f"protocol '{m.protocol}' needs a scalable formation: give lattice, a and b, "
            "or delta_upsilon",
        )
    if corners is not None:
        D = np.empty((0, 2))
    elif scalable:
        if objective != "lattice":
            raise InputError(
                "formation", f"protocol '{m.protocol}' takes a finite formation, not a lattice"
            )
        lattice = _build_lattice(m.formation, m.sensing.range)
        D = np.empty((0, 2))
    elif m.formation is not None:
        D = _build_formation(m.formation, n_robots, m.sensing.range, f_rng, base, lim.max_points)
    elif objective == "map":
        raise InputError("formation", "required key is missing")
    else:
        D = np.empty((0, 2))
    if n_robots is None and D.shape[0] == 0:
        raise InputError("robots.count", "required when there is no formation")
    n = n_robots if n_robots is not None else D.shape[0]
    if proto_cls.fixed_team and proto_cls.claims == "map point" and not proto_cls.omniscient:
        from swarmshaper.protocols.ch4_groups import check_assumption_4_3_1, perturb_formation

        if n != D.shape[0]:
            raise InputError(
                "robots.count",
                f"protocol '{m.protocol}' needs one robot per formation point: "
                f"{n} robots, {D.shape[0]} points",
            )
        if m.formation is not None and m.formation.perturb:
            D = perturb_formation(D, f_rng)
        else:
            try:
                check_assumption_4_3_1(D)
            except InputError as e:
                raise InputError(
                    "formation", f"{e.problem} (Assumption 4.3.1; set formation.perturb = true)"
                ) from None
    init = r.init or (
        "positions"
        if r.positions is not None
        else ("random" if corners is not None else "random-connected")
    )
    if init == "random" and corners is None:
        raise InputError("robots.init", "'random' is for leader-follower teams ([leaders])")
    start = None
    if init == "positions":
        if r.positions is None:
            raise InputError("robots.positions", "required when robots.init = 'positions'")
        start = np.asarray(r.positions, dtype=float)
        if start.shape[0] != n:
            raise InputError(
                "robots.positions", f"has {start.shape[0]} positions but the team has {n} robots"
            )
        _check_coords(start, "robots.positions")
    elif r.positions is not None:
        raise InputError("robots.positions", f"given but robots.init is '{init}'")
    points = None
    if r.points is not None:
        points = np.asarray(r.points, dtype=np.int64)
        if points.shape[0] != n:
            raise InputError("robots.points", f"has {points.shape[0]} entries for {n} robots")
        if points.size and points.max() >= D.shape[0]:
            k = int(np.argmax(points))
            raise InputError(f"robots.points[{k}]", f"no formation point {int(points[k])}")
        if proto_cls.claims != "map point":
            raise InputError("robots.points", f"protocol '{m.protocol}' claims no map points")
    t_max = m.stop.t_max
    events = _events(m, n, t_max, proto_cls.fixed_team, r.radius)
    n_joins = sum(e.size for e in events if isinstance(e, Join))
    _check_sizes(m, lim, n, n_joins, dt)
    arena = None
    if m.arena is not None:
        b = m.arena.bounds
        if not (b[0] < b[2] and b[1] < b[3]):
            raise InputError("arena.bounds", "must be [xmin, ymin, xmax, ymax] with min < max")
        _check_coords(np.asarray(b), "arena.bounds")
        arena = (b[0], b[1], b[2], b[3])
    if "borders" in m.sensing.extra and arena is None:
        raise InputError("sensing.extra", "the borders sensor needs [arena] bounds")
    if not math.isfinite(m.sensing.range):
        raise InputError("sensing.range", "must be finite")
    leaders = None
    headings: np.ndarray | str | None = None
    sensors = tuple(m.sensing.extra)
    leader_motion = None
    if corners is not None:
        leaders = _check_team(m, start, arena, safety, safety_fields)
        leader_motion = _leader_motion(m, leaders, arena, base)
        if arena is not None and "borders" not in sensors:
            sensors = (*sensors, "borders")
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
        formation=D,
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
        lattice=lattice,
        dynamics=dyn,
        adapter=adapter,
        safety=safety,
        events=events,
        robot_radius=float(r.radius),
        initial_points=points,
        arena=arena,
        sensors=sensors,
        limits=lim,
        leaders=leaders,
        headings=headings,
        corners=corners,
        leader_motion=leader_motion,
        follower_region=(
            float(r.region) if corners is not None and "region" in r.model_fields_set else None
        ),
        source=file,
        raw=dict(data),
        base_dir=str(base),
    )


def _corners(m: ScenarioModel, objective: str) -> Any:
    """The Chapter 5 objective of a scenario, or None; refuses keys out of place."""
    f = m.formation
    given = [k for k in _CORNER_KEYS if f is not None and getattr(f, k) is not None]
    if objective != "corners":
        if given:
            raise InputError(
                f"formation.{given[0]}", f"protocol '{m.protocol}' does not corner leaders"
            )
        if m.leaders is not None:
            raise InputError("leaders", f"protocol '{m.protocol}' has no leaders")
        return None
    from swarmshaper.protocols.ch5_desired import CornerFormation

    if f is None or f.corner_range is None:
        raise InputError("formation.corner_range", "required key is missing")
    others = [
        k
        for k in ("points", "shape", "image", "n", "radius", *_LATTICE_KEYS)
        if getattr(f, k) is not None
    ]
    if others:
        raise InputError(
            f"formation.{others[0]}", f"protocol '{m.protocol}' takes corner_range, not {others[0]}"
        )
    if m.leaders is None:
        raise InputError("leaders.positions", "required key is missing")
    if m.robots.radius <= 0:
        raise InputError(
            "robots.radius", "must be > 0 (followers are bodies that must not collide)"
        )
    if f.corner_range <= 2.0 * m.robots.radius:
        raise InputError(
            "formation.corner_range",
            f"{f.corner_range:g} m leaves no room between a leader and a follower "
            f"(bodies need {2.0 * m.robots.radius:g} m)",
        )
    return CornerFormation(
        corner_range=float(f.corner_range),
        form=f.desired or "centroid",
        tolerance=f.tolerance,
        angle_tolerance=f.angle_tolerance,
    )


def _check_team(
    m: ScenarioModel,
    start: np.ndarray | None,
    arena: tuple[float, float, float, float] | None,
    safety: tuple[PluginSpec, ...],
    safety_fields: list[str],
) -> np.ndarray:
    """Leaders, followers and the arena of a Chapter 5 team; returns the leaders."""
    r = float(m.robots.radius)
    assert m.leaders is not None
    lead = np.asarray(m.leaders.positions, dtype=float)
    _check_coords(lead, "leaders.positions")
    if m.robots.positions is None and m.robots.count is None:
        raise InputError("robots.count", "required key is missing")
    if m.robots.init not in (None, "random", "positions"):
        raise InputError(
            "robots.init", "must be 'random' or 'positions' for a leader-follower team"
        )
    if m.events:
        raise InputError("events", "leader-follower teams do not take join or leave events yet")
    _no_overlap(lead, r, "leaders.positions")
    _inside(lead, r, arena, "leaders.positions")
    if start is not None:
        _no_overlap(start, r, "robots.positions")
        _inside(start, r, arena, "robots.positions")
        d = np.hypot(*(start[:, None] - lead[None]).transpose(2, 0, 1))
        k, j = np.unravel_index(int(np.argmin(d)), d.shape)
        if d[k, j] < 2 * r:
            raise InputError(
                f"robots.positions[{k}]",
                f"overlaps leader {j} ({d[k, j]:.3g} m apart, bodies need {2 * r:.3g} m)",
            )
    for spec, sf in zip(safety, safety_fields, strict=True):
        if spec.name not in AVOIDANCE_STAGES.values():
            continue
        rng_ = spec.options.range if spec.options.range is not None else 4 * r
        if rng_ < 2 * r:
            raise InputError(
                f"{sf}.range",
                f"{rng_:g} m is below two body radii ({2 * r:g} m): robots would touch "
                "before they avoid each other",
            )
        if rng_ > m.sensing.range:
            raise InputError(
                f"{sf}.range",
                f"{rng_:g} m exceeds the sensing range {m.sensing.range:g} m "
                "(a robot avoids only what it senses)",
            )
    return lead


def _leader_motion(
    m: ScenarioModel,
    leaders: np.ndarray,
    arena: tuple[float, float, float, float] | None,
    base: Path,
) -> Any:
    """``[leaders] waypoints | plan`` with ``speed``: the path of the leaders'
    centroid, checked to keep every leader's body inside the arena."""
    from swarmshaper.protocols.ch5_leaders import LeaderMotion, leader_polyline

    lm = m.leaders
    assert lm is not None
    given = lm.model_fields_set
    if lm.waypoints is not None and lm.plan is not None:
        raise InputError("leaders.plan", "give waypoints or plan, not both")
    if lm.waypoints is None and lm.plan is None:
        for key in ("speed", "depart", "lookahead", "goal_tolerance"):
            if key in given:
                raise InputError(f"leaders.{key}", "needs leaders.waypoints or leaders.plan")
        return None
    if lm.speed is None:
        raise InputError("leaders.speed", "required when the leaders move")
    r = float(m.robots.radius)
    centre = leaders.mean(axis=0)
    spread = leaders - centre
    obstacles = np.zeros((0, 3))
    if lm.waypoints is not None:
        wp = np.asarray(lm.waypoints, dtype=float)
        _check_coords(wp, "leaders.waypoints")
        for k, w in enumerate(wp):
            try:
                _inside(w + spread, r, arena, "leaders.positions")
            except InputError:
                raise InputError(
                    f"leaders.waypoints[{k}]",
                    f"({w[0]:g}, {w[1]:g}) takes a leader's body outside arena.bounds "
                    f"{list(arena or ())}",
                ) from None
        path = leader_polyline(np.vstack([centre, wp]), 0.05)
    else:
        path, obstacles = _planned_path(lm.plan, centre, base)
        hit = _outside_rows(path, spread, r, arena)
        if hit is not None:
            raise InputError(
                "leaders.plan",
                f"the planned path takes a leader's body outside arena.bounds "
                f"{list(arena or ())} near ({hit[0]:.4g}, {hit[1]:.4g})",
            )
    return LeaderMotion(
        path=path,
        speed=float(lm.speed),
        depart=float(lm.depart),
        lookahead=float(lm.lookahead),
        goal_tolerance=float(lm.goal_tolerance),
        obstacles=obstacles,
    )


def _outside_rows(
    path: np.ndarray, spread: np.ndarray, r: float, arena: tuple[float, float, float, float] | None
) -> np.ndarray | None:
    """The first path point at which some leader's body leaves the arena, or None."""
    if arena is None:
        return None
    xmin, ymin, xmax, ymax = arena
    lo, hi = spread.min(axis=0), spread.max(axis=0)
    out = (
        (path[:, 0] + lo[0] - r < xmin)
        | (path[:, 0] + hi[0] + r > xmax)
        | (path[:, 1] + lo[1] - r < ymin)
        | (path[:, 1] + hi[1] + r > ymax)
    )
    return path[int(np.flatnonzero(out)[0])] if out.any() else None


def _planned_path(file: str, centre: np.ndarray, base: Path) -> tuple[np.ndarray, np.ndarray]:
    """The polyline of a ``swarmshaper plan`` scene, planned now, and its discs."""
    from swarmshaper.planning.api import plan
    from swarmshaper.planning.scenario import load_plan_scenario

    path = base / file
    try:
        sc = load_plan_scenario(path)
    except InputError as e:
        raise InputError(f"leaders.plan ({file}): {e.field}", e.problem) from None
    gap = float(np.hypot(*(sc.start - centre)))
    if gap > 1e-6 * max(1.0, float(np.abs(centre).max())):
        raise InputError(
            "leaders.plan",
            f"the scene's start ({sc.start[0]:g}, {sc.start[1]:g}) is not the leaders' centroid "
            f"({centre[0]:g}, {centre[1]:g})",
        )
    try:
        res = plan(sc.start, sc.goal, sc.discs, robot_radius=sc.robot_radius, prune=sc.prune)
    except InputError as e:
        raise InputError(f"leaders.plan ({file}): {e.field}", e.problem) from None
    if not res.reachable:
        raise InputError("leaders.plan", f"{file}: the goal cannot be reached from the start")
    return np.asarray(res.path.polyline, dtype=float), np.asarray(sc.discs, dtype=float)


#: ``[avoidance] method`` -> the safety stage it runs
AVOIDANCE_STAGES = {"cones": "heading-cones", "barrier": "barrier-certificates"}


def _avoidance(
    m: ScenarioModel, safety: tuple[PluginSpec, ...], fields: list[str]
) -> tuple[tuple[PluginSpec, ...], list[str]]:
    """``[avoidance] method = "cones" | "barrier" | "none"`` plus the stage's keys:
    the ``heading-cones`` or ``barrier-certificates`` stage, run before the
    ``[[safety]]`` stages."""
    table = dict(m.avoidance or {})
    method = table.pop("method", "cones")
    if PROTOCOLS.get(m.protocol).objective != "corners":
        raise InputError("avoidance", f"protocol '{m.protocol}' has no leader-follower avoidance")
    if not isinstance(method, str) or method not in (*AVOIDANCE_STAGES, "none"):
        raise InputError(
            "avoidance.method", f"must be 'cones', 'barrier' or 'none', not {method!r}"
        )
    given = [s.name for s in safety if s.name in AVOIDANCE_STAGES.values()]
    if given:
        raise InputError(
            "avoidance", f"give the avoidance once: here or as [[safety]] stage {given[0]!r}"
        )
    if method == "none":
        if table:
            raise InputError(f"avoidance.{next(iter(table))}", "method = 'none' takes no keys")
        return safety, fields
    name = AVOIDANCE_STAGES[method]
    spec = PluginSpec(name, validate_options(SAFETY.get(name).Options, table, "avoidance"))
    return (spec, *safety), ["avoidance", *fields]


def _closest_pair(p: np.ndarray) -> tuple[int, int, float]:
    """The closest two of the points ``p`` (``(m, 2)``, m >= 2): rows and distance."""
    d = np.hypot(*(p[:, None] - p[None]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    i, j = np.unravel_index(int(np.argmin(d)), d.shape)
    return int(i), int(j), float(d[i, j])


def _no_overlap(p: np.ndarray, r: float, field: str) -> None:
    if p.shape[0] < 2:
        return
    i, j, gap = _closest_pair(p)
    if gap < 2 * r:
        raise InputError(
            f"{field}[{max(i, j)}]",
            f"overlaps {field.split('.')[0]} {min(i, j)} ({gap:.3g} m apart, "
            f"bodies need {2 * r:.3g} m)",
        )


def _inside(
    p: np.ndarray, r: float, arena: tuple[float, float, float, float] | None, field: str
) -> None:
    if arena is None:
        return
    xmin, ymin, xmax, ymax = arena
    out = (p[:, 0] - r < xmin) | (p[:, 0] + r > xmax) | (p[:, 1] - r < ymin) | (p[:, 1] + r > ymax)
    if out.any():
        k = int(np.flatnonzero(out)[0])
        raise InputError(
            f"{field}[{k}]",
            f"the body at ({p[k, 0]:g}, {p[k, 1]:g}) of radius {r:g} m is not inside "
            f"arena.bounds {list(arena)}",
        )


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file.

    Raises
    ------
    InputError
        Unreadable or malformed TOML, or any invalid field.
    """
    path = Path(path)
    return scenario_from_dict(read_toml(path), file=str(path), base_dir=path.parent)
