"""What one robot knows: the only input a robot's decision code receives.

A :class:`LocalView` holds the robot's sensed displacements to its
neighbours and the messages it received from them; a robot's own memory is
kept separately by the protocol.  Neither holds positions, the world, or
another robot's internal state.  :class:`ViewBatch` stacks every robot's
view (CSR, grouped by observer) so that controllers can be vectorised; each
row of it is one robot's view and nothing more.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["LocalView", "ViewBatch"]


@dataclass(frozen=True, slots=True)
class LocalView:
    """Robot ``own_id``'s view at one step.

    Attributes
    ----------
    own_id
        The robot's own identification number.
    own_point
        Its current map-point decision (index into the objective map, -1 none).
    displacements
        ``(k, 2)`` sensed ``x_j - x_i`` to its k sensed neighbours.
    neighbour_ids
        ``(k,)`` IDs announced by those neighbours (-1 where nothing was heard);
        for protocols without communication, the sensor's track labels
        (:mod:`~swarmshaper.engine.tracking`): opaque, per observer, kept
        while the neighbour stays in range.
    neighbour_points
        ``(k,)`` map points announced by them (-1 where unknown).
    """

    own_id: int
    own_point: int
    displacements: np.ndarray
    neighbour_ids: np.ndarray
    neighbour_points: np.ndarray

    @property
    def k(self) -> int:
        return int(self.displacements.shape[0])


class ViewBatch:
    """All robots' local views of one step, stacked by observer.

    Attributes
    ----------
    offsets
        ``(n + 1,)``; robot i's neighbours are rows ``offsets[i]:offsets[i+1]``.
    observer
        ``(E,)`` the robot each row belongs to.
    displacements
        ``(E, 2)`` sensed displacements.
    neighbour_ids, neighbour_points
        ``(E,)`` received IDs and map points (-1 unknown).
    own_points
        ``(n,)`` each robot's own current map point.
    """

    __slots__ = (
        "offsets",
        "observer",
        "displacements",
        "neighbour_ids",
        "neighbour_points",
        "own_points",
    )

    def __init__(
        self,
        offsets: np.ndarray,
        observer: np.ndarray,
        displacements: np.ndarray,
        neighbour_ids: np.ndarray,
        neighbour_points: np.ndarray,
        own_points: np.ndarray,
    ) -> None:
        self.offsets = offsets
        self.observer = observer
        self.displacements = displacements
        self.neighbour_ids = neighbour_ids
        self.neighbour_points = neighbour_points
        self.own_points = own_points

    @property
    def n(self) -> int:
        return int(self.offsets.shape[0] - 1)

    def view(self, i: int) -> LocalView:
        """Robot ``i``'s own view (copies, so a brain cannot alter the batch)."""
        a, b = self.offsets[i], self.offsets[i + 1]
        return LocalView(
            own_id=int(i),
            own_point=int(self.own_points[i]),
            displacements=self.displacements[a:b].copy(),
            neighbour_ids=self.neighbour_ids[a:b].copy(),
            neighbour_points=self.neighbour_points[a:b].copy(),
        )
