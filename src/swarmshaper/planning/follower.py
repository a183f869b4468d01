"""Chapter 6's path follower as a brain on the engine (Section 6.5).

The robot of (6.1) follows a planned polyline with the wheel law (6.2)
(:func:`~swarmshaper.planning.wheel_law.wheel_law`).  It is a brain like any
other: each step it receives its :class:`~swarmshaper.engine.localview.LocalisedView`
(its own pose from the ``localisation`` sensor, which Chapter 6 assumes, and
its wheel speeds) and its memory (its progress along the path and its heading
one period ago), and returns the next wheel speeds.  The two-wheeled dynamics
plug-in moves it, the ``goal`` measure says when it arrived.  So path
following runs in the same loop as the swarms, and the robot can be given
limits, a dead zone or a delay like any two-wheeled robot.

Choice of ``Q_1(k)``: see :mod:`swarmshaper.planning.follow`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from swarmshaper.engine.brain import Brain, BrainContext, Workspace
from swarmshaper.engine.localview import ViewBatch
from swarmshaper.engine.measure import Frame, Measure
from swarmshaper.options import NoOptions
from swarmshaper.planning.wheel_law import wheel_law

__all__ = ["FollowMemory", "GoalMeasure", "PathFollower", "PolylinePath", "sample_polyline"]


def sample_polyline(
    waypoints: np.ndarray, spacing: float, max_samples: int | None = None
) -> np.ndarray:
    """``(k, 2)`` the polyline through ``waypoints`` ``(w, 2)``, sampled every
    ``spacing`` metres or less (each segment's end included).

    A path longer than ``max_samples`` (default
    :data:`~swarmshaper.limits.MAX_PATH_SAMPLES`) times ``spacing`` is sampled
    evenly more coarsely, every ``length / max_samples`` metres or less, as
    the planner does: its vertices stay, and the polyline holds at most
    ``max_samples`` points plus one per segment (a long path of alternating
    waypoints sampled every 0.05 m once needed terabytes).
    """
    from swarmshaper.limits import MAX_PATH_SAMPLES

    cap = MAX_PATH_SAMPLES if max_samples is None else int(max_samples)
    waypoints = np.asarray(waypoints, dtype=float).reshape(-1, 2)
    a, b = waypoints[:-1], waypoints[1:]
    seg = np.hypot(*(b - a).T)
    length = float(seg.sum())
    if length > cap * spacing:
        spacing = length / cap
    k = np.maximum(1, np.ceil(seg / spacing)).astype(np.int64)
    which = np.repeat(np.arange(k.size), k)  # the segment of each sample
    first = np.cumsum(k) - k
    i = np.arange(which.size, dtype=np.int64) - first[which] + 1  # 1..k within it
    t = (i / k[which])[:, None]
    return np.vstack([waypoints[:1], a[which] + t * (b - a)[which]])


class PolylinePath:
    """A path sampled as a polyline, with arc lengths, for progress lookups."""

    def __init__(self, polyline: np.ndarray, goal: np.ndarray) -> None:
        poly = np.asarray(polyline, dtype=float)
        self.poly = poly
        self.seg = np.hypot(*np.diff(poly, axis=0).T)
        self.s_cum = np.concatenate([[0.0], np.cumsum(self.seg)])
        self.total = float(self.s_cum[-1])
        self.goal = np.asarray(goal, dtype=float)


@dataclass
class FollowMemory:
    """The follower's controller state.

    Attributes
    ----------
    idx
        Index of the polyline vertex nearest the robot, searched forward only.
    e_prev
        ``(2,)`` heading vector one period ago (for the measured rotation of (6.2)).
    arrived
        Whether the robot has been within the goal tolerance; it then stops.
    """

    idx: int
    e_prev: np.ndarray
    arrived: bool = False


class PathFollower(Brain):
    """(6.2) on a polyline; ``params`` is a :class:`~swarmshaper.planning.wheel_law.FollowParams`.

    Every robot of the role follows the same path.
    """

    name = "ch6-path-follower"
    command = "wheels"
    sensors = ("localisation",)

    def __init__(
        self, context: BrainContext, path: PolylinePath, params: Any, options: Any = None
    ) -> None:
        super().__init__(context, options if options is not None else NoOptions())
        self.path = path
        self.params = params

    def init_memory(self, view) -> FollowMemory:
        h = view.pose[2]
        return FollowMemory(idx=0, e_prev=np.array([np.cos(h), np.sin(h)]))

    def _target(self, pose: np.ndarray, mem: FollowMemory) -> np.ndarray:
        """Advance the progress index and return ``Q_1(k)``."""
        p, path = self.params, self.path
        poly, s_cum = path.poly, path.s_cum
        reach = 2.0 * p.lookahead + p.v_up * p.tau + 1.0  # forward search span
        idx = mem.idx
        hi = max(int(np.searchsorted(s_cum, s_cum[idx] + reach)) + 1, idx + 2)
        hi = min(hi, len(poly))
        d = np.hypot(*(poly[idx:hi] - pose[:2]).T)
        idx += int(np.argmin(d))
        mem.idx = idx
        s_t = s_cum[idx] + p.lookahead
        if s_t >= path.total:
            return path.goal
        j = int(np.searchsorted(s_cum, s_t)) - 1
        f = (s_t - s_cum[j]) / max(path.seg[j], 1e-300)
        return poly[j] + f * (poly[j + 1] - poly[j])

    def control(self, batch: ViewBatch, memories: list[Any], workspace: Workspace) -> np.ndarray:
        """Next wheel speeds of every row; each row updates its own controller state."""
        poses = batch.extra["pose"]
        out = np.empty((batch.n, 2))
        targets = np.empty((batch.n, 2))
        goal, tol = self.path.goal, self.params.goal_tolerance
        for i in range(batch.n):
            mem = memories[i]
            pose = poses[i]
            mem.arrived |= bool(np.hypot(*(pose[:2] - goal)) <= tol)
            if mem.arrived:  # at the goal: stop there (a run with one robot ends here)
                out[i] = 0.0
                targets[i] = goal
                continue
            q1 = self._target(pose, mem)
            v = q1 - pose[:2]
            nv = float(np.hypot(*v))
            e = v / nv if nv > 0 else np.zeros(2)  # (6.2) e(k)
            e_r = np.array([np.cos(pose[2]), np.sin(pose[2])])
            out[i] = wheel_law(batch.wheels[i], mem.e_prev, e_r, e, self.params)
            mem.e_prev = e_r
            targets[i] = q1
        workspace.reports["follow_targets"] = targets
        return out


class GoalMeasure(Measure):
    """Each robot's first arrival within ``tolerance`` of the goal; ``reached``
    once every alive robot has arrived (read by the ``goal-reached`` stop rule),
    ``time_to_goal`` the time the last one did.  Also keeps the follower's
    target points per step (of the first robot)."""

    name = "goal"
    judges = True

    def __init__(self, goal: np.ndarray, tolerance: float) -> None:
        self.goal = np.asarray(goal, dtype=float)
        self.tolerance = float(tolerance)
        self.reached = False
        self.distance = np.inf
        self.targets: list[np.ndarray] = []
        self.time_to_goal: float | None = None
        self.arrivals: dict[int, float] = {}

    def observe(self, frame: Frame) -> None:
        w = frame.world
        x = w.positions
        d = np.hypot(*(x - self.goal).T) if x.shape[0] else np.array([np.inf])
        self.distance = float(d.max())
        for u in w.uid[d <= self.tolerance].tolist():
            self.arrivals.setdefault(int(u), frame.t)
        self.reached = bool(w.n) and all(int(u) in self.arrivals for u in w.uid.tolist())
        if self.reached and self.time_to_goal is None:
            self.time_to_goal = frame.t
        tg = frame.reports.get("follow_targets")
        if tg is not None:
            self.targets.append(np.asarray(tg)[0].copy())

    @property
    def converged(self) -> bool:
        """The goal objective is reached: every alive robot has arrived."""
        return self.reached

    def series(self):
        return {"goal_distance": self.distance}

    def summary(self):
        return {"reached": self.reached, "time_to_goal": self.time_to_goal}
