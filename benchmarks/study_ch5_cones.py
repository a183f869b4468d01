"""The three Section 5.7 teams from random starts, with and without the heading cones.

Scenarios 1-3 of Section 5.7 (4 followers around 1 leader, 5 around 1, 6
around 2 leaders 2 m apart) on the set-up of ``examples/ch5-leaders.toml``
(body radius 0.5 m, corner range 4 m, a 20 m square arena, wheel base 1 m,
wheel speeds at most 1 m/s changed by at most 0.1 m/s per 0.05 s period,
R' = 2 m), each from the same random starts and headings with
``heading-cones`` and with no avoidance.  Prints a Markdown table: runs
converged, runs with a collision (bodies overlapping) or a border violation,
the smallest body gap over all runs, and the median t_formation.

The scenarios are :func:`swarmshaper.experiments.ch5.team_scenario`'s
(``swarmshaper reproduce ch5`` also compares the barrier certificates).
``--robust`` prints a second table, with the cones on: the same teams with
Section 5.6's unsynchronised control (one follower acts per step), a command
delay of 3 steps, a static-friction dead zone of 0.05 m/s, and motors that
fail for a period with probability 0.02 per wheel and period.

Usage::

    python benchmarks/study_ch5_cones.py --seeds 20 [--robust]
"""

from __future__ import annotations

import argparse

import numpy as np

#: robustness variants: ([dynamics] keys, [protocol_options] keys)
ROBUST = {
    "one follower per step": ({}, {"update": "one-at-a-time"}),
    "delay 3 steps": ({"delay_steps": 3}, {}),
    "dead zone 0.05 m/s": ({"dead_zone": 0.05}, {}),
    "motor failure 0.02": ({"motor_failure": 0.02}, {}),
}


def _row(raw: dict, seeds: int, **labels) -> dict:
    from swarmshaper.runner import run
    from swarmshaper.scenario import scenario_from_dict

    ms = [run(scenario_from_dict(dict(raw, seed=s))).metrics for s in range(seeds)]
    tf = [m["t_formation"] for m in ms if m["t_formation"] is not None]
    return {
        **labels,
        "converged": sum(m["converged"] for m in ms),
        "collided": sum(m["collisions"] > 0 for m in ms),
        "crossed": sum(m["border_violations"] > 0 for m in ms),
        "min_gap": min(m["min_separation"] for m in ms),
        "t_formation": float(np.median(tf)) if tf else None,
        "runs": seeds,
    }


def study(seeds: int) -> list[dict]:
    """One row per team and avoidance setting (cones, none)."""
    from swarmshaper.experiments.ch5 import TEAMS, team_scenario

    rows = []
    for team in TEAMS:
        for method in ("cones", "none"):
            raw = team_scenario(team, method)
            rows.append(_row(raw, seeds, team=team, case=method))
    return rows


def robust(seeds: int) -> list[dict]:
    """One row per team and robustness variant (cones on)."""
    from swarmshaper.experiments.ch5 import TEAMS, team_scenario

    rows = []
    for team in TEAMS:
        for case, (dyn, opts) in ROBUST.items():
            raw = team_scenario(team, "cones")
            raw["dynamics"].update(dyn)
            raw["protocol_options"] = dict(opts)
            rows.append(_row(raw, seeds, team=team, case=case))
    return rows


def _print(rows: list[dict], head: str) -> None:
    print(
        f"| team | {head} | converged | runs with a collision | runs crossing a border "
        "| min body gap (m) | median t_formation (s) |"
    )
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        tf = "-" if r["t_formation"] is None else f"{r['t_formation']:.2f}"
        print(
            f"| {r['team']} | {r['case']} | {r['converged']}/{r['runs']} | {r['collided']} "
            f"| {r['crossed']} | {r['min_gap']:.3f} | {tf} |"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--robust", action="store_true", help="also the robustness table")
    args = ap.parse_args()
    _print(study(args.seeds), "avoidance")
    if args.robust:
        print()
        _print(robust(args.seeds), "variant (cones on)")


if __name__ == "__main__":
    main()
