"""Robots' brains, one module per thesis section; importing registers them."""

from swarmshaper.protocols import (  # noqa: F401
    centralised,
    ch2_conflict,
    ch2_most_neighbour,
    ch3_scalable,
    ch3_seeded,
    ch4_arbitrary,
    ch5_leader_follower,
    ch5_leaders,
    ch6_follow,
    mse,
    region_growth,
)
from swarmshaper.protocols.base import (
    PROTOCOLS,
    ROLE_BRAINS,
    Brain,
    BrainContext,
    Ch2Options,
    Decision,
    MapPointBrain,
)

__all__ = [
    "PROTOCOLS",
    "ROLE_BRAINS",
    "Brain",
    "BrainContext",
    "Ch2Options",
    "Decision",
    "MapPointBrain",
]
