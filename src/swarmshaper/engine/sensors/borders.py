"""The arena's walls within range: displacement to the nearest point of each wall.

The arena is the rectangle ``[arena] bounds = [xmin, ymin, xmax, ymax]``.  A
robot within ``range`` of a wall (default: the sensing range) senses the
displacement from itself to the foot of the perpendicular on that wall, so a
robot in a corner senses two walls.  The sensor gives directions and distances
only, never where the robot is.
"""

from __future__ import annotations

import numpy as np

from swarmshaper.engine.localview import OFFSETS, Layout
from swarmshaper.engine.sensors import SENSORS, Sensor
from swarmshaper.options import Positive, StrictModel

__all__ = ["BorderSensor"]


class BorderOptions(StrictModel):
    range: Positive | None = None


@SENSORS.register("borders")
class BorderSensor(Sensor):
    """Fills ``border_offsets`` ``(n + 1,)`` and ``borders`` ``(B_total, 2)``."""

    name = "borders"
    Options = BorderOptions
    provides = {"border_offsets": OFFSETS, "borders": Layout.ragged("border_offsets")}

    def read(self, ctx, rng):
        if ctx.arena is None:
            raise ValueError("the borders sensor needs [arena] bounds")
        x = ctx.positions
        n = x.shape[0]
        rng_ = self.options.range if self.options.range is not None else self.sensing_range
        xmin, ymin, xmax, ymax = ctx.arena
        # signed gaps to the four walls (left, bottom, right, top), as displacements
        disp = np.stack(
            [
                np.stack([xmin - x[:, 0], np.zeros(n)], axis=1),
                np.stack([np.zeros(n), ymin - x[:, 1]], axis=1),
                np.stack([xmax - x[:, 0], np.zeros(n)], axis=1),
                np.stack([np.zeros(n), ymax - x[:, 1]], axis=1),
            ],
            axis=1,
        )  # (n, 4, 2)
        dist = np.abs(disp).sum(axis=2)
        near = dist <= rng_
        obs = np.repeat(np.arange(n), 4)[near.ravel()]
        offsets = np.zeros(n + 1, dtype=np.intp)
        np.cumsum(np.bincount(obs, minlength=n), out=offsets[1:])
        return {"border_offsets": offsets, "borders": disp[near]}
