"""The omniscient observer: per-step facts about a run that no robot knows.

The monitor sees the world (true positions, every decision) in order to
measure the run and to evaluate stop rules.  It never steers a robot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from swarmshaper.engine.sensing import Links

__all__ = ["Monitor", "StepFacts", "formation_error", "is_connected"]


def formation_error(positions: np.ndarray, points: np.ndarray, D: np.ndarray) -> float:
    """RMS over robots of ``|x_i - d_i - c|``, c the mean offset (robots' own claims).

    Robots without a point (-1) are ignored.
    """
    ok = points >= 0
    if not ok.any():
        return float("nan")
    r = positions[ok] - D[points[ok]]
    r = r - r.mean(axis=0)
    return float(np.sqrt(np.einsum("ij,ij->", r, r) / r.shape[0]))


def is_connected(n: int, observer: np.ndarray, target: np.ndarray) -> bool:
    """Whether the graph with the given directed links is (weakly) connected."""
    if n <= 1:
        return True
    if observer.size < n - 1:
        return False
    g = csr_matrix((np.ones(observer.size, dtype=np.int8), (observer, target)), shape=(n, n))
    k, _ = connected_components(g, directed=True, connection="weak")
    return bool(k == 1)


@dataclass
class StepFacts:
    """What the monitor measured at one step."""

    t: float
    degree: int
    one_to_one: bool
    formation_error: float
    mean_control: float
    max_control: float
    connected: bool


class Monitor:
    """Tracks a run's global measures step by step.

    Parameters
    ----------
    D
        ``(m, 2)`` objective map.
    n
        Team size.
    tolerance
        Formation-error tolerance (m) for convergence.
    force_threshold
        Mean ``|u_i|`` below which the thesis's Section 2.4 stop holds (t_s).
    """

    def __init__(self, D: np.ndarray, n: int, tolerance: float, force_threshold: float) -> None:
        self.D = D
        self.n = n
        self.tolerance = tolerance
        self.force_threshold = force_threshold
        self.t_m: float | None = None
        self.t_s: float | None = None
        self.t_converged: float | None = None
        self.path_length = np.zeros(n)
        self.min_pair_distance = np.inf
        self.connected_throughout = True
        self.last: StepFacts | None = None

    def observe(
        self, t: float, positions: np.ndarray, points: np.ndarray, u: np.ndarray, links: Links
    ) -> StepFacts:
        n = self.n
        valid = points[points >= 0]
        degree = int(np.unique(valid).size)
        one_to_one = degree == n and valid.size == n
        err = formation_error(positions, points, self.D)
        speed = np.sqrt(np.einsum("ij,ij->i", u, u))
        mean_u = float(speed.mean()) if n else 0.0
        max_u = float(speed.max()) if n else 0.0
        connected = is_connected(n, links.observer, links.target)
        self.connected_throughout &= connected
        if links.n_links:
            td = links.true_displacement
            dmin = float(np.sqrt(np.einsum("ij,ij->i", td, td).min()))
        else:
            dmin = float(cKDTree(positions).query(positions, k=2)[0][:, 1].min()) if n > 1 else 0.0
        self.min_pair_distance = min(self.min_pair_distance, dmin)
        if self.t_m is None and degree == min(n, self.D.shape[0]):
            self.t_m = t
        if self.t_m is not None and self.t_s is None and mean_u < self.force_threshold:
            self.t_s = t
        converged = one_to_one and err <= self.tolerance
        if converged and self.t_converged is None:
            self.t_converged = t
        if not converged:
            self.t_converged = None
        self.last = StepFacts(t, degree, one_to_one, err, mean_u, max_u, connected)
        return self.last

    def moved(self, old: np.ndarray, new: np.ndarray) -> None:
        d = new - old
        self.path_length += np.sqrt(np.einsum("ij,ij->i", d, d))

    @property
    def converged(self) -> bool:
        return (
            self.last is not None
            and self.last.one_to_one
            and (self.last.formation_error <= self.tolerance)
        )
