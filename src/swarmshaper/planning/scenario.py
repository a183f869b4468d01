"""Planning scenario files (``swarmshaper plan``): TOML -> validated inputs.

Keys (documented in ``docs/scenarios.md``)::

    name = "one-disc"
    start = [x, y]
    goal = [x, y]
    robot_radius = 0.0            # clearance: every disc is inflated by it
    prune = true                  # cluster pruning (same length either way)
    obstacles_file = "discs.csv"  # columns x, y, r (header row), optional
    [[obstacles]]                 # any number of discs, optional
    x = 0.0
    y = 0.0
    r = 1.0
    [points]                      # optional: obstacle points covered by discs
    file = "scan.csv"             # columns x, y; or image = "grid.png" + resolution
    max_radius = 1.0
    [follow]                      # optional: run the two-wheeled follower
    radius = 3.0                  # (6.1)-(6.2) parameters, thesis defaults

The obstacles are the union of the three sources.  Every problem is raised
as one :class:`~swarmshaper.errors.InputError` naming file, field, problem.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, ValidationError

from swarmshaper.errors import InputError
from swarmshaper.limits import (
    COORD_LIMIT,
    MAX_OBSTACLES,
    MAX_POINTS,
    SizeLimit,
    check_finite_coordinates,
    coordinate_problem,
    first_bad_coordinate,
)
from swarmshaper.options import StrictModel
from swarmshaper.planning.api import validate_discs, validate_point
from swarmshaper.planning.obstacles import discs_from_points, points_from_occupancy_image
from swarmshaper.planning.wheel_law import FollowGains, FollowParams
from swarmshaper.tomlfile import input_error, read_text_file, read_toml

__all__ = ["PlanScenario", "load_plan_scenario", "plan_scenario_from_dict", "read_csv_columns"]


#: the one strict base of every scenario table, shared with ``simulate``: no "3" for
#: 3.0, no 1 for true (TOML integers are still accepted for floats), no inf or nan
_Model = StrictModel


#: ``[x, y]``: strict mode refuses lists for tuple fields, so a list of two
_XY = Annotated[list[float], Field(min_length=2, max_length=2)]


class DiscModel(_Model):
    x: float
    y: float
    r: float


class PointsModel(_Model):
    file: str | None = None
    image: str | None = None
    resolution: float | None = Field(None, gt=0)
    threshold: float = Field(0.5, gt=0, lt=1)
    origin: _XY = [0.0, 0.0]
    max_radius: float = Field(1.0, gt=0)
    min_radius: float = Field(0.0, ge=0)
    method: Literal["greedy", "grid"] = "greedy"


class FollowModel(FollowGains):
    radius: float = 3.0
    tau: float = 0.01
    max_time: float | None = Field(None, gt=0)
    initial_heading: float | None = None


class PlanModel(_Model):
    name: str = "plan"
    start: _XY
    goal: _XY
    robot_radius: float = Field(0.0, ge=0)
    prune: bool = True
    obstacles: list[DiscModel] = []
    obstacles_file: str | None = None
    points: PointsModel | None = None
    follow: FollowModel | None = None


@dataclass(frozen=True, eq=False)
class PlanScenario:
    """A validated planning problem.

    Attributes
    ----------
    discs
        ``(n, 3)`` obstacle discs ``[x, y, r]`` (before inflation).
    follow
        Follower parameters, or None to plan only.
    """

    name: str
    start: np.ndarray
    goal: np.ndarray
    discs: np.ndarray
    robot_radius: float
    prune: bool
    follow: FollowParams | None
    initial_heading: float | None
    source: str | None = None


def read_csv_columns(
    path: Path, columns: tuple[str, ...], field: str, *, limit: SizeLimit | None = None
) -> np.ndarray:
    """Read named numeric columns of a CSV file with a header row.

    The file must be UTF-8 text (a leading byte-order mark is allowed); every
    value must be finite and within :data:`~swarmshaper.limits.COORD_LIMIT`.

    Parameters
    ----------
    path
        The file.
    columns
        Column names required in the header (case-insensitive).
    field
        The field blamed for problems.
    limit
        Most data rows allowed (:data:`~swarmshaper.limits.MAX_OBSTACLES`, ...).

    Returns
    -------
    np.ndarray
        ``(rows, len(columns))``.
    """
    name = path.name
    text = read_text_file(path, field).removeprefix("\ufeff")
    reader = csv.reader(io.StringIO(text, newline=""))
    most = limit.value if limit is not None else None
    rows: list[list[str]] = []
    lines: list[int] = []
    try:
        for r in reader:
            if r and any(c.strip() for c in r):
                rows.append(r)
                lines.append(reader.line_num)
                if most is not None and len(rows) > most + 1:  # + 1: the header
                    limit.check(len(rows) - 1, field, f"'{name}' has more than {most} data rows")
    except csv.Error as e:
        raise InputError(field, f"'{name}' line {reader.line_num}: {e}") from None
    if not rows:
        raise InputError(field, f"'{name}' is empty")
    header = [c.strip().lower() for c in rows[0]]
    missing = [c for c in columns if c not in header]
    if missing:
        raise InputError(field, f"'{name}' needs a header with columns {', '.join(columns)}")
    idx = [header.index(c) for c in columns]
    out = []
    for row, line in zip(rows[1:], lines[1:], strict=True):
        try:
            out.append([float(row[i]) for i in idx])
        except (ValueError, IndexError, OverflowError):
            raise InputError(
                field, f"'{name}' line {line}: expected numbers for {', '.join(columns)}"
            ) from None
    if not out:
        raise InputError(field, f"'{name}' has a header but no rows")
    arr = np.asarray(out, dtype=float)
    bad = first_bad_coordinate(arr)
    if bad is not None:
        line, col = lines[1 + bad[0]], columns[bad[1]]
        problem = coordinate_problem(float(arr[bad]))
        if problem == "must be finite":
            raise InputError(field, f"'{name}' line {line}: values must be finite")
        raise InputError(field, f"'{name}' line {line}: {col} = {problem}")
    return arr


def plan_scenario_from_dict(
    data: dict[str, Any], *, file: str | None = None, base_dir: Path | None = None
) -> PlanScenario:
    """Validate a planning scenario given as a dict (parsed TOML)."""
    try:
        return _resolve(data, base_dir or Path("."), file)
    except InputError as e:
        raise (e.in_file(file) if file and not e.file else e) from None


def _resolve(data: dict[str, Any], base: Path, file: str | None) -> PlanScenario:
    if isinstance(data, dict) and isinstance(data.get("obstacles"), list):
        MAX_OBSTACLES.check(len(data["obstacles"]), "obstacles")  # before validating them all
    try:
        m = PlanModel.model_validate(data)
    except ValidationError as err:
        raise input_error(err, PlanModel) from None
    start = validate_point(m.start, "start")
    goal = validate_point(m.goal, "goal")
    check_finite_coordinates(m.robot_radius, "robot_radius")
    parts = [validate_discs([[o.x, o.y, o.r] for o in m.obstacles], "obstacles")]
    if m.obstacles_file is not None:
        p = base / m.obstacles_file
        arr = read_csv_columns(p, ("x", "y", "r"), "obstacles_file", limit=MAX_OBSTACLES)
        bad = np.flatnonzero(~(arr[:, 2] > 0))
        if bad.size:
            raise InputError(
                "obstacles_file", f"'{p.name}' line {int(bad[0]) + 2}: radius must be positive"
            )
        parts.append(arr)
    if m.points is not None:
        parts.append(_point_discs(m.points, base))
    discs = np.vstack(parts) if parts else np.zeros((0, 3))
    MAX_OBSTACLES.check(
        len(discs), "obstacles", f"{len(discs)} discs in all (obstacles, obstacles_file, points)"
    )
    follow = None
    heading = None
    if m.follow is not None:
        kw = m.follow.model_dump()
        heading = kw.pop("initial_heading")
        follow = FollowParams(**kw)
    return PlanScenario(
        name=m.name,
        start=start,
        goal=goal,
        discs=discs,
        robot_radius=float(m.robot_radius),
        prune=m.prune,
        follow=follow,
        initial_heading=heading,
        source=file,
    )


def _point_discs(p: PointsModel, base: Path) -> np.ndarray:
    if (p.file is None) == (p.image is None):
        raise InputError("points", "give exactly one of 'file' or 'image'")
    if p.min_radius > p.max_radius:
        raise InputError("points.min_radius", "must not exceed points.max_radius")
    check_finite_coordinates(p.max_radius, "points.max_radius")
    check_finite_coordinates(p.origin, "points.origin")
    if p.file is not None:
        pts = read_csv_columns(base / p.file, ("x", "y"), "points.file", limit=MAX_POINTS)
    else:
        if p.resolution is None:
            raise InputError("points.resolution", "required with points.image")
        pts = points_from_occupancy_image(
            base / p.image,
            p.resolution,
            p.threshold,
            origin=(p.origin[0], p.origin[1]),
            field="points.image",
            limit=COORD_LIMIT,
        )
        if len(pts) == 0:
            raise InputError("points.image", "no occupied cells in the image")
    try:
        return discs_from_points(
            pts, max_radius=p.max_radius, min_radius=p.min_radius, method=p.method
        )
    except InputError as e:
        raise InputError(
            f"points.{e.field}".replace("points.points", "points"), e.problem
        ) from None


def load_plan_scenario(path: str | Path) -> PlanScenario:
    """Read and validate a planning scenario file."""
    path = Path(path)
    return plan_scenario_from_dict(read_toml(path), file=str(path), base_dir=path.parent)
