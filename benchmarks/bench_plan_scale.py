"""Planning at scale (issue 20, part 7): the precomputed roadmap against ``plan()`` and OMPL.

Scenes are ``bench_ch6.make_scene``'s (n discs, radius uniform in [1, 3] m,
centres uniform in a square of side 4 sqrt(n) m, start and goal 1 m outside
opposite corners; scene k of size n has seed ``1000 n + k``).  Per scene:

* the landed ``plan()`` (``--landed all``; ``first`` runs it on the first
  scene of each size only, ``none`` skips it): with ``--landed-src DIR`` the
  source tree of the landed commit (``git archive <commit> src | tar -x -C
  DIR``) runs in a child process with ``PYTHONPATH=DIR/src``; without it, this
  tree's ``plan()`` searching one circle at a time (the landed search, on
  preprocessing tested to give identical values);
* ``plan()`` as it is now (tiles of circles, batched preprocessing);
* :class:`~swarmshaper.planning.roadmap.Roadmap`: the build, then the corner
  query and ``--queries`` more between random free points of the square
  (seeded), each timed; the corner query's length is compared with ``plan()``'s
  (relative difference, must be <= 1e-9) and so is the sequence of circles the
  path runs along; ``--check-queries`` also runs ``plan()`` on the extra
  queries and compares them;
* OMPL's BIT* and Informed RRT* on the corner query with ``bench_ch6``'s exact
  segment-vs-disc motion validator (``--budget`` s, then ``--simplify`` s),
  every path re-checked exactly; ratio OMPL / ours.

Usage::

    python benchmarks/bench_plan_scale.py --sizes 1000 --scenes 5 --check-queries
    python benchmarks/bench_plan_scale.py --sizes 5000 --scenes 3
    python benchmarks/bench_plan_scale.py --sizes 10000 --scenes 2 --landed first

Prints one Markdown row per scene and a summary per size to stdout, progress to
stderr, and with ``--csv PATH`` one row per scene.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from bench_ch6 import (  # noqa: E402 (the sibling benchmark, not a package)
    DEPTH_TOL,
    PLANNERS,
    DiscWorld,
    machine_info,
    make_scene,
    ompl_version,
    run_ompl,
)

from swarmshaper.planning import Arc, plan  # noqa: E402
from swarmshaper.planning.api import PlanResult  # noqa: E402
from swarmshaper.planning.roadmap import Roadmap  # noqa: E402

REL_TOL = 1e-9

_CHILD = """
import json, sys, numpy as np
from swarmshaper.planning import Arc, plan
z = np.load(sys.argv[1])
r = plan(z["start"], z["goal"], z["discs"])
circ = []
for piece in (r.path.pieces if r.path is not None else ()):
    if isinstance(piece, Arc) and abs(piece.sweep) > 1e-9:
        key = [round(piece.center[0], 9), round(piece.center[1], 9), round(piece.radius, 9)]
        if not circ or circ[-1] != key:
            circ.append(key)
print(json.dumps({"t": r.plan_time_s, "length": r.length, "circles": circ}))
"""


def landed_plan(
    sc: object, src: str | None
) -> tuple[float, float, list[tuple[float, float, float]]]:
    """Time, length and circles of the landed ``plan()`` on a scene (see the module doc)."""
    if src is None:
        import swarmshaper.planning.tangent_graph as tg

        saved = tg.TILE_FROM
        tg.TILE_FROM = 1 << 62  # one circle at a time, as landed
        try:
            r = plan(sc.start, sc.goal, sc.discs)
        finally:
            tg.TILE_FROM = saved
        return r.plan_time_s, r.length, circles(r)
    with tempfile.TemporaryDirectory() as tmp:
        f = os.path.join(tmp, "scene.npz")
        np.savez(f, start=sc.start, goal=sc.goal, discs=sc.discs)
        env = dict(os.environ, PYTHONPATH=os.path.join(os.path.abspath(src), "src"))
        out = subprocess.run(
            [sys.executable, "-c", _CHILD, f], env=env, capture_output=True, text=True, check=True
        )
    res = json.loads(out.stdout.strip().splitlines()[-1])
    return res["t"], res["length"], [tuple(c) for c in res["circles"]]


def circles(res: PlanResult) -> list[tuple[float, float, float]]:
    """The circles a path runs along, in order (the 'discs touched')."""
    out: list[tuple[float, float, float]] = []
    if res.path is None:
        return out
    for piece in res.path.pieces:
        if isinstance(piece, Arc) and abs(piece.sweep) > 1e-9:
            key = (round(piece.center[0], 9), round(piece.center[1], 9), round(piece.radius, 9))
            if not out or out[-1] != key:
                out.append(key)
    return out


def rel(a: float, b: float) -> float:
    """Relative difference of two lengths (0 when both are infinite)."""
    if math.isinf(a) and math.isinf(b):
        return 0.0
    return abs(a - b) / max(abs(a), 1e-300)


def free_points(discs: np.ndarray, side: float, k: int, seed: int) -> np.ndarray:
    """``k`` random points of the square at least 1e-3 m outside every disc."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < k:
        p = rng.uniform(0.0, side, 2)
        if float((np.hypot(*(discs[:, :2] - p).T) - discs[:, 2]).min()) > 1e-3:
            out.append(p)
    return np.array(out).reshape(-1, 2)


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 5000, 10000])
    ap.add_argument("--scenes", type=int, default=2, help="scenes per size")
    ap.add_argument("--queries", type=int, default=5, help="extra roadmap queries per scene")
    ap.add_argument("--landed", choices=("all", "first", "none"), default="all")
    ap.add_argument("--landed-src", default=None, help="source tree of the landed commit")
    ap.add_argument("--check-queries", action="store_true", help="plan() on the extra queries too")
    ap.add_argument("--no-ompl", action="store_true")
    ap.add_argument("--budget", type=float, default=1.0, help="OMPL solve budget (s)")
    ap.add_argument("--simplify", type=float, default=0.25, help="OMPL simplification (s)")
    ap.add_argument("--csv", default=None)
    return ap.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    info = machine_info()
    use_ompl = not args.no_ompl and ompl_version() is not None
    if use_ompl:
        from ompl import util as ou

        ou.setLogLevel(ou.LogLevel.LOG_ERROR)
        ou.RNG.setSeed(12345)
    print(f"command: python benchmarks/bench_plan_scale.py {' '.join(sys.argv[1:])}")
    for k, v in info.items():
        print(f"- {k}: {v}")
    print(f"- load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"- OMPL: {ompl_version() if use_ompl else 'not used'}")
    print()
    print(f"- landed plan(): {args.landed_src or 'this tree, one circle at a time'}")
    print()
    head = (
        "| n | scene | landed plan() s | plan() s | roadmap build s | query s (corner) "
        "| query s (median, max of extra) | length m | rel. diff plan(), roadmap "
        "| same circles | extra checked | " + " | ".join(f"{p} OMPL/ours" for p in PLANNERS) + " |"
    )
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    rows: list[dict[str, object]] = []
    t_all = time.perf_counter()
    for n in args.sizes:
        for s_i in range(args.scenes):
            sc = make_scene(n, s_i)
            side = 4.0 * math.sqrt(n)
            row: dict[str, object] = {"n": n, "scene": s_i, "seed": sc.seed}
            landed = None
            if args.landed == "all" or (args.landed == "first" and s_i == 0):
                print(f"n={n} scene={s_i}: landed plan() ...", file=sys.stderr, flush=True)
                landed = landed_plan(sc, args.landed_src)
                row["landed_s"] = landed[0]
            print(f"n={n} scene={s_i}: plan() ...", file=sys.stderr, flush=True)
            now = plan(sc.start, sc.goal, sc.discs)
            row["plan_s"] = now.plan_time_s
            print(f"n={n} scene={s_i}: roadmap ...", file=sys.stderr, flush=True)
            rm = Roadmap(sc.discs)
            row["build_s"] = rm.build_time_s
            row["nodes"], row["edges"] = rm.n_nodes, rm.n_edges
            ours = rm.plan(sc.start, sc.goal)
            row["query_s"] = ours.plan_time_s
            row["length"] = ours.length
            if landed is not None:
                row["rel_diff_plan"] = rel(landed[1], now.length)
                row["rel_diff"] = rel(landed[1], ours.length)
                row["same_circles"] = landed[2] == circles(now) == circles(ours)
            pts = free_points(sc.discs, side, 2 * args.queries, seed=sc.seed + 7)
            qt, checked, worst = [], 0, 0.0
            for a, b in zip(pts[0::2], pts[1::2], strict=True):
                r = rm.plan(a, b)
                qt.append(r.plan_time_s)
                if args.check_queries:
                    worst = max(worst, rel(plan(a, b, sc.discs).length, r.length))
                    checked += 1
            row["extra_median_s"] = float(np.median(qt)) if qt else math.nan
            row["extra_max_s"] = float(np.max(qt)) if qt else math.nan
            row["extra_checked"] = checked
            row["extra_worst_rel"] = worst
            if use_ompl:
                world = DiscWorld(sc.discs)
                for p in PLANNERS:
                    print(f"n={n} scene={s_i}: OMPL {p} ...", file=sys.stderr, flush=True)
                    o = run_ompl(
                        sc, world, p, "exact", budget=args.budget, simplify_s=args.simplify,
                        resolution=0.1,
                    )  # fmt: skip
                    ok = o.success and o.depth_simplified <= DEPTH_TOL
                    row[f"{p}_ratio"] = o.length_simplified / ours.length if ok else math.nan
                    row[f"{p}_ok"] = ok
            rows.append(row)

            def f(key: str, spec: str = ".3g", row: dict[str, object] = row) -> str:
                v = row.get(key)
                return (
                    "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:{spec}}"
                )

            ompl_cells = " | ".join(
                f(f"{p}_ratio", ".4f") if row.get(f"{p}_ok") else ("fail" if use_ompl else "-")
                for p in PLANNERS
            )
            extra = f"{checked}, worst {worst:.1e}" if checked else "-"
            print(
                f"| {n} | {s_i} | {f('landed_s')} | {f('plan_s')} | {f('build_s')} | "
                f"{f('query_s')} | {f('extra_median_s')}, {f('extra_max_s')} | "
                f"{f('length', '.3f')} | {f('rel_diff_plan', '.1e')}, {f('rel_diff', '.1e')} | "
                f"{row.get('same_circles', '-')} | {extra} | "
                f"{ompl_cells} |",
                flush=True,
            )
    print()
    for n in args.sizes:
        rs = [r for r in rows if r["n"] == n]
        q = [r["query_s"] for r in rs] + [r["extra_median_s"] for r in rs]
        qmax = max([r["query_s"] for r in rs] + [r["extra_max_s"] for r in rs])
        ld = [r["landed_s"] for r in rs if "landed_s" in r]
        diffs = [r[k] for r in rs for k in ("rel_diff", "rel_diff_plan") if k in r]
        print(
            f"n={n}: roadmap query median {np.median(q):.3f} s, max {qmax:.3f} s; build median "
            f"{np.median([r['build_s'] for r in rs]):.2f} s; plan() median "
            f"{np.median([r['plan_s'] for r in rs]):.2f} s; landed plan() median "
            f"{(np.median(ld) if ld else math.nan):.2f} s over {len(ld)} scene(s); "
            f"max rel. length diff {max(diffs) if diffs else math.nan:.1e}"
        )
    print(f"\ntotal {time.perf_counter() - t_all:.0f} s")
    if args.csv:
        keys = sorted({k for r in rows for k in r})
        with open(args.csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=keys)
            w.writeheader()
            w.writerows(rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
