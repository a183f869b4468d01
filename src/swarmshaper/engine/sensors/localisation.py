"""Own pose in the arena frame (an overhead camera or any localisation system).

Chapter 6's path follower works in the frame its path was planned in, and the
thesis's lab gave each robot its pose from a camera above the table.  This is
the only sensor that reports an absolute pose, and only brains that declare it
receive it.
"""

from __future__ import annotations

import numpy as np

from swarmshaper.engine.localview import PER_ROBOT
from swarmshaper.engine.sensors import SENSORS, Sensor
from swarmshaper.options import NonNegative, StrictModel

__all__ = ["Localisation"]


class LocalisationOptions(StrictModel):
    noise_std: NonNegative = 0.0
    heading_noise_std: NonNegative = 0.0


@SENSORS.register("localisation")
class Localisation(Sensor):
    """Fills ``pose`` ``(n, 3)``: ``[x, y, heading]`` (heading 0 without one)."""

    name = "localisation"
    Options = LocalisationOptions
    provides = {"pose": PER_ROBOT}

    def read(self, ctx, rng):
        n = ctx.positions.shape[0]
        pose = np.zeros((n, 3))
        pose[:, :2] = ctx.positions
        if ctx.heading is not None:
            pose[:, 2] = ctx.heading
        o = self.options
        if o.noise_std > 0:
            pose[:, :2] += rng.normal(0.0, o.noise_std, size=(n, 2))
        if o.heading_noise_std > 0:
            pose[:, 2] += rng.normal(0.0, o.heading_noise_std, size=n)
        return {"pose": pose}
