"""Benchmark the Chapter 2 engine: wall time per simulated second, steps/s, peak memory.

For each protocol and n in 9, 50, 200, 1000: a random formation (spacing
10 m, connected under R = 20 m) and a random connected start (mean sensing
degree about 12), r = 18 m, dt = 0.01 s, 5 simulated seconds.  Each case
runs in a fresh process so that its peak RSS is its own.  A second measure,
"quiet step", times steps in which no protocol triggers: the robots start
on their formation (every robot initialises to its own point) and the
step (sensing, channel, conflict check, controller, monitor, dynamics) is
timed per robot.

Usage::

    python benchmarks/bench_ch2.py            # prints a Markdown table
    python benchmarks/bench_ch2.py --sizes 9 50
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import resource
import subprocess
import sys
import time

import numpy as np

PROTOCOLS = ("ch2-conflict", "ch2-most-neighbour", "ch2-conflict-plus", "ch2-most-neighbour-plus")


def _case(protocol: str, n: int, quiet: bool, t_sim: float, seed: int = 0) -> dict:
    from swarmshaper import formations as fm
    from swarmshaper.engine.sensors.neighbours import SensingParams
    from swarmshaper.engine.simulation import EngineParams, Simulation
    from swarmshaper.engine.stop import StopParams
    from swarmshaper.protocols import PROTOCOLS as REG

    R, r = 20.0, 18.0
    rng = np.random.default_rng(seed)
    D = fm.random_formation(n, spacing=10.0, connect_range=R, rng=rng)
    if quiet:
        start = D + rng.normal(0.0, 0.01, D.shape) + 100.0
    else:
        region = math.sqrt(n * math.pi * R * R / 12.0)
        start = fm.random_connected_points(n, region=region, connect_range=R, rng=rng)
    brain = REG.get(protocol).build(D, sensing_range=R, control_range=r)
    marks: list[tuple[float, float]] = []

    def progress(phase: str, t: float, total: float) -> None:
        if phase == "run":
            marks.append((t, time.perf_counter()))

    t0 = time.perf_counter()
    sim = Simulation(  # the constructor runs the Initialisation (2.9) of every robot
        start,
        brain,
        sensing=SensingParams(R),
        rng=np.random.default_rng(seed + 1),
        engine=EngineParams(dt=0.01, record_every=10),
        stop=StopParams(rule="t-max", t_max=t_sim),
        formation=D,
    )
    init_s = time.perf_counter() - t0
    out = sim.run(progress)
    wall = time.perf_counter() - t0
    (ta, wa), (tb, wb) = marks[0], marks[-1]
    per_sim_s = (wb - wa) / (tb - ta)
    steps_per_s = (tb - ta) / 0.01 / (wb - wa)
    return {
        "protocol": protocol,
        "n": n,
        "quiet": quiet,
        "init_s": init_s,
        "wall_s": wall,
        "wall_per_sim_s": per_sim_s,
        "steps_per_s": steps_per_s,
        "us_per_robot_step": 1e6 / steps_per_s / n,
        "activations": out.activations,
        "remaps": out.remaps,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[9, 50, 200, 1000])
    ap.add_argument("--t-sim", type=float, default=5.0)
    ap.add_argument("--one", nargs=3, metavar=("PROTOCOL", "N", "QUIET"))
    a = ap.parse_args()
    if a.one:
        print(json.dumps(_case(a.one[0], int(a.one[1]), a.one[2] == "1", a.t_sim)))
        return
    rows = []
    for quiet in (False, True):
        for p in PROTOCOLS if not quiet else PROTOCOLS[:1]:
            for n in a.sizes:
                cmd = [
                    sys.executable,
                    __file__,
                    "--one",
                    p,
                    str(n),
                    "1" if quiet else "0",
                    "--t-sim",
                    str(a.t_sim),
                ]
                res = subprocess.run(cmd, capture_output=True, text=True, check=True)
                rows.append(json.loads(res.stdout))
                print(json.dumps(rows[-1]), file=sys.stderr)
    print(
        f"Machine: {platform.processor() or platform.machine()}, {platform.python_version()}, "
        f"numpy {np.__version__}; {a.t_sim} simulated s per case, dt = 0.01 s\n"
    )
    print(
        "| protocol | n | start | init (s) | wall per sim-s (s) | steps/s | us per robot-step |"
        " activations | remaps | peak RSS (MB) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['protocol']} | {r['n']} | {'on formation (quiet)' if r['quiet'] else 'random'}"
            f" | {r['init_s']:.2f} | {r['wall_per_sim_s']:.3f} | {r['steps_per_s']:.0f} | "
            f"{r['us_per_robot_step']:.1f} | {r['activations']} | {r['remaps']} | "
            f"{r['peak_rss_mb']:.0f} |"
        )


if __name__ == "__main__":
    main()
