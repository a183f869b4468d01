"""Chapter 6: globally shortest paths among disc obstacles and path following.

Public entry points are :func:`plan`, :class:`Roadmap` (one scene's tangent
graph built once, for many queries) and :func:`follow`; the building blocks live
in :mod:`.discs` (areas, filtering), :mod:`.clusters` (conglomerates, hulls,
convex clusters), :mod:`.tangent_graph` (the search), :mod:`.path`,
:mod:`.follow`, :mod:`.follower` (the robot's brain), :mod:`.wheel_law` (the law
(6.2)), :mod:`.obstacles` (points to discs) and :mod:`.plots`.
"""

from swarmshaper.planning.api import PlanResult, follow, plan
from swarmshaper.planning.clusters import ClusterResult, disc_hull, identify_clusters
from swarmshaper.planning.discs import (
    common_area,
    exclusive_area,
    filter_discs,
    union_area,
)
from swarmshaper.planning.follow import FollowResult, follow_path
from swarmshaper.planning.obstacles import discs_from_points, points_from_occupancy_image
from swarmshaper.planning.path import Arc, Path, Segment
from swarmshaper.planning.roadmap import Roadmap
from swarmshaper.planning.wheel_law import FollowParams

__all__ = [
    "Arc",
    "ClusterResult",
    "FollowParams",
    "FollowResult",
    "Path",
    "PlanResult",
    "Roadmap",
    "Segment",
    "common_area",
    "disc_hull",
    "discs_from_points",
    "exclusive_area",
    "filter_discs",
    "follow",
    "follow_path",
    "identify_clusters",
    "plan",
    "points_from_occupancy_image",
    "union_area",
]
