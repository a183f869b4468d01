"""Connectivity of the three link types of Section 2.2 and Theorem 2.3.3.

Link types: a) sensing, ``|x' - x''| <= R``; b) map, ``|d(x') - d(x'')| <= r``;
c) both.  Theorem 2.3.3: connectivity is maintained if ``R >= sqrt(S/2) + r``,
S the mapping energy (2.27) of the global optimum.
"""

from __future__ import annotations

import math

import numpy as np

from swarmshaper.engine.sensors.neighbours import pairs_within
from swarmshaper.measures.connectivity import is_connected
from swarmshaper.protocols.reference import best_fit_assignment

__all__ = ["link_connectivity", "mapping_energy", "theorem_2_3_3"]


def link_connectivity(
    positions: np.ndarray, points: np.ndarray, D: np.ndarray, R: float, r: float
) -> dict[str, bool]:
    """Whether the team is connected under each link type a), b), c).

    Parameters
    ----------
    positions
        ``(n, 2)``.
    points
        ``(n,)`` map point of each robot.
    """
    n = positions.shape[0]
    a = pairs_within(positions, R)
    b = pairs_within(D[points], r)
    sa = {tuple(p) for p in a.tolist()}
    c = np.array([p for p in b.tolist() if tuple(p) in sa], dtype=np.intp).reshape(-1, 2)
    return {
        "a_sensing": is_connected(n, a[:, 0], a[:, 1]),
        "b_map": is_connected(n, b[:, 0], b[:, 1]),
        "c_both": is_connected(n, c[:, 0], c[:, 1]),
    }


def mapping_energy(positions: np.ndarray, points: np.ndarray, D: np.ndarray, r: float) -> float:
    """(2.27) ``S = sum |(x' - x'') - (d' - d'')|^2`` over ordered pairs with map distance <= r."""
    pairs = pairs_within(D[points], r)
    if pairs.size == 0:
        return 0.0
    i, j = pairs[:, 0], pairs[:, 1]
    res = (positions[i] - positions[j]) - (D[points[i]] - D[points[j]])
    return float(2.0 * np.einsum("ij,ij->", res, res))


def theorem_2_3_3(
    positions: np.ndarray, D: np.ndarray, R: float, r: float
) -> dict[str, float | bool]:
    """Evaluate the condition ``R >= sqrt(S/2) + r`` at a start configuration.

    S is evaluated at the best-fit assignment (Hungarian with the best
    translation), an upper bound of the optimum of (2.27), so ``holds``
    is a sufficient reading of the theorem.
    """
    fit = best_fit_assignment(positions, D)
    S = mapping_energy(positions, np.asarray(fit.assignment), D, r)
    bound = math.sqrt(S / 2.0) + r
    return {"S": S, "required_R": bound, "R": R, "holds": bool(R >= bound)}
