"""The centralised baseline: the optimal assignment computed with global knowledge.

Not a decentralised protocol: at t0 it is handed every start position and
assigns robots to points by the centralised reference (minimum total
straight-line travel, :mod:`swarmshaper.protocols.reference`); the robots
then never remap and run (2.6) over every sensed neighbour.  It isolates
what the decentralised mapping decisions cost.  Robots that join later get
no assignment (the baseline has no rule for them), so it refuses events.
"""

from __future__ import annotations

import numpy as np

from swarmshaper.engine.localview import ViewBatch
from swarmshaper.protocols.base import PROTOCOLS, MapPointBrain
from swarmshaper.protocols.controllers import displacement_consensus
from swarmshaper.protocols.reference import centralised_reference

__all__ = ["CentralisedProtocol"]


@PROTOCOLS.register("centralised")
class CentralisedProtocol(MapPointBrain):
    """Fixed optimal assignment from the world at t0; (2.6) over all sensed neighbours."""

    name = "centralised"
    omniscient = True
    fixed_team = True
    payload = "map point"

    def assign(self, positions: np.ndarray) -> np.ndarray:
        """``(n,)`` the reference assignment for the ``(n, 2)`` start."""
        return np.asarray(centralised_reference(positions, self.D).assignment, dtype=np.int64)

    def control(self, batch: ViewBatch, memories=None, workspace=None) -> np.ndarray:
        return displacement_consensus(batch, self.D, None)
