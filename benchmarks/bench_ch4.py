"""Benchmark the Chapter 4 protocols: wall time per simulated second, time per activation,
activations per robot, and the cost of a step in which no protocol runs.

Full runs: a random formation of n points (spacing 10 m, connected under
R = 35 m), a random connected start with mean sensing degree about 12,
dt = 0.01 s, 2 simulated seconds, each in a fresh process; sizes are capped
per protocol (``FULL_MAX_N``) because both decision searches visit every
point of D, so one activation costs O(N).  Time per activation in a run is
the wall time in the decision call over the number of calls.  "quiet" runs
start every robot on its formation point with an activation probability of
1e-12, so after t0 only sensing, tracking, the controller, the monitor and
the dynamics run.  A separate table times one decision on views of a random
start at the same density for every n (``--cost``).

Usage::

    python benchmarks/bench_ch4.py                 # prints Markdown tables
    python benchmarks/bench_ch4.py --sizes 8 50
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

CASES = (
    ("ch4-probabilistic", 0.06),
    ("ch4-arbitrary-plus", 0.06),
    ("ch4-arbitrary", None),
)
#: full runs from random starts only up to these sizes (the decision search
#: of both protocols visits every point of D, so an activation costs O(N))
FULL_MAX_N = {"ch4-probabilistic": 50, "ch4-arbitrary": 8, "ch4-arbitrary-plus": 200}
#: quiet runs (every robot decides once at t0) only up to these sizes
QUIET_MAX_N = {"ch4-probabilistic": 50, "ch4-arbitrary-plus": 1000}


def _activation_cost(protocol: str, n: int, samples: int = 20) -> dict:
    """Median wall time of one decision on views from a random start (fixed density)."""
    from swarmshaper import formations as fm
    from swarmshaper.engine.localview import LocalView
    from swarmshaper.engine.sensors.neighbours import SensingParams, sense
    from swarmshaper.protocols import PROTOCOLS
    from swarmshaper.protocols.ch4_arbitrary import Ch4Memory

    R = 35.0
    rng = np.random.default_rng(0)
    D = fm.random_formation(n, spacing=10.0, connect_range=R, rng=rng)
    region = math.sqrt(n * math.pi * R * R / 12.0)
    x = fm.random_connected_points(n, region=region, connect_range=R, rng=rng)
    cls = PROTOCOLS.get(protocol)
    extra = {"activation_probability": 0.06} if protocol != "ch4-arbitrary" else {}
    prot = cls.build(D, sensing_range=R, control_range=R, **extra)
    links = sense(x, SensingParams(R))
    times, sizes = [], []
    for i in rng.choice(n, size=min(samples, n), replace=False):
        a, b = links.offsets[i], links.offsets[i + 1]
        v = LocalView.make(links.displacement[a:b], own_id=int(i))
        t = time.perf_counter()
        prot.decide(v, Ch4Memory())
        times.append(time.perf_counter() - t)
        sizes.append(b - a)
    return {
        "protocol": protocol,
        "n": n,
        "ms_per_activation": 1e3 * float(np.median(times)),
        "mean_neighbours": float(np.mean(sizes)),
    }


def _case(protocol: str, act: float | None, n: int, quiet: bool, t_sim: float) -> dict:
    from swarmshaper import formations as fm
    from swarmshaper.engine.sensors.neighbours import SensingParams
    from swarmshaper.engine.simulation import EngineParams, Simulation
    from swarmshaper.engine.stop import StopParams
    from swarmshaper.protocols import PROTOCOLS

    R = 35.0
    rng = np.random.default_rng(0)
    D = fm.random_formation(n, spacing=10.0, connect_range=R, rng=rng)
    if quiet:
        start = D + rng.normal(0.0, 0.01, D.shape) + 50.0
        act = 1e-12
    else:
        region = math.sqrt(n * math.pi * R * R / 12.0)
        start = fm.random_connected_points(n, region=region, connect_range=R, rng=rng)
    extra = {} if act is None else {"activation_probability": act}
    prot = PROTOCOLS.get(protocol).build(D, sensing_range=R, control_range=R, **extra)
    spent = [0.0, 0]
    decide = prot.decide

    def timed(view, memory):
        t = time.perf_counter()
        out = decide(view, memory)
        spent[0] += time.perf_counter() - t
        spent[1] += 1
        return out

    prot.decide = timed  # type: ignore[method-assign]
    marks: list[tuple[float, float]] = []
    t0 = time.perf_counter()
    Simulation(
        start,
        prot,
        sensing=SensingParams(R),
        engine=EngineParams(dt=0.01, record_every=10),
        stop=StopParams(rule="t-max", t_max=t_sim),
        rng=np.random.default_rng(1),
        formation=D,
    ).run(lambda phase, t, total: marks.append((t, time.perf_counter())))
    wall = time.perf_counter() - t0
    (ta, wa), (tb, wb) = marks[0], marks[-1]
    steps = (tb - ta) / 0.01
    return {
        "protocol": protocol,
        "activation": act,
        "n": n,
        "quiet": quiet,
        "wall_s": wall,
        "wall_per_sim_s": (wb - wa) / (tb - ta),
        "us_per_robot_step": 1e6 * (wb - wa) / steps / n,
        "activations_per_robot": spent[1] / n,
        "ms_per_activation": 1e3 * spent[0] / max(1, spent[1]),
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[8, 50, 200, 1000])
    ap.add_argument("--t-sim", type=float, default=2.0)
    ap.add_argument("--one", nargs=4, metavar=("PROTOCOL", "ACT", "N", "QUIET"))
    ap.add_argument("--cost", nargs=2, metavar=("PROTOCOL", "N"))
    a = ap.parse_args()
    if a.cost:
        print(json.dumps(_activation_cost(a.cost[0], int(a.cost[1]))))
        return
    if a.one:
        act = None if a.one[1] == "none" else float(a.one[1])
        print(json.dumps(_case(a.one[0], act, int(a.one[2]), a.one[3] == "1", a.t_sim)))
        return
    rows = []
    jobs = [(p, act, n, False) for p, act in CASES for n in a.sizes if n <= FULL_MAX_N[p]]
    jobs += [(p, act, n, True) for p, act in CASES[:2] for n in a.sizes if n <= QUIET_MAX_N[p]]
    for p, act, n, quiet in jobs:
        cmd = [
            sys.executable,
            __file__,
            "--one",
            p,
            "none" if act is None else str(act),
            str(n),
            "1" if quiet else "0",
            "--t-sim",
            str(a.t_sim),
        ]
        res = subprocess.run(cmd, capture_output=True, text=True, check=True)
        rows.append(json.loads(res.stdout))
        print(json.dumps(rows[-1]), file=sys.stderr)
    print(
        f"Machine: {platform.machine()}, Python {platform.python_version()}, numpy "
        f"{np.__version__}; {a.t_sim} simulated s per case, dt = 0.01 s, R = 35 m\n"
    )
    print(
        "| protocol | activation probability | n | start | wall per sim-s (s) | "
        "us per robot-step | activations per robot | ms per activation | peak RSS (MB) |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        act = "always" if r["activation"] is None else f"{r['activation']:g}"
        print(
            f"| {r['protocol']} | {act} | {r['n']} | "
            f"{'on formation (quiet)' if r['quiet'] else 'random'} | "
            f"{r['wall_per_sim_s']:.3f} | {r['us_per_robot_step']:.1f} | "
            f"{r['activations_per_robot']:.1f} | {r['ms_per_activation']:.2f} | "
            f"{r['peak_rss_mb']:.0f} |"
        )


if __name__ == "__main__":
    main()
