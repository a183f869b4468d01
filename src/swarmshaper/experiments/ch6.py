"""Chapter 6 reproduced on documented example scenes (the thesis prints no disc positions).

``reproduce(out_dir)`` writes

* ``fig_6_6_6_7_filtering.png``: 15 discs before and after filtering;
* ``fig_6_13_6_15_clusters_path.png``: 11 discs, their convex clusters and the
  optimal path through them;
* ``fig_6_16_6_18_following.png`` and ``fig_6_19_wheel_speeds.png``: the
  two-wheeled robot following that path under (6.1)-(6.2) with the thesis's
  parameters;
* ``summary.md`` / ``summary.json``: the thesis's statements beside ours.

The scenes are in ``experiments/ch6_scenes.json``.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from swarmshaper.experiments._common import Progress, report, save_figure, save_video
from swarmshaper.planning.api import plan
from swarmshaper.planning.clusters import identify_clusters
from swarmshaper.planning.discs import filter_discs, union_area
from swarmshaper.planning.follow import follow_path
from swarmshaper.planning.wheel_law import FollowParams

__all__ = ["reproduce", "SCENES"]

SCENES: dict[str, Any] = json.loads(
    resources.files("swarmshaper.experiments").joinpath("ch6_scenes.json").read_text()
)
THESIS = json.loads(
    resources.files("swarmshaper.experiments").joinpath("thesis_ch6.json").read_text()
)


#: the phase name of :func:`reproduce`'s progress
_STEPS = "Chapter 6 steps"


def _scene(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    s = SCENES[name]
    return (
        np.asarray(s["discs"], float),
        np.asarray(s["start"], float),
        np.asarray(s["goal"], float),
    )


def reproduce(
    out_dir: str | Path, *, video: bool = True, progress: Progress | None = None
) -> list[Path]:
    """Run the Chapter 6 examples and write their figures and summary (with
    ``video``, also ``fig_6_16_6_18_following.gif``, the path-following run).

    Parameters
    ----------
    out_dir
        Output folder (created).
    video
        Also write the GIF of the path-following run.
    progress
        Called as ``progress("Chapter 6 steps", done, 3)`` after each of the
        three examples (filtering, clusters and path, following).

    Returns
    -------
    list[Path]
        The files written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from swarmshaper.planning.plots import (
        plot_clusters,
        plot_discs,
        plot_path,
        plot_trajectory,
        plot_wheel_speeds,
    )

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    summary: dict[str, Any] = {}
    report(progress, _STEPS, 0, 3)

    # Section 6.2: filtering (Figures 6.6-6.7)
    discs, start, goal = _scene("filtering_15")
    f = filter_discs(discs)
    a_all, a_kept = union_area(discs), union_area(discs[f.kept])
    res_f = plan(start, goal, discs)
    summary["filtering"] = {
        "thesis": THESIS["filtering_example"],
        "n_discs": len(discs),
        "removed": [int(i) + 1 for i in f.removed],
        "kept": [int(i) + 1 for i in f.kept],
        "union_area_all": a_all,
        "union_area_kept": a_kept,
        "relative_area_change": abs(a_all - a_kept) / a_all,
        "path_length": res_f.length,
    }
    fig, axes = plt.subplots(1, 2, figsize=(13, 6), constrained_layout=True)
    plot_discs(discs, labels=True, ax=axes[0])
    axes[0].set_title(f"Figure 6.6 analogue: {len(discs)} obstacle discs")
    plot_discs(discs, removed=list(f.removed), labels=True, ax=axes[1])
    plot_path(res_f.path, start=start, goal=goal, ax=axes[1])
    axes[1].set_title(
        f"Figure 6.7 analogue: {len(f.removed)} invalid (dashed) removed, {len(f.kept)} kept"
    )
    written.append(save_figure(fig, out / "fig_6_6_6_7_filtering.png"))
    report(progress, _STEPS, 1, 3)

    # Sections 6.3-6.4: clusters and the optimal path (Figures 6.13-6.15)
    discs, start, goal = _scene("clusters_11")
    cr = identify_clusters(discs)
    res = plan(start, goal, discs)
    unpruned = plan(start, goal, discs, prune=False)
    summary["clusters"] = {
        "thesis": THESIS["cluster_example"],
        "n_discs": len(discs),
        "convex_clusters": [[int(i) + 1 for i in c] for c in cr.convex],
        "conglomerates": [[int(i) + 1 for i in c] for c in cr.components],
        "path_length": res.length,
        "path_length_unpruned": unpruned.length,
        "n_segments": res.n_segments,
        "n_arcs": res.n_arcs,
        "plan_time_s": res.plan_time_s,
    }
    fig, ax = plt.subplots(figsize=(11, 6), constrained_layout=True)
    plot_clusters(discs, cr.convex, ax=ax)
    plot_path(res.path, start=start, goal=goal, ax=ax)
    ax.set_title(
        f"Figures 6.13-6.15 analogue: {len(cr.convex)} convex clusters, optimal path "
        f"{res.length:.3f} m ({res.n_segments} segments, {res.n_arcs} arcs)"
    )
    written.append(save_figure(fig, out / "fig_6_13_6_15_clusters_path.png"))
    report(progress, _STEPS, 2, 3)

    # Section 6.5: path following (Figures 6.16-6.19)
    # the robot's body (radius R) must clear the discs: plan with that clearance
    params = FollowParams()
    res_b = plan(start, goal, discs, robot_radius=params.radius)
    fr = follow_path(res_b.path, params, obstacles=discs)
    summary["following"] = {
        "robot_radius_clearance": params.radius,
        "path_length": res_b.length,
        "thesis_parameters": THESIS["path_following"],
        "reached": bool(fr.reached),
        "time_to_goal_s": float(fr.time_to_goal),
        "max_tracking_error_m": float(np.max(fr.tracking_error)),
        "mean_tracking_error_m": float(np.mean(fr.tracking_error)),
        "max_wheel_speed": float(np.max(np.abs(fr.wheel_speeds))),
    }
    fig, ax = plt.subplots(figsize=(11, 6), constrained_layout=True)
    plot_discs(discs, ax=ax)
    plot_path(res_b.path, start=start, goal=goal, ax=ax)
    plot_trajectory(fr, robot_radius=params.radius, every=60, ax=ax)
    ax.set_title(
        f"Figures 6.16-6.18 analogue: goal reached in {fr.time_to_goal:.2f} s, "
        f"max tracking error {np.max(fr.tracking_error):.3f} m"
    )
    written.append(save_figure(fig, out / "fig_6_16_6_18_following.png"))
    if video and fr.recording is not None:
        written.append(save_video(fr.recording, out / "fig_6_16_6_18_following.gif"))
    fig, ax = plt.subplots(figsize=(9, 4.5), constrained_layout=True)
    plot_wheel_speeds(fr, ax=ax)
    ax.set_title("Figure 6.19 analogue: wheel speeds")
    written.append(save_figure(fig, out / "fig_6_19_wheel_speeds.png"))
    report(progress, _STEPS, 3, 3)

    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    written.append(out / "summary.json")
    fs, cs, fo = summary["filtering"], summary["clusters"], summary["following"]
    md = [
        "# Chapter 6 examples beside the thesis",
        "",
        "| item | thesis | ours |",
        "|---|---|---|",
        f"| filtering (Figs 6.6-6.7) | {fs['thesis']} | {fs['n_discs']} discs, "
        f"{len(fs['removed'])} removed {fs['removed']}, {len(fs['kept'])} kept; union area "
        f"{fs['union_area_all']:.4f} m^2 before and {fs['union_area_kept']:.4f} m^2 after "
        f"(relative change {fs['relative_area_change']:.1e}) |",
        f"| clusters (Figs 6.14-6.15) | {cs['thesis']} | {cs['n_discs']} discs in "
        f"{len(cs['convex_clusters'])} convex clusters {cs['convex_clusters']} |",
        f"| optimal path (Fig 6.13) | globally optimal path through the clusters | "
        f"{cs['path_length']:.4f} m ({cs['n_segments']} segments, {cs['n_arcs']} arcs); "
        f"unpruned search {cs['path_length_unpruned']:.4f} m |",
        f"| following (Figs 6.16-6.19) | R = 3 m, tau = 0.01 s, omega_0 = 0.1, v_up = 20 m/s, "
        f"sigma = 0.5 / 1; the robot follows the path | path planned with 3 m clearance "
        f"({fo['path_length']:.3f} m); reached: {fo['reached']}, in "
        f"{fo['time_to_goal_s']:.2f} s; tracking error max {fo['max_tracking_error_m']:.3f} m, "
        f"mean {fo['mean_tracking_error_m']:.3f} m; max wheel speed "
        f"{fo['max_wheel_speed']:.1f} m/s |",
        "",
        "Disc numbers are 1-based, as in the thesis's figures.  The thesis prints no disc",
        "positions, so the scenes are ours (experiments/ch6_scenes.json); the comparison is",
        "of kind (counts, behaviour), not of numbers.",
    ]
    (out / "summary.md").write_text("\n".join(md) + "\n")
    written.append(out / "summary.md")
    return written
