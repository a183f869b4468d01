"""Team events: robots joining and leaving between steps (``[[events]]``).

An event is applied at the first step whose time is at or after its ``t``,
before that step's sensing.  A joining robot gets a fresh uid (never one
that was used before) and starts with an empty memory: its brain's
:meth:`~swarmshaper.engine.brain.Brain.arrive` runs on its first view (for
Chapter 2 brains, the Initialisation (2.9)) and its memory is set up on the
next step, once it has heard its neighbours.  A leaving robot is gone from
sensing, the channel and the team; what it held (its map point) is free.
``join = { count = k, near = d }`` places ``k`` robots where the team is at
the time of the event (the experimenter's hand, not a robot's decision): each
at a random point at most ``d`` m from a random alive robot and at least
``gap`` m (default ``d / 2``) from every robot, drawn with the run's seed.
``leave = { fraction = f }`` removes ``round(f * n)`` of the alive robots,
drawn with the run's seed from those that no later event names.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Join", "Leave", "TeamEvent"]


@dataclass(frozen=True)
class Join:
    """Robots that arrive at ``positions`` ``(k, 2)``, or ``count`` robots near the team."""

    t: float
    positions: np.ndarray | None
    radius: float | None = None
    heading: float | None = None
    role: str = "robot"
    count: int = 0
    near: float = 0.0
    gap: float = 0.0

    @property
    def size(self) -> int:
        """How many robots join."""
        return self.count if self.positions is None else int(self.positions.shape[0])

    def place(self, team: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """``(count, 2)`` positions near ``team`` ``(n, 2)``; see the module docstring.

        Each robot tries up to 1000 random draws; one that finds no free spot
        (a team packed tighter than ``gap``) takes the farthest-from-everyone
        draw it saw.
        """
        if self.positions is not None:
            return self.positions
        placed = np.asarray(team, dtype=float).reshape(-1, 2)
        if placed.shape[0] == 0:
            raise ValueError("no robot left to join near")
        out = []
        for _ in range(self.count):
            best, best_d = None, -1.0
            for _try in range(1000):
                anchor = placed[rng.integers(placed.shape[0])]
                ang = rng.uniform(0.0, 2.0 * np.pi)
                rad = self.near * np.sqrt(rng.uniform((self.gap / self.near) ** 2, 1.0))
                p = anchor + rad * np.array([np.cos(ang), np.sin(ang)])
                d = float(np.sqrt(((placed - p) ** 2).sum(axis=1)).min())
                if d > best_d:
                    best, best_d = p, d
                if d >= self.gap:
                    break
            assert best is not None
            out.append(best)
            placed = np.vstack([placed, best])
        return np.array(out)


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
