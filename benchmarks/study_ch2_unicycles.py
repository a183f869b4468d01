"""The Chapter 2 thesis case on two-wheeled robots, beside the same starts with x' = u.

For each variant and seed (Section 2.4 set-up: nine robots, R = 20 m,
r = 18 m, dt = 0.01 s, random connected starts in a 40 m square), the run is
repeated with the two-wheeled model (6.1) (wheel base 1 m) through the
near-identity adapter (lookahead 0.5 m, docs/design.md).  Prints a Markdown
table: runs converged (formation error below 0.1 m with a one-to-one
mapping), median path ratio (travelled / the centralised optimum of
straight-line travel) and median time to convergence, over converged runs.

Usage::

    python benchmarks/study_ch2_unicycles.py --seeds 20
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor

import numpy as np

VARIANTS = ("ch2-conflict", "ch2-most-neighbour", "ch2-conflict-plus", "ch2-most-neighbour-plus")
WHEELS = {"model": "two-wheeled", "wheel_base": 1.0, "adapter": "near-identity", "lookahead": 0.5}


def _one(args: tuple[str, bool, int]) -> dict:
    from swarmshaper.experiments.ch2 import THESIS
    from swarmshaper.runner import run
    from swarmshaper.scenario import scenario_from_dict

    protocol, wheeled, seed = args
    d = {
        "name": "ch2-unicycles",
        "protocol": protocol,
        "seed": seed,
        "sensing": {"range": 20.0},
        "control": {"range": 18.0, "dt": 0.01},
        "formation": {"points": THESIS["objective_map"]},
        "robots": {"count": 9, "region": 40.0},
        "stop": {"t_max": 60.0, "tolerance": 0.1},
    }
    if wheeled:
        d["dynamics"] = WHEELS
    m = run(scenario_from_dict(d)).metrics
    return {
        "protocol": protocol,
        "wheeled": wheeled,
        "seed": seed,
        "converged": m["converged"],
        "path_ratio": m["path_ratio"],
        "t_conv": m["t_converged"],
        "outcome": m["outcome"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    jobs = [(p, w, s) for p in VARIANTS for w in (False, True) for s in range(a.seeds)]
    with ProcessPoolExecutor(a.workers) as ex:
        rows = list(ex.map(_one, jobs))
    print("| variant | dynamics | converged | median path ratio | median t_conv (s) |")
    print("|---|---|---|---|---|")
    for p in VARIANTS:
        for w in (False, True):
            sel = [r for r in rows if r["protocol"] == p and r["wheeled"] == w]
            ok = [r for r in sel if r["converged"]]
            ratio = np.median([r["path_ratio"] for r in ok]) if ok else float("nan")
            tconv = np.median([r["t_conv"] for r in ok]) if ok else float("nan")
            dyn = "two-wheeled + near-identity" if w else "single integrator (2.1)"
            print(f"| {p} | {dyn} | {len(ok)}/{len(sel)} | {ratio:.2f} | {tconv:.2f} |")


if __name__ == "__main__":
    main()
