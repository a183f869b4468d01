"""Measures of scalable (lattice) formations (Chapter 3).

There is no fixed N-point target: a team has *converged* when every pair of
robots within sensing range sits at a displacement of Upsilon (3.5) within
``tolerance``, no two robots share a lattice site (a displacement near 0), and
the team is connected.  Per step, from the true displacements of the sensing
links:

* ``formation_error``: the RMS over links of the distance from the link's
  displacement to the nearest lattice vector (the RMS edge error);
* ``lattice_defects``: robots with a sensed neighbour whose displacement is in
  no Upsilon pattern (farther than ``tolerance`` from every vector of Upsilon,
  or near 0: a shared site).

At the end, ``shape_error`` is the RMS distance from each robot to the nearest
site of the best-fitting translate of the lattice
(:func:`~swarmshaper.formations.scalable.fit_lattice`): fitted omnisciently by
the measure, never by a robot.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from swarmshaper.engine.measure import MEASURES, Frame, Measure, MeasureSetup

__all__ = ["LatticeMeasure", "RecoveryMeasure", "link_lattice_errors"]


def link_lattice_errors(
    disp: np.ndarray, basis: np.ndarray, R: float
) -> tuple[np.ndarray, np.ndarray]:
    """Distance of each displacement to its nearest lattice vector, and whether that
    vector is in Upsilon (nonzero and within R).

    Rounding the lattice coordinates finds the nearest vector whenever it is
    closer than half the lattice's smallest height, which covers every
    tolerance that can tell one site from another.

    Parameters
    ----------
    disp
        ``(E, 2)`` displacements.
    basis
        ``(2, 2)`` reduced generators (rows).
    R
        Sensing range (m).

    Returns
    -------
    err, in_upsilon
        ``(E,)`` distances (m) and bools.
    """
    coords = np.rint(disp @ np.linalg.inv(basis))
    vec = coords @ basis
    err = np.hypot(*(disp - vec).T)
    length = np.hypot(*vec.T)
    in_up = (np.abs(coords).sum(axis=1) > 0) & (length <= R * (1.0 + 1e-9))
    return err, in_up


class LatticeMeasure(Measure):
    """Convergence to a scalable formation.

    Parameters
    ----------
    formation
        The :class:`~swarmshaper.formations.scalable.ScalableFormation`.
    tolerance
        Largest edge error (m) of a converged link.
    connectivity
        The run's connectivity measure (read after it observed the step).
    """

    name = "lattice"
    judges = True

    def __init__(self, formation: Any, tolerance: float, connectivity: Measure) -> None:
        self.formation = formation
        self.basis = np.asarray(formation.generators, dtype=float)
        self.R = float(formation.R)
        self.tolerance = float(tolerance)
        self.connectivity = connectivity
        self.formation_error = float("nan")
        self.lattice_defects = 0
        self.converged = False
        self.t_converged: float | None = None
        self._positions: np.ndarray | None = None

    def observe(self, frame: Frame) -> None:
        links = frame.links
        n = frame.world.n
        self._positions = frame.world.positions
        half = links.observer < links.target  # each pair once
        disp = links.true_displacement[half]
        if disp.shape[0] == 0:
            self.formation_error = float("nan") if n > 1 else 0.0
            self.lattice_defects = 0
            self.converged = n == 1
        else:
            err, in_up = link_lattice_errors(disp, self.basis, self.R)
            self.formation_error = float(np.sqrt(np.mean(err**2)))
            bad = (err > self.tolerance) | ~in_up
            if bad.any():
                ends = np.concatenate([links.observer[half][bad], links.target[half][bad]])
                self.lattice_defects = int(np.unique(ends).size)
            else:
                self.lattice_defects = 0
            self.converged = self.lattice_defects == 0 and bool(self.connectivity.connected)
        if self.converged:
            if self.t_converged is None:
                self.t_converged = frame.t
        else:
            self.t_converged = None

    def series(self) -> dict[str, float]:
        return {"formation_error": self.formation_error, "lattice_defects": self.lattice_defects}

    def fit(self) -> tuple[np.ndarray, float, np.ndarray] | None:
        """The best-fitting lattice translate of the last positions (omniscient)."""
        if self._positions is None or self._positions.shape[0] == 0:
            return None
        from swarmshaper.formations.scalable import fit_lattice

        return fit_lattice(self._positions, self.formation)

    def summary(self) -> dict[str, Any]:
        return {
            "t_converged": self.t_converged,
            "lattice_defects": self.lattice_defects,
            "lattice_converged": self.converged,
        }


class RecoveryMeasure(Measure):
    """Whether the team re-converged after each team event, and how long it took.

    Parameters
    ----------
    objective
        The measure whose ``converged`` says the formation is reached (the
        assignment or the lattice measure); observed before this one.
    """

    name = "recovery"

    def __init__(self, objective: Measure) -> None:
        self.objective = objective
        self._version: int | None = None
        self.events: list[dict[str, Any]] = []

    def observe(self, frame: Frame) -> None:
        v = frame.world.version
        if self._version is not None and v != self._version:
            self.events.append({"t": frame.t, "reconverged": False, "after_s": None})
        self._version = v
        if self.events and not self.events[-1]["reconverged"] and self.objective.converged:
            ev = self.events[-1]
            ev["reconverged"] = True
            ev["after_s"] = round(frame.t - ev["t"], 10)

    def summary(self) -> dict[str, Any]:
        return {"recoveries": [dict(e) for e in self.events]}


@MEASURES.register("lattice")
def _lattice(setup: MeasureSetup) -> LatticeMeasure:
    """The lattice objective's judge; reads the ``connectivity`` measure built before it."""
    return LatticeMeasure(
        setup.objective.lattice, setup.stop.tolerance, setup.before["connectivity"]
    )


@MEASURES.register("recovery")
def _recovery(setup: MeasureSetup) -> RecoveryMeasure:
    """Re-convergence after team events, as the judge built before it says."""
    judge = next(m for m in setup.before.values() if m.judges)
    return RecoveryMeasure(judge)
