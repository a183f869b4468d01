"""Benchmark of ch3-scalable-plus at scale: step cost, convergence, per-activation cost.

For each team size n (random connected start at the Section 3.6 density,
:func:`~swarmshaper.experiments.ch3.random_scenario`, stop rule
``converged``) and seed, one run is stepped with
:class:`~swarmshaper.engine.simulation.Simulation`.  Reported per case:

* wall time per simulated second and per robot-step (us);
* time to convergence, or the final ``lattice_defects`` and connectivity at
  t_max;
* the protocol's cost per activation: the wall time of the brain's decision
  phase (``decide_batch``) divided by the activations (every robot every
  step), and the mean time of one call of each kind of local work at a fixed
  neighbourhood size ``k`` (``--k``, default 6): Protocol 3.5.1
  (``ScalableMapper.edge_plan``, run when a robot's neighbour set changed)
  and the grain rule (``GrainRule.plan``).  The local work must not grow
  with n.

Usage::

    python benchmarks/bench_ch3.py --sizes 9 100 1000 --seeds 0 1 --t-max 60
    python benchmarks/bench_ch3.py --sizes 10000 --seeds 0 --t-max 60

Prints a markdown table.  Run one benchmark at a time (single core).
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict

import numpy as np

from swarmshaper.engine.simulation import Simulation
from swarmshaper.experiments.ch3 import random_scenario, thesis_scenario


def _instrument(brain) -> dict:
    """Wrap the brain's decision phase and its two kinds of local work with timers.

    The kinds are timed where they are pure functions of one robot's sensed
    displacements (``d``, ``(k, 2)``): Protocol 3.5.1 (``mapper.edge_plan``)
    and the grain rule (``grain.plan``), each per neighbourhood size k.
    """
    stats = {"batch_s": 0.0, "rows": 0, "runs": defaultdict(lambda: [0, 0.0])}
    batch0 = brain.decide_batch

    def decide_batch(batch, rows, memories, workspace):
        t = time.perf_counter()
        out = batch0(batch, rows, memories, workspace)
        stats["batch_s"] += time.perf_counter() - t
        stats["rows"] += int(rows.size)
        return out

    def timed(fn, kind):
        def wrapper(d):
            t = time.perf_counter()
            out = fn(d)
            cell = stats["runs"][(kind, len(d))]
            cell[0] += 1
            cell[1] += time.perf_counter() - t
            return out

        return wrapper

    brain.decide_batch = decide_batch
    brain.mapper.edge_plan = timed(brain.mapper.edge_plan, "protocol")
    if getattr(brain, "grain", None) is not None:
        brain.grain.plan = timed(brain.grain.plan, "grain")
    return stats


def bench_one(n: int, seed: int, t_max: float, k_fixed: int, options: dict | None) -> dict:
    if n == 9:
        sc = thesis_scenario(
            "ch3-scalable-plus", seed=seed, t_max=t_max, rule="converged", options=options
        )
    else:
        sc = random_scenario(n, seed=seed, t_max=t_max, options=options)
    sim = Simulation.from_scenario(sc)
    t0 = time.perf_counter()
    sim.reset()
    brain = sim._groups[0].brain
    stats = _instrument(brain)
    t_reset = time.perf_counter() - t0
    t1 = time.perf_counter()
    steps = 0
    robot_steps = 0
    while not sim.done:
        robot_steps += sim.world.n
        sim.step()
        steps += 1
    wall = time.perf_counter() - t1
    m = sim.measures()
    runs = stats["runs"]
    total_runs = sum(c[0] for c in runs.values())
    total_run_s = sum(c[1] for c in runs.values())
    per_k = {}
    for kind in ("protocol", "grain"):
        nk, tk = runs.get((kind, k_fixed), [0, 0.0])
        per_k[kind] = (1e6 * tk / nk if nk else float("nan"), nk)
    return {
        "n": n,
        "seed": seed,
        "sim_s": sim.t,
        "wall_s": wall,
        "reset_s": t_reset,
        "wall_per_sim_s": wall / max(sim.t, 1e-9),
        "us_robot_step": 1e6 * wall / max(robot_steps, 1),
        "converged": bool(m["lattice_converged"]),
        "t_converged": m["t_converged"],
        "defects": int(m["lattice_defects"]),
        "connected": bool(m["connected"]),
        "connected_throughout": bool(m["connected_throughout"]),
        "us_per_activation": 1e6 * stats["batch_s"] / max(stats["rows"], 1),
        "runs": total_runs,
        "us_per_run": 1e6 * total_run_s / max(total_runs, 1),
        "us_protocol_k": per_k["protocol"][0],
        "protocol_k": per_k["protocol"][1],
        "us_grain_k": per_k["grain"][0],
        "grain_k": per_k["grain"][1],
    }


def _fmt(v, nd=1) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return "nan" if np.isnan(v) else f"{v:.{nd}f}"
    return str(v)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[9, 100, 1000])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--t-max", type=float, default=60.0)
    ap.add_argument("--k", type=int, default=6, help="neighbourhood size of the per-run cost")
    ap.add_argument(
        "--grain", choices=["majority", "off"], default=None, help="ch3-scalable-plus grain option"
    )
    ap.add_argument(
        "--options", type=json.loads, default={}, help="ch3-scalable-plus options, JSON"
    )
    args = ap.parse_args(argv)
    options = dict(args.options)
    if args.grain:
        options["grain"] = args.grain
    options = options or None
    head = (
        "| n | seed | wall s / sim s | us / robot-step | converged at (s) | defects | "
        f"connected | us / activation | runs | us / run | us / 3.5.1 run at k={args.k} | "
        f"us / grain run at k={args.k} |"
    )
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    rows = []
    for n in args.sizes:
        for seed in args.seeds:
            r = bench_one(n, seed, args.t_max, args.k, options)
            rows.append(r)
            conv = _fmt(r["t_converged"], 2) if r["converged"] else f"no ({_fmt(r['sim_s'], 0)})"
            print(
                f"| {n} | {seed} | {_fmt(r['wall_per_sim_s'], 2)} | {_fmt(r['us_robot_step'])} | "
                f"{conv} | {r['defects']} ({100 * r['defects'] / n:.1f}%) | "
                f"{'yes' if r['connected_throughout'] else ('end' if r['connected'] else 'no')} | "
                f"{_fmt(r['us_per_activation'], 2)} | {r['runs']} | {_fmt(r['us_per_run'], 0)} | "
                f"{_fmt(r['us_protocol_k'], 0)} ({r['protocol_k']}) | "
                f"{_fmt(r['us_grain_k'], 0)} ({r['grain_k']}) |",
                flush=True,
            )
    by_n: dict[int, list[dict]] = defaultdict(list)
    for r in rows:
        by_n[r["n"]].append(r)
    if len(args.seeds) > 1:
        print()
        print("| n | converged | mean t_conv (s) | mean defects | wall s / sim s |")
        print("|---|---|---|---|---|")
        for n, rs in by_n.items():
            ok = [r for r in rs if r["converged"]]
            tc = np.mean([r["t_converged"] for r in ok]) if ok else float("nan")
            print(
                f"| {n} | {len(ok)}/{len(rs)} | {_fmt(float(tc), 2)} | "
                f"{np.mean([r['defects'] for r in rs]):.1f} | "
                f"{np.mean([r['wall_per_sim_s'] for r in rs]):.2f} |"
            )


if __name__ == "__main__":
    main()
