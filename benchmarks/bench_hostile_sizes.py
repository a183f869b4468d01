"""Issue 22, part 3: the sizes that ran for minutes, against the loops they replace.

``join``: ``Join.place`` (``join = { count, near = 18, gap = 9 }``) against the
one-try-at-a-time loop it replaces, on the same team and seed (same points).
``followers``: Chapter 5's ``random_followers`` of 3,000 bodies against the old
Python loop.  ``ch5``: ``ch5-leaders.toml`` with 3,000 followers in a 120 m arena
for ``t_max`` s (the start, the run and the corner reference).  CPU seconds::

    .venv/bin/python benchmarks/bench_hostile_sizes.py join 3000
    .venv/bin/python benchmarks/bench_hostile_sizes.py join 10000
    .venv/bin/python benchmarks/bench_hostile_sizes.py followers 3000
    .venv/bin/python benchmarks/bench_hostile_sizes.py ch5 3000 0.5
"""

from __future__ import annotations

import copy
import sys
import time
from pathlib import Path

import numpy as np

from swarmshaper.engine.events import Join
from swarmshaper.formations import random_connected_points
from swarmshaper.objectives.corners import random_followers
from swarmshaper.runner import run
from swarmshaper.scenario import scenario_from_dict
from swarmshaper.tomlfile import read_toml

EX = Path(__file__).resolve().parents[1] / "examples"


def old_place(count, near, gap, team, rng):
    """``Join.place`` before issue 22."""
    placed = np.asarray(team, dtype=float).reshape(-1, 2)
    out = []
    for _ in range(count):
        best, best_d = None, -1.0
        for _try in range(1000):
            anchor = placed[rng.integers(placed.shape[0])]
            ang = rng.uniform(0.0, 2.0 * np.pi)
            rad = near * np.sqrt(rng.uniform((gap / near) ** 2, 1.0))
            p = anchor + rad * np.array([np.cos(ang), np.sin(ang)])
            d = float(np.sqrt(((placed - p) ** 2).sum(axis=1)).min())
            if d > best_d:
                best, best_d = p, d
            if d >= gap:
                break
        out.append(best)
        placed = np.vstack([placed, best])
    return np.array(out)


def old_followers(objective, scenario, rng):
    """``random_followers`` before issue 22 (an arena, no region)."""
    r = objective.radius
    xmin, ymin, xmax, ymax = objective.arena
    lo, hi = np.array([xmin + r, ymin + r]), np.array([xmax - r, ymax - r])
    gap = 2 * r + scenario.min_spacing
    placed = list(np.asarray(objective.leaders, dtype=float))
    for _ in range(scenario.n_robots):
        for _ in range(scenario.max_tries):
            p = lo + (hi - lo) * rng.random(2)
            if all(np.hypot(*(p - q)) >= gap for q in placed):
                break
        placed.append(p)
    return np.array(placed[len(objective.leaders) :])


def _ch5(count: int, t_max: float | None = None):
    raw = copy.deepcopy(read_toml(EX / "ch5-leaders.toml"))
    raw["robots"]["count"] = count
    raw["arena"] = {"bounds": [-60.0, -60.0, 60.0, 60.0]}
    if t_max is not None:
        raw["stop"] = dict(raw["stop"], t_max=t_max)
    return scenario_from_dict(raw)


def _timed(label: str, f):
    t = time.process_time()
    out = f()
    print(f"{label}: {time.process_time() - t:.2f} s CPU")
    return out


def main(argv: list[str]) -> None:
    what, n = argv[0], int(argv[1])
    if what == "join":
        team = random_connected_points(
            12, region=40.0, connect_range=21.0, rng=np.random.default_rng(3)
        )
        new = _timed(
            f"Join.place, {n} joiners",
            lambda: Join(0.0, None, count=n, near=18.0, gap=9.0).place(
                team, np.random.default_rng(7)
            ),
        )
        old = _timed(
            "the old loop", lambda: old_place(n, 18.0, 9.0, team, np.random.default_rng(7))
        )
        print("same points:", bool(np.array_equal(new, old)))
    elif what == "followers":
        sc = _ch5(n)
        new = _timed(
            f"random_followers, {n}",
            lambda: random_followers(sc.objective, sc, np.random.default_rng(1)),
        )
        old = _timed(
            "the old loop", lambda: old_followers(sc.objective, sc, np.random.default_rng(1))
        )
        print("same points:", bool(np.array_equal(new, old)))
    elif what == "ch5":
        sc = _ch5(n, float(argv[2]))
        res = _timed(f"ch5 run of {n} followers", lambda: run(sc))
        print("reference:", res.metrics["reference_path_length"], res.metrics["reference_method"])
    else:
        raise SystemExit(__doc__)


if __name__ == "__main__":
    main(sys.argv[1:])
