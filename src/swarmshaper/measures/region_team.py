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
given pose), then refined by iterative closest point (each robot matched to
its nearest inside cell centre and the region moved by the mean residual,
until it moves less than 1e-6 m, at most 20 rounds), and last, when some
robot is still not entered, moved by the offset of up to one cell each way
(in quarter cells) at which the most robots are entered: the free
translation's counterpart of the map objective's best-fit translation.  With one robot per
sampled point ``c`` is the least-squares translation for every assignment
at once (``sum_i |x_i - s_a(i) - c|^2`` is minimised by the mean residual,
which does not depend on ``a``), so it needs no assignment and trusts no
robot's claim; the consensus controller (2.6) keeps the team's centroid, so
a Chapter 2 team that converges to ``D + c`` is judged at exactly that
``c`` (its robots sit on cell centres, and the refinement does not move
it).  A team that fills the shape with other points than the samples (a
lattice) has another centroid; the refinement registers the shape to it.
The metrics
themselves (M1, M2, M3, ``t_enter``, ``t_cover``, the series) are those of
:class:`~swarmshaper.measures.region.RegionMeasure`, unchanged.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from swarmshaper.engine.measure import MEASURES, Frame, MeasureSetup
from swarmshaper.formations.region import Region, round_half_away
from swarmshaper.measures.region import RegionMeasure

__all__ = ["ICP_ROUNDS", "TeamRegionMeasure", "inside_tree", "team_frame"]


#: rounds of the closest-cell refinement of :func:`team_frame`
ICP_ROUNDS = 20


def inside_tree(region: Region) -> cKDTree:
    """A KD-tree of ``region``'s inside cell centres in the shape's own frame."""
    return cKDTree(region.placed((0.0, 0.0), 0.0).inside_centres())


#: offsets (in cells, along the shape's axes) the last stage of :func:`team_frame`
#: tries: a quarter cell apart, up to one cell each way
_OFFSETS = np.stack(np.meshgrid(np.arange(-4, 5) / 4, np.arange(-4, 5) / 4), -1).reshape(-1, 2)
_OFFSETS = _OFFSETS[np.lexsort((_OFFSETS[:, 1], _OFFSETS[:, 0], np.hypot(*_OFFSETS.T)))]


def _entered_counts(placed: Region, positions: np.ndarray) -> np.ndarray:
    """``(len(_OFFSETS),)`` how many robots are entered with ``placed`` moved by each
    of :data:`_OFFSETS`."""
    q = placed.to_local(positions) / placed.cell
    q = q[None, :, :] - _OFFSETS[:, None, :]
    i0, j0 = placed.centre
    col = j0 + round_half_away(q[..., 0]).astype(np.int64)
    row = i0 - round_half_away(q[..., 1]).astype(np.int64)
    rows, cols = placed.shape
    ok = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
    grey = np.ones(row.shape)
    grey[ok] = placed.grey[row[ok], col[ok]]
    return np.count_nonzero(grey <= placed.entry_level, axis=1)


def team_frame(
    region: Region, samples: np.ndarray, positions: np.ndarray, tree: cKDTree | None = None
) -> Region:
    """The region translated onto the team at ``positions`` (``(m, 2)``), at the
    region's heading (module docstring): the centroid of ``samples`` (``(n, 2)``,
    at the region's given pose) on the team's; then at most :data:`ICP_ROUNDS`
    rounds of iterative closest point (each robot matched to its nearest inside
    cell centre, the region moved by the mean residual, until it moves less
    than 1e-6 m); then, unless every robot is entered there, the offset of up
    to one cell each way, in quarter cells, with the most robots entered (the
    smallest offset among equals).  The given region itself when there is no
    robot.  ``tree`` is :func:`inside_tree` of the region when already at hand."""
    if positions.shape[0] == 0:
        return region
    c = positions.mean(axis=0) - samples.mean(axis=0)
    tree = inside_tree(region) if tree is None else tree
    h = region.heading
    cos_h, sin_h = np.cos(h), np.sin(h)
    placed = region.placed((region.origin[0] + c[0], region.origin[1] + c[1]), h)
    for _ in range(ICP_ROUNDS):
        local = placed.to_local(positions)
        _, j = tree.query(local)
        r = (tree.data[j] - local).mean(axis=0)  # in the shape's axes
        if np.hypot(r[0], r[1]) < 1e-6:
            break
        # moving the shape by -r moves every robot's local position by +r
        o = (
            placed.origin[0] - cos_h * r[0] + sin_h * r[1],
            placed.origin[1] - sin_h * r[0] - cos_h * r[1],
        )
        placed = placed.placed(o, h)
    counts = _entered_counts(placed, positions)
    if counts[0] < positions.shape[0]:  # _OFFSETS[0] is no offset
        d = _OFFSETS[int(np.argmax(counts))] * placed.cell
        o = (
            placed.origin[0] + cos_h * d[0] - sin_h * d[1],
            placed.origin[1] + sin_h * d[0] + cos_h * d[1],
        )
        placed = placed.placed(o, h)
    return placed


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
        self.tree = inside_tree(region)

    def observe(self, frame: Frame) -> None:
        self.region = team_frame(self.given, self.samples, frame.world.positions, self.tree)
        self.offset = np.subtract(self.region.origin, self.given.origin)
        super().observe(frame)


@MEASURES.register("region-team")
def _team_region_measure(setup: MeasureSetup) -> TeamRegionMeasure:
    o = setup.objective  # a module function, so that a run pickles (docs/design.md)
    return TeamRegionMeasure(o.region, o.samples, o.avoid_range, setup.sensing_range)
