"""The distance each robot travelled, by uid (robots that left keep theirs)."""

from __future__ import annotations

import numpy as np

from swarmshaper.engine.measure import Measure
from swarmshaper.engine.world import World

__all__ = ["PathMeasure"]


class PathMeasure(Measure):
    """Accumulates ``|x(t + dt) - x(t)|`` per robot."""

    name = "paths"

    def __init__(self, world: World) -> None:
        self._len = world.add_column("path_length", 0.0)
        self.left: dict[int, float] = {}

    def moved(self, world: World, old_positions: np.ndarray) -> None:
        d = world.positions - old_positions
        col = world.column("path_length")
        col += np.sqrt(np.einsum("ij,ij->i", d, d))

    def on_remove(self, uids, rows, world) -> None:
        col = world.column("path_length")
        for u, r in zip(uids.tolist(), rows.tolist(), strict=True):
            self.left[int(u)] = float(col[r])

    def lengths(self, world: World) -> np.ndarray:
        """``(n,)`` path lengths of the alive robots."""
        return world.column("path_length").copy()

    def summary(self):
        return {}
