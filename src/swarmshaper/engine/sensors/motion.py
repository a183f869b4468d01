"""Relative motion of the tracked neighbours: how each displacement changed.

For every sensing link the sensor reports ``d_ij(t) - d_ij(t - 1)``, the
change of the sensed displacement since the previous sample, or NaN on the
first sample of a link (a neighbour that just came into range).  That is what
a tracking sensor sees anyway: it follows a blob from one frame to the next.
It gives no positions and no velocities in the arena frame; a robot that
wants its neighbour's own motion adds its own last step, which it knows.
Links are remembered by the robots' uids, so joins and leaves change no other
link's reading.  With sensor noise the reading carries the noise of both
samples.
"""

from __future__ import annotations

import numpy as np

from swarmshaper.engine.keys import find_sorted
from swarmshaper.engine.localview import PER_LINK
from swarmshaper.engine.sensors import SENSORS, Sensor

__all__ = ["MotionSensor"]


@SENSORS.register("motion")
class MotionSensor(Sensor):
    """Fills ``motion`` ``(E, 2)``, aligned with the sensing links."""

    name = "motion"
    provides = {"motion": PER_LINK}

    def __init__(self, options=None, sensing_range: float = np.inf) -> None:
        super().__init__(options, sensing_range)
        self.reset()

    def reset(self) -> None:
        self._keys = np.empty(0, dtype=np.int64)
        self._disp = np.empty((0, 2))

    def read(self, ctx, rng):
        links = ctx.links
        if links is None:
            raise ValueError("the motion sensor reads the sensing links")
        keys = links.uid_keys
        out = np.full((keys.size, 2), np.nan)
        hit, pos = find_sorted(self._keys, keys)
        out[hit] = links.displacement[hit] - self._disp[pos[hit]]
        self._keys = keys
        self._disp = links.displacement.copy()
        return {"motion": out}
