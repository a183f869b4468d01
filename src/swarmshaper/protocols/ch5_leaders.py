"""Chapter 5's leaders on the move: a group of leaders escorted along a path.

The thesis's leaders stand still (Section 5.7,
:class:`~swarmshaper.protocols.ch5_leader_follower.StationaryLeader`).  An
escort wants them to move: ``[leaders] waypoints`` (or ``plan``, a path
planned by Chapter 6 among disc obstacles) is the path of the leaders'
centroid, and each leader follows that path translated by its own place in
the group at the start, so the group keeps its shape.  The followers are
unchanged: they see the leaders move through their ``leaders`` sensor and
keep cornering them.

A leader is the guide, not a swarm member: it knows its own pose (the
``localisation`` sensor; it receives that sensor and the followers do not)
and its path.  It drives the path by pure pursuit at the given speed: the
target is the point ``lookahead`` metres ahead of its progress along its
path, the curvature ``2 sin(alpha) / L`` (``alpha`` the angle from its
heading to the target, ``L`` the distance to it), and the wheel speeds
``v -+ omega b / 2`` (``b`` the wheel base, ``omega = v * curvature``).  A
target behind it (``|alpha| > pi / 2``) makes it turn in place first.  It
sets off at ``depart`` seconds (counted on its own clock of steps) and
slows down over the last ``lookahead`` metres, stopping within
``goal_tolerance`` of its end point.

The leaders keep to their path: the scenario's avoidance stages filter the
followers' commands, not theirs (the escorted group does not swerve; its
escort gives way).  The leaders cannot collide with each other, as each
drives a translated copy of one path at the same speed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from swarmshaper.engine.brain import Brain, BrainContext, Workspace
from swarmshaper.engine.localview import ViewBatch
from swarmshaper.planning.follower import PolylinePath, sample_polyline
from swarmshaper.protocols.base import ROLE_BRAINS

__all__ = ["LeaderMotion", "LeaderMemory", "PathLeader", "leader_polyline"]


def leader_polyline(waypoints: np.ndarray, spacing: float) -> np.ndarray:
    """``(k, 2)`` the polyline through ``waypoints`` ``(w, 2)``, vertices at most
    ``spacing`` metres apart, repeated waypoints dropped (no zero-length segment
    for pure pursuit).  A path longer than
    :data:`~swarmshaper.limits.MAX_PATH_SAMPLES` times ``spacing`` (50 km at
    0.05 m) is sampled evenly more coarsely (:func:`sample_polyline`)."""
    wp = np.asarray(waypoints, dtype=float)
    keep = np.concatenate([[True], np.hypot(*np.diff(wp, axis=0).T) > 0])
    return sample_polyline(wp[keep], spacing)


@dataclass(frozen=True)
class LeaderMotion:
    """How the leaders move (``[leaders]`` of a scenario).

    Attributes
    ----------
    path
        ``(k, 2)`` the polyline of the leaders' centroid, from its start.
    speed
        Cruise speed (m/s).
    depart
        When the leaders set off (s).
    lookahead
        Pure-pursuit lookahead (m).
    goal_tolerance
        A leader this close to its end point stops (m).
    obstacles
        ``(o, 3)`` the discs the path was planned among (for figures; the
        simulation has no obstacles), or ``(0, 3)``.
    """

    path: np.ndarray
    speed: float
    depart: float = 0.0
    lookahead: float = 1.0
    goal_tolerance: float = 0.05
    obstacles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    @property
    def goal(self) -> np.ndarray:
        """``(2,)`` the centroid's end point."""
        return self.path[-1]


@dataclass
class LeaderMemory:
    """A leader's own memory: its place in the group, its progress, its clock."""

    offset: np.ndarray
    idx: int = 0
    ticks: int = 0
    arrived: bool = False


@ROLE_BRAINS.register("ch5-path-leader")
class PathLeader(Brain):
    """A leader driving its part of the group's path (see the module docstring)."""

    name = "ch5-path-leader"
    command = "wheels"
    sensors = ("localisation",)
    #: the leaders keep to their path; the followers give way to them
    scenario_safety = False

    def __init__(
        self, context: BrainContext, motion: LeaderMotion, max_wheel_speed: float | None = None
    ) -> None:
        super().__init__(context)
        if context.wheel_base is None:
            raise ValueError("ch5-path-leader needs context.wheel_base (two-wheeled robots)")
        self.motion = motion
        self.path = PolylinePath(motion.path, motion.goal)
        self.max_wheel_speed = max_wheel_speed

    def init_memory(self, view) -> LeaderMemory:
        # its place in the group: where it starts against the centroid's start
        return LeaderMemory(offset=np.asarray(view.pose[:2], dtype=float) - self.path.poly[0])

    def _progress(self, p: np.ndarray, mem: LeaderMemory) -> np.ndarray:
        """Advance the progress index (forward only) and return the pursuit target."""
        path, la = self.path, self.motion.lookahead
        s_cum, poly = path.s_cum, path.poly
        hi = min(
            len(poly), max(int(np.searchsorted(s_cum, s_cum[mem.idx] + 2 * la)) + 1, mem.idx + 2)
        )
        d = np.hypot(*(poly[mem.idx : hi] - p).T)
        mem.idx += int(np.argmin(d))
        s_t = s_cum[mem.idx] + la
        if s_t >= path.total:
            return path.goal
        j = int(np.searchsorted(s_cum, s_t, side="right")) - 1
        f = (s_t - s_cum[j]) / max(path.seg[j], 1e-300)
        return poly[j] + f * (poly[j + 1] - poly[j])

    def wheels_for(self, pose: np.ndarray, mem: LeaderMemory) -> np.ndarray:
        """``(2,)`` the next wheel speeds of a leader at ``pose`` ``[x, y, heading]``."""
        m = self.motion
        t = mem.ticks * self.context.dt
        mem.ticks += 1
        if t < m.depart or mem.arrived:
            return np.zeros(2)
        p = np.asarray(pose[:2], dtype=float) - mem.offset  # on the centroid's path
        left = float(np.hypot(*(self.path.goal - p)))
        if left <= m.goal_tolerance and mem.idx >= len(self.path.poly) - 2:
            mem.arrived = True
            return np.zeros(2)
        target = self._progress(p, mem)
        to = target - p
        dist = float(np.hypot(*to))
        if dist <= 1e-12:
            return np.zeros(2)
        alpha = float(np.arctan2(to[1], to[0]) - pose[2])
        alpha = (alpha + np.pi) % (2 * np.pi) - np.pi
        b = float(self.context.wheel_base)
        v = m.speed * min(1.0, left / m.lookahead) if left < m.lookahead else m.speed
        if abs(alpha) > 0.5 * np.pi:  # the target is behind: turn in place toward it
            omega = np.sign(alpha) * 2.0 * m.speed / b
            v = 0.0
        else:
            omega = v * 2.0 * np.sin(alpha) / dist  # pure pursuit
        # a counter-clockwise turn (omega > 0) needs v_r > v_l
        wheels = np.array([v - 0.5 * omega * b, v + 0.5 * omega * b])
        peak = float(np.abs(wheels).max())
        cap = self.max_wheel_speed
        if cap is not None and peak > cap:  # keep the curvature, slow down
            wheels *= cap / peak
        return wheels

    def control(self, batch: ViewBatch, memories: list[Any], workspace: Workspace) -> np.ndarray:
        poses = batch.extra["pose"]
        out = np.zeros((batch.n, 2))
        for i in range(batch.n):
            out[i] = self.wheels_for(poses[i], memories[i])
        return out
