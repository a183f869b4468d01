"""The thesis's methods and ``region-growth`` beside ``mse`` on one region (docs/regions.md).

Every method fills the five-pointed star of ``examples/mse-region.toml`` (its image,
cell rule, heading and start: ``robots.count`` robots drawn connected in a 10 m
square about the arena's origin, ``--square`` sets its side; R = 2.5 m, 0.2 m
bodies), with the star's centre cell placed on the start square's centre (``origin
= [0, 0]``), so that every method is asked to fill the shape where the team stands:
``mse`` at that pose (its robots know where they are), the others where the team
builds it (docs/regions.md, "A map protocol on a region").  Each method runs to
the ``converged`` rule (every robot entered, 99 % covered, all at rest) or
``--t-max``.

    python benchmarks/study_region_methods.py --seeds 10 --count 30 --out out/region-methods

prints one markdown table (medians over the seeds; ``filled`` counts the runs that
met the rule) and writes ``runs.json`` (every run's keys) under ``--out``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
import tomllib
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

#: method -> (example file, overrides)
METHODS: dict[str, tuple[str, dict[str, Any]]] = {
    "mse": ("mse-region.toml", {}),
    "region-growth": ("ch3-region-growth.toml", {}),
    "centralised": ("ch2-region.toml", {"protocol": "centralised"}),
    "ch2-conflict": ("ch2-region.toml", {"protocol": "ch2-conflict"}),
    "ch2-conflict-plus": ("ch2-region.toml", {}),
    "ch2-most-neighbour-plus": ("ch2-region.toml", {"protocol": "ch2-most-neighbour-plus"}),
    "ch4-arbitrary-plus": ("ch2-region.toml", {"protocol": "ch4-arbitrary-plus"}),
}
KEYS = (
    "converged",
    "t_enter",
    "t_cover",
    "coverage_rate",
    "entering_rate",
    "path_ratio",
    "collision_steps",
    "min_body_gap",
    "sim_time",
    "wall_time_s",
    "region_frame",
)


def scenario(
    method: str, seed: int, count: int, t_max: float, square: float = 10.0
) -> dict[str, Any]:
    """The raw scenario of one run (a dict, as parsed from TOML); ``square`` is the
    side (m) of the start square."""
    name, over = METHODS[method]
    raw = tomllib.loads((EXAMPLES / name).read_text())
    raw.update(over)
    raw["seed"] = seed
    raw["formation"]["origin"] = [0.0, 0.0]
    raw["robots"]["count"] = count
    raw["robots"]["region"] = square
    raw["stop"] = {**raw.get("stop", {}), "rule": "converged", "t_max": t_max}
    raw["sensing"] = {**raw.get("sensing", {}), "range": 2.5}
    if "range" in raw.get("control", {}):
        raw["control"]["range"] = 2.2  # r of (2.6), below R
    raw["record"] = {"every": 50}
    return raw


def one(job: tuple[str, int, int, float, float]) -> dict[str, Any]:
    from swarmshaper.runner import run
    from swarmshaper.scenario import scenario_from_dict

    method, seed, count, t_max, square = job
    sc = scenario_from_dict(scenario(method, seed, count, t_max, square), base_dir=EXAMPLES)
    t0 = time.perf_counter()
    m = run(sc).metrics
    out = {k: m.get(k) for k in KEYS}
    out.update(method=method, seed=seed, wall_s=time.perf_counter() - t0)
    return out


def _median(values: list[Any]) -> float | None:
    v = [x for x in values if x is not None]
    return statistics.median(v) if v else None


def _fmt(v: float | None, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def table(rows: list[dict[str, Any]], seeds: int) -> str:
    """The markdown table of medians, one line a method."""
    lines = [
        "| method | frame | filled | t_enter (s) | t_cover (s) | final coverage | "
        "path ratio | runs with collisions | min body gap (m) | wall s / sim s |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for method in METHODS:
        rs = [r for r in rows if r["method"] == method]
        if not rs:
            continue
        filled = sum(bool(r["converged"]) for r in rs)
        hit = sum((r["collision_steps"] or 0) > 0 for r in rs)
        rate = _median([r["wall_s"] / r["sim_time"] for r in rs if r["sim_time"]])
        lines.append(
            f"| `{method}` | {rs[0]['region_frame'] or 'placed'} | {filled}/{seeds} | "
            f"{_fmt(_median([r['t_enter'] for r in rs]), '.2f')} | "
            f"{_fmt(_median([r['t_cover'] for r in rs]), '.2f')} | "
            f"{_fmt(_median([r['coverage_rate'] for r in rs]), '.4f')} | "
            f"{_fmt(_median([r['path_ratio'] for r in rs]), '.2f')} | {hit}/{seeds} | "
            f"{_fmt(_median([r['min_body_gap'] for r in rs]), '.3f')} | {_fmt(rate, '.2f')} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--count", type=int, default=30)
    ap.add_argument("--t-max", type=float, default=20.0)
    ap.add_argument("--square", type=float, default=10.0, help="start square side (m)")
    ap.add_argument("--methods", nargs="*", default=list(METHODS), choices=list(METHODS))
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args(argv)
    jobs = [(m, s, a.count, a.t_max, a.square) for m in a.methods for s in range(1, a.seeds + 1)]
    if a.workers > 1:
        with ProcessPoolExecutor(a.workers) as pool:
            rows = list(pool.map(one, jobs))
    else:
        rows = [one(j) for j in jobs]
    text = table(rows, a.seeds)
    print(text)
    if a.out is not None:
        a.out.mkdir(parents=True, exist_ok=True)
        (a.out / "runs.json").write_text(json.dumps(rows, indent=1, default=float) + "\n")
        (a.out / "table.md").write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
