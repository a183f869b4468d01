"""``kind = "failed-motors"``: some robots' motors fail for good at a random time.

When the run starts, ``max(1, round(fraction * n))`` of the ``n`` robots
alive at t0 are drawn from the fault's own random stream, each with a
failure time drawn uniformly in ``[after, before]`` (``before`` defaults to
``[stop] t_max``).  From the first step that starts at or after its failure
time the robot does not move: the plant's motion of it is undone and it is
left at rest (wheel speeds zero on wheeled robots, which it feels).  It is
still sensed by the others, and its brain still runs, claims and
broadcasts: only the plant ignores its commands.  Robots that join later
never fail.  This is unlike the two-wheeled model's ``motor_failure``
option, a wheel that misses single periods at random.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field

from swarmshaper.engine.faults import FAULTS, Fault, FaultSetup
from swarmshaper.engine.world import World
from swarmshaper.errors import InputError
from swarmshaper.options import NonNegative, StrictModel

__all__ = ["FailedMotors"]


class FailedMotorsOptions(StrictModel):
    #: fraction of the starting team whose motors fail (at least one robot)
    fraction: float = Field(gt=0, le=1)
    #: earliest failure time (s)
    after: NonNegative = 0.0
    #: latest failure time (s); None: the run's t_max
    before: NonNegative | None = None


@FAULTS.register("failed-motors")
class FailedMotors(Fault):
    """Robots that stop moving at drawn times but stay in the team.

    ``summary`` gives the failed robots' uids and failure times.
    """

    name = "failed-motors"
    Options = FailedMotorsOptions
    acts_on_plant = True

    @classmethod
    def check_setup(cls, options: StrictModel, t_max: float) -> None:
        o = options
        before = t_max if o.before is None else o.before
        if o.before is not None and o.before > t_max:
            raise InputError("before", f"{o.before:g} s is after stop.t_max = {t_max:g} s")
        if o.after > before:
            raise InputError("after", f"{o.after:g} s is after before = {before:g} s")

    def reset(self, setup: FaultSetup, rng: np.random.Generator) -> None:
        super().reset(setup, rng)
        o = self.options
        uid = setup.world.uid
        k = min(uid.size, max(1, int(round(o.fraction * uid.size)))) if uid.size else 0
        before = setup.t_max if o.before is None else float(o.before)
        picked = rng.choice(uid, size=k, replace=False) if k else np.empty(0, np.int64)
        times = rng.uniform(float(o.after), before, size=k)
        order = np.argsort(picked)
        #: the failing robots' uids (ascending) and their failure times (s)
        self.uids = np.asarray(picked, dtype=np.int64)[order]
        self.times = times[order]
        self._dynamics = setup.dynamics

    def failed(self, t: float) -> np.ndarray:
        """The uids whose motors have failed by time ``t`` (s)."""
        return self.uids[self.times <= t + 1e-12]

    def moved(self, world: World, before: np.ndarray, t: float) -> None:
        gone = self.failed(t)
        if gone.size == 0:
            return
        gone = gone[world.alive(gone)]
        if gone.size == 0:
            return
        rows = world.rows_of(gone)
        world.state[rows] = self._dynamics.at_rest(before[rows])

    def summary(self) -> dict[str, Any]:
        out = super().summary()
        out.update(
            robots=self.uids.tolist(), failure_times=[round(float(x), 6) for x in self.times]
        )
        return out
