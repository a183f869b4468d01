"""Range and size limits on user input, shared by ``plan`` and ``simulate``.

Every limit is checked up front and refused with one
:class:`~swarmshaper.errors.InputError` naming the field, the limit and how to
raise it, so that no input can make a run fail late, lose precision silently
or never finish.

Coordinates: :data:`COORD_LIMIT`
    Positions, radii and extents (start, goal, disc centres and radii, obstacle
    points, an image's origin plus its size times the resolution) must be
    finite and within ``1e6`` m of the origin.  The geometry of Chapter 6 uses
    tolerances relative to the scene scale ``s`` (the largest coordinate):
    discs closer than ``1e-9 s`` count as touching, a start or goal that near a
    disc counts as inside it, and segments may graze a disc by ``1e-10 s``.  At
    ``s = 1e6`` m these are 1 mm and 0.1 mm, the most a robot-sized scene can
    afford; at ``1e9`` m discs a metre apart would merge into walls, and from
    about ``1e154`` m squared distances overflow (at ``1e200`` m a unit disc
    was silently ignored, at ``1e308`` m an open plane was called
    unreachable).  This bound is about precision, so it cannot be raised:
    work in a local frame instead.

Sizes: :data:`MAX_OBSTACLES`, :data:`MAX_POINTS`, :data:`MAX_IMAGE_PIXELS`,
:data:`MAX_FOLLOW_STEPS`, :data:`MAX_FILE_BYTES`
    Bounds on work and memory, each raised by setting the environment variable
    it names to a larger positive integer, e.g.
    ``SWARMSHAPER_MAX_OBSTACLES=200000 swarmshaper plan big.toml``.

Paths: :data:`MAX_PATH_SAMPLES`
    Not an error: a path too long for this many samples at the requested
    spacing is sampled more coarsely.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from swarmshaper.errors import InputError, one_line

__all__ = [
    "COORD_LIMIT",
    "DISPLAY_CHARS",
    "MAX_FILE_BYTES",
    "MAX_FOLLOW_STEPS",
    "MAX_IMAGE_PIXELS",
    "MAX_OBSTACLES",
    "MAX_PATH_SAMPLES",
    "MAX_POINTS",
    "SizeLimit",
    "check_finite_coordinates",
    "coordinate_problem",
    "display_text",
    "first_bad_coordinate",
]

#: largest absolute coordinate, radius or extent (m); see the module docstring
COORD_LIMIT = 1e6

#: most samples of a planned path's polyline: longer paths are sampled more coarsely
#: than the requested spacing (at the default 0.05 m, paths over 50 km)
MAX_PATH_SAMPLES = 1_000_000

#: longest user text (a scenario name) shown in a line of output or a figure
DISPLAY_CHARS = 80


@dataclass(frozen=True)
class SizeLimit:
    """A size limit that an environment variable can raise.

    Attributes
    ----------
    env
        Environment variable overriding :attr:`default`.
    default
        The limit when the variable is unset.
    unit
        What is counted, plural ("obstacle discs").
    """

    env: str
    default: int
    unit: str

    @property
    def value(self) -> int:
        """The limit in force (the environment variable, if set, else the default)."""
        raw = os.environ.get(self.env)
        if raw is None or raw.strip() == "":
            return self.default
        try:
            v = int(raw)
        except ValueError:
            v = 0
        if v <= 0:
            raise InputError(self.env, f"must be a positive integer, got {raw!r}", "(environment)")
        return v

    def check(self, count: int, field: str, what: str | None = None) -> None:
        """Raise :class:`InputError` for ``field`` when ``count`` exceeds the limit.

        Parameters
        ----------
        count
            The size asked for.
        field
            The field to blame.
        what
            The start of the problem (default: ``"<count> <unit> are too many"``);
            the limit and how to raise it follow.
        """
        limit = self.value
        if count > limit:
            raise InputError(field, f"{what or f'{count} {self.unit} are too many'} " + self.hint())

    def hint(self) -> str:
        """``"(limit N unit; set the environment variable X to raise it)"``."""
        return (
            f"(limit {self.value} {self.unit}; set the environment variable {self.env} to raise it)"
        )


#: obstacle discs of one planning problem (all sources together): a dense random
#: scene of this size plans in about 1.5 minutes (CPU) and 0.6 GB
MAX_OBSTACLES = SizeLimit("SWARMSHAPER_MAX_OBSTACLES", 100_000, "obstacle discs")
#: obstacle points (a points file's rows, an occupancy image's occupied cells)
MAX_POINTS = SizeLimit("SWARMSHAPER_MAX_POINTS", 1_000_000, "obstacle points")
#: pixels of an input image, checked from its header before decoding (5000 x 5000;
#: Pillow's own decompression-bomb limit, about 89 million, applies on top)
MAX_IMAGE_PIXELS = SizeLimit("SWARMSHAPER_MAX_IMAGE_PIXELS", 25_000_000, "pixels")
#: sampling periods of one path-following run (max_time / tau): at most about
#: three minutes on the engine's follower (170 us per step measured)
MAX_FOLLOW_STEPS = SizeLimit("SWARMSHAPER_MAX_FOLLOW_STEPS", 1_000_000, "follower steps")
#: bytes of one input text file (a scenario, an obstacle or points CSV)
MAX_FILE_BYTES = SizeLimit("SWARMSHAPER_MAX_FILE_BYTES", 64 * 2**20, "bytes")


def coordinate_problem(value: float, limit: float = COORD_LIMIT) -> str | None:
    """What is wrong with a coordinate (or radius), or None if it is usable."""
    if not math.isfinite(value):
        return "must be finite"
    if abs(value) > limit:
        return (
            f"{value:g} is beyond the coordinate limit of {limit:g} m (the planner's "
            "tolerances are relative to the scene scale; use a local frame)"
        )
    return None


def first_bad_coordinate(values: object, limit: float = COORD_LIMIT) -> tuple[int, ...] | None:
    """Index of the first entry that is non-finite or beyond ``limit``, or None."""
    arr = np.asarray(values, dtype=float)
    bad = ~(np.abs(arr) <= limit)  # NaN compares False: bad too
    if not bad.any():
        return None
    return tuple(int(i) for i in np.argwhere(bad)[0])


def check_finite_coordinates(
    values: object,
    field: str,
    *,
    columns: Sequence[str] | None = None,
    limit: float = COORD_LIMIT,
) -> np.ndarray:
    """Return ``values`` as a float array after checking every entry.

    Parameters
    ----------
    values
        A number, a ``(k,)`` point or a ``(n, m)`` table of rows.
    field
        The field to blame: used as is for a scalar or a point, as
        ``field[i].column`` (with ``columns``) or ``field[i]`` for a table.
    columns
        Column names of a table.
    limit
        The bound (m); :data:`COORD_LIMIT` by default.

    Raises
    ------
    InputError
        For the first entry that is not finite or exceeds ``limit`` in size.
    """
    arr = np.asarray(values, dtype=float)
    idx = first_bad_coordinate(arr, limit)
    if idx is None:
        return arr
    name = field
    if arr.ndim == 2:
        name = f"{field}[{idx[0]}]" + (f".{columns[idx[1]]}" if columns else "")
    raise InputError(name, coordinate_problem(float(arr[idx]), limit) or "out of range")


def display_text(text: str, limit: int = DISPLAY_CHARS) -> str:
    """``text`` for a line of output or a figure: one line, at most ``limit`` characters.

    Characters that are not printable (newlines, control and format characters)
    are escaped; longer text keeps its start and ends in ``"..."``.
    """
    return one_line(text, limit)
