"""Pieces shared by the Chapter 2 protocols: the robot's memory and (2.9)/(2.6) glue."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from swarmshaper.engine.localview import LocalView, ViewBatch
from swarmshaper.protocols.base import Ch2Options, MapPointBrain, conflict_flags
from swarmshaper.protocols.ch2_initialisation import MapIndex, initial_mapping
from swarmshaper.protocols.controllers import displacement_consensus

__all__ = ["Ch2Memory", "Ch2Protocol", "c_norm"]


@dataclass
class Ch2Memory:
    """A robot's memory set M_{x_i}(t_l) of Definition 2.3.1 (map-point indices).

    Attributes
    ----------
    points
        The remembered map points.
    exhausted
        How often the memory left this robot no admissible point.
    """

    points: set[int] = field(default_factory=set)
    exhausted: int = 0


def c_norm(residual: np.ndarray, same_point: np.ndarray, alpha: float) -> np.ndarray:
    """The ``|.|_c`` norm of (2.13): the plain norm, or alpha for two robots on one point.

    Parameters
    ----------
    residual
        ``(..., 2)`` displacement mismatches.
    same_point
        ``(...)`` bool, True where the two robots hold the same map point.
    """
    return np.where(same_point, alpha, np.linalg.norm(residual, axis=-1))


class Ch2Protocol(MapPointBrain):
    """Initialisation (2.9), memory at t0, conflict checking (2.10), controller (2.6).

    Robots broadcast their map point (2.5): the payload is the claim.
    """

    Options = Ch2Options
    payload = "map point"
    #: (2.6) over the control neighbourhood (r) or, for the plus variants, every
    #: sensed neighbour (None)
    all_neighbours: bool = False

    def __init__(self, context, options=None) -> None:
        super().__init__(context, options)
        self._tree = cKDTree(self.D)
        # D_{d'} of (2.9) per neighbourhood size: map knowledge every robot has
        self._index = MapIndex(self.D, self.context.sensing_range, self._tree)

    def arrive(self, view: LocalView) -> int:
        """Initialisation (2.9) from the robot's own sensed displacements."""
        own, _, _ = initial_mapping(
            view.displacements, self.D, self.context.sensing_range, self._tree, self._index
        )
        return own

    def init_memory(self, view: LocalView) -> Ch2Memory:
        """Definition 2.3.1: M(t0) holds the map points of the neighbourhood G_{x_i}(R).

        Read as the points the robot holds and hears at t0 (after the first
        broadcasts), i.e. d(G_{x_i}(R)) of (2.5).
        """
        pts = view.messages
        held = {int(p) for p in pts[pts >= 0]}
        held.add(view.own_claim)
        return Ch2Memory(points=held)

    def triggered(self, batch: ViewBatch, rng: np.random.Generator) -> np.ndarray:
        return conflict_flags(batch)

    def control(self, batch: ViewBatch, memories=None, workspace=None) -> np.ndarray:
        """(2.6) over the control neighbourhood (every sensed neighbour for ``-plus``)."""
        r = None if self.all_neighbours else self.context.control_range
        return displacement_consensus(batch, self.D, r)

    def _fallback(self, memory: Ch2Memory, held_now: set[int], compute) -> tuple[list[int], bool]:
        """Apply the memory-exhausted policy; ``compute()`` lists admissible points."""
        cand = compute()
        if cand:
            return cand, False
        memory.exhausted += 1
        if self.options.on_memory_exhausted == "stay":
            return [], True
        memory.points = set(held_now)
        cand = compute()
        if not cand:
            cand = [d for d in range(self.D.shape[0]) if d not in held_now]
        return cand, True
