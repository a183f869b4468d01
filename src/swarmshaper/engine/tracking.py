"""Neighbour tracking for robots that cannot communicate (Chapters 3-4).

A robot "can identify and track other robots within the range but cannot
differentiate them, and once some robots move out of the range, they are
immediately forgotten" (Section 4.2).  The tracker gives every sensed link
an opaque label that persists while the neighbour stays in range; a robot
that leaves and comes back gets a new label.  Labels are drawn from one
counter, so the same robot carries different labels for different
observers and a label says nothing about who the neighbour is.  Links are
remembered by the robots' uids, so joins and leaves change no other label.
"""

from __future__ import annotations

import numpy as np

from swarmshaper.engine.keys import find_sorted
from swarmshaper.engine.sensors.neighbours import Links

__all__ = ["Tracker"]


class Tracker:
    """Assigns persistent, opaque track labels to sensing links."""

    def __init__(self) -> None:
        self._keys = np.empty(0, dtype=np.int64)
        self._labels = np.empty(0, dtype=np.int64)
        self._next = 0

    def labels(self, links: Links) -> np.ndarray:
        """``(E,)`` the label of each link (same link as last step: same label)."""
        keys = links.uid_keys
        out = np.full(keys.size, -1, dtype=np.int64)
        hit, pos = find_sorted(self._keys, keys)
        out[hit] = self._labels[pos[hit]]
        new = out < 0
        k = int(new.sum())
        out[new] = np.arange(self._next, self._next + k)
        self._next += k
        self._keys = keys
        self._labels = out.copy()
        return out
