"""Displacement sensing within a range R (2.3).

The sensor gives robot i the displacements ``x_j - x_i`` to every robot within
``R`` (optionally with Gaussian noise), never positions.  Links are returned
in compressed sparse row (CSR) form, grouped by observer and sorted by target
uid, so that one robot's neighbourhood is a contiguous slice and per-robot work
is bounded by its neighbourhood (Remark 2.3.1).

Where a noisy reading may lie: a neighbour is sensed when its *true* distance
is at most R; the reading is the true displacement plus zero-mean Gaussian
noise (``noise_std`` per component, drawn afresh every step, independently at
the two ends of a link).  A reading may therefore lie beyond R, by a few
``noise_std``.  Sensor data is never bad input: every brain must accept any
finite reading (tests run every protocol with noise).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["SensingParams", "Links", "sense", "pairs_within"]

_SHIFT = np.int64(32)
_LOW = np.int64((1 << 32) - 1)


@dataclass(frozen=True)
class SensingParams:
    """Parameters of the displacement sensor.

    Attributes
    ----------
    range
        Sensing range R in metres; a robot at true distance <= R is sensed.
    noise_std
        Standard deviation (m) of the Gaussian noise on each component.
    """

    range: float
    noise_std: float = 0.0


class Links:
    """Directed sensing links of one step, sorted by (observer, target).

    Attributes
    ----------
    observer, target
        ``(E,)`` rows: robot ``observer[e]`` senses robot ``target[e]``.
    offsets
        ``(n + 1,)`` CSR row pointer: links of row i are ``offsets[i]:offsets[i + 1]``.
    true_displacement
        ``(E, 2)`` exact ``x_target - x_observer`` (engine and measures only).
    displacement
        ``(E, 2)`` what the observer's sensor reports (noisy if configured).
    row_keys
        ``(E,)`` sorted int64 ``observer << 32 | target``.
    """

    __slots__ = (
        "observer",
        "target",
        "offsets",
        "true_displacement",
        "displacement",
        "row_keys",
        "symmetric",
        "_uid",
        "_uid_keys",
    )

    def __init__(
        self, observer, target, offsets, true_disp, disp, row_keys, uid, symmetric=True
    ) -> None:
        self.observer = observer
        self.target = target
        self.offsets = offsets
        self.true_displacement = true_disp
        self.displacement = disp
        self.row_keys = row_keys
        #: every link has its reverse (False once a fault has dropped some links)
        self.symmetric = symmetric
        self._uid = uid
        self._uid_keys: np.ndarray | None = None

    @property
    def n_links(self) -> int:
        return int(self.observer.shape[0])

    @property
    def n(self) -> int:
        return int(self.offsets.shape[0] - 1)

    def degree(self) -> np.ndarray:
        """``(n,)`` number of sensed neighbours of each robot."""
        return np.diff(self.offsets)

    @property
    def uid_keys(self) -> np.ndarray:
        """``(E,)`` sorted int64 ``uid(observer) << 32 | uid(target)``, the key by
        which the channel and the tracker remember a link across steps."""
        if self._uid_keys is None:
            uid = self._uid
            if uid is None or (uid.size and uid[-1] == uid.size - 1):
                self._uid_keys = self.row_keys  # uids equal rows
            else:
                self._uid_keys = (uid[self.observer] << _SHIFT) | uid[self.target]
        return self._uid_keys

    def reverse(self, rows: np.ndarray) -> np.ndarray:
        """Indices of the links ``target -> observer`` of the given link indices.

        Sensing is symmetric (the range test uses the true distance), so every
        link has its reverse: looking it up is a binary search, not a scan.
        """
        keys = (self.target[rows].astype(np.int64) << _SHIFT) | self.observer[rows]
        return np.searchsorted(self.row_keys, keys)

    def incoming(self, row: int) -> np.ndarray:
        """Indices of the links on which robot ``row`` is seen (``target == row``).

        With symmetric links these are the reverses of the robot's own links
        (a binary search); once a fault has dropped links, a scan.
        """
        if self.symmetric:
            return self.reverse(np.arange(self.offsets[row], self.offsets[row + 1]))
        return np.flatnonzero(self.target == row)

    def subset(self, keep: np.ndarray) -> Links:
        """The links where ``keep`` ``(E,)`` is True, in the same order (not symmetric)."""
        obs = self.observer[keep]
        out = Links(
            obs,
            self.target[keep],
            np.searchsorted(obs, np.arange(self.n + 1)),
            self.true_displacement[keep],
            self.displacement[keep],
            self.row_keys[keep],
            self._uid,
            symmetric=False,
        )
        if self._uid_keys is not None:
            out._uid_keys = self._uid_keys[keep]
        return out


def pairs_within(positions: np.ndarray, radius: float) -> np.ndarray:
    """``(P, 2)`` unordered index pairs ``i < j`` with ``|x_i - x_j| <= radius``."""
    if positions.shape[0] < 2:
        return np.empty((0, 2), dtype=np.intp)
    return cKDTree(positions).query_pairs(radius, output_type="ndarray")


def sense(
    positions: np.ndarray,
    params: SensingParams,
    rng: np.random.Generator | None = None,
    uid: np.ndarray | None = None,
) -> Links:
    """Sense every robot's neighbourhood.

    Parameters
    ----------
    positions
        ``(n, 2)`` true positions (the world's state; never given to a brain).
    params
        Sensor range and noise.
    rng
        Generator for the noise; required when ``params.noise_std > 0``.
    uid
        ``(n,)`` ascending robot ids of the rows (default: the rows).

    Returns
    -------
    Links
    """
    n = positions.shape[0]
    pairs = pairs_within(positions, params.range).astype(np.int64, copy=False)
    i, j = pairs[:, 0], pairs[:, 1]
    keys = np.concatenate([(i << _SHIFT) | j, (j << _SHIFT) | i])
    keys.sort()  # (observer, target) order; a plain sort of int64 keys is the fast path
    obs = keys >> _SHIFT
    tgt = keys & _LOW
    offsets = np.searchsorted(obs, np.arange(n + 1))
    # np.take is several times faster than fancy indexing for row gathers
    true_disp = np.take(positions, tgt, axis=0) - np.take(positions, obs, axis=0)
    if params.noise_std > 0.0:
        if rng is None:
            raise ValueError("noisy sensing needs an rng")
        disp = true_disp + rng.normal(0.0, params.noise_std, size=true_disp.shape)
    else:
        disp = true_disp
    return Links(obs, tgt, offsets, true_disp, disp, keys, uid)
