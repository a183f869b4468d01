"""Assignment measures of map-point formations (Chapters 2 and 4).

Per step, from every robot's claim (its map point) and the true positions:

* the degree of d(X), the number of distinct points held (Figure 2.4);
* one-to-one: every alive robot holds a point and no point is held twice;
* the formation error: RMS over robots of ``|x_i - d_i - c|`` with c the
  mean offset (the robots' own claims, up to translation);
* t_m: first time the degree reaches ``min(n, m)``;
* t_s: first time from t_m on with the mean command below the Section 2.4
  threshold;
* t_converged: start of the last stretch with a one-to-one mapping and the
  formation error within tolerance.
"""

from __future__ import annotations

import numpy as np

from swarmshaper.engine.measure import MEASURES, Frame, Measure, MeasureSetup

__all__ = ["AssignmentMeasure", "formation_error"]


def formation_error(positions: np.ndarray, points: np.ndarray, D: np.ndarray) -> float:
    """RMS over robots of ``|x_i - d_i - c|``, c the mean offset (robots' own claims).

    Robots without a point (-1) are ignored; NaN when none has one.
    """
    ok = points >= 0
    if not ok.any():
        return float("nan")
    if ok.all():
        r = positions - np.take(D, points, axis=0)
    else:
        r = positions[ok] - np.take(D, points[ok], axis=0)
    r = r - r.mean(axis=0)
    return float(np.sqrt(np.einsum("ij,ij->", r, r) / r.shape[0]))


class AssignmentMeasure(Measure):
    """Parameters
    ----------
    D
        ``(m, 2)`` objective map.
    tolerance
        Formation-error tolerance (m) for convergence.
    force_threshold
        Mean ``|u_i|`` below which the Section 2.4 stop holds (t_s).
    """

    name = "assignment"
    judges = True

    def __init__(self, D: np.ndarray, tolerance: float, force_threshold: float) -> None:
        self.D = D
        self.tolerance = tolerance
        self.force_threshold = force_threshold
        self.t_m: float | None = None
        self.t_s: float | None = None
        self.t_converged: float | None = None
        self.degree = 0
        self.one_to_one = False
        self.formation_error = float("nan")
        self.mean_control = 0.0

    def observe(self, frame: Frame) -> None:
        claims = frame.claims
        n = claims.shape[0]
        valid = claims[claims >= 0]
        m = self.D.shape[0]
        self.degree = int(np.count_nonzero(np.bincount(valid, minlength=m))) if valid.size else 0
        self.one_to_one = self.degree == n and valid.size == n
        self.formation_error = formation_error(frame.world.positions, claims, self.D)
        u = frame.velocity if frame.velocity is not None else frame.command
        self.mean_control = float(np.sqrt(u[:, 0] ** 2 + u[:, 1] ** 2).mean()) if n else 0.0
        if self.t_m is None and self.degree == min(n, self.D.shape[0]):
            self.t_m = frame.t
        if self.t_m is not None and self.t_s is None and self.mean_control < self.force_threshold:
            self.t_s = frame.t
        if self.converged:
            if self.t_converged is None:
                self.t_converged = frame.t
        else:
            self.t_converged = None

    @property
    def converged(self) -> bool:
        return self.one_to_one and self.formation_error <= self.tolerance

    def series(self):
        return {"degree": self.degree, "formation_error": self.formation_error}

    def summary(self):
        return {"t_m": self.t_m, "t_s": self.t_s, "t_converged": self.t_converged}


@MEASURES.register("assignment")
def _assignment(setup: MeasureSetup) -> AssignmentMeasure:
    """The map objective's judge: the objective's points, the stop tolerances."""
    D = np.asarray(setup.objective.points, dtype=float)
    return AssignmentMeasure(D, setup.stop.tolerance, setup.stop.force_threshold)
