"""Neighbour tracking for robots that cannot communicate (Chapters 3-4).

A robot "can identify and track other robots within the range but cannot
differentiate them, and once some robots move out of the range, they are
immediately forgotten" (Section 4.2).  The tracker gives every sensed link
an opaque label that persists while the neighbour stays in range; a robot
that leaves and comes back gets a new label.  Labels are drawn from one
counter, so the same robot carries different labels for different
observers and a label says nothing about who the neighbour is.
"""

from __future__ import annotations

import numpy as np

from swarmshaper.engine.sensing import Links

__all__ = ["Tracker"]


class Tracker:
    """Assigns persistent, opaque track labels to sensing links.

    Parameters
    ----------
    n_robots
        Team size.
    """

    def __init__(self, n_robots: int) -> None:
        self.n = n_robots
        self._keys = np.empty(0, dtype=np.int64)
        self._labels = np.empty(0, dtype=np.int64)
        self._next = 0

    def labels(self, links: Links) -> np.ndarray:
        """``(E,)`` the label of each link (same link as last step: same label)."""
        keys = links.observer.astype(np.int64) * self.n + links.target
        out = np.full(keys.size, -1, dtype=np.int64)
        if self._keys.size:
            pos = np.minimum(np.searchsorted(self._keys, keys), self._keys.size - 1)
            hit = self._keys[pos] == keys
            out[hit] = self._labels[pos[hit]]
        new = out < 0
        k = int(new.sum())
        out[new] = np.arange(self._next, self._next + k)
        self._next += k
        self._keys = keys
        self._labels = out.copy()
        return out
