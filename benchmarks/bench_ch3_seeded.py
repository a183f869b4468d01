"""Benchmark of ch3-scalable-seeded: step cost against n, and time to formation.

For each team size n, one run of
:func:`~swarmshaper.experiments.ch3.seeded_scenario` (random connected start
at the Section 3.6 density, the robot nearest the centroid is the seed, stop
rule ``converged``) is stepped with
:class:`~swarmshaper.engine.simulation.Simulation`.  Reported per case:

* wall time per simulated second, and per robot-step (us) of the whole step
  (sensing, motion sensor, brain, measures) and of the brain alone
  (``SeededProtocol.control``, every robot's rule vectorised); the brain's
  share must stay flat in n, since each robot's work is bounded by its
  neighbourhood;
* time to convergence (simulated s) or the final defects at ``--t-max``.

Usage::

    python benchmarks/bench_ch3_seeded.py --sizes 9 100 1000 --tau 0.01
    python benchmarks/bench_ch3_seeded.py --sizes 1000 10000 --tau 0.05 --t-max 400

Prints a markdown table.  Run one benchmark at a time.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from swarmshaper.build import build_simulation
from swarmshaper.experiments.ch3 import seeded_scenario
from swarmshaper.runner import result_of


def _case(n: int, seed: int, tau: float, t_max: float) -> dict:
    sc = seeded_scenario(n, seed=seed, tau=tau, t_max=t_max, record_every=max(1, n // 20))
    t0 = time.perf_counter()
    sim = build_simulation(sc)
    build_s = time.perf_counter() - t0
    brain = sim._default_brain
    spent = [0.0]
    control0 = brain.control

    def control(batch, memories, workspace):
        t = time.perf_counter()
        out = control0(batch, memories, workspace)
        spent[0] += time.perf_counter() - t
        return out

    brain.control = control
    t1 = time.perf_counter()
    steps = 0
    while not sim.done:
        sim.step()
        steps += 1
    run_s = time.perf_counter() - t1
    m = result_of(sc, sim, sim.output()).metrics
    robot_steps = steps * n
    return {
        "n": n,
        "seed": seed,
        "build_s": build_s,
        "run_s": run_s,
        "sim_s": sim.t,
        "us_step": 1e6 * run_s / robot_steps,
        "us_brain": 1e6 * spent[0] / robot_steps,
        "converged": m.get("converged"),
        "t_converged": m.get("t_converged"),
        "defects": m.get("lattice_defects"),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[9, 100, 1000])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tau", type=float, default=0.01)
    ap.add_argument("--t-max", type=float, default=200.0)
    args = ap.parse_args()
    print(
        f"python {platform.python_version()}, numpy {np.__version__}, {os.cpu_count()} cores; "
        f"ch3-scalable-seeded, tau {args.tau:g} s, seed {args.seed}, t_max {args.t_max:g} s"
    )
    print()
    print(
        "| n | build (s) | wall s / sim s | us / robot-step | of which the brain | "
        "converged at (sim s) | defects at the end |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for n in args.sizes:
        r = _case(n, args.seed, args.tau, args.t_max)
        conv = f"{r['t_converged']:.2f}" if r["converged"] else f"no ({r['sim_s']:.0f} s)"
        print(
            f"| {n} | {r['build_s']:.1f} | {r['run_s'] / max(r['sim_s'], 1e-9):.3f} | "
            f"{r['us_step']:.2f} | {r['us_brain']:.2f} | {conv} | {r['defects']} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
