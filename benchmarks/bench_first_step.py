"""Time to the first step: one Initialisation (2.9) per run, against the two the
drivers used to make.

Until issue 18, ``Simulation.__init__`` set the run up and every driver
(``runner.run``, the environment, the lab loops, the Chapter 3 study) called
``reset()`` again, so a run paid the Initialisation twice.  Now the drivers
step the new simulation straight away.  In one process, on the same
scenario, this times:

* ``after``: ``build_simulation`` + the first ``step()``, as a driver does
  now (one Initialisation);
* ``before``: ``build_simulation`` + ``reset()`` + the first ``step()``,
  what every driver did before, so both figures come from the same run of
  the benchmark on the same machine load.

The scenario is ``swarmshaper bench step``'s: ``ch2-conflict`` on a random
formation of n points (spacing 10 m, connected under R = 20 m) from a random
connected start.

Usage::

    python benchmarks/bench_first_step.py --sizes 1000 --repeat 2
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from swarmshaper import formations as fm
from swarmshaper.build import build_simulation
from swarmshaper.scenario import scenario_from_dict


def scenario(n: int, seed: int, protocol: str):
    rng = np.random.default_rng(seed)
    D = fm.random_formation(n, spacing=10.0, connect_range=20.0, rng=rng)
    return scenario_from_dict(
        {
            "name": f"first-step-{n}",
            "protocol": protocol,
            "seed": seed,
            "sensing": {"range": 20.0},
            "control": {"range": 18.0, "dt": 0.01},
            "formation": {"points": D.tolist()},
            "robots": {"count": n, "region": float(np.sqrt(n) * 10.0)},
            "stop": {"rule": "t-max", "t_max": 1.0},
            "record": {"every": 10_000},
            "limits": {"max_robots": max(n, 200_000), "max_points": max(n, 200_000)},
        }
    )


def time_to_first_step(sc, *, twice: bool) -> float:
    t0 = time.perf_counter()
    sim = build_simulation(sc)
    if twice:  # the drivers' second Initialisation, before issue 18
        sim.reset()
    sim.step()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000])
    ap.add_argument("--repeat", type=int, default=1, help="pairs timed per size (median kept)")
    ap.add_argument("--protocol", default="ch2-conflict")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    print(
        f"Machine: {platform.machine()}, Python {platform.python_version()}, "
        f"numpy {np.__version__}; median of {a.repeat} pair(s) per size\n"
    )
    print("| protocol | n | before: two Initialisations (s) | after: one (s) | before / after |")
    print("|---|---|---|---|---|")
    for n in a.sizes:
        sc = scenario(n, a.seed, a.protocol)
        before, after = [], []
        for k in range(a.repeat):  # alternate the order: a drift in load hits both
            pair = [(True, before), (False, after)]
            for twice, out in pair if k % 2 == 0 else pair[::-1]:
                out.append(time_to_first_step(sc, twice=twice))
        b, f = float(np.median(before)), float(np.median(after))
        print(f"| {a.protocol} | {n} | {b:.2f} | {f:.2f} | {b / f:.2f} |", flush=True)


if __name__ == "__main__":
    main()
