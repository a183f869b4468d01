"""Benchmark the centralised reference and the shape error: wall time and gap to exact.

For each n: a random formation (``random_formation``, spacing 10 m,
connected under 20 m) and two starts,

* ``spread``: random connected points in a square holding about 12
  neighbours per robot within 20 m (as in ``bench_ch2.py``), so that the
  start and the formation differ in shape and position;
* ``near``: the formation shuffled, shifted by (37, -12) m and perturbed by
  Gaussian noise of 3 m per axis.

Both :func:`centralised_reference` (``total_length``) and
:func:`best_fit_assignment` (``rms``) run with ``method="auto"`` (what a
caller gets).  Up to ``--exact-max`` the other method runs too, and the
table gives the sparse result's relative gap ``sparse / exact - 1`` (the
exact method uses its 8 restarts, the sparse one its default 2).

Usage::

    python benchmarks/bench_reference.py                 # n = 100 ... 10000
    python benchmarks/bench_reference.py --sizes 300 2000 --exact-max 2000
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time

import numpy as np
import scipy

from swarmshaper import formations as fm
from swarmshaper.protocols.reference import (
    EXACT_MAX_PAIRS,
    best_fit_assignment,
    centralised_reference,
)

FUNCTIONS = {
    "centralised_reference": (centralised_reference, "total_length"),
    "best_fit_assignment": (best_fit_assignment, "rms"),
}


def _case(n: int, scenario: str, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``(start, formation)`` of one benchmark case."""
    rng = np.random.default_rng(seed)
    formation = fm.random_formation(n, spacing=10.0, connect_range=20.0, rng=rng)
    if scenario == "spread":
        region = math.sqrt(n * math.pi * 20.0**2 / 12.0)
        start = fm.random_connected_points(n, region=region, connect_range=20.0, rng=rng)
    else:
        start = formation[rng.permutation(n)] + np.array([37.0, -12.0])
        start = start + rng.normal(0.0, 3.0, start.shape)
    return start, formation


def _run(fn_name: str, start: np.ndarray, formation: np.ndarray, method: str) -> tuple:
    fn, field = FUNCTIONS[fn_name]
    t0 = time.perf_counter()
    res = fn(start, formation, method=method)
    return res.method, time.perf_counter() - t0, float(getattr(res, field))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 300, 1000, 3000, 10000])
    ap.add_argument(
        "--scenarios", nargs="+", choices=["spread", "near"], default=["spread", "near"]
    )
    ap.add_argument("--functions", nargs="+", choices=list(FUNCTIONS), default=list(FUNCTIONS))
    ap.add_argument(
        "--exact-max",
        type=int,
        default=1000,
        help="also run the other method (and report the gap) up to this n (default 1000)",
    )
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()

    print(
        f"python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
        f"{os.cpu_count()} cores; auto = exact while n*m <= {EXACT_MAX_PAIRS}"
    )
    print()
    print("| n | start | function | method | wall s | value | gap to exact |")
    print("|---:|---|---|---|---:|---:|---:|")
    for n in args.sizes:
        for scenario in args.scenarios:
            start, formation = _case(n, scenario, args.seed)
            for fn_name in args.functions:
                rows = [_run(fn_name, start, formation, "auto")]
                if n <= args.exact_max:
                    other = "sparse" if rows[0][0] == "exact" else "exact"
                    rows.append(_run(fn_name, start, formation, other))
                exact = next((v for meth, _, v in rows if meth == "exact"), None)
                for meth, wall, value in rows:
                    gap = "" if exact is None or meth == "exact" else f"{value / exact - 1:.2e}"
                    if exact == 0.0 and meth != "exact":
                        gap = f"{value:.2e} (abs)"
                    cells = [str(n), scenario, fn_name, meth, f"{wall:.2f}", f"{value:.6g}", gap]
                    print("| " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
