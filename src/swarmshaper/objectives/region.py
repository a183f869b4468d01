"""The ``region`` objective: a shape to fill, given as an image (mean-shift exploration).

The target is a region (:class:`~swarmshaper.formations.region.Region`): a
grey field over square cells, 0 inside the shape and rising towards 1
outside, placed at a pose.  ``[formation]`` gives the image (a binary image,
dark = inside, or a CSV of grey levels), the cell size (MSE's ``"auto"``
rule or metres), the pose (``origin``, ``heading``), whether the robots
negotiate the pose (``negotiate``) and the avoidance range the region is
sized for (``avoid_range``); its keys are :class:`RegionTable`'s.

What every robot stores (``BrainContext.objective``) is a :class:`RegionFacts`:
the grey field, the cell size, the avoidance range, and the pose only when
``negotiate = false``.  With ``negotiate = true`` (MSE's way) the pose is in
:attr:`RegionFacts.informed_pose`, which the protocol hands to its informed
robots only (docs/regions.md).

The judge is the ``region`` measure (:mod:`swarmshaper.measures.region`:
every robot entered and 99 % of the inside cells covered); the end-of-run
keys are MSE's metrics, the times to enter and to cover, their series every
0.1 s, and the path lengths against the centralised reference to ``n``
points sampled in the region at its pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, ClassVar

import numpy as np
from pydantic import PlainValidator

from swarmshaper.errors import InputError
from swarmshaper.formations.region import Region, auto_cell, load_grey
from swarmshaper.limits import COORD_LIMIT
from swarmshaper.measures.region import (
    COVER_TARGET,
    coverage_rate,
    distance_variance,
    entering_rate,
)
from swarmshaper.objectives.base import (
    OBJECTIVES,
    Objective,
    ResolveInput,
    fmt,
    round_time,
    verdict,
)
from swarmshaper.objectives.tables import (
    Finite,
    Length,
    Point,
    check_coords,
    foreign_keys,
    validate_table,
)
from swarmshaper.options import StrictModel

__all__ = ["RegionFacts", "RegionObjective", "RegionTable"]

#: MSE's avoidance range r_avoid (m), the authors' ``InitSimuParam``
MSE_AVOID_RANGE = 1.5


def _cell(v: Any) -> str | float:
    """``"auto"`` or a positive, finite cell size in metres (never coerced)."""
    if isinstance(v, str):
        if v == "auto":
            return v
        raise ValueError(f'must be "auto" or a cell size in metres, got {v!r}')
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ValueError(f'must be "auto" or a cell size in metres, got {v!r}')
    v = float(v)
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"must be positive and finite, got {v:g}")
    if v > COORD_LIMIT:
        raise ValueError(f"must be at most {COORD_LIMIT:g} m, got {v:g}")
    return v


#: ``[formation] cell``: one clear message rather than one per member of a union
Cell = Annotated[Any, PlainValidator(_cell)]


class RegionTable(StrictModel):
    """``[formation]`` of a region objective."""

    image: str
    cell: Cell = "auto"
    origin: Point = [0.0, 0.0]
    heading: Finite = 0.0
    negotiate: bool = True
    avoid_range: Length = MSE_AVOID_RANGE


@dataclass(frozen=True, eq=False)
class RegionFacts:
    """What every robot of a region run stores (``BrainContext.objective``).

    Attributes
    ----------
    grey
        ``(rows, cols)`` the grey field, read-only (rows from the top).
    cell
        The cell size (m).
    avoid_range
        ``r_avoid`` (m) the region is sized for.
    negotiate
        True: the robots agree on the pose by consensus, from the informed ones.
    pose
        ``(x, y, heading)`` of the shape, known to every robot, when
        ``negotiate`` is False; None otherwise.
    informed_pose
        ``(x, y, heading)``: what an informed robot is told.  With
        ``negotiate`` True only the protocol's informed robots may have it
        (the protocol copies it into their memories when they arrive); no
        other robot's code reads it.
    """

    grey: np.ndarray
    cell: float
    avoid_range: float
    negotiate: bool
    pose: tuple[float, float, float] | None
    informed_pose: tuple[float, float, float]
    _shape: Region = field(init=False, repr=False)

    def __post_init__(self) -> None:
        shape = Region(self.grey, self.cell)
        object.__setattr__(self, "grey", shape.grey)
        object.__setattr__(self, "_shape", shape)

    def region(self, pose: tuple[float, float, float]) -> Region:
        """The shape placed at ``pose`` ``(x, y, heading)`` (a robot's estimate of it)."""
        return self._shape.placed((pose[0], pose[1]), pose[2])


@OBJECTIVES.register("region")
@dataclass(frozen=True, eq=False)
class RegionObjective(Objective):
    """A region to fill.

    Attributes
    ----------
    region
        The shape at its true pose.
    avoid_range
        ``r_avoid`` (m).
    negotiate
        Whether the pose is negotiated (only informed robots know it).
    image
        The file name the region came from (for the recording's meta).
    """

    kind: ClassVar[str] = "region"
    describe: ClassVar[str] = "a region to fill"
    tables: ClassVar[tuple[str, ...]] = ("formation",)
    Table: ClassVar[type[StrictModel]] = RegionTable
    measures: ClassVar[tuple[str, ...]] = ("region",)
    #: a protocol that needs a map gets n points sampled in the shape (objectives/region_team.py)
    offers: ClassVar[tuple[str, ...]] = ("map",)
    keys: ClassVar[tuple[str, ...]] = (
        "coverage_rate",
        "entering_rate",
        "distance_variance",
        "t_enter",
        "t_cover",
        "cell_size",
        "inside_cells",
        "reference_path_length",
        "path_ratio",
        "reference_method",
        "region_series",
        # robots that do not know where they are: the frame the team built the shape in
        "region_frame",
        "region_offset",
        # a map protocol's own claims on the sampled points
        "one_to_one",
        "formation_error",
        "remaps",
    )

    region: Region
    avoid_range: float = MSE_AVOID_RANGE
    negotiate: bool = True
    image: str = ""

    @classmethod
    def resolve(cls, inp: ResolveInput) -> RegionObjective:
        table = inp.tables.get("formation")
        if table is None:
            raise InputError("formation", "required key is missing")
        foreign_keys(cls, table, inp.protocol)
        f = validate_table(RegionTable, table, "formation")
        n = inp.n_robots
        if n is None:
            raise InputError(
                "robots.count", "required with a region (the cell size and the reference need it)"
            )
        path = Path(f.image)
        if not path.is_absolute():
            path = inp.base / path
        grey = load_grey(path, "formation.image")
        n_in = int(np.count_nonzero(grey == 0.0))
        if n > n_in:
            # one robot per inside cell at most: the reference gives each robot its
            # own cell, and a coarser shape than the team cannot show it
            raise InputError(
                "robots.count",
                f"{n} robots, but the region of '{path.name}' has only {n_in} inside cells "
                "(at most one robot per cell: give a finer image)",
            )
        cell = auto_cell(n, n_in, f.avoid_range) if f.cell == "auto" else float(f.cell)
        origin = (float(f.origin[0]), float(f.origin[1]))
        check_coords(np.asarray([origin]), "formation.origin")
        region = Region(grey, cell, origin, float(f.heading))
        # the shape's extent, not only its origin, stays within the coordinates' bound
        rows, cols = region.shape
        i0, j0 = region.centre
        xs = (np.array([-0.5, cols - 0.5]) - j0) * cell
        ys = (i0 - np.array([-0.5, rows - 0.5])) * cell
        box = region.to_world(np.array([[x, y] for x in xs for y in ys]))
        check_coords(box, "formation.origin" if f.cell == "auto" else "formation.cell")
        placed = cls(
            region=region, avoid_range=float(f.avoid_range), negotiate=f.negotiate, image=path.name
        )
        if "localisation" in inp.protocol_cls.sensors:
            return placed
        # robots that do not know where they are build the shape where they stand
        from swarmshaper.objectives.region_team import TeamRegionObjective

        return TeamRegionObjective.of(placed, inp)

    @property
    def brain_facts(self) -> RegionFacts:
        r = self.region
        pose = (r.origin[0], r.origin[1], r.heading)
        return RegionFacts(
            grey=r.grey,
            cell=r.cell,
            avoid_range=self.avoid_range,
            negotiate=self.negotiate,
            pose=None if self.negotiate else pose,
            informed_pose=pose,
        )

    def meta(self) -> dict[str, Any]:
        r = self.region
        return {
            "objective": {
                "kind": self.kind,
                "image": self.image,
                "grid": list(r.shape),
                "cell": r.cell,
                "origin": list(r.origin),
                "heading": r.heading,
                "negotiate": self.negotiate,
                "avoid_range": self.avoid_range,
            }
        }

    # -- the result ---------------------------------------------------------------------
    def metrics(self, scenario: Any, sim: Any, out: Any, summary: dict[str, Any]) -> dict[str, Any]:
        x = out.extra
        final = x["final_positions"]
        start = x["start_positions"]
        n = final.shape[0]
        r = self.judged_at(final)
        # the final state itself (the measure last saw the positions before the last move)
        enter = entering_rate(r, final)
        cover = coverage_rate(r, final, self.avoid_range)
        var = distance_variance(final, scenario.sensing.range) if n else None
        reached = bool(n and enter >= 1.0 and cover >= COVER_TARGET)
        if n == 0:
            outcome = "no-robots"
        elif reached:
            outcome = "filled"
        elif enter >= 1.0:
            outcome = "entered"  # every robot in, the shape not yet covered
        else:
            outcome = "not-entered"
        ref = ratio = method = None
        reference = self.reference(start) if 0 < n <= r.n_inside else None
        if reference is not None:
            ref, method = float(reference.total_length), reference.method
            total = float(x["path_lengths"].sum())
            ratio = total / ref if ref > 0 else None
        return {
            "converged": reached,
            "outcome": outcome,
            "coverage_rate": cover,
            "entering_rate": enter,
            "distance_variance": var,
            "t_enter": round_time(summary.get("t_enter")),
            "t_cover": round_time(summary.get("t_cover")),
            "cell_size": r.cell,
            "inside_cells": r.n_inside,
            "reference_path_length": ref,
            "path_ratio": ratio,
            "reference_method": method,
            "region_series": summary.get("region_series"),
        }

    def judged_at(self, positions: np.ndarray) -> Region:
        """The region as the run is judged with the robots at ``positions``: at its
        given pose (robots that know where they are place it there)."""
        return self.region

    def reference(self, start: np.ndarray) -> Any:
        """The centralised reference of the team starting at ``start`` (``(n, 2)``):
        least travel to ``n`` points sampled in the region at its pose, no
        translation (``placed_reference``), or None."""
        from swarmshaper.protocols.reference import placed_reference

        return placed_reference(start, self.region.sample(start.shape[0]))

    def summary_line(self, m: dict[str, Any]) -> str:
        collisions = m.get("collision_steps")
        return (
            verdict(m, "region filled", "region NOT filled")
            + f"t_enter={fmt(m['t_enter'], '.4g')} t_cover={fmt(m['t_cover'], '.4g')} "
            f"sim_time={m['sim_time']} s; entering {fmt(m['entering_rate'], '.3f')}, "
            f"coverage {fmt(m['coverage_rate'], '.3f')}, "
            f"distance variance {fmt(m['distance_variance'], '.3g')} m^2; "
            f"path ratio {fmt(m['path_ratio'], '.3f')}; "
            f"min separation {fmt(m['min_pair_distance'], '.3g')} m"
            + ("" if collisions is None else f"; collision steps {collisions}")
        )

    def figure(self, recording: Any, metrics: dict[str, Any], path: Any) -> None:
        from swarmshaper.analysis.region_plots import plot_region_run

        plot_region_run(recording, metrics, path, self.region)

    def reward(self, sim: Any) -> float:
        """What is missing: ``(1 - entering rate) + (1 - coverage rate)``, 0 when filled."""
        if not sim.has_measure("region"):
            return 0.0
        m = sim.measure("region")
        return (1.0 - m.entering) + (1.0 - m.coverage)
