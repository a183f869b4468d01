"""Section 5.7 regenerated, and an escort run of Chapters 5 and 6 together.

``reproduce(out_dir)`` writes

* ``fig_5_9_scenario1.png``, ``fig_5_12_scenario2.png``,
  ``fig_5_15_scenario3.png``: trajectories of 4 followers around 1 leader, 5
  around 1 and 6 around 2 (the set-up of ``examples/ch5-leaders.toml``),
  seed 0 with the heading cones: bodies with headings, the leaders red, the
  followers' starts green and ends blue, their desired points as stars;
* ``fig_5_10_5_11_errors_scenario1.png`` (and ``_5_13_5_14_`` for scenario 2,
  ``_5_16_5_17_`` for scenario 3): each follower's displacement and
  view-angle errors over time, with their sum;
* ``table_avoidance.md``: over ``seeds`` random starts per scenario, the
  heading cones against barrier certificates against no avoidance: runs
  converged, runs with a collision or a border violation, smallest body gap,
  median time to formation;
* ``fig_escort.png``, ``fig_escort_errors.png``: ``examples/ch5-escort.toml``,
  three leaders driving a path planned among the Chapter 6 example discs
  with eight followers around them;
* ``fig_5_9_scenario1.gif`` and ``fig_escort.gif``: short videos of those runs
  (``video``);
* ``summary.json`` and ``summary.md``: the thesis's statements beside ours
  (Section 5.7 prints no numbers: its figures show every follower reaching
  its desired point without a collision).
"""

from __future__ import annotations

import copy
import json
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

__all__ = ["METHODS", "TEAMS", "avoidance_table", "reproduce", "team_scenario"]

_EXAMPLES = Path(__file__).resolve().parents[3] / "examples"

#: Section 5.7's scenarios: (followers, leader positions)
TEAMS: dict[str, tuple[int, list[list[float]]]] = {
    "Scenario 1 (4 / 1)": (4, [[0.0, 0.0]]),
    "Scenario 2 (5 / 1)": (5, [[0.0, 0.0]]),
    "Scenario 3 (6 / 2)": (6, [[-1.0, 0.0], [1.0, 0.0]]),
}
#: the avoidance settings compared: ``[avoidance]`` tables
METHODS: dict[str, dict[str, Any]] = {
    "cones": {"method": "cones", "range": 2.0, "margin": 0.2},
    "barrier": {"method": "barrier", "range": 2.0, "margin": 0.2},
    "none": {"method": "none"},
}
_FIGS = {
    "Scenario 1 (4 / 1)": ("fig_5_9_scenario1", "fig_5_10_5_11_errors_scenario1"),
    "Scenario 2 (5 / 1)": ("fig_5_12_scenario2", "fig_5_13_5_14_errors_scenario2"),
    "Scenario 3 (6 / 2)": ("fig_5_15_scenario3", "fig_5_16_5_17_errors_scenario3"),
}


def _example(name: str) -> Path:
    path = _EXAMPLES / name
    if not path.is_file():
        raise FileNotFoundError(f"{name}: the examples/ folder of a source checkout is needed")
    return path


def team_scenario(team: str, method: str = "cones", seed: int = 0) -> dict[str, Any]:
    """The raw scenario of a Section 5.7 team with an avoidance method."""
    from swarmshaper.tomlfile import read_toml

    count, leaders = TEAMS[team]
    raw = copy.deepcopy(read_toml(_example("ch5-leaders.toml")))
    raw.pop("safety", None)
    raw["robots"]["count"] = count
    raw["leaders"]["positions"] = leaders
    raw["avoidance"] = dict(METHODS[method])
    raw["seed"] = int(seed)
    return raw


def _metrics(job: tuple[str, str, int]) -> dict[str, Any]:
    from swarmshaper.runner import run
    from swarmshaper.scenario import scenario_from_dict

    team, method, seed = job
    m = run(scenario_from_dict(team_scenario(team, method, seed))).metrics
    keep = ("converged", "collisions", "border_violations", "min_separation", "t_formation")
    return {"team": team, "method": method, "seed": seed, **{k: m[k] for k in keep}}


def _describe(job: list[Any]) -> tuple[int, dict[str, Any]]:
    """An avoidance-table job's database row: its seed, team and method."""
    team, method, seed = job
    return int(seed), {"team": team, "method": method}


def avoidance_table(
    seeds: int = 20,
    methods: tuple[str, ...] = tuple(METHODS),
    *,
    workers: int | None = None,
    progress: bool | Progress | None = False,
    teams: tuple[str, ...] | None = None,
    db: str | Path | None = None,
) -> list[dict[str, Any]]:
    """One row per team (``teams``, default every one of :data:`TEAMS`) and
    avoidance method over seeds ``0..seeds-1``.  ``db``: a results database
    (docs/sweeps.md) that keeps every run (study ``"ch5-avoidance"``)."""
    teams = tuple(TEAMS) if teams is None else tuple(teams)
    jobs = [(t, m, s) for t in teams for m in methods for s in range(seeds)]
    with results_db(db) as store:
        runs = run_parallel(
            _metrics,
            jobs,
            workers=workers,
            progress=progress,
            label="avoidance table runs",
            db=store,
            study="ch5-avoidance",
            describe=_describe,
        )
    rows = []
    for t in teams:
        for meth in methods:
            ms = [r for r in runs if r["team"] == t and r["method"] == meth]
            tf = [r["t_formation"] for r in ms if r["t_formation"] is not None]
            rows.append(
                {
                    "team": t,
                    "method": meth,
                    "runs": len(ms),
                    "converged": sum(r["converged"] for r in ms),
                    "runs_with_collision": sum(r["collisions"] > 0 for r in ms),
                    "collisions": sum(r["collisions"] for r in ms),
                    "runs_with_border_violation": sum(r["border_violations"] > 0 for r in ms),
                    "min_separation": min(r["min_separation"] for r in ms),
                    "median_t_formation": float(np.median(tf)) if tf else None,
                }
            )
    return rows


def _table_md(rows: list[dict[str, Any]]) -> str:
    lines = [
        "| team | avoidance | converged | runs with a collision (onsets) | "
        "runs crossing a wall | smallest body gap (m) | median t_formation (s) |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        tf = "-" if r["median_t_formation"] is None else f"{r['median_t_formation']:.1f}"
        lines.append(
            f"| {r['team']} | {r['method']} | {r['converged']}/{r['runs']} | "
            f"{r['runs_with_collision']} ({r['collisions']}) | "
            f"{r['runs_with_border_violation']} | {r['min_separation']:.3f} | {tf} |"
        )
    return "\n".join(lines) + "\n"


def _run_figures(res: Any, sc: Any, title: str, out: Path, names: tuple[str, str]) -> list[Path]:
    import matplotlib.pyplot as plt

    from swarmshaper.analysis.ch5_plots import plot_cornering, plot_error_series

    m = res.metrics
    kappa = _final_kappa(res, sc)
    fig, ax = plt.subplots(figsize=(7, 7), constrained_layout=True)
    plot_cornering(res.recording, ax, kappa=kappa, arena=sc.arena, snapshots=3, title=title)
    written = [save_figure(fig, out / f"{names[0]}.png")]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
    plot_error_series(m["error_series"], axes[0], axes[1])
    axes[0].set_title("displacement errors |x_i - kappa_i|")
    axes[1].set_title("view-angle errors")
    written.append(save_figure(fig, out / f"{names[1]}.png"))
    return written


def _final_kappa(res: Any, sc: Any) -> np.ndarray:
    """The followers' desired points at the end, recomputed from the final positions."""
    from swarmshaper.measures.leader_follower import corner_errors

    rec = res.recording
    last = rec.n_samples - 1
    a, b = rec.sample_offsets[last], rec.sample_offsets[last + 1]
    uid = rec.sample_uid[a:b]
    kappa, _, _ = corner_errors(
        rec.sample_pos[a:b], rec.uid_role[uid], sc.objective.corners, sc.sensing.range
    )
    return kappa


def escort(out: Path, video: bool = False) -> tuple[dict[str, Any], list[Path]]:
    """Run ``examples/ch5-escort.toml``; its summary and figures (and GIF)."""
    import matplotlib.pyplot as plt

    from swarmshaper.analysis.ch5_plots import plot_cornering, plot_error_series
    from swarmshaper.planning.plots import plot_discs
    from swarmshaper.runner import run
    from swarmshaper.scenario import load_scenario

    sc = load_scenario(_example("ch5-escort.toml"))
    res = run(sc)
    m = res.metrics
    motion = sc.objective.motion
    fig, ax = plt.subplots(figsize=(11, 9), constrained_layout=True)
    plot_discs(motion.obstacles, ax=ax)
    ax.plot(motion.path[:, 0], motion.path[:, 1], "--", color="tab:red", lw=0.8, label="planned")
    plot_cornering(
        res.recording,
        ax,
        kappa=_final_kappa(res, sc),
        arena=sc.arena,
        snapshots=6,
        title=(
            f"Escort: 3 leaders on a planned path ({_path_length(motion.path):.1f} m at "
            f"{motion.speed:g} m/s), 8 followers; collisions {m['collisions']}, mean lag "
            f"{m['tracking_lag']:.2f} m"
        ),
    )
    written = [save_figure(fig, out / "fig_escort.png")]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
    plot_error_series(m["error_series"], axes[0], axes[1])
    for a in axes:
        a.axvline(motion.depart, color="0.5", ls=":", lw=1)
    axes[0].set_title("escort: displacement errors (dotted: the leaders set off)")
    axes[1].set_title("escort: view-angle errors")
    written.append(save_figure(fig, out / "fig_escort_errors.png"))
    if video:
        written.append(save_video(res.recording, out / "fig_escort.gif", sc.sensing.range))
    keys = (
        "converged",
        "sim_time",
        "t_formation",
        "collisions",
        "border_violations",
        "min_separation",
        "tracking_error_mean",
        "tracking_error_max",
        "tracking_lag",
        "tracking_lag_s",
        "tracking_time",
        "wall_time_s",
    )
    return {k: m[k] for k in keys} | {"path_length": _path_length(motion.path)}, written


def _path_length(p: np.ndarray) -> float:
    return float(np.hypot(*np.diff(p, axis=0).T).sum())


def reproduce(
    out_dir: str | Path,
    *,
    seeds: int = 20,
    methods: tuple[str, ...] = tuple(METHODS),
    progress: bool | Progress | None = False,
    workers: int | None = None,
    escort_run: bool = True,
    video: bool = True,
    db: str | Path | None = None,
) -> list[Path]:
    """Write the Section 5.7 figures, the avoidance table and (``escort_run``) the
    escort run; with ``video``, short GIFs of Scenario 1 and of the escort.
    ``db``: keeps the avoidance table's runs (:func:`avoidance_table`)."""
    import matplotlib

    matplotlib.use("Agg")
    from swarmshaper.runner import run
    from swarmshaper.scenario import scenario_from_dict

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    summary: dict[str, Any] = {"scenarios": {}}
    for team, names in _FIGS.items():
        sc = scenario_from_dict(team_scenario(team, "cones", 0))
        res = run(sc)
        m = res.metrics
        summary["scenarios"][team] = {
            k: m[k]
            for k in (
                "converged",
                "t_formation",
                "collisions",
                "border_violations",
                "min_separation",
                "final_displacement_error",
                "final_angle_error",
            )
        }
        written += _run_figures(res, sc, f"{team}, seed 0, heading cones", out, names)
        if video and team == next(iter(TEAMS)):
            written.append(save_video(res.recording, out / f"{names[0]}.gif", sc.sensing.range))
    rows = avoidance_table(seeds, methods, workers=workers, progress=progress, db=db)
    summary["avoidance"] = rows
    (out / "table_avoidance.md").write_text(_table_md(rows))
    written.append(out / "table_avoidance.md")
    if escort_run:
        summary["escort"], figs = escort(out, video)
        written += figs
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    written.append(out / "summary.json")
    (out / "summary.md").write_text(_summary_md(summary, seeds))
    written.append(out / "summary.md")
    return written


def _summary_md(s: dict[str, Any], seeds: int) -> str:
    lines = [
        "# Section 5.7 beside the thesis",
        "",
        "The thesis prints no numbers for its simulations (positions, gains and times are",
        "not given); it states what its figures show.  Ours, on the set-up of",
        "examples/ch5-leaders.toml (seed 0, heading cones):",
        "",
        "| scenario | thesis (Section 5.7.1) | ours, seed 0 |",
        "|---|---|---|",
    ]
    for team, m in s["scenarios"].items():
        worst = max(m["final_displacement_error"])
        tf = "-" if m["t_formation"] is None else f"{m['t_formation']:.1f} s"
        lines.append(
            f"| {team} | every follower within its radius of its desired point, no "
            f"collision | converged {m['converged']}, t_formation {tf}, largest final "
            f"displacement error {worst:.3f} m, collisions {m['collisions']}, border "
            f"violations {m['border_violations']}, smallest body gap "
            f"{m['min_separation']:.3f} m |"
        )
    lines += [
        "",
        f"Avoidance over {seeds} random starts per scenario (table_avoidance.md):",
        "",
        _table_md(s["avoidance"]),
    ]
    e = s.get("escort")
    if e is None:
        return "\n".join(lines)
    lines += [
        "Escort (examples/ch5-escort.toml; not in the thesis): "
        f"converged {e['converged']} at {e['sim_time']:.1f} s simulated "
        f"({e['wall_time_s']:.1f} s wall), path {e['path_length']:.1f} m; collisions "
        f"{e['collisions']}, border violations {e['border_violations']}, smallest body gap "
        f"{e['min_separation']:.3f} m; while the leaders moved after the formation was first "
        f"reached ({e['tracking_time']:.1f} s): mean displacement error "
        f"{e['tracking_error_mean']:.3f} m (largest {e['tracking_error_max']:.3f} m), mean lag "
        f"along the motion {e['tracking_lag']:.3f} m ({e['tracking_lag_s']:.2f} s).",
        "",
    ]
    return "\n".join(lines)
