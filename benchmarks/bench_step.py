"""The engine's step cost against the neighbour-search floor, over team sizes.

Runs ``swarmshaper bench step --on-formation --json`` (and, for the smaller sizes,
without ``--on-formation``) for each size in a fresh process and prints a Markdown
table: microseconds per robot-step, the bare ``cKDTree`` build plus
``query_pairs`` on the same positions in the same process (the floor), and
their ratio.  Targets (issue 7): on-formation steps at n = 10,000 cost at most 3 us
per robot and at most 3x the floor.

Usage::

    python benchmarks/bench_step.py --sizes 100 1000 10000 30000 --repeat 3
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys

import numpy as np


def _one(n: int, on_formation: bool, protocol: str, steps: int) -> dict:
    cmd = [
        sys.executable,
        "-m",
        "swarmshaper.cli",
        "bench",
        "step",
        "--n",
        str(n),
        "--protocol",
        protocol,
        "--steps",
        str(steps),
        "--json",
    ]
    if on_formation:
        cmd.append("--on-formation")
    out = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 1000, 10000, 30000])
    ap.add_argument(
        "--busy-max", type=int, default=1000, help="largest n run without --on-formation"
    )
    ap.add_argument("--protocol", default="ch2-conflict")
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeat", type=int, default=3, help="processes per case (median kept)")
    a = ap.parse_args()
    print(
        f"Machine: {platform.machine()}, Python {platform.python_version()}, "
        f"numpy {np.__version__}; {a.steps} timed steps per process, median of "
        f"{a.repeat} processes\n"
    )
    print("| protocol | n | start | us per robot-step | floor us per robot | ratio |")
    print("|---|---|---|---|---|---|")
    for on_formation in (True, False):
        for n in a.sizes:
            if not on_formation and n > a.busy_max:
                continue
            rows = [_one(n, on_formation, a.protocol, a.steps) for _ in range(a.repeat)]
            med = {
                k: float(np.median([r[k] for r in rows]))
                for k in ("us_per_robot_step", "floor_us_per_robot", "ratio")
            }
            print(
                f"| {a.protocol} | {n} | {'on formation' if on_formation else 'random'} | "
                f"{med['us_per_robot_step']:.3f} | {med['floor_us_per_robot']:.3f} | "
                f"{med['ratio']:.2f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
