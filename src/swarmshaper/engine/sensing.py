"""Displacement sensing within a range R (2.3).

The sensor gives robot i the displacements ``x_j - x_i`` to every robot within
``R`` (optionally with Gaussian noise), never positions.  Links are returned
in compressed sparse row (CSR) form, grouped by observer, so that one robot's
neighbourhood is a contiguous slice and per-robot work is bounded by its
neighbourhood (Remark 2.3.1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["SensingParams", "Links", "sense"]


@dataclass(frozen=True)
class SensingParams:
    """Parameters of the displacement sensor.

    Attributes
    ----------
    range
        Sensing range R in metres; a robot at distance <= R is sensed.
    noise_std
        Standard deviation (m) of zero-mean Gaussian noise added to each
        component of each sensed displacement, drawn afresh every step and
        independently for the two ends of a link.
    """

    range: float
    noise_std: float = 0.0


@dataclass(frozen=True)
class Links:
    """Directed sensing links of one step, sorted by (observer, target).

    Attributes
    ----------
    observer, target
        ``(E,)`` int arrays: robot ``observer[e]`` senses robot ``target[e]``.
    offsets
        ``(n + 1,)`` CSR row pointer: links of robot i are
        ``offsets[i]:offsets[i + 1]``.
    true_displacement
        ``(E, 2)`` exact ``x_target - x_observer`` (engine use only).
    displacement
        ``(E, 2)`` what the observer's sensor reports (noisy if configured).
    """

    observer: np.ndarray
    target: np.ndarray
    offsets: np.ndarray
    true_displacement: np.ndarray
    displacement: np.ndarray

    @property
    def n_links(self) -> int:
        return int(self.observer.shape[0])

    def degree(self) -> np.ndarray:
        """``(n,)`` number of sensed neighbours of each robot."""
        return np.diff(self.offsets)


def pairs_within(positions: np.ndarray, radius: float) -> np.ndarray:
    """``(P, 2)`` unordered index pairs ``i < j`` with ``|x_i - x_j| <= radius``."""
    if positions.shape[0] < 2:
        return np.empty((0, 2), dtype=np.intp)
    tree = cKDTree(positions)
    return tree.query_pairs(radius, output_type="ndarray")


def sense(
    positions: np.ndarray,
    params: SensingParams,
    rng: np.random.Generator | None = None,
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

    Returns
    -------
    Links
        The directed links, grouped by observer.
    """
    n = positions.shape[0]
    pairs = pairs_within(positions, params.range)
    obs = np.concatenate([pairs[:, 0], pairs[:, 1]])
    tgt = np.concatenate([pairs[:, 1], pairs[:, 0]])
    order = np.lexsort((tgt, obs))
    obs = obs[order]
    tgt = tgt[order]
    offsets = np.zeros(n + 1, dtype=np.intp)
    np.cumsum(np.bincount(obs, minlength=n), out=offsets[1:])
    true_disp = positions[tgt] - positions[obs]
    if params.noise_std > 0.0:
        if rng is None:
            raise ValueError("noisy sensing needs an rng")
        disp = true_disp + rng.normal(0.0, params.noise_std, size=true_disp.shape)
    else:
        disp = true_disp
    return Links(obs, tgt, offsets, true_disp, disp)
