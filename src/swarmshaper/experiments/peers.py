"""``reproduce peers``: mean-shift exploration beside swarmshaper's methods on shapes.

Issue 19's study.  Every method fills the same shapes from the same starts:

Shapes
    The five grey images published with mean-shift exploration (MSE; G. Sun,
    R. Zhou, Z. Ma et al., Nature Communications 14, 3476, 2023; MIT
    licence, github.com/WindyLab/Shape-assembly-code, ``ShapeImage/``),
    read at run time from the authors' code (a folder, or a bare git
    directory), never shipped; and two of ours: the five-pointed star of
    ``examples/mse-star.png`` and a crescent drawn here (:func:`crescent_mask`).
    Each is written to ``shapes/<name>.csv`` in the output folder, the grey
    CSV every run reads.
Starts
    ``n`` robots drawn connected in a square about the arena's origin, of side
    ``10 sqrt(n / 30)`` m (the density of the 30-robot examples), with the
    shape's centre cell on the square's centre, heading 0.  R = 2.5 m for
    every method (r = 2.2 m for the control law (2.6)), 0.2 m bodies, the
    cell from MSE's rule (``cell = "auto"``), seed k of every method the same
    start.
Methods
    ``mse`` (the port, a fifth of the robots informed of the pose, the
    others negotiate it), ``centralised`` (the optimal assignment to n
    samples of the shape, straight lines under (2.6)), the two Chapter 2
    plus variants on those samples, and ``region-growth``.  ``mse`` fills
    the shape at its pose; the others where the team builds it (the
    ``region_team`` objective).  Chapter 4's ``ch4-arbitrary-plus`` is left
    out: it gathers the whole team within R/2 first, and filled 0/10 of the
    30-robot star (docs/regions.md).
Stop
    The ``converged`` rule (every robot entered, 99 % covered, all at rest)
    or ``t_max = max(20, 4 sqrt(n))`` s.

Outputs: ``peers.md`` (one table per n, and the target table of issue 19 at
the sizes run), ``peers.json`` (every run), ``curves_<shape>.png`` (the
entering and coverage rates, median over the seeds, per method and n),
``snapshots.png`` (each method at four moments on the first shape, the
smallest n, seed 0, as Figure 4 of the paper) and, unless ``video`` is off,
``peers_<method>.gif`` for that run.
"""

from __future__ import annotations

import functools
import hashlib
import io
import json
import math
import statistics
import subprocess
import time
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from swarmshaper.errors import InputError
from swarmshaper.experiments._common import (
    Progress,
    report,
    results_db,
    run_parallel,
    save_figure,
    save_video,
)

__all__ = [
    "METHODS",
    "OURS",
    "PUBLISHED",
    "crescent_mask",
    "published_grey",
    "reproduce",
    "run_scenario",
]

#: the five published shapes: name -> file in the authors' ``ShapeImage/``
PUBLISHED = {
    "snow": "Image_geom_snow.mat",
    "starfish": "Image_geom_starfish.mat",
    "R": "Image_letter_R.mat",
    "O": "Image_letter_O.mat",
    "B": "Image_letter_B.mat",
}
#: our two shapes
OURS = ("star", "crescent")
#: method -> (example file it starts from, overrides)
METHODS: dict[str, tuple[str, dict[str, Any]]] = {
    "mse": ("mse-region.toml", {}),
    "centralised": ("ch2-region.toml", {"protocol": "centralised"}),
    "ch2-conflict-plus": ("ch2-region.toml", {"protocol": "ch2-conflict-plus"}),
    "ch2-most-neighbour-plus": ("ch2-region.toml", {"protocol": "ch2-most-neighbour-plus"}),
    "region-growth": ("ch3-region-growth.toml", {}),
}
#: the summary keys every run keeps
KEYS = (
    "converged",
    "outcome",
    "t_enter",
    "t_cover",
    "coverage_rate",
    "entering_rate",
    "distance_variance",
    "path_ratio",
    "collision_steps",
    "min_body_gap",
    "min_pair_distance",
    "sim_time",
    "region_frame",
)
_IMAGE_DIRS = ("ShapeImage", "Shape assembly code/ShapeImage")


def _examples() -> Path:
    return Path(str(resources.files("swarmshaper"))).parents[1] / "examples"


def crescent_mask(size: int = 90) -> np.ndarray:
    """Our second shape: a disc less an offset disc, ``(size, size)`` bool (True inside)."""
    yy, xx = np.mgrid[0:size, 0:size].astype(float)
    c = (size - 1) / 2.0
    outer = (xx - c) ** 2 + (yy - c) ** 2 <= (0.45 * size) ** 2
    bite = (xx - c - 0.28 * size) ** 2 + (yy - c + 0.08 * size) ** 2 <= (0.33 * size) ** 2
    return outer & ~bite


def published_grey(code: str | Path, name: str) -> np.ndarray:
    """The grey matrix of published shape ``name`` from the authors' code.

    ``code`` is the repository as a folder (``ShapeImage/`` at its top, or
    under ``Shape assembly code/``) or as a bare git directory (its ``HEAD``).
    """
    from scipy.io import loadmat

    file = PUBLISHED[name]
    root = Path(code)
    raw = None
    for sub in _IMAGE_DIRS:
        if (root / sub / file).is_file():
            raw = (root / sub / file).read_bytes()
            break
    if raw is None:
        got = subprocess.run(
            ["git", f"--git-dir={root}", "show", f"HEAD:{_IMAGE_DIRS[1]}/{file}"],
            capture_output=True,
        )
        if got.returncode != 0:
            raise InputError("--code", f"holds no {_IMAGE_DIRS[0]}/{file}", str(root))
        raw = got.stdout
    try:
        grey = np.asarray(loadmat(io.BytesIO(raw))["gray_mtr"], dtype=np.float64)
    except Exception as e:  # a damaged .mat: one line naming it
        raise InputError(
            "--code", f"{file} is not a readable grey image ({e})", str(root)
        ) from None
    if grey.ndim != 2 or not np.isfinite(grey).all() or not (grey == 0).any():
        raise InputError("--code", f"{file} is not a grey field with an inside cell", str(root))
    return grey


def _grey_of(name: str, code: str | Path | None) -> np.ndarray:
    from swarmshaper.formations.image import read_gray
    from swarmshaper.formations.region import grey_from_mask

    if name == "star":
        pixels = read_gray(_examples() / "mse-star.png", "formation.image")
        return grey_from_mask(pixels < 0.5 * 255)
    if name == "crescent":
        return grey_from_mask(crescent_mask())
    if code is None:
        raise InputError("--code", f"shape '{name}' is read from the authors' code: give --code")
    return published_grey(code, name)


def _write_grey_csv(grey: np.ndarray, path: Path) -> None:
    # repr: every level read back exactly
    path.write_text("\n".join(",".join(repr(float(v)) for v in row) for row in grey) + "\n")


def t_max_of(n: int) -> float:
    """The run's bound (simulated s): the larger of 20 and 4 sqrt(n)."""
    return max(20.0, 4.0 * math.sqrt(n))


def run_scenario(method: str, shape_csv: str, n: int, seed: int, t_max: float) -> dict[str, Any]:
    """The raw scenario (as parsed from TOML) of one run; see the module docstring."""
    name, over = METHODS[method]
    raw = tomllib.loads((_examples() / name).read_text())
    raw.update(over)
    raw["name"] = f"peers-{method}"
    raw["seed"] = int(seed)
    raw["formation"] = {**raw["formation"], "image": shape_csv, "origin": [0.0, 0.0]}
    raw["formation"]["heading"] = 0.0
    raw["robots"] = {**raw["robots"], "count": int(n), "region": 10.0 * math.sqrt(n / 30.0)}
    raw["stop"] = {**raw.get("stop", {}), "rule": "converged", "t_max": float(t_max)}
    raw["sensing"] = {**raw.get("sensing", {}), "range": 2.5}
    if "range" in raw.get("control", {}):
        raw["control"]["range"] = 2.2  # r of (2.6), below R
    raw["record"] = {"every": 10}
    return raw


def _run(shapes_dir: str, job: list[Any], recording: bool = False) -> Any:
    from swarmshaper.runner import run
    from swarmshaper.scenario import scenario_from_dict

    method, shape, n, seed, t_max, _ = job  # the last: the shape's digest (keys only)
    raw = run_scenario(method, f"{shape}.csv", n, seed, t_max)
    sc = scenario_from_dict(raw, base_dir=Path(shapes_dir))
    wall = time.perf_counter()
    res = run(sc)
    m = res.metrics
    row = {"method": method, "shape": shape, "n": n, "seed": seed, **{k: m.get(k) for k in KEYS}}
    row["wall_per_sim_s"] = (time.perf_counter() - wall) / max(float(m["sim_time"]), 1e-9)
    row["series"] = m.get("region_series")
    return (row, res, sc) if recording else row


def _trial(shapes_dir: str, job: list[Any]) -> dict[str, Any]:
    """One run's row (a module function: the worker pool pickles it, bound to
    the folder of the shapes' CSVs, which stays out of the job and its key)."""
    return _run(shapes_dir, job)


def _describe(job: list[Any]) -> tuple[int, dict[str, Any]]:
    method, shape, n, seed, t_max, _ = job
    return int(seed), {"method": method, "shape": shape, "n": n, "t_max": t_max}


def _median(values: list[Any]) -> float | None:
    v = [float(x) for x in values if x is not None]
    return statistics.median(v) if v else None


def _fmt(v: float | None, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def _cell_stats(rs: list[dict[str, Any]]) -> dict[str, Any]:
    return {
        "runs": len(rs),
        "filled": sum(bool(r["converged"]) for r in rs),
        "t_enter": _median([r["t_enter"] for r in rs]),
        "t_cover": _median([r["t_cover"] for r in rs]),
        "coverage": _median([r["coverage_rate"] for r in rs]),
        "distance_variance": _median([r["distance_variance"] for r in rs]),
        "path_ratio": _median([r["path_ratio"] for r in rs]),
        "min_separation": min(
            (r["min_pair_distance"] for r in rs if r["min_pair_distance"] is not None),
            default=None,
        ),
        "runs_with_collisions": sum((r["collision_steps"] or 0) > 0 for r in rs),
        "wall_per_sim_s": _median([r["wall_per_sim_s"] for r in rs]),
    }


def _tables(rows: list[dict[str, Any]], sizes, shapes, methods) -> tuple[str, dict]:
    stats: dict[str, Any] = {}
    lines: list[str] = []
    for n in sizes:
        lines += [
            f"## n = {n}",
            "",
            "| shape | method | frame | filled | t_enter (s) | t_cover (s) | final coverage | "
            "distance variance (m^2) | path ratio | min separation (m) | runs with collisions | "
            "wall s / sim s |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for shape in shapes:
            for meth in methods:
                rs = [r for r in rows if (r["n"], r["shape"], r["method"]) == (n, shape, meth)]
                if not rs:
                    continue
                s = _cell_stats(rs)
                stats[f"{n}/{shape}/{meth}"] = s
                lines.append(
                    f"| {shape} | `{meth}` | {rs[0]['region_frame'] or 'placed'} | "
                    f"{s['filled']}/{s['runs']} | {_fmt(s['t_enter'], '.2f')} | "
                    f"{_fmt(s['t_cover'], '.2f')} | {_fmt(s['coverage'], '.4f')} | "
                    f"{_fmt(s['distance_variance'], '.3f')} | {_fmt(s['path_ratio'], '.2f')} | "
                    f"{_fmt(s['min_separation'], '.3f')} | "
                    f"{s['runs_with_collisions']}/{s['runs']} | "
                    f"{_fmt(s['wall_per_sim_s'], '.2f')} |"
                )
        lines.append("")
    return "\n".join(lines), stats


def _target_table(stats: dict[str, Any], sizes, shapes, methods) -> str:
    """Issue 19's target, at the sizes run: the best swarmshaper method beside ``mse``.

    A method meets the target on a shape and n when its median ``t_enter`` is
    below ``mse``'s, its median coverage at least ``mse``'s, its median path
    ratio at most 1.3 and no run collides; the best is the one that meets it
    with the earliest ``t_enter``, or else the one with the earliest
    ``t_enter`` (marked as not meeting it)."""
    ours = [m for m in methods if m != "mse"]
    lines = [
        "| n | shape | mse t_enter (s) | mse coverage | mse path ratio | best of ours | "
        "its t_enter (s) | its coverage | its path ratio | runs with collisions | target met |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for n in sizes:
        for shape in shapes:
            ref = stats.get(f"{n}/{shape}/mse")
            cand = [(m, stats[f"{n}/{shape}/{m}"]) for m in ours if f"{n}/{shape}/{m}" in stats]
            if ref is None or not cand:
                continue

            def meets(s: dict[str, Any], ref: dict[str, Any] = ref) -> bool:
                return (
                    s["t_enter"] is not None
                    and (ref["t_enter"] is None or s["t_enter"] < ref["t_enter"])
                    and (s["coverage"] or 0.0) >= (ref["coverage"] or 0.0)
                    and s["path_ratio"] is not None
                    and s["path_ratio"] <= 1.3
                    and s["runs_with_collisions"] == 0
                )

            def when(item: tuple[str, dict]) -> float:
                t = item[1]["t_enter"]
                return math.inf if t is None else t

            good = [c for c in cand if meets(c[1])]
            m, s = min(good or cand, key=when)
            lines.append(
                f"| {n} | {shape} | {_fmt(ref['t_enter'], '.2f')} | "
                f"{_fmt(ref['coverage'], '.4f')} | "
                f"{_fmt(ref['path_ratio'], '.2f')} | `{m}` | {_fmt(s['t_enter'], '.2f')} | "
                f"{_fmt(s['coverage'], '.4f')} | {_fmt(s['path_ratio'], '.2f')} | "
                f"{s['runs_with_collisions']}/{s['runs']} | {'yes' if good else 'no'} |"
            )
    return "\n".join(lines)


def _median_curve(series: list[dict[str, list[float]]], key: str) -> tuple[np.ndarray, np.ndarray]:
    """The median over runs of one rate on the 0.1 s grid; a run that ended holds its last value."""
    longest = max(len(s["t"]) for s in series)
    grid = np.round(np.arange(longest) * 0.1, 10)
    vals = np.array(
        [np.pad(np.asarray(s[key], float), (0, longest - len(s[key])), mode="edge") for s in series]
    )
    return grid, np.median(vals, axis=0)


def _curves(out: Path, rows: list[dict[str, Any]], shape: str, sizes, methods) -> Path:
    from swarmshaper.analysis.plots import _plt

    plt = _plt()
    fig, axes = plt.subplots(
        2, len(sizes), figsize=(4.2 * len(sizes), 6.5), squeeze=False, constrained_layout=True
    )
    colours = [plt.get_cmap("tab10")(k % 10) for k in range(len(methods))]
    for col, n in enumerate(sizes):
        for k, meth in enumerate(methods):
            ser = [
                r["series"]
                for r in rows
                if (r["n"], r["shape"], r["method"]) == (n, shape, meth) and r["series"]
            ]
            if not ser:
                continue
            for row, (key, name) in enumerate((("entering", "entering"), ("coverage", "coverage"))):
                t, v = _median_curve(ser, key)
                axes[row][col].plot(t, v, color=colours[k], label=meth)
                axes[row][col].set_ylabel(f"{name} rate (median of {len(ser)} runs)")
        for row in (0, 1):
            ax = axes[row][col]
            ax.set_xlabel("t (s)")
            ax.set_ylim(-0.02, 1.02)
            ax.grid(alpha=0.3)
        axes[0][col].set_title(f"{shape}, n = {n}")
    axes[0][0].legend(fontsize=8, loc="lower right")
    return save_figure(fig, out / f"curves_{shape}.png")


def _snapshots(out: Path, runs: list[tuple[str, Any, Any, dict]], shape: str, n: int) -> Path:
    from swarmshaper.analysis.plots import _plt
    from swarmshaper.analysis.region_plots import INSIDE_COLOUR, draw_region

    plt = _plt()
    fig, axes = plt.subplots(
        len(runs), 4, figsize=(13, 3.2 * len(runs)), squeeze=False, constrained_layout=True
    )
    for row, (meth, res, sc, m) in enumerate(runs):
        rec = res.recording
        region = sc.objective.region
        dx, dy = m.get("region_offset") or (0.0, 0.0)
        region = region.placed((region.origin[0] + dx, region.origin[1] + dy), region.heading)
        times = rec.times
        for col, frac in enumerate((0.0, 0.25, 0.5, 1.0)):
            k = int(round(frac * (len(times) - 1)))
            ax = axes[row][col]
            draw_region(region, ax)
            p = rec.positions[k]
            p = p[np.isfinite(p).all(axis=1)]
            ax.scatter(p[:, 0], p[:, 1], s=6, color="#1d3557", label="robots")
            ax.set_aspect("equal")
            ax.set_title(f"{meth}: t = {times[k]:.1f} s", fontsize=9)
            ax.set_xlabel("x (m)")
            ax.set_ylabel("y (m)")
    from matplotlib.patches import Patch

    axes[0][0].legend(
        handles=[
            Patch(facecolor=INSIDE_COLOUR, label="shape (inside)"),
            *axes[0][0].get_legend_handles_labels()[0],
        ],
        fontsize=7,
        loc="upper left",
    )
    fig.suptitle(f"{shape}, n = {n}, seed 0: each method at 0, 1/4, 1/2 and the end of its run")
    return save_figure(fig, out / "snapshots.png")


def reproduce(
    out_dir: str | Path,
    *,
    sizes: tuple[int, ...] = (50, 100, 300, 1000),
    seeds: int = 10,
    shapes: tuple[str, ...] | None = None,
    methods: tuple[str, ...] = tuple(METHODS),
    code: str | Path | None = None,
    video: bool = True,
    workers: int | None = None,
    progress: bool | Progress | None = False,
    db: str | Path | None = None,
) -> list[Path]:
    """Run the study and write its files (module docstring).

    Parameters
    ----------
    out_dir
        Output folder (created).
    sizes
        Team sizes n.
    seeds
        Starts per shape, size and method (seeds 0..seeds-1).
    shapes
        Shape names among :data:`PUBLISHED` and :data:`OURS`; default all
        seven with ``code``, ours alone without it.
    methods
        Among :data:`METHODS`; ``mse`` must be one for the target table.
    code
        The authors' repository (folder or bare git directory) for the
        published shapes.
    video
        Also write one GIF per method (the snapshot run).
    workers
        Worker processes.
    progress
        As in :func:`~swarmshaper.experiments._common.run_parallel`.
    db
        A results database that keeps every run (study ``"peers"``) but the
        recorded ones (seed 0 of the first shape at the smallest n), which run
        each time: their recordings make the snapshots and the GIFs.

    Returns
    -------
    list[Path]
        The files written.
    """
    from swarmshaper.outdir import write_files

    if shapes is None:
        shapes = (*PUBLISHED, *OURS) if code is not None else OURS
    for s in shapes:
        if s not in PUBLISHED and s not in OURS:
            valid = ", ".join((*PUBLISHED, *OURS))
            raise InputError("--shapes", f"unknown shape '{s}' (shapes: {valid})")
    for m in methods:
        if m not in METHODS:
            raise InputError("--methods", f"unknown method '{m}' (methods: {', '.join(METHODS)})")
    if not sizes or any(n < 3 for n in sizes):
        raise InputError("--sizes", "give team sizes of at least 3")
    if not shapes:
        raise InputError("--shapes", "name at least one shape")
    if not methods:
        raise InputError("--methods", "name at least one method")
    greys = {s: _grey_of(s, code) for s in shapes}  # every shape read before any run
    import tempfile

    from swarmshaper.scenario import scenario_from_dict

    with tempfile.TemporaryDirectory() as tmp:  # every cell valid before anything is written
        for s, g in greys.items():
            _write_grey_csv(g, Path(tmp) / f"{s}.csv")
        for n in sizes:
            for s in shapes:
                for m in methods:
                    raw = run_scenario(m, f"{s}.csv", n, 0, t_max_of(n))
                    scenario_from_dict(raw, file=f"{m} on {s}, n = {n}", base_dir=Path(tmp))
    out = Path(out_dir)
    (out / "shapes").mkdir(parents=True, exist_ok=True)
    for s, g in greys.items():
        _write_grey_csv(g, out / "shapes" / f"{s}.csv")
    # a run is keyed by what it runs, the shape by its grey field: not by the folder
    digest = {
        s: hashlib.sha256(np.ascontiguousarray(g).tobytes()).hexdigest() for s, g in greys.items()
    }
    shapes_dir = str((out / "shapes").resolve())
    jobs = [
        [m, s, n, k, t_max_of(n), digest[s]]
        for n in sizes
        for s in shapes
        for m in methods
        for k in range(seeds)
    ]
    # the recorded runs (snapshots, GIFs) run here: first shape, smallest n, seed 0
    from swarmshaper.sweeps.run import json_roundtrip

    n0, s0 = min(sizes), shapes[0]

    def recorded(job: list[Any]) -> bool:
        return (job[1], job[2], job[3]) == (s0, n0, 0)

    snap: dict[str, tuple[dict[str, Any], Any, Any]] = {}
    for i, job in enumerate(j for j in jobs if recorded(j)):
        report(progress, "recorded runs", i, len(methods))
        row, res, sc = _run(shapes_dir, job, True)
        snap[job[0]] = (json_roundtrip(row), res, sc)
    report(progress, "recorded runs", len(methods), len(methods))
    with results_db(db) as store:
        pooled = iter(
            run_parallel(
                functools.partial(_trial, shapes_dir),
                [j for j in jobs if not recorded(j)],
                workers=workers,
                progress=progress,
                label="peer runs",
                db=store,
                study="peers",
                describe=_describe,
            )
        )
    rows = [snap[j[0]][0] if recorded(j) else next(pooled) for j in jobs]
    md_tables, stats = _tables(rows, sizes, shapes, methods)
    written = [_curves(out, rows, s, sizes, methods) for s in shapes]
    if video:
        written += [
            save_video(r.recording, out / f"peers_{m}.gif", 2.5) for m, (_, r, _) in snap.items()
        ]
    runs = [(m, res, sc, res.metrics) for m, (_, res, sc) in snap.items()]
    written.append(_snapshots(out, runs, s0, n0))
    md = [
        f"# Peers: {', '.join(methods)} on {len(shapes)} shapes, {seeds} seeds a cell",
        "",
        "Medians over the seeds (over the runs that reached it, for the times); "
        "*filled*: runs that met the `converged` rule; min separation: the smallest "
        "centre distance of any run; t_max = max(20, 4 sqrt(n)) s.  "
        "Shapes: "
        + ", ".join(f"{s} ({'published' if s in PUBLISHED else 'ours'})" for s in shapes)
        + ".",
        "",
        md_tables,
        "## Target (issue 19): the best of ours beside mse",
        "",
        _target_table(stats, sizes, shapes, methods) if "mse" in methods else "(mse not run)",
        "",
    ]
    setup = {
        "sizes": list(sizes),
        "seeds": seeds,
        "shapes": list(shapes),
        "methods": list(methods),
        "t_max": {str(n): t_max_of(n) for n in sizes},
    }
    files = {
        "peers.md": "\n".join(md).encode(),
        "peers.json": (
            json.dumps({"setup": setup, "stats": stats, "runs": rows}, indent=1) + "\n"
        ).encode(),
    }
    return [*write_files(out, files), *written]
