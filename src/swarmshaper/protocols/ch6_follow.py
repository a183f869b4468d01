"""Section 6.5 as a protocol: robots that follow a given path with the wheel law (6.2).

``ch6-path-follower`` runs :class:`~swarmshaper.planning.follower.PathFollower`
from a scenario file: the path is a polyline of waypoints in the arena frame
(``[protocol_options] waypoints``), every robot of the team follows it (each
from where it starts), and the ``goal-reached`` stop ends the run when every
robot is within ``goal_tolerance`` of the last waypoint.  The robots need the
two-wheeled model (the brain commands wheel speeds) and their own pose (the
``localisation`` sensor, added automatically).  ``swarmshaper plan`` with a
``[follow]`` table runs the same brain on a planned path.
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from swarmshaper.engine.brain import BrainContext
from swarmshaper.engine.measure import Measure
from swarmshaper.options import Finite, NonNegative, Positive, StrictModel
from swarmshaper.planning.follow import FollowParams
from swarmshaper.planning.follower import GoalMeasure, PathFollower, PolylinePath
from swarmshaper.protocols.base import PROTOCOLS

__all__ = ["FollowOptions", "PathFollowerProtocol"]

Point = Annotated[list[Finite], Field(min_length=2, max_length=2)]


class FollowOptions(StrictModel):
    """The path and the gains of (6.2) (defaults: the thesis's, Section 6.5)."""

    waypoints: list[Point] = Field(min_length=2, max_length=100_000)
    spacing: Positive = 0.05
    omega_0: NonNegative = 0.1
    v_up: Positive = 20.0
    sigma_l_1: NonNegative = 0.5
    sigma_r_1: NonNegative = 0.5
    sigma_l_2: NonNegative = 1.0
    sigma_r_2: NonNegative = 1.0
    sigma_reading: Literal["prose", "printed"] = "prose"
    brake: bool = True
    lookahead: Positive = 1.0
    goal_tolerance: Positive = 0.5


def _sample(waypoints: np.ndarray, spacing: float) -> np.ndarray:
    """The polyline through the waypoints, sampled every ``spacing`` metres or less."""
    out = [waypoints[:1]]
    for a, b in zip(waypoints[:-1], waypoints[1:], strict=True):
        k = max(1, int(np.ceil(np.hypot(*(b - a)) / spacing)))
        t = np.arange(1, k + 1)[:, None] / k
        out.append(a + t * (b - a))
    return np.vstack(out)


@PROTOCOLS.register("ch6-path-follower")
class PathFollowerProtocol(PathFollower):
    """(6.2) along ``waypoints``; one path for the whole team."""

    name = "ch6-path-follower"
    Options = FollowOptions

    def __init__(self, context: BrainContext, options: FollowOptions | None = None) -> None:
        if options is None:
            raise ValueError("ch6-path-follower needs its waypoints")
        o = options
        wp = np.asarray(o.waypoints, dtype=float)
        params = FollowParams(
            radius=1.0,  # unused by the law: the dynamics plug-in holds the wheel base
            tau=context.dt,
            omega_0=o.omega_0,
            v_up=o.v_up,
            sigma_l_1=o.sigma_l_1,
            sigma_r_1=o.sigma_r_1,
            sigma_l_2=o.sigma_l_2,
            sigma_r_2=o.sigma_r_2,
            sigma_reading=o.sigma_reading,
            brake=o.brake,
            lookahead=o.lookahead,
            goal_tolerance=o.goal_tolerance,
        )
        super().__init__(context, PolylinePath(_sample(wp, o.spacing), wp[-1]), params, o)

    def extra_measures(self) -> list[Measure]:
        return [GoalMeasure(self.path.goal, self.options.goal_tolerance)]
