"""``kind = "missed-neighbours"``: the sensor misses a neighbour now and then.

Every step, each directed link (robot i sensing robot j) is dropped with
probability ``probability``, independently of every other link and step,
from the fault's own random stream.  A robot simply does not see that
neighbour this step: no displacement, and (Chapter 2) no message from it,
since messages are paired with sensed neighbours; a tracker (Chapters 3-4)
forgets a track it loses, as it does for a robot that leaves the range.
The two ends of a pair miss each other independently, so i may see j
while j does not see i.  The measures keep the true links.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field

from swarmshaper.engine.faults import FAULTS, Fault
from swarmshaper.engine.sensors.neighbours import Links
from swarmshaper.engine.world import World
from swarmshaper.options import StrictModel

__all__ = ["MissedNeighbours"]


class MissedNeighboursOptions(StrictModel):
    #: probability that a link is missed, per directed link per step
    probability: float = Field(gt=0, lt=1)


@FAULTS.register("missed-neighbours")
class MissedNeighbours(Fault):
    """Drop each directed sensing link with a probability, every step.

    Counts the links it saw and the links it dropped (``summary``).
    """

    name = "missed-neighbours"
    Options = MissedNeighboursOptions
    acts_on_sensing = True

    def reset(self, setup, rng) -> None:
        super().reset(setup, rng)
        self.links_seen = 0
        self.links_missed = 0

    def sensed(self, links: Links, world: World, t: float) -> Links:
        e = links.n_links
        if e == 0:
            return links
        keep = self.rng.random(e) >= self.options.probability
        self.links_seen += e
        self.links_missed += int(e - np.count_nonzero(keep))
        return links.subset(keep)

    def summary(self) -> dict[str, Any]:
        out = super().summary()
        out.update(links_sensed=self.links_seen, links_missed=self.links_missed)
        return out
