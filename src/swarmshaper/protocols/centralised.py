"""The centralised baseline: the optimal assignment computed with global knowledge.

Not a decentralised protocol: at t0 it is handed every start position and
assigns robots to points by the centralised reference (minimum total
straight-line travel, :mod:`swarmshaper.analysis.reference`); the robots
then never remap and run (2.6) over every sensed neighbour.  It isolates
what the decentralised mapping decisions cost.
"""

from __future__ import annotations

import numpy as np

from swarmshaper.analysis.reference import centralised_reference
from swarmshaper.engine.localview import LocalView, ViewBatch
from swarmshaper.protocols.base import PROTOCOLS, Protocol
from swarmshaper.protocols.controllers import displacement_consensus

__all__ = ["CentralisedProtocol"]


@PROTOCOLS.register("centralised")
class CentralisedProtocol(Protocol):
    """Fixed optimal assignment from the world at t0; (2.6) over all sensed neighbours."""

    name = "centralised"
    centralised = True

    def assign(self, positions: np.ndarray) -> np.ndarray:
        """``(n,)`` the reference assignment for the ``(n, 2)`` start."""
        return np.asarray(centralised_reference(positions, self.D).assignment, dtype=np.int64)

    def initialise(self, view: LocalView) -> int:  # pragma: no cover - never called
        raise RuntimeError("the centralised baseline is assigned by the engine")

    def control(self, batch: ViewBatch, memories: list | None = None) -> np.ndarray:
        return displacement_consensus(batch, self.D, None)
