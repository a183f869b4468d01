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

from typing import Annotated

import numpy as np
from pydantic import Field

from swarmshaper.engine.brain import BrainContext
from swarmshaper.engine.measure import Measure
from swarmshaper.errors import InputError
from swarmshaper.options import Finite, Positive
from swarmshaper.planning.follower import GoalMeasure, PathFollower, PolylinePath, sample_polyline
from swarmshaper.planning.wheel_law import FollowGains, FollowParams
from swarmshaper.protocols.base import PROTOCOLS

__all__ = ["FollowOptions", "PathFollowerProtocol"]

Point = Annotated[list[Finite], Field(min_length=2, max_length=2)]


class FollowOptions(FollowGains):
    """The path (waypoints in the arena frame, sampled every ``spacing`` m) and
    the gains of (6.2), with the thesis's defaults (Section 6.5)."""

    waypoints: list[Point] = Field(min_length=2, max_length=100_000)
    spacing: Positive = 0.05


@PROTOCOLS.register("ch6-path-follower")
class PathFollowerProtocol(PathFollower):
    """(6.2) along ``waypoints``; one path for the whole team."""

    name = "ch6-path-follower"
    Options = FollowOptions

    def __init__(self, context: BrainContext, options: FollowOptions | None = None) -> None:
        if options is None:
            raise InputError("protocol_options.waypoints", "required key is missing")
        o = options
        wp = np.asarray(o.waypoints, dtype=float)
        gains = o.model_dump(include=set(FollowGains.model_fields))
        # radius is unused by the law: the dynamics plug-in holds the wheel base
        params = FollowParams(radius=1.0, tau=context.dt, **gains)
        super().__init__(context, PolylinePath(sample_polyline(wp, o.spacing), wp[-1]), params, o)

    def extra_measures(self) -> list[Measure]:
        return [GoalMeasure(self.path.goal, self.options.goal_tolerance)]
