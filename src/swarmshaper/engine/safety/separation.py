"""Keep robot bodies apart: a repulsive velocity from neighbours closer than a distance.

For every sensed neighbour closer than ``distance`` (centre to centre, m;
default twice the body radius plus ``margin``), the stage removes the part of
the robot's command that approaches the neighbour and adds a push away from it
proportional to the overlap (``gain`` per second: a pair at half the distance
separates at ``gain * distance / 2`` m/s each).  Two robots on the same spot
have no direction between them; each then pushes along a random direction
drawn from the run's stream, which separates them.  The stage sees only the
robot's own sensed displacements.  It is what keeps teams whose protocol
contracts them (the Chapter 4 gathering, coincident starts) from collapsing to
a point.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from swarmshaper.engine.safety import SAFETY, SafetyStage
from swarmshaper.options import NonNegative, Positive, StrictModel

__all__ = ["Separation"]


class SeparationOptions(StrictModel):
    distance: Positive | None = None
    margin: NonNegative = 0.0
    gain: Positive = Field(5.0, le=1e6)


@SAFETY.register("separation")
class Separation(SafetyStage):
    """Options: ``distance`` (m), ``margin`` (m), ``gain`` (1/s)."""

    name = "separation"
    Options = SeparationOptions

    @property
    def distance(self) -> float:
        o = self.options
        if o.distance is not None:
            return float(o.distance)
        return 2.0 * self.context.radius + float(o.margin)

    def apply(self, batch, command, rng):
        n = batch.n
        changed = np.zeros(n, dtype=bool)
        dmin = self.distance
        if dmin <= 0.0 or batch.displacements.shape[0] == 0:
            return command, changed
        disp = batch.displacements
        dist = np.sqrt(np.einsum("ij,ij->i", disp, disp))
        close = np.flatnonzero(dist < dmin)
        if close.size == 0:
            return command, changed
        obs = batch.observer[close]
        d = disp[close]
        r = dist[close]
        unit = np.empty_like(d)
        far = r > 1e-12
        unit[far] = d[far] / r[far, None]
        k = int((~far).sum())
        if k:
            ang = rng.uniform(0.0, 2.0 * np.pi, k)
            unit[~far] = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        out = command.copy()
        # drop the approaching component, once per close neighbour
        approach = np.einsum("ij,ij->i", out[obs], unit)
        cut = np.maximum(approach, 0.0)[:, None] * unit
        push = (self.options.gain * (dmin - r))[:, None] * unit
        delta = -(cut + push)
        np.add.at(out, obs, delta)
        changed[obs] = True
        return out, changed
