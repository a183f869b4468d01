"""Team events: robots joining and leaving between steps (``[[events]]``).

An event is applied at the first step whose time is at or after its ``t``,
before that step's sensing.  A joining robot gets a fresh uid (never one
that was used before) and starts with an empty memory: its brain's
:meth:`~swarmshaper.engine.brain.Brain.arrive` runs on its first view (for
Chapter 2 brains, the Initialisation (2.9)) and its memory is set up on the
next step, once it has heard its neighbours.  A leaving robot is gone from
sensing, the channel and the team; what it held (its map point) is free.
``leave = { fraction = f }`` removes ``round(f * n)`` of the alive robots,
drawn with the run's seed from those that no later event names.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Join", "Leave", "TeamEvent"]


@dataclass(frozen=True)
class Join:
    """Robots that arrive at ``positions`` ``(k, 2)``."""

    t: float
    positions: np.ndarray
    radius: float | None = None
    heading: float | None = None
    role: str = "robot"


@dataclass(frozen=True)
class Leave:
    """Robots that leave: the given uids, or a fraction of the alive ones."""

    t: float
    robots: tuple[int, ...] = ()
    fraction: float | None = None

    def pick(self, alive: np.ndarray, protected: set[int], rng: np.random.Generator) -> np.ndarray:
        """The uids that leave, given the alive uids ``(n,)``."""
        if self.fraction is None:
            return np.asarray(self.robots, dtype=np.int64)
        pool = np.array([u for u in alive.tolist() if u not in protected], dtype=np.int64)
        k = min(int(round(self.fraction * alive.size)), pool.size)
        if k == 0:
            return np.empty(0, dtype=np.int64)
        return np.sort(rng.choice(pool, size=k, replace=False))


TeamEvent = Join | Leave
