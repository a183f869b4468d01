"""MSE's region measures in the frame a team without localisation builds the shape in.

A robot that does not know where it is (no ``localisation`` sensor: every
thesis robot) cannot place a shape at a pose of the arena.  What it knows of
a region is what a Chapter 2 robot knows of its map D: the shape in the
team's shared frame (its cells and its orientation), not where the team will
build it.  So the region is judged where the team put it: the shape at its
given heading, translated by

    c = mean_i x_i - mean_k s_k,

``x_i`` the robots' positions and ``s_k`` the ``n`` points the region is
sampled into (:meth:`~swarmshaper.formations.region.Region.sample`, at the
given pose).  With one robot per sampled point this ``c`` is the
least-squares translation for every assignment at once (``sum_i |x_i -
s_a(i) - c|^2`` is minimised by the mean residual, which does not depend on
``a``), so it needs no assignment and trusts no robot's claim; and the
consensus controller (2.6) keeps the team's centroid, so a Chapter 2 team
that converges to ``D + c`` is judged at exactly that ``c``.  The metrics
themselves (M1, M2, M3, ``t_enter``, ``t_cover``, the series) are those of
:class:`~swarmshaper.measures.region.RegionMeasure`, unchanged.
"""

from __future__ import annotations

import numpy as np

from swarmshaper.engine.measure import MEASURES, Frame, MeasureSetup
from swarmshaper.formations.region import Region
from swarmshaper.measures.region import RegionMeasure

__all__ = ["TeamRegionMeasure", "team_frame"]


def team_frame(region: Region, samples: np.ndarray, positions: np.ndarray) -> Region:
    """The region translated so that the centroid of ``samples`` (``(n, 2)``, at the
    region's given pose) lies on the centroid of ``positions`` (``(m, 2)``); the
    given region itself when there is no robot."""
    if positions.shape[0] == 0:
        return region
    c = positions.mean(axis=0) - samples.mean(axis=0)
    return region.placed((region.origin[0] + c[0], region.origin[1] + c[1]), region.heading)


class TeamRegionMeasure(RegionMeasure):
    """:class:`~swarmshaper.measures.region.RegionMeasure` with the region placed,
    every step, where the team stands (:func:`team_frame`).

    Parameters
    ----------
    region
        The target at its given pose (its heading is kept).
    samples
        ``(n, 2)`` the points the region is sampled into, at that pose.
    avoid_range, sensing_range
        As for :class:`~swarmshaper.measures.region.RegionMeasure`.

    Attributes
    ----------
    offset
        ``(2,)`` the translation of this step's frame from the given pose (m).
    """

    name = "region"

    def __init__(
        self, region: Region, samples: np.ndarray, avoid_range: float, sensing_range: float
    ) -> None:
        super().__init__(region, avoid_range, sensing_range)
        self.given = region
        self.samples = np.asarray(samples, dtype=float).reshape(-1, 2)
        self.offset = np.zeros(2)

    def observe(self, frame: Frame) -> None:
        self.region = team_frame(self.given, self.samples, frame.world.positions)
        self.offset = np.subtract(self.region.origin, self.given.origin)
        super().observe(frame)


@MEASURES.register("region-team")
def _team_region_measure(setup: MeasureSetup) -> TeamRegionMeasure:
    o = setup.objective  # a module function, so that a run pickles (docs/design.md)
    return TeamRegionMeasure(o.region, o.samples, o.avoid_range, setup.sensing_range)
