"""Measures of a run, one module per concern.

``assignment``
    formation error, one-to-one, the degree of d(X), t_m, t_s and the time to
    convergence (Chapters 2 and 4).
``control``
    mean and max command size.
``control_edges``
    the norm sum of the control-edge errors brains report (Chapters 3-4).
``connectivity``
    whether the sensing graph stayed connected.
``bodies``
    minimum separation between robots (centres and bodies) and collisions.
``lattice``
    convergence to a scalable formation (Chapter 3): edges in Upsilon,
    defects, the best-fitting lattice.
``recovery``
    whether, and how fast, the team re-converged after each join or leave.
``leader_follower``
    cornering errors, collisions, border violations and tracking (Chapter 5).
``region``
    a region's coverage, entering rate and distance variance, MSE's M1-M3
    (docs/regions.md).

Each registers a factory under its name in
:data:`swarmshaper.engine.measure.MEASURES`; a run's builder picks them by
name (the standard set, then its objective's).  The distance each robot
travelled is the engine's own bookkeeping (the world's ``path_length``).
Measures are omniscient and never steer a run; stop rules read them.
"""

from swarmshaper.measures.assignment import AssignmentMeasure
from swarmshaper.measures.bodies import BodiesMeasure
from swarmshaper.measures.connectivity import ConnectivityMeasure, is_connected
from swarmshaper.measures.control import ControlEdgeMeasure, ControlMeasure
from swarmshaper.measures.lattice import LatticeMeasure, RecoveryMeasure
from swarmshaper.measures.leader_follower import LeaderFollowerMeasure
from swarmshaper.measures.region import RegionMeasure
from swarmshaper.measures.region_team import TeamRegionMeasure  # noqa: F401

__all__ = [
    "AssignmentMeasure",
    "BodiesMeasure",
    "ConnectivityMeasure",
    "ControlEdgeMeasure",
    "ControlMeasure",
    "LatticeMeasure",
    "LeaderFollowerMeasure",
    "RecoveryMeasure",
    "RegionMeasure",
    "is_connected",
]
