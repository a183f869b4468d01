"""Initialisation (2.9) of a whole team: the current search against the one it replaced.

The scenario is ``swarmshaper bench step``'s (as in ``bench_first_step.py``):
``ch2-conflict`` on a random formation of n points (spacing 10 m, connected
under R = 20 m) from a random connected start.  The robots' t0 views are
recorded as the simulation is built (each robot's sensed displacements, as
``Ch2Protocol.arrive`` passes them), then, in one process:

* ``new``: every robot's :func:`initial_mapping` with one shared
  :class:`MapIndex` built from scratch (its build is timed separately);
* ``reference``: the implementation before issue 20 (a frozen copy below,
  ``_initial_mapping_reference``) on the same views, over every robot up to
  ``--sample`` of them and a seeded random sample beyond (it takes about
  0.1 s a robot at n = 10,000), with ``new`` timed again on that sample, the
  two alternating in blocks so that a drift in load hits both (the
  reference reads its D_{d'} from the current ``MapIndex.sets``, which
  tests/test_init_fast.py checks against the old one);
* ``agree``: own point, neighbours' points and cost identical on the sample.

Usage (docs/PERFORMANCE.md, "Initialisation (2.9)"; about 15 s and 90 s)::

    python benchmarks/bench_init.py --sizes 1000 --sample 1000
    python benchmarks/bench_init.py --sizes 10000 --sample 500
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

import swarmshaper.protocols.ch2_common as ch2_common
from swarmshaper.build import build_simulation
from swarmshaper.protocols.ch2_initialisation import MapIndex, initial_mapping

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_first_step import scenario  # noqa: E402


def _initial_mapping_reference(
    displacements: np.ndarray, D: np.ndarray, index: MapIndex
) -> tuple[int, np.ndarray, float]:
    """(2.9) as solved before issue 20 (commit 96dc88f), frozen: every candidate's
    cost matrix in one array, row/column bounds, LSAs in bound order."""
    m = D.shape[0]
    k = displacements.shape[0]
    if k == 0:
        return 0, np.empty(0, dtype=np.intp), 0.0
    nbr, count, rel = index.sets(k)
    valid = nbr >= 0
    disp = np.asarray(displacements, dtype=float)
    costs = np.empty((m, k, nbr.shape[1]))
    for a in range(0, m, 4096):
        b = min(m, a + 4096)
        diff = disp[None, :, None, :] - rel[a:b, None, :, :]
        costs[a:b] = np.einsum("cjpk,cjpk->cjp", diff, diff)
    costs[~np.broadcast_to(valid[:, None, :], costs.shape)] = np.inf
    lb_rows = costs.min(axis=2).sum(axis=1)
    col_min = costs.min(axis=1)
    lb_cols = np.partition(col_min, k - 1, axis=1)[:, :k].sum(axis=1)
    lb = np.maximum(lb_rows, lb_cols)
    order = np.lexsort((np.arange(m), lb))
    best = (np.inf, -1, np.empty(0, dtype=np.intp))
    for c in order:
        if lb[c] > best[0] + 1e-12:
            break
        cost = costs[c, :, : count[c]]
        rows, cols = linear_sum_assignment(cost)
        total = float(cost[rows, cols].sum())
        if total < best[0] - 1e-12 or (abs(total - best[0]) <= 1e-12 and c < best[1]):
            neigh = np.empty(k, dtype=np.intp)
            neigh[rows] = nbr[c, cols]
            best = (total, int(c), neigh)
    return best[1], best[2], best[0]


def team_views(n: int, seed: int) -> tuple[np.ndarray, float, list[np.ndarray]]:
    """``(D, R, displacements of every robot at t0)`` of the benchmark scenario."""
    views: list[np.ndarray] = []
    seen: dict[str, object] = {}
    real = ch2_common.initial_mapping

    def record(displacements, D, sensing_range, tree=None, index=None):
        views.append(np.array(displacements, dtype=float))
        seen.update(D=D, R=sensing_range)
        return 0, np.empty(0, dtype=np.intp), 0.0

    sc = scenario(n, seed, "ch2-conflict")
    ch2_common.initial_mapping = record  # the views only: no decision is made
    try:
        build_simulation(sc)
    finally:
        ch2_common.initial_mapping = real
    return np.asarray(seen["D"], dtype=float), float(seen["R"]), views


def build_index(D: np.ndarray, R: float, ks: set[int], sliced: bool) -> tuple[MapIndex, float]:
    t0 = time.perf_counter()
    index = MapIndex(D, R, cKDTree(D))
    for k in sorted(ks):
        if k:
            index.sliced(k) if sliced else index.sets(k)
    return index, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000])
    ap.add_argument("--sample", type=int, default=1000, help="robots timed with the reference")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    print(
        f"Machine: {platform.machine()}, Python {platform.python_version()}, "
        f"numpy {np.__version__}\n"
    )
    print(
        "| n | mean k | new: index (s) | new: all robots (s) | new total (s) "
        "| sample | reference (ms/robot) | new (ms/robot) | reference / new "
        "| reference total, extrapolated (s) | agree |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for n in a.sizes:
        D, R, views = team_views(n, a.seed)
        ks = {v.shape[0] for v in views}
        index, t_index = build_index(D, R, ks, sliced=True)
        t0 = time.perf_counter()
        for v in views:
            initial_mapping(v, D, R, index.tree, index)
        t_all = time.perf_counter() - t0

        rng = np.random.default_rng(a.seed)
        pick = np.arange(n) if n <= a.sample else np.sort(rng.choice(n, a.sample, replace=False))
        ref_index, t_ref_index = build_index(D, R, ks, sliced=False)
        t_ref = t_new = 0.0
        same = True
        for b, block in enumerate(np.array_split(pick, max(1, pick.size // 50))):
            runs = [("ref", _initial_mapping_reference), ("new", None)]
            got: dict[str, list] = {}
            for name, _ in runs if b % 2 == 0 else runs[::-1]:
                t0 = time.perf_counter()
                if name == "ref":
                    got[name] = [_initial_mapping_reference(views[i], D, ref_index) for i in block]
                    t_ref += time.perf_counter() - t0
                else:
                    got[name] = [initial_mapping(views[i], D, R, index.tree, index) for i in block]
                    t_new += time.perf_counter() - t0
            for (o1, n1, c1), (o2, n2, c2) in zip(got["ref"], got["new"], strict=True):
                same &= o1 == o2 and c1 == c2 and np.array_equal(n1, n2)
        per_ref, per_new = t_ref / pick.size, t_new / pick.size
        print(
            f"| {n} | {np.mean([v.shape[0] for v in views]):.1f} | {t_index:.2f} | {t_all:.2f} "
            f"| {t_index + t_all:.2f} | {pick.size} | {1e3 * per_ref:.2f} | {1e3 * per_new:.2f} "
            f"| {per_ref / per_new:.1f} | {t_ref_index + per_ref * n:.0f} "
            f"| {'yes' if same else 'NO'} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
