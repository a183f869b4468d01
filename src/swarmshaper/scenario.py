"""Scenario files: TOML -> validated, frozen parameters.

A scenario is parsed with :mod:`tomllib`, validated by pydantic models that
reject unknown keys, and resolved into a frozen :class:`Scenario` holding
plain parameter dataclasses and arrays.  Every problem is raised as one
:class:`~swarmshaper.errors.InputError` naming the file, the field and the
problem.  The keys are documented in ``docs/scenarios.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from swarmshaper import formations as fm
from swarmshaper.engine.comms import CommsParams
from swarmshaper.engine.sensing import SensingParams
from swarmshaper.engine.simulation import EngineParams
from swarmshaper.engine.stop import STOP_RULES, StopParams
from swarmshaper.errors import InputError
from swarmshaper.protocols import PROTOCOLS, ProtocolOptions
from swarmshaper.registry import Registry
from swarmshaper.tomlfile import input_error, read_toml

__all__ = ["Scenario", "load_scenario", "scenario_from_dict", "FORMATIONS"]


def _finite(v: float | None) -> float | None:
    if v is not None and not math.isfinite(v):
        raise ValueError("must be finite")
    return v


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=False)


class SensingModel(_Model):
    range: float = Field(20.0, gt=0)
    noise_std: float = Field(0.0, ge=0)
    _f = field_validator("range", "noise_std")(_finite)


class CommsModel(_Model):
    range: float | None = Field(None, gt=0)
    loss: float = Field(0.0, ge=0, lt=1)
    delay: int = Field(0, ge=0)
    _f = field_validator("range", "loss")(_finite)


class ControlModel(_Model):
    range: float = Field(18.0, gt=0)
    dt: float = Field(0.01, gt=0, le=1.0)
    schedule: Literal["sequential", "synchronous"] = "sequential"
    _f = field_validator("range", "dt")(_finite)


class FormationModel(_Model):
    points: list[tuple[float, float]] | None = None
    shape: str | None = None
    n: int | None = Field(None, ge=1)
    spacing: float = Field(10.0, gt=0)
    radius: float | None = Field(None, gt=0)
    image: str | None = None
    width: float | None = Field(None, gt=0)
    threshold: float = Field(0.5, gt=0, lt=1)
    invert: bool = False
    connect_range: float | None = Field(None, gt=0)
    perturb: bool = False
    _f = field_validator("spacing", "radius", "width", "connect_range")(_finite)


class RobotsModel(_Model):
    count: int | None = Field(None, ge=1)
    init: Literal["random-connected", "positions"] | None = None
    positions: list[tuple[float, float]] | None = None
    region: float = Field(40.0, gt=0)
    min_spacing: float = Field(0.0, ge=0)
    max_tries: int = Field(1000, ge=1)
    _f = field_validator("region", "min_spacing")(_finite)


class StopModel(_Model):
    rule: str = "converged"
    t_max: float = Field(60.0, gt=0)
    tolerance: float = Field(0.1, gt=0)
    rest_speed: float = Field(0.05, gt=0)
    force_threshold: float = Field(10.0, gt=0)
    _f = field_validator("t_max", "tolerance", "rest_speed", "force_threshold")(_finite)


class ProtocolOptionsModel(_Model):
    on_memory_exhausted: Literal["reset", "stay"] = "reset"
    alpha: float = Field(1.0e6, gt=0)
    activation_probability: float | None = Field(None, gt=0, le=1)


class RecordModel(_Model):
    every: int = Field(0, ge=0)


class ScenarioModel(_Model):
    name: str = "scenario"
    protocol: str
    seed: int = Field(0, ge=0)
    activation_probability: float | None = Field(None, gt=0, le=1)
    sensing: SensingModel = SensingModel()
    comms: CommsModel = CommsModel()
    control: ControlModel = ControlModel()
    formation: FormationModel
    robots: RobotsModel = RobotsModel()
    stop: StopModel = StopModel()
    protocol_options: ProtocolOptionsModel = ProtocolOptionsModel()
    record: RecordModel = RecordModel()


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
class Scenario:
    """A validated scenario, ready to run.

    Attributes
    ----------
    name, protocol, seed
        As in the file.
    formation
        ``(m, 2)`` the objective map.
    n_robots
        Team size.
    start
        ``(n, 2)`` explicit start positions, or ``None`` for a random
        connected start drawn from the seed.
    region, min_spacing, max_tries
        Random start parameters.
    sensing, comms, engine, stop, protocol_options
        Parameter dataclasses.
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
    protocol_options: ProtocolOptions
    source: str | None = None
    raw: dict[str, Any] = field(default_factory=dict, repr=False)
    base_dir: str = "."

    def with_seed(self, seed: int) -> Scenario:
        """The same scenario with another seed (a random formation is drawn anew)."""
        data = dict(self.raw, seed=int(seed))
        return scenario_from_dict(data, file=self.source, base_dir=Path(self.base_dir))



def _build_formation(
    f: FormationModel, n_robots: int | None, R: float, rng: np.random.Generator, base: Path
) -> np.ndarray:
    given = [k for k in ("points", "shape", "image") if getattr(f, k) is not None]
    if len(given) != 1:
        raise InputError("formation", "give exactly one of 'points', 'shape' or 'image'")
    if f.points is not None:
        return fm.validate_formation(f.points, n_robots=n_robots, field="formation.points")
    n = f.n if f.n is not None else n_robots
    if n is None:
        raise InputError("formation.n", "required with 'shape' or 'image' (or give robots.count)")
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
        return fm.validate_formation(pts, n_robots=n_robots, field="formation.image")
    builder = FORMATIONS.get(f.shape)
    return fm.validate_formation(builder(f, n, R, rng), n_robots=n_robots, field="formation.shape")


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


def _resolve(data: dict[str, Any], base: Path, file: str | None) -> Scenario:
    try:
        m = ScenarioModel.model_validate(data)
    except ValidationError as err:
        raise input_error(err, ScenarioModel) from None
    proto_cls = PROTOCOLS.get(m.protocol)
    STOP_RULES.get(m.stop.rule)
    act = m.activation_probability
    if act is not None and m.protocol_options.activation_probability is not None:
        raise InputError(
            "activation_probability", "give it at the top level or in [protocol_options], not both"
        )
    act = act if act is not None else m.protocol_options.activation_probability
    if m.protocol == "ch4-probabilistic" and act is None:
        raise InputError("activation_probability", "required by protocol 'ch4-probabilistic'")
    seq = np.random.SeedSequence(m.seed)
    f_rng = np.random.default_rng(seq.spawn(1)[0])
    r = m.robots
    n_robots = r.count
    if r.positions is not None and n_robots is None:
        n_robots = len(r.positions)
    D = _build_formation(m.formation, n_robots, m.sensing.range, f_rng, base)
    n = n_robots if n_robots is not None else D.shape[0]
    if proto_cls.fixed_size_formation:
        from swarmshaper.protocols.ch4_groups import check_assumption_4_3_1, perturb_formation

        if n != D.shape[0]:
            raise InputError(
                "robots.count",
                f"protocol '{m.protocol}' needs one robot per formation point: "
                f"{n} robots, {D.shape[0]} points",
            )
        if m.formation.perturb:
            D = perturb_formation(D, f_rng)
        else:
            try:
                check_assumption_4_3_1(D)
            except InputError as e:
                raise InputError(
                    "formation", f"{e.problem} (Assumption 4.3.1; set formation.perturb = true)"
                ) from None
    init = r.init or ("positions" if r.positions is not None else "random-connected")
    start = None
    if init == "positions":
        if r.positions is None:
            raise InputError("robots.positions", "required when robots.init = 'positions'")
        start = np.asarray(r.positions, dtype=float)
        if start.shape[0] != n:
            raise InputError(
                "robots.positions", f"has {start.shape[0]} positions but the team has {n} robots"
            )
        if not np.isfinite(start).all():
            raise InputError("robots.positions", "positions must be finite")
    elif r.positions is not None:
        raise InputError("robots.positions", "given but robots.init is 'random-connected'")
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
        ),
        protocol_options=ProtocolOptions(
            sensing_range=m.sensing.range,
            control_range=m.control.range,
            alpha=m.protocol_options.alpha,
            on_memory_exhausted=m.protocol_options.on_memory_exhausted,
            extra={} if act is None else {"activation_probability": act},
        ),
        source=file,
        raw=dict(data),
        base_dir=str(base),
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
