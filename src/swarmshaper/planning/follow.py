"""Path following with the wheel-speed law (6.2) (Section 6.5).

:func:`follow_path` runs one robot along a planned path: the brain
:class:`~swarmshaper.planning.follower.PathFollower` on the engine, steering
by the law (6.2) of :mod:`swarmshaper.planning.wheel_law` (whose module
docstring gives our reading of (6.2)).

Choice of ``Q_1(k)``.  The thesis follows the polyline ``x(k) Q_1(k) Q_2(k) ... Q``
without saying when ``Q_1`` advances.  We keep the arc-length position ``s(k)``
of the point of the sampled path nearest to the robot (searched forward from the
previous one) and take ``Q_1(k)`` at arc length ``s(k) + lookahead`` (the goal
when that is past the end).  The run stops when the robot is within
``goal_tolerance`` of the goal.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from swarmshaper.planning.path import Path
from swarmshaper.planning.wheel_law import FollowParams

__all__ = [
    "FollowResult",
    "follow_path",
    "polyline_distance",
]


@dataclass(frozen=True, eq=False)
class FollowResult:
    """A path-following run.

    Attributes
    ----------
    t
        ``(k,)`` times (s).
    poses
        ``(k, 3)`` poses ``[x, y, psi]``.
    wheel_speeds
        ``(k, 2)`` wheel speeds ``[v_l, v_r]`` applied from each time on.
    targets
        ``(k, 2)`` the target points ``Q_1(k)``.
    tracking_error
        ``(k,)`` distance from the robot to the planned path (m).
    reached
        Whether the goal was reached within the time limit.
    time_to_goal
        First time within ``goal_tolerance`` of the goal (s), NaN if never.
    recording
        The run as the engine recorded it (for ``swarmshaper animate``).
    """

    t: np.ndarray
    poses: np.ndarray
    wheel_speeds: np.ndarray
    targets: np.ndarray
    tracking_error: np.ndarray
    reached: bool
    time_to_goal: float
    #: the engine's :class:`~swarmshaper.engine.recorder.Recording` of the run
    recording: Any = None


def polyline_distance(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance from each point ``(k, 2)`` to the polyline ``(m, 2)`` (``(k,)``)."""
    from scipy.spatial import cKDTree

    points = np.atleast_2d(points)
    if len(poly) == 1:
        return np.hypot(*(points - poly[0]).T)
    _, idx = cKDTree(poly).query(points)
    best = np.full(len(points), np.inf)
    for off in (-1, 0):
        j = np.clip(idx + off, 0, len(poly) - 2)
        a, b = poly[j], poly[j + 1]
        ab = b - a
        den = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
        t = np.clip(np.einsum("ij,ij->i", points - a, ab) / den, 0.0, 1.0)
        best = np.minimum(best, np.hypot(*(points - a - t[:, None] * ab).T))
    return best


def follow_path(
    path: Path,
    params: FollowParams | None = None,
    *,
    initial_heading: float | None = None,
    obstacles: np.ndarray | None = None,
) -> FollowResult:
    """Run the robot (6.1) under the law (6.2) from the path's start to its goal.

    Parameters
    ----------
    path
        A planned :class:`~swarmshaper.planning.path.Path`.
    params
        :class:`~swarmshaper.planning.wheel_law.FollowParams` (thesis defaults if None).
    initial_heading
        Initial heading angle (rad); by default the direction the path leaves
        the start.  The wheels start at rest.
    obstacles
        ``(k, 3)`` discs the path was planned among, kept in the recording's
        meta with the path (for ``swarmshaper animate`` and ``replay``).
    """
    params = params or FollowParams()
    poly = path.polyline
    if len(poly) < 2:
        poly = np.array([path.start, path.goal], dtype=float)
    seg = np.hypot(*np.diff(poly, axis=0).T)
    s_cum = np.concatenate([[0.0], np.cumsum(seg)])
    total = float(s_cum[-1])
    goal = np.asarray(path.goal, dtype=float)
    if initial_heading is None:
        far = np.searchsorted(s_cum, min(params.lookahead, total))
        d0 = poly[min(max(far, 1), len(poly) - 1)] - poly[0]
        initial_heading = float(np.arctan2(d0[1], d0[0])) if np.any(d0) else 0.0
    max_time = params.max_time
    if max_time is None:
        max_time = 20.0 + 5.0 * total / (0.5 * params.v_up)
    n_steps = int(np.ceil(max_time / params.tau))
    scene = {"paths": [np.round(poly, 9).tolist()]}
    if obstacles is not None:
        scene["obstacles"] = np.round(np.asarray(obstacles, float).reshape(-1, 3), 9).tolist()
    return _follow_on_engine(poly, goal, params, float(initial_heading), n_steps, scene)


def _follow_on_engine(
    poly: np.ndarray,
    goal: np.ndarray,
    params: FollowParams,
    heading: float,
    n_steps: int,
    scene: dict | None = None,
) -> FollowResult:
    """One robot, one brain (:class:`~swarmshaper.planning.follower.PathFollower`),
    the engine's two-wheeled model (6.1) and the ``goal-reached`` stop."""
    from swarmshaper.engine.brain import BrainContext
    from swarmshaper.engine.dynamics.two_wheeled import TwoWheeled
    from swarmshaper.engine.measure import DEFAULT_MEASURES
    from swarmshaper.engine.sensors.neighbours import SensingParams
    from swarmshaper.engine.simulation import EngineParams, Simulation
    from swarmshaper.engine.stop import StopParams
    from swarmshaper.planning.follower import GoalMeasure, PathFollower, PolylinePath

    dyn = TwoWheeled(TwoWheeled.Options(wheel_base=2.0 * params.radius, initial_heading=heading))
    brain = PathFollower(
        BrainContext(sensing_range=1.0, dt=params.tau), PolylinePath(poly, goal), params
    )
    goal_m = GoalMeasure(goal, params.goal_tolerance)
    sim = Simulation(
        poly[:1],
        brain,
        sensing=SensingParams(1.0),
        rng=np.random.default_rng(0),
        engine=EngineParams(dt=params.tau, record_every=1),
        stop=StopParams(rule="goal-reached", t_max=n_steps * params.tau),
        dynamics=dyn,
        measures=[*DEFAULT_MEASURES, lambda setup: goal_m],  # one run: the goal read after
        meta={"scenario": "path-following", "protocol": brain.name, **(scene or {})},
    )
    out = sim.run()
    rec = out.recording
    poses_a = np.column_stack([rec.sample_pos, rec.sample_heading])
    wheels = rec.sample_wheels
    speeds = np.vstack([wheels[1:], wheels[-1:]])
    steps = out.steps
    targets = np.vstack([np.asarray(goal_m.targets[:steps]).reshape(-1, 2), goal[None]])
    t = params.tau * np.arange(len(poses_a))
    reached = goal_m.reached
    return FollowResult(
        t=t,
        poses=poses_a,
        wheel_speeds=speeds,
        targets=targets,
        tracking_error=polyline_distance(poses_a[:, :2], poly),
        reached=reached,
        time_to_goal=float(t[-1]) if reached else float("nan"),
        recording=rec,
    )
