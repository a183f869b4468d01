"""Whether the sensing graph (link type a of Section 2.2) is connected."""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from swarmshaper.engine.measure import Frame, Measure

__all__ = ["ConnectivityMeasure", "is_connected"]


def is_connected(n: int, observer: np.ndarray, target: np.ndarray) -> bool:
    """Whether the graph with the given directed links is (weakly) connected."""
    if n <= 1:
        return True
    if observer.size < n - 1:
        return False
    g = csr_matrix((np.ones(observer.size, dtype=np.int8), (observer, target)), shape=(n, n))
    k, _ = connected_components(g, directed=True, connection="weak")
    return bool(k == 1)


class ConnectivityMeasure(Measure):
    """Per step: connected or not; over the run: connected throughout."""

    name = "connectivity"

    def __init__(self) -> None:
        self.connected = True
        self.throughout = True

    def observe(self, frame: Frame) -> None:
        links = frame.links
        n = links.n
        if n <= 1:
            ok = True
        elif links.n_links < 2 * (n - 1):  # symmetric links: a tree needs 2 (n - 1)
            ok = False
        else:
            # the links are already CSR by observer: no conversion needed
            g = csr_matrix(
                (np.ones(links.n_links, dtype=np.int8), links.target, links.offsets), shape=(n, n)
            )
            ok = connected_components(g, directed=False, return_labels=False) == 1
        self.connected = bool(ok)
        self.throughout &= self.connected

    def series(self):
        return {"connected": self.connected}

    def summary(self):
        return {"connected_throughout": bool(self.throughout)}
