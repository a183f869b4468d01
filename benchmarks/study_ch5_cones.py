"""The three Section 5.7 teams from random starts, with and without the heading cones.

Scenarios 1-3 of Section 5.7 (4 followers around 1 leader, 5 around 1, 6
around 2 leaders 2 m apart) on the set-up of ``examples/ch5-leaders.toml``
(body radius 0.5 m, corner range 4 m, a 20 m square arena, wheel base 1 m,
wheel speeds at most 1 m/s changed by at most 0.1 m/s per 0.05 s period,
R' = 2 m), each from the same random starts and headings with
``heading-cones`` and with no avoidance.  Prints a Markdown table: runs
converged, runs with a collision (bodies overlapping) or a border violation,
the smallest body gap over all runs, and the median t_formation.

Usage::

    python benchmarks/study_ch5_cones.py --seeds 20
"""

from __future__ import annotations

import argparse
import copy
from pathlib import Path

import numpy as np

TEAMS = {
    "Scenario 1 (4 / 1)": (4, [[0.0, 0.0]]),
    "Scenario 2 (5 / 1)": (5, [[0.0, 0.0]]),
    "Scenario 3 (6 / 2)": (6, [[-1.0, 0.0], [1.0, 0.0]]),
}
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "ch5-leaders.toml"


def study(seeds: int) -> list[dict]:
    """One row per team and avoidance setting."""
    from swarmshaper.runner import run
    from swarmshaper.scenario import scenario_from_dict
    from swarmshaper.tomlfile import read_toml

    base = read_toml(EXAMPLE)
    rows = []
    for team, (count, leaders) in TEAMS.items():
        for cones in (True, False):
            raw = copy.deepcopy(base)
            raw["robots"]["count"] = count
            raw["leaders"]["positions"] = leaders
            if not cones:
                raw.pop("safety")
            ms = [run(scenario_from_dict(dict(raw, seed=s))).metrics for s in range(seeds)]
            tf = [m["t_formation"] for m in ms if m["t_formation"] is not None]
            rows.append(
                {
                    "team": team,
                    "avoidance": "heading-cones" if cones else "none",
                    "converged": sum(m["converged"] for m in ms),
                    "collided": sum(m["collisions"] > 0 for m in ms),
                    "crossed": sum(m["border_violations"] > 0 for m in ms),
                    "min_gap": min(m["min_separation"] for m in ms),
                    "t_formation": float(np.median(tf)) if tf else None,
                    "runs": seeds,
                }
            )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    args = ap.parse_args()
    print(
        "| team | avoidance | converged | runs with a collision | runs crossing a border "
        "| min body gap (m) | median t_formation (s) |"
    )
    print("|---|---|---|---|---|---|---|")
    for r in study(args.seeds):
        tf = "-" if r["t_formation"] is None else f"{r['t_formation']:.2f}"
        print(
            f"| {r['team']} | {r['avoidance']} | {r['converged']}/{r['runs']} | {r['collided']} "
            f"| {r['crossed']} | {r['min_gap']:.3f} | {tf} |"
        )


if __name__ == "__main__":
    main()
