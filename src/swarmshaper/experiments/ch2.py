"""Section 2.4 reproduced: nine robots, R = 20 m, r = 18 m, the thesis's objective map.

``reproduce(out_dir)`` runs every Chapter 2 variant (faithful and plus) and
the centralised baseline from the same random connected starts, and writes

* ``table_2_1.md/.csv`` and ``table_2_2.md/.csv``: t_m, t_s and the final
  mapping of the first nine runs beside the thesis's Tables 2.1 and 2.2;
* ``statistics.md/.csv`` and ``runs.csv``: success rate, outcome counts,
  path ratio, t_m, t_s and time to convergence over all runs;
* ``fig_2_2_paths_<protocol>.png``, ``fig_2_3_objective_map.png``,
  ``fig_2_4_degree.png`` and ``fig_distributions.png``.

Run seeds come from ``SeedSequence(root_seed).spawn(runs)``; run k of every
variant uses the same seed, hence the same start, and can be replayed with
``swarmshaper simulate examples/thesis-ch2-conflict.toml --seed S``.
"""

from __future__ import annotations

import csv
import json
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from swarmshaper.experiments._common import (
    Progress,
    results_db,
    run_parallel,
    save_figure,
    save_video,
)
from swarmshaper.runner import run
from swarmshaper.scenario import Scenario, scenario_from_dict

__all__ = ["reproduce", "thesis_scenario", "VARIANTS", "THESIS"]

VARIANTS = (
    "ch2-conflict",
    "ch2-most-neighbour",
    "ch2-conflict-plus",
    "ch2-most-neighbour-plus",
    "centralised",
)


def _thesis_data() -> dict[str, Any]:
    text = resources.files("swarmshaper.experiments").joinpath("thesis_ch2.json").read_text()
    return json.loads(text)


THESIS = _thesis_data()


def thesis_scenario(protocol: str = "ch2-conflict", seed: int = 0) -> Scenario:
    """The Section 2.4 set-up as a scenario."""
    return scenario_from_dict(
        {
            "name": "thesis-ch2",
            "protocol": protocol,
            "seed": seed,
            "sensing": {"range": THESIS["sensing_range"]},
            "control": {"range": THESIS["control_range"], "dt": 0.01},
            "formation": {"points": THESIS["objective_map"]},
            "robots": {"count": THESIS["n_robots"], "region": 40.0},
            "stop": {"t_max": 60.0, "tolerance": 0.1},
        }
    )


def run_seeds(root_seed: int, runs: int) -> list[int]:
    """Per-run integer seeds spawned from the root seed."""
    children = np.random.SeedSequence(root_seed).spawn(runs)
    return [int(c.generate_state(1)[0]) for c in children]


def _one(args: tuple[str, int]) -> dict[str, Any]:
    protocol, seed = args
    m = run(thesis_scenario(protocol, seed)).metrics
    return {k: v for k, v in m.items() if k not in ("final_connectivity", "theorem_2_3_3")} | {
        "theorem_holds": m["theorem_2_3_3"]["holds"],
        "control_graph_connected_end": m["final_connectivity"]["c_both"],
    }


def _describe(job: list[Any]) -> tuple[int, dict[str, Any]]:
    """A study job's database row: its seed and its protocol."""
    protocol, seed = job
    return int(seed), {"protocol": protocol}


def study_runs(
    seeds: list[int],
    *,
    variants: tuple[str, ...] = VARIANTS,
    workers: int | None = None,
    progress: bool | Progress | None = False,
    db: str | Path | None = None,
) -> list[dict[str, Any]]:
    """Every variant from every seed's start: one row of metrics a run.

    ``db``: a results database (docs/sweeps.md) that keeps each run as it
    ends and gives back the runs it holds (study ``"ch2"``), so a killed
    study resumes.
    """
    jobs = [(p, s) for p in variants for s in seeds]
    with results_db(db) as store:
        return run_parallel(
            _one,
            jobs,
            workers=workers,
            progress=progress,
            chunksize=4,
            label="Tables 2.1-2.2 runs",
            db=store,
            study="ch2",
            describe=_describe,
        )


def _pct(values: list[float], q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


def _stats(rows: list[dict[str, Any]]) -> dict[str, Any]:
    ok = [r for r in rows if r["converged"]]
    outcomes: dict[str, int] = {}
    for r in rows:
        outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1

    def dist(key: str, sel: list[dict[str, Any]]) -> dict[str, float | None]:
        v = [float(r[key]) for r in sel if r[key] is not None]
        return {
            "median": _pct(v, 50),
            "p10": _pct(v, 10),
            "p90": _pct(v, 90),
            "mean": (float(np.mean(v)) if v else None),
        }

    return {
        "runs": len(rows),
        "converged": len(ok),
        "success_rate": len(ok) / len(rows) if rows else 0.0,
        "outcomes": outcomes,
        "path_ratio": dist("path_ratio", ok),
        "t_m": dist("t_m", ok),
        "t_s": dist("t_s", ok),
        "t_converged": dist("t_converged", ok),
        "remaps": dist("remaps", rows),
        "memory_exhausted_runs": sum(1 for r in rows if r["memory_exhausted"] > 0),
        "min_pair_distance": dist("min_pair_distance", rows),
        "theorem_2_3_3_holds": sum(1 for r in rows if r["theorem_holds"]),
    }


def _fmt(v: Any, nd: int = 2) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{nd}f}"
    return str(v)


def _mapping(m: list[int]) -> str:
    return "{" + ", ".join(f"d{k}" for k in m) + "}"


def _write_table(out: Path, name: str, thesis_rows: list[dict], ours: list[dict], title: str):
    md = [
        f"# {title}",
        "",
        "| run | thesis t_m (s) | thesis t_s (s) | thesis d(X(t_s)) | our t_m (s) | our t_s (s) |"
        " our t_conv (s) | our d(X(t_s)) | our outcome |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    rows_csv = []
    for k in range(max(len(thesis_rows), len(ours))):
        th = thesis_rows[k] if k < len(thesis_rows) else None
        us = ours[k] if k < len(ours) else None
        cells = [str(k + 1)]
        cells += (
            [_fmt(th["t_m"]), _fmt(th["t_s"]), _mapping(th["final_mapping"])] if th else ["-"] * 3
        )
        cells += (
            [
                _fmt(us["t_m"]),
                _fmt(us["t_s"]),
                _fmt(us["t_converged"]),
                _mapping(us["final_mapping"]),
                us["outcome"],
            ]
            if us
            else ["-"] * 5
        )
        md.append("| " + " | ".join(cells) + " |")
        rows_csv.append(cells)
    md += [
        "",
        "t_m: first time every map point is held; t_s: first time after t_m that the mean",
        "|u_i| falls below 10 (the thesis's stop, our reading); t_conv: first time the formation",
        "error is below 0.1 m with a one-to-one mapping (our default stop). Seeds: runs.csv.",
    ]
    (out / f"{name}.md").write_text("\n".join(md) + "\n")
    with open(out / f"{name}.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "run",
                "thesis_t_m",
                "thesis_t_s",
                "thesis_mapping",
                "t_m",
                "t_s",
                "t_conv",
                "mapping",
                "outcome",
            ]
        )
        w.writerows(rows_csv)
    return [out / f"{name}.md", out / f"{name}.csv"]


def reproduce(
    out_dir: str | Path,
    *,
    runs: int = 100,
    root_seed: int = 0,
    progress: bool | Progress | None = False,
    workers: int | None = None,
    video: bool = True,
    db: str | Path | None = None,
) -> list[Path]:
    """Run the Section 2.4 study and write its tables and figures (and, with
    ``video``, a short GIF of each Figure 2.2 run).

    Parameters
    ----------
    out_dir
        Output folder (created).
    runs
        Random starts per variant (the thesis tabulates 9).
    root_seed
        Root of the run seeds.
    progress
        ``True`` for a progress bar, or a ``progress(phase, done, total)``
        callback told of the trials done (see ``run_parallel``).
    workers
        Worker processes (default: the number of CPUs, at most 4).
    db
        A results database that keeps every run (:func:`study_runs`).

    Returns
    -------
    list[Path]
        The files written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    seeds = run_seeds(root_seed, runs)
    results = study_runs(seeds, workers=workers, progress=progress, db=db)
    by: dict[str, list[dict[str, Any]]] = {p: [] for p in VARIANTS}
    for r in results:
        by[r["protocol"]].append(r)
    written: list[Path] = []
    # runs.csv
    keys = [
        "protocol",
        "seed",
        "converged",
        "outcome",
        "t_m",
        "t_s",
        "t_converged",
        "path_ratio",
        "total_path_length",
        "reference_path_length",
        "remaps",
        "protocol_activations",
        "memory_exhausted",
        "min_pair_distance",
        "connected_throughout",
        "control_graph_connected_end",
        "theorem_holds",
        "sim_time",
    ]
    with open(out / "runs.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        w.writerows(results)
    written.append(out / "runs.csv")
    written += _write_table(
        out,
        "table_2_1",
        THESIS["table_2_1_protocol_2_3_1"],
        by["ch2-conflict"][:9],
        "Table 2.1 (Protocol 2.3.1) beside ours",
    )
    written += _write_table(
        out,
        "table_2_2",
        THESIS["table_2_2_protocol_2_3_2"],
        by["ch2-most-neighbour"][:9],
        "Table 2.2 (Protocol 2.3.2) beside ours",
    )
    stats = {p: _stats(rows) for p, rows in by.items()}
    thesis_stats = {}
    for key, name in (
        ("table_2_1_protocol_2_3_1", "ch2-conflict"),
        ("table_2_2_protocol_2_3_2", "ch2-most-neighbour"),
    ):
        tm = [r["t_m"] for r in THESIS[key]]
        ts = [r["t_s"] for r in THESIS[key]]
        thesis_stats[name] = {
            "t_m_mean": float(np.mean(tm)),
            "t_s_mean": float(np.mean(ts)),
            "t_m_range": [min(tm), max(tm)],
            "t_s_range": [min(ts), max(ts)],
        }
    (out / "statistics.json").write_text(
        json.dumps({"ours": stats, "thesis": thesis_stats}, indent=2) + "\n"
    )
    written.append(out / "statistics.json")
    md = [
        f"# Section 2.4 statistics over {runs} random connected starts (root seed {root_seed})",
        "",
        "| variant | success | outcomes | path ratio median [p10, p90] | t_m median (s) | "
        "t_s median (s) | t_conv median [p10, p90] (s) | remaps median (count) | "
        "runs with memory exhausted |"
        " Thm 2.3.3 holds |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for p, s in stats.items():
        oc = ", ".join(f"{k}: {v}" for k, v in sorted(s["outcomes"].items()))
        pr, tc = s["path_ratio"], s["t_converged"]
        md.append(
            f"| {p} | {s['converged']}/{s['runs']} ({100 * s['success_rate']:.0f}%) | {oc} | "
            f"{_fmt(pr['median'])} [{_fmt(pr['p10'])}, {_fmt(pr['p90'])}] | "
            f"{_fmt(s['t_m']['median'])} | {_fmt(s['t_s']['median'])} | "
            f"{_fmt(tc['median'])} [{_fmt(tc['p10'])}, {_fmt(tc['p90'])}] | "
            f"{_fmt(s['remaps']['median'], 0)} | {s['memory_exhausted_runs']} | "
            f"{s['theorem_2_3_3_holds']}/{s['runs']} |"
        )
    md += ["", "Thesis (9 runs each): "]
    for p, s in thesis_stats.items():
        md.append(
            f"- {p}: t_m mean {s['t_m_mean']:.2f} s (range {s['t_m_range']}), t_s mean "
            f"{s['t_s_mean']:.2f} s (range {s['t_s_range']}); success 9/9 as tabulated."
        )
    (out / "statistics.md").write_text("\n".join(md) + "\n")
    written.append(out / "statistics.md")
    with open(out / "statistics.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "variant",
                "runs",
                "converged",
                "success_rate",
                "path_ratio_median",
                "t_m_median",
                "t_s_median",
                "t_converged_median",
            ]
        )
        for p, s in stats.items():
            w.writerow(
                [
                    p,
                    s["runs"],
                    s["converged"],
                    s["success_rate"],
                    s["path_ratio"]["median"],
                    s["t_m"]["median"],
                    s["t_s"]["median"],
                    s["t_converged"]["median"],
                ]
            )
    written.append(out / "statistics.csv")
    written += _figures(out, seeds[0], by, video)
    return written


def _figures(
    out: Path, seed: int, by: dict[str, list[dict[str, Any]]], video: bool = False
) -> list[Path]:
    from swarmshaper.analysis.plots import _plt, plot_degree, plot_objective_map, plot_paths

    plt = _plt()
    paths = []
    recs = {
        p: run(thesis_scenario(p, seed)).recording for p in ("ch2-conflict", "ch2-most-neighbour")
    }
    for p, rec in recs.items():
        fig, ax = plt.subplots(figsize=(7, 6.5), constrained_layout=True)
        plot_paths(rec, ax, title=f"Figure 2.2 analogue: paths under {p} (seed {seed})")
        f = out / f"fig_2_2_paths_{p}.png"
        paths.append(save_figure(fig, f))
        if video:
            paths.append(save_video(rec, f.with_suffix(".gif"), THESIS["sensing_range"]))
    fig, ax = plt.subplots(figsize=(6, 6), constrained_layout=True)
    plot_objective_map(np.asarray(THESIS["objective_map"], float), ax, r=THESIS["control_range"])
    ax.set_title("Figure 2.3 analogue: objective map (grey: pairs within r)")
    f = out / "fig_2_3_objective_map.png"
    paths.append(save_figure(fig, f))
    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    for p, rec in recs.items():
        plot_degree(rec, ax, label=p)
    ax.set_xlim(0, 3)
    ax.legend()
    ax.set_title(f"Figure 2.4 analogue: degree of d(X) (seed {seed})")
    f = out / "fig_2_4_degree.png"
    paths.append(save_figure(fig, f))
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.5), constrained_layout=True)
    names = list(by)
    units = {
        "t_m": "t_m (s)",
        "t_converged": "t_conv (s)",
        "path_ratio": "path ratio (1 = optimal)",
    }
    for ax, key in zip(axes, ("t_m", "t_converged", "path_ratio"), strict=True):
        data = [[r[key] for r in by[p] if r["converged"] and r[key] is not None] for p in names]
        ax.boxplot(data, tick_labels=[n.replace("ch2-", "") for n in names])
        ax.set_title(key + " (converged runs)")
        ax.set_ylabel(units[key])
        ax.tick_params(axis="x", rotation=30)
        ax.grid(alpha=0.3)
    f = out / "fig_distributions.png"
    paths.append(save_figure(fig, f))
    return paths
