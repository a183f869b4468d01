"""Leaders sensed at any range (Chapter 5): displacement to every robot whose role is leader."""

from __future__ import annotations

import numpy as np

from swarmshaper.engine.localview import OFFSETS, Layout
from swarmshaper.engine.sensors import SENSORS, Sensor
from swarmshaper.engine.world import role_code
from swarmshaper.options import NonNegative, StrictModel

__all__ = ["LeaderSensor"]


class LeaderOptions(StrictModel):
    noise_std: NonNegative = 0.0


@SENSORS.register("leaders")
class LeaderSensor(Sensor):
    """Fills ``leader_offsets`` ``(n + 1,)`` and ``leaders`` ``(L_total, 2)``: for
    each robot, the displacements to every leader but itself, in uid order."""

    name = "leaders"
    Options = LeaderOptions
    provides = {"leader_offsets": OFFSETS, "leaders": Layout.ragged("leader_offsets")}

    def read(self, ctx, rng):
        x = ctx.positions
        n = x.shape[0]
        lead = np.flatnonzero(ctx.role == role_code("leader"))
        obs = np.repeat(np.arange(n), lead.size)
        tgt = np.tile(lead, n)
        keep = obs != tgt
        obs, tgt = obs[keep], tgt[keep]
        disp = x[tgt] - x[obs]
        if self.options.noise_std > 0:
            disp = disp + rng.normal(0.0, self.options.noise_std, size=disp.shape)
        offsets = np.zeros(n + 1, dtype=np.intp)
        np.cumsum(np.bincount(obs, minlength=n), out=offsets[1:])
        return {"leader_offsets": offsets, "leaders": disp}
