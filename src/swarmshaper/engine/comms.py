"""The Chapter 2 communication channel: IDs only, limited range, lossy, delayed.

Every step each robot broadcasts its own ID and its map point ``d^{x_i}(x_i)``
(2.5).  A receiver pairs a message with the sensed displacement of its
sender.  Each message reaches a sensed neighbour within the comms range with
probability ``1 - loss``, ``delay`` steps after it was sent.  When a message
is lost the receiver keeps the last value it received from that neighbour
while the neighbour stays sensed; a neighbour it has never heard from is
unknown (``-1``).  The channel is engine state; a robot only ever sees what
it received.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from swarmshaper.engine.sensing import Links

__all__ = ["CommsParams", "Channel"]

UNKNOWN = -1


@dataclass(frozen=True)
class CommsParams:
    """Channel parameters.

    Attributes
    ----------
    range
        Comms range (m); ``None`` means the sensing range.
    loss
        Per-message loss probability in [0, 1).
    delay
        Delivery delay in steps (0 = received in the step it is sent).
    """

    range: float | None = None
    loss: float = 0.0
    delay: int = 0


class Channel:
    """Delivers broadcast map points along sensing links.

    Parameters
    ----------
    params
        Channel parameters.
    sensing_range
        Used when ``params.range`` is ``None``.
    n_robots
        Team size.
    """

    def __init__(self, params: CommsParams, sensing_range: float, n_robots: int) -> None:
        self.params = params
        self.range = sensing_range if params.range is None else params.range
        self.n = n_robots
        self._history: deque[np.ndarray] = deque(maxlen=params.delay + 1)
        self._prev_keys = np.empty(0, dtype=np.int64)
        self._prev_vals = np.empty(0, dtype=np.int64)
        self._delivered: np.ndarray | None = None
        self._simple = params.loss == 0.0 and self.range >= sensing_range

    def broadcast(self, points: np.ndarray) -> None:
        """Record this step's broadcasts ``(n,)`` (map point per robot, -1 for none)."""
        self._history.append(points.copy())

    def _sent(self) -> np.ndarray | None:
        """Broadcasts that arrive now (sent ``delay`` steps ago), or None."""
        if len(self._history) < self.params.delay + 1:
            return None
        return self._history[0]

    def receive(self, links: Links, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """What each observer holds from each sensed neighbour this step.

        Returns
        -------
        ids, points
            ``(E,)`` sender ID and map point per link, ``-1`` where unknown.
        """
        sent = self._sent()
        tgt = links.target
        e = tgt.shape[0]
        if self._simple:
            self._delivered = np.ones(e, dtype=bool)
            if sent is None:
                return np.full(e, UNKNOWN), np.full(e, UNKNOWN)
            return tgt.astype(np.int64), sent[tgt].astype(np.int64)
        in_range = np.einsum("ij,ij->i", links.true_displacement, links.true_displacement) <= (
            self.range**2
        )
        delivered = in_range
        if self.params.loss > 0.0:
            delivered = delivered & (rng.random(e) >= self.params.loss)
        self._delivered = delivered
        keys = links.observer.astype(np.int64) * self.n + tgt
        vals = np.full(e, UNKNOWN, dtype=np.int64)
        # keep what was last heard from a neighbour that is still sensed
        if self._prev_keys.size:
            pos = np.searchsorted(self._prev_keys, keys)
            pos = np.minimum(pos, self._prev_keys.size - 1)
            hit = self._prev_keys[pos] == keys
            vals[hit] = self._prev_vals[pos[hit]]
        if sent is not None:
            vals[delivered] = sent[tgt[delivered]]
        heard = vals != UNKNOWN
        ids = np.where(heard, tgt, UNKNOWN).astype(np.int64)
        self._prev_keys = keys
        self._prev_vals = vals.copy()
        return ids, vals

    def deliver_now(self, links: Links, sender: int, point: int, held: np.ndarray) -> np.ndarray:
        """Deliver a decision made mid-step (sequential schedule, zero delay).

        Updates ``held`` (the ``(E,)`` map points held per link) in place for
        the links on which ``sender`` is heard this step and returns the
        indices of the updated links.
        """
        if self.params.delay != 0 or self._delivered is None:
            return np.empty(0, dtype=np.intp)
        idx = np.flatnonzero((links.target == sender) & self._delivered)
        held[idx] = point
        if not self._simple:
            self._prev_vals[idx] = point
        return idx
