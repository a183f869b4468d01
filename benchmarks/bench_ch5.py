"""Chapter 5 at scale: the cost of the avoidance stages, heading cones against barriers.

Usage::

    .venv/bin/python benchmarks/bench_ch5.py                      # the docs/PERFORMANCE.md table
    .venv/bin/python benchmarks/bench_ch5.py --sizes 6 200 --solvers exact-2d daqp-direct
    .venv/bin/python benchmarks/bench_ch5.py --sizes 1000 --sim-time 1.0 --no-solvers

Each case is ``examples/ch5-leaders.toml`` (``ch5-leader-follower`` followers
on two-wheeled robots, body radius 0.5 m, wheel base 1 m, wheel limit 1 m/s,
increment limit 0.1 m/s per period, dt = 0.05 s, R = 20 m) scaled to n
followers around M leaders (1 leader at 6 followers, 2 at 50, 3 at 200, 5 at
1000, on a circle of 1.5 m about the origin): the corner range is
``max(4, 2.5 n / (2 pi))`` m (neighbouring corners at least 2.5 m apart), the
arena a square of half side ``corner range + 10`` m, and the followers start
at random non-overlapping places (bodies at least 0.2 m apart) in the ring
of width 10 m about the corner circle, with random headings, so that they
meet each other on their way in.  The start is drawn once per size and is
the same for every stage.  Each stage runs with R' = 2 m and a margin of
0.2 m (the example's cones).

For each size it runs: no avoidance; ``heading-cones``; ``barrier-certificates``
with its default solver; and (unless ``--no-solvers``) the barrier stage with
every solver of ``--solvers``.  Reported: the wall time per simulated second
(the whole step), the stage's own cost per robot per step (the stage object's
``apply`` is wrapped with a timer; every robot the stage filters counts,
leaders included), and for the barriers the QPs solved per step (robots whose
nominal command broke a barrier row), the time per QP (the stage's
``_solve`` wrapped the same way, divided by the QPs it solved: everything
the QP path costs, the batched closed form of ``exact-2d`` included), the
time per solver call alone (the general solvers: the per-robot solver
function, after one warm-up call), the infeasible QPs and the collisions
(``collisions`` of the run's measures).  Output is a Markdown table on stdout.
"""

from __future__ import annotations

import argparse
import copy
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from swarmshaper.build import build_simulation
from swarmshaper.engine.safety import SAFETY, SafetyContext
from swarmshaper.scenario import scenario_from_dict
from swarmshaper.tomlfile import read_toml

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "ch5-leaders.toml"
LEADERS = {6: 1, 50: 2, 200: 3, 1000: 5}
ALL_SOLVERS = ("exact-2d", "daqp-direct", "daqp", "quadprog", "osqp", "clarabel")


def leaders_for(n: int) -> int:
    """M for n followers (1-5, growing with n)."""
    return LEADERS.get(n, int(np.clip(round(np.log10(max(n, 1))) + 1, 1, 5)))


def layout(n: int, seed: int) -> dict[str, Any]:
    """The scenario table of n followers (see the module docstring)."""
    rng = np.random.default_rng(seed)
    m = leaders_for(n)
    a = 2 * np.pi * np.arange(m) / m
    lead = np.zeros((1, 2)) if m == 1 else 1.5 * np.stack([np.cos(a), np.sin(a)], axis=1)
    rc = max(4.0, 2.5 * n / (2 * np.pi))
    half = rc + 10.0
    r, gap = 0.5, 1.2  # bodies and the least centre distance at the start
    lo, hi = max(3.0, rc - 5.0), rc + 5.0
    placed = np.array(lead)
    out = []
    while len(out) < n:
        p = rng.uniform(-hi, hi, 2)
        if not lo <= np.hypot(*p) <= hi or np.any(np.abs(p) > half - r):
            continue
        if np.min(np.hypot(*(placed - p).T)) < gap:
            continue
        placed = np.vstack([placed, p])
        out.append(p)
    raw = copy.deepcopy(read_toml(EXAMPLE))
    raw["seed"] = seed
    raw["leaders"]["positions"] = lead.tolist()
    raw["robots"].update(
        count=n,
        init="positions",
        positions=np.array(out).tolist(),
        headings=rng.uniform(-np.pi, np.pi, n).tolist(),
    )
    raw["formation"]["corner_range"] = float(rc)
    raw["arena"]["bounds"] = [-half, -half, half, half]
    raw.pop("safety")
    return raw


class _Timer:
    """Wraps a bound method: total seconds spent in it."""

    def __init__(self, fn, count=None) -> None:
        self.fn, self.count, self.seconds, self.rows = fn, count, 0.0, 0

    def __call__(self, *args, **kw):
        t = time.perf_counter()
        res = self.fn(*args, **kw)
        self.seconds += time.perf_counter() - t
        if self.count is not None:
            self.rows += self.count(args)
        return res


def run_case(raw: dict[str, Any], stage: str, solver: str | None, sim_time: float) -> dict:
    """One run; the stage's and the QPs' timings."""
    raw = copy.deepcopy(raw)
    raw["stop"] = {"rule": "t-max", "t_max": sim_time}
    sc = scenario_from_dict(raw)
    sim = build_simulation(sc)
    st = None
    if stage != "none":
        dyn = sc.dynamics.options
        ctx = SafetyContext(
            sc.sensing.range,
            sim.dt,
            sc.formation,
            sc.robot_radius,
            wheel_base=dyn.wheel_base,
            max_wheel_speed=dyn.max_wheel_speed,
        )
        cls = SAFETY.get(stage)
        opts: dict[str, Any] = {"range": 2.0, "margin": 0.2}
        if solver is not None:
            opts["solver"] = solver
        st = cls(ctx, cls.Options(**opts))
        st.apply = _Timer(st.apply, count=lambda args: args[0].n)
        if hasattr(st, "_solve"):
            st._solve = _Timer(st._solve)
        if getattr(st, "_qp", None) is not None:
            st._qp = _Timer(st._qp)
            st._qp(np.eye(2), np.ones(2), np.zeros(2))  # warm-up call, not counted
            st._qp.seconds = 0.0
        sim.safety = [st]
    sim.reset()
    t0 = time.perf_counter()
    out = sim.run()
    wall = time.perf_counter() - t0
    metrics = sim.measures()  # not result_of: its centralised reference is O(n^3)
    row = {
        "wall_per_sim_s": wall / out.sim_time,
        "steps": out.steps,
        "collisions": metrics.get("collisions"),
        "stage_us": None,
        "qp_per_step": None,
        "us_per_qp": None,
        "us_per_call": None,
        "infeasible": None,
    }
    if st is not None:
        row["stage_us"] = 1e6 * st.apply.seconds / max(1, st.apply.rows)
        if hasattr(st, "stats"):
            q = st.stats["qp"]
            row["qp_per_step"] = q / max(1, out.steps)
            row["us_per_qp"] = 1e6 * st._solve.seconds / q if q else None
            if getattr(st, "_qp", None) is not None and q:
                row["us_per_call"] = 1e6 * st._qp.seconds / q
            row["infeasible"] = st.stats["infeasible"]
    return row


def _fmt(v: Any, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[6, 50, 200, 1000])
    p.add_argument(
        "--sim-time",
        type=float,
        default=None,
        help="simulated seconds per run (default 20, 10, 5 and 1 s at 6, 50, 200, 1000)",
    )
    p.add_argument("--solvers", nargs="+", default=list(ALL_SOLVERS), choices=ALL_SOLVERS)
    p.add_argument("--no-solvers", action="store_true", help="only the default solver")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    default_t = {6: 20.0, 50: 10.0, 200: 5.0, 1000: 1.0}
    print(
        f"Machine: {platform.machine()}, Python {platform.python_version()}, "
        f"numpy {np.__version__}; seed {a.seed}\n"
    )
    print(
        "| followers | leaders | sim s | stage | solver | wall per sim-s (s) "
        "| stage us per robot-step | QPs per step | us per QP | us per solver call "
        "| infeasible | collisions |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for n in a.sizes:
        raw = layout(n, a.seed)
        t = a.sim_time if a.sim_time is not None else default_t.get(n, 2.0)
        cases: list[tuple[str, str | None]] = [
            ("none", None),
            ("heading-cones", None),
            ("barrier-certificates", None),
        ]
        if not a.no_solvers:
            default = SAFETY.get("barrier-certificates").Options().solver
            cases += [("barrier-certificates", s) for s in a.solvers if s != default]
        for stage, solver in cases:
            r = run_case(raw, stage, solver, t)
            shown = solver or ("default" if stage == "barrier-certificates" else "-")
            print(
                f"| {n} | {leaders_for(n)} | {t:g} | {stage} | {shown} "
                f"| {r['wall_per_sim_s']:.3f} | {_fmt(r['stage_us'], '.1f')} "
                f"| {_fmt(r['qp_per_step'], '.1f')} | {_fmt(r['us_per_qp'], '.1f')} "
                f"| {_fmt(r['us_per_call'], '.1f')} "
                f"| {_fmt(r['infeasible'], 'd')} | {r['collisions']} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
