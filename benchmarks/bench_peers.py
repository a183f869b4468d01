"""Cost per robot-step of the ``mse`` port and of the authors' code, in one run (issue 19, part 6).

Mean-shift exploration (G. Sun, R. Zhou, Z. Ma et al., Nature Communications 14, 3476,
2023): the authors' MATLAB code (github.com/WindyLab/Shape-assembly-code, MIT licence
per its README) builds an image-sized array per robot every step; the port
(``protocol = "mse"``) works on each robot's windows.  This script measures both on
the same machine, in one invocation, on the same shape (``--shape``, default the
letter R), from the same start:

1. For each n of ``--octave-n`` (default 50 and 100), the authors' code runs in GNU
   Octave through ``benchmarks/mse_octave.py`` for ``--t`` simulated seconds (seed
   ``--seed``), under ``nice -n 10``.  Its cost is the harness's ``octave_loop_s``:
   ``tic``/``toc`` inside Octave around the authors' control loop (every step's
   neighbours, negotiation, commands, motion, metrics and recording; start-up,
   initialisation and export are outside it).
2. The port starts from that run's start positions, on the same grey image and cell,
   with its own informed robots and heading beliefs (seed ``--seed``), and runs the
   same number of steps.  Its cost is the whole engine step (``sim.step()``: sensing,
   messages, control, the region measures, the recorder, the plant), and, separately,
   the protocol's ``control`` alone (wrapped on the instance).
3. For each n of ``--port-n`` (default 1000) and each duration of ``--t-port`` (default
   1 s and 4 s: the first second, and the whole assembly), the port alone, from
   a jittered square lattice at the authors' start spacing (r_sense / (1.5 sqrt 2) =
   1.18 m, jitter +-0.21 m, as ``Lib_InitialFunctions.m`` spaces its start) centred on
   the target point.  The issue's target is at most 20 us per robot-step at n = 1000.

The printed table gives us per robot-step and the ratio Octave / port (engine step) at
the same n.  The grey image comes from the user's copy of the authors' code
(``--code`` or ``$SWARMSHAPER_MSE_CODE``), through the harness.

Usage::

    export SWARMSHAPER_MSE_CODE=path/to/Shape-assembly-code
    .venv/bin/python benchmarks/bench_peers.py                # R; Octave 50, 100; port 1000
    .venv/bin/python benchmarks/bench_peers.py --t 0.5 --json out/bench_peers.json
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
HARNESS = ROOT / "benchmarks" / "mse_octave.py"


def octave(code: str, shape: str, n: int, seed: int, t: float, out: Path) -> dict:
    """One harness run; returns its summary and arrays (start, grey)."""
    cmd = ["nice", "-n", "10", sys.executable, str(HARNESS), "--shape", shape, "--n", str(n)]
    cmd += ["--seed", str(seed), "--t", f"{t:g}", "--traj-every", f"{t:g}", "--out", str(out)]
    cmd += ["--code", code]
    r = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if r.returncode != 0:
        raise SystemExit(f"bench_peers: Octave run failed: {r.stderr.strip()}")
    s = json.loads((out / "summary.json").read_text())
    with np.load(out / "mse_octave.npz") as z:
        return {"summary": s, "start": z["start_pos"], "grey": z["gray"]}


def lattice_start(n: int, centre: tuple[float, float], seed: int) -> np.ndarray:
    """``(n, 2)`` a jittered square lattice at the authors' start spacing."""
    a = 2.5 / (1.5 * math.sqrt(2))
    s = a - 1.5 / 2
    k = math.ceil(math.sqrt(n))
    g = np.array([(i % k, i // k) for i in range(n)], dtype=float) * a
    g += np.random.default_rng(seed).uniform(-s / 2, s / 2, g.shape)
    return g - g.mean(axis=0) + np.asarray(centre)


def port(
    grey: np.ndarray,
    cell: float,
    start: np.ndarray,
    origin: tuple[float, float],
    steps: int,
    seed: int,
) -> dict[str, float]:
    """Seconds per step of the port: the engine step and the protocol's control."""
    from swarmshaper.build import build_simulation
    from swarmshaper.scenario import scenario_from_dict

    with tempfile.TemporaryDirectory() as tmp:
        text = "\n".join(",".join(repr(float(v)) for v in row) for row in grey) + "\n"
        (Path(tmp) / "grey.csv").write_text(text)
        raw = {
            "protocol": "mse",
            "seed": seed,
            "formation": {"image": "grey.csv", "cell": cell, "origin": list(origin)},
            "robots": {
                "count": len(start),
                "init": "positions",
                "positions": np.asarray(start).tolist(),
                "radius": 0.2,
            },
            "sensing": {"range": 2.5},
            "control": {"dt": 0.01},
            "stop": {"rule": "t-max", "t_max": (steps + 1) * 0.01},
        }
        t0 = time.perf_counter()
        sim = build_simulation(scenario_from_dict(raw, file="bench.toml", base_dir=Path(tmp)))
        setup = time.perf_counter() - t0
    brain = next(iter(sim.brains.values()))
    spent = [0.0]
    control = brain.control

    def timed(*args):
        c0 = time.perf_counter()
        out = control(*args)
        spent[0] += time.perf_counter() - c0
        return out

    brain.control = timed
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        sim.step()
    total, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {
        "step_s": total / steps,
        "step_cpu_s": cpu / steps,
        "control_s": spent[0] / steps,
        "setup_s": setup,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--code", default=os.environ.get("SWARMSHAPER_MSE_CODE"))
    ap.add_argument("--shape", default="R", help="one of the authors' five shapes")
    ap.add_argument("--octave-n", type=int, nargs="*", default=[50, 100])
    ap.add_argument("--port-n", type=int, nargs="*", default=[1000])
    ap.add_argument("--t", type=float, default=1.0, help="simulated seconds timed")
    ap.add_argument(
        "--t-port",
        type=float,
        nargs="+",
        default=[1.0, 4.0],
        help="simulated seconds timed for the port-only sizes (one row each)",
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    if not a.code:
        print("bench_peers: --code or SWARMSHAPER_MSE_CODE (the authors' code)", file=sys.stderr)
        return 2
    rows = []
    grey = None
    with tempfile.TemporaryDirectory() as tmp:
        for n in a.octave_n:
            oc = octave(a.code, a.shape, n, a.seed, a.t, Path(tmp) / f"n{n}")
            s = oc["summary"]
            grey, ref = oc["grey"], (s["reference"]["x"], s["reference"]["y"])
            p = port(grey, s["cell"], oc["start"], ref, s["steps"], a.seed)
            rows.append(
                {
                    "n": n,
                    "steps": s["steps"],
                    "cell": s["cell"],
                    "start": "the authors' (Octave seed)",
                    "octave_us": s["octave_loop_s"] / (s["steps"] * n) * 1e6,
                    "octave_loop_s": s["octave_loop_s"],
                    "octave_cpu_s": s["octave_cpu_s"],
                    "octave_wall_s": s["octave_wall_s"],
                    "port_us": p["step_s"] / n * 1e6,
                    "port_cpu_us": p["step_cpu_s"] / n * 1e6,
                    "control_us": p["control_s"] / n * 1e6,
                }
            )
            print(json.dumps(rows[-1]), flush=True)
        if a.port_n and grey is None:
            oc = octave(a.code, a.shape, 10, a.seed, 0.01, Path(tmp) / "grey")
            s = oc["summary"]
            grey, ref = oc["grey"], (s["reference"]["x"], s["reference"]["y"])
    black = int((grey == 0).sum())
    for n, tp in ((n, tp) for n in a.port_n for tp in a.t_port):
        cell = math.sqrt(math.pi / 4 * n / black) * 1.5
        k = round(tp / 0.01)
        p = port(grey, cell, lattice_start(n, ref, a.seed), ref, k, a.seed)
        rows.append(
            {
                "n": n,
                "steps": k,
                "cell": cell,
                "start": "jittered lattice",
                "octave_us": None,
                "port_us": p["step_s"] / n * 1e6,
                "port_cpu_us": p["step_cpu_s"] / n * 1e6,
                "control_us": p["control_s"] / n * 1e6,
            }
        )
        print(json.dumps(rows[-1]), flush=True)
    print()
    print(f"shape {a.shape}, from t = 0, seed {a.seed}")
    print(
        "| n | steps | cell (m) | start | authors' code in Octave: control loop, us per robot-step "
        "(process CPU / wall) | port: engine step, us per robot-step (CPU) | of which "
        "control | Octave / port |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        if r["octave_us"] is None:
            oc = ratio = "--"
        else:
            share = r["octave_cpu_s"] / r["octave_wall_s"]
            oc = f"{r['octave_us']:,.0f} ({share:.2f})"
            ratio = f"{r['octave_us'] / r['port_us']:,.0f}"
        print(
            f"| {r['n']} | {r['steps']} | {r['cell']:.3f} | {r['start']} | {oc} | "
            f"{r['port_us']:.1f} ({r['port_cpu_us']:.1f}) | {r['control_us']:.1f} | {ratio} |"
        )
    if a.json is not None:
        machine = {"python": platform.python_version(), "machine": platform.machine()}
        a.json.write_text(json.dumps({"rows": rows, "machine": machine}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
