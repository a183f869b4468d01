"""``swarmshaper bench step``: the engine's step cost against the neighbour-search floor.

A random formation of ``n`` points (spacing 10 m, connected under R = 20 m)
and a team of ``n`` robots.  ``on_formation`` puts every robot on its own formation
point, holding that point from the start (``[robots] points``), so no protocol
triggers and the Initialisation (2.9), which is not part of a step, is
skipped; otherwise the robots start from a random connected start and run
the protocol's Initialisation first (not timed).  The steps are timed after a
short warm-up; in the same process, on the same positions, the bare
``cKDTree`` build plus ``query_pairs`` is timed as the floor any step must pay.
Each timed step is followed by one floor measurement on the positions of that
step, so both see the same machine load; the medians are reported.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from swarmshaper import formations as fm

__all__ = ["StepBench", "bench_step"]


@dataclass(frozen=True)
class StepBench:
    """One measurement (the keys of ``bench step --json``)."""

    n: int
    protocol: str
    on_formation: bool
    steps: int
    us_per_robot_step: float
    floor_us_per_robot: float
    ratio: float
    reset_s: float

    def as_json(self) -> dict:
        return {
            "n": self.n,
            "protocol": self.protocol,
            "on_formation": self.on_formation,
            "steps": self.steps,
            "us_per_robot_step": self.us_per_robot_step,
            "floor_us_per_robot": self.floor_us_per_robot,
            "ratio": self.ratio,
            "reset_s": self.reset_s,
        }


def _floor(x: np.ndarray, R: float) -> float:
    """Seconds of one bare ``cKDTree(x).query_pairs(R)``."""
    t0 = time.perf_counter()
    cKDTree(x).query_pairs(R, output_type="ndarray")
    return time.perf_counter() - t0


def bench_step(
    n: int = 1000,
    protocol: str = "ch2-conflict",
    *,
    on_formation: bool = True,
    steps: int = 50,
    seed: int = 0,
    R: float = 20.0,
    progress: Callable[[str, float, float], None] | None = None,
) -> StepBench:
    """Time the engine's step for ``n`` robots under ``protocol``.

    Parameters
    ----------
    n
        Team size (= formation points).
    protocol
        A registered map-point protocol.
    on_formation
        Robots start on their formation points, holding them (no protocol
        triggers, no Initialisation); else from a random connected start.
    steps
        Timed steps (after 5 warm-up steps).
    seed
        Seed of the formation, the start and the run.
    R
        Sensing range (m) of the formation's connectivity and of the floor.
    progress
        Called as ``progress(phase, done, total)``: phase ``"build"`` (0 of 1,
        then 1 of 1: the simulation, with its Initialisation) and ``"steps"``
        (warm-up and timed steps done).

    Returns
    -------
    StepBench
    """
    from swarmshaper.build import build_simulation
    from swarmshaper.scenario import scenario_from_dict

    rng = np.random.default_rng(seed)
    D = fm.random_formation(n, spacing=10.0, connect_range=R, rng=rng)
    data: dict = {
        "name": f"bench-{n}",
        "protocol": protocol,
        "seed": seed,
        "sensing": {"range": R},
        "control": {"range": 18.0, "dt": 0.01},
        "formation": {"points": D.tolist()},
        "stop": {"rule": "t-max", "t_max": (steps + 10) * 0.01},
        "record": {"every": 10_000},
        "limits": {"max_robots": max(n, 200_000), "max_points": max(n, 200_000)},
    }
    if on_formation:
        data["robots"] = {"positions": (D + 1000.0).tolist(), "points": list(range(n))}
    else:
        data["robots"] = {"count": n, "region": float(np.sqrt(n) * 10.0)}
    sc = scenario_from_dict(data)
    tell = progress or (lambda phase, done, total: None)
    tell("build", 0, 1)
    t0 = time.perf_counter()
    sim = build_simulation(sc, progress=tell)  # "init": the Initialisation (2.9), robot by robot
    reset_s = time.perf_counter() - t0
    tell("build", 1, 1)
    for k in range(5):
        sim.step()
        tell("steps", k + 1, steps + 5)
    step_t, floor_t = [], []
    for k in range(steps):
        t0 = time.perf_counter()
        sim.step()
        step_t.append(time.perf_counter() - t0)
        floor_t.append(_floor(sim.world.positions, R))
        tell("steps", k + 6, steps + 5)
    per_step = float(np.median(step_t))
    floor = float(np.median(floor_t))
    return StepBench(
        n=n,
        protocol=protocol,
        on_formation=on_formation,
        steps=steps,
        us_per_robot_step=per_step / n * 1e6,
        floor_us_per_robot=floor / n * 1e6,
        ratio=per_step / floor,
        reset_s=reset_s,
    )
