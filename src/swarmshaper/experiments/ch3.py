"""Section 3.6 reproduced: scalable formations with no communication, R = 21 m.

Scenario builders (used by the study, the tests and the benchmarks):

* :func:`thesis_scenario`: the Section 3.6 case, 9 robots, the Delta-Upsilon
  of (3.26), R = 21 m, a random connected start in a 40 m square;
* :func:`random_scenario`: n robots at the same start density (one robot per
  about 178 m^2, the lattice of (3.26) has one site per 162 m^2);
* :func:`growth_scenario` and :func:`failure_scenario`: the thesis case
  with robots added in waves until the team doubles, or a third removed.

The thesis prints no sampling period; we use tau = 0.01 s (the dt of
Chapters 2 and 4), so that (3.7) moves a robot at most ``tau * q`` m per
sample with q control edges.  :func:`reproduce` writes the study; its
figures are drawn by :mod:`swarmshaper.analysis.ch3_plots`.
"""

from __future__ import annotations

import json
import math
from importlib import resources
from typing import Any

from swarmshaper.scenario import Scenario, scenario_from_dict

__all__ = [
    "THESIS",
    "VARIANTS",
    "TAU",
    "thesis_scenario",
    "random_scenario",
    "growth_scenario",
    "failure_scenario",
    "region_for",
]

THESIS: dict[str, Any] = json.loads(
    resources.files("swarmshaper.experiments").joinpath("thesis_ch3.json").read_text()
)
VARIANTS = ("ch3-scalable", "ch3-scalable-plus")
#: our sampling period of (3.7) (the thesis prints none)
TAU = 0.01
#: side of the start square of the 9-robot case (m)
THESIS_REGION = 40.0


def region_for(n: int) -> float:
    """Side (m) of the start square of ``n`` robots at the 9-robot case's density."""
    return THESIS_REGION * math.sqrt(n / THESIS["n_robots"])


def _base(protocol: str, n: int, seed: int, t_max: float, rule: str) -> dict[str, Any]:
    return {
        "name": f"thesis-ch3-{n}" if n == THESIS["n_robots"] else f"random-ch3-{n}",
        "protocol": protocol,
        "seed": seed,
        "sensing": {"range": THESIS["sensing_range"]},
        "control": {"tau": TAU},
        "formation": {"lattice": "thesis-3-26"},
        "robots": {"count": n, "init": "random-connected", "region": region_for(n)},
        "stop": {"rule": rule, "t_max": t_max, "tolerance": 0.5},
    }


def thesis_scenario(
    protocol: str = "ch3-scalable",
    *,
    seed: int = 0,
    t_max: float = 30.0,
    rule: str = "thesis-ch3",
    options: dict[str, Any] | None = None,
) -> Scenario:
    """The Section 3.6 case as a scenario.

    ``rule = "thesis-ch3"`` stops at the thesis's t_s (the average square root
    of the control edges below 0.1 m); ``"converged"`` runs on until every
    sensed link is in Upsilon within the tolerance (0.5 m), the team is
    connected and no two robots share a site, and the team is at rest.
    """
    data = _base(protocol, THESIS["n_robots"], seed, t_max, rule)
    if options:
        data["protocol_options"] = dict(options)
    return scenario_from_dict(data)


def random_scenario(
    n: int,
    protocol: str = "ch3-scalable-plus",
    *,
    seed: int = 0,
    t_max: float = 60.0,
    rule: str = "converged",
    record_every: int = 0,
) -> Scenario:
    """``n`` robots from a random connected start at the thesis case's density."""
    data = _base(protocol, n, seed, t_max, rule)
    if record_every:
        data["record"] = {"every": record_every}
    return scenario_from_dict(data)


def growth_scenario(
    protocol: str = "ch3-scalable-plus",
    *,
    seed: int = 0,
    waves: int = 3,
    first: float = 8.0,
    every: float = 8.0,
    t_max: float = 60.0,
) -> Scenario:
    """The thesis case, then robots added in ``waves`` until the team doubles.

    Wave ``w`` arrives at ``first + w * every`` s; each robot is placed by
    ``join = { count, near = 18 m }``: within 18 m of a random member and at
    least 9 m from every robot, so it senses the patch it should extend.
    """
    n = THESIS["n_robots"]
    sizes = [n // waves + (1 if w < n % waves else 0) for w in range(waves)]
    data = _base(protocol, n, seed, t_max, "t-max")
    data["name"] = "thesis-ch3-growth"
    data["events"] = [
        {"t": first + w * every, "join": {"count": k, "near": 18.0}} for w, k in enumerate(sizes)
    ]
    return scenario_from_dict(data)


def failure_scenario(
    protocol: str = "ch3-scalable-plus",
    *,
    seed: int = 0,
    at: float = 10.0,
    n: int = 18,
    t_max: float = 40.0,
) -> Scenario:
    """``n`` robots form; at ``at`` s a third of them, drawn with the seed, leave."""
    data = _base(protocol, n, seed, t_max, "t-max")
    data["name"] = f"ch3-failure-{n}"
    data["events"] = [{"t": at, "leave": {"fraction": 1.0 / 3.0}}]
    return scenario_from_dict(data)
