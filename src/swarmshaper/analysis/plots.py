"""Figures drawn from recordings.  matplotlib is imported inside each function."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from swarmshaper.analysis.colours import robot_colours
from swarmshaper.engine.recorder import Recording
from swarmshaper.limits import display_text

__all__ = [
    "plot_degree",
    "plot_goal_run",
    "plot_map_run",
    "plot_objective_map",
    "plot_paths",
    "plot_run",
    "plot_series",
    "robot_colours",
    "series_label",
]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


#: units of the recorded per-step series, for axis labels
SERIES_UNITS = {
    "formation_error": "m",
    "shape_error": "m",
    "degree": "points",
    "lattice_defects": "robots",
    "n_alive": "robots",
    "mean_control": "m/s",
    "max_control": "m/s",
    "min_distance": "m",
    "edge_norm_sum": "m",
    "goal_distance": "m",
    "sum_displacement_error": "m",
    "max_displacement_error": "m",
    "sum_angle_error": "rad",
    "max_angle_error": "rad",
    "connected": "0/1",
}

#: integer-valued series (integer ticks)
INTEGER_SERIES = frozenset({"degree", "lattice_defects", "n_alive", "connected"})

#: paths are drawn thin and faint above this many robots, and not at all above
#: :data:`MAX_PATH_TEAM`
FAINT_PATH_TEAM = 30
MAX_PATH_TEAM = 120


def series_label(name: str) -> str:
    """An axis label for a recorded series: ``"formation error (m)"``."""
    unit = SERIES_UNITS.get(name)
    text = {"degree": "degree of d(X)", "n_alive": "robots in the team"}.get(
        name, name.replace("_", " ")
    )
    return f"{text} ({unit})" if unit else text


def integer_ticks(axis: Any) -> None:
    """Integer tick positions on ``axis`` (``ax.xaxis`` or ``ax.yaxis``): counts, robots."""
    from matplotlib.ticker import MaxNLocator

    axis.set_major_locator(MaxNLocator(integer=True))


def _first_last(alive: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First and last sample of each column of ``alive`` ``(K, U)`` (-1: never alive)."""
    any_ = alive.any(axis=0)
    first = np.where(any_, np.argmax(alive, axis=0), -1)
    last = np.where(any_, alive.shape[0] - 1 - np.argmax(alive[::-1], axis=0), -1)
    return first, last


def marker_handles(
    *, left: bool, label_example: str | None = None, start: bool = True
) -> list[Any]:
    """Legend entries of the start/end markers: hollow circle = start, filled = end,
    cross = left the team, and what a label such as ``9(1)`` means."""
    from matplotlib.lines import Line2D

    grey = "0.35"
    out = []
    if start:
        out.append(Line2D([], [], ls="", marker="o", mfc="none", mec=grey, ms=6, label="start"))
    out.append(Line2D([], [], ls="", marker="o", color=grey, ms=6, label="end"))
    if left:
        out.append(Line2D([], [], ls="", marker="x", color=grey, ms=6, label="left the team"))
    if label_example:
        uid, point = label_example.rstrip(")").split("(")
        out.append(
            Line2D(
                [], [], ls="", marker="", label=f"{label_example}: robot {uid} at map point {point}"
            )
        )
    return out


def plot_paths(
    rec: Recording,
    ax,
    *,
    title: str | None = None,
    labels: bool = True,
    legend: bool = True,
) -> None:
    """Figure 2.2 style: paths, start (hollow) and end (filled), labels ``robot(point)``.

    Robots that joined start where they joined; robots that left end where
    they left (marked with a cross).  Two-wheeled robots get a heading tick.
    Colours are :func:`~swarmshaper.analysis.colours.robot_colours` (those of
    the run's video and HTML replay); ``legend`` explains the markers and
    labels.  Above :data:`FAINT_PATH_TEAM` robots the paths are thin and faint.
    """
    pos = rec.positions
    pts = rec.points
    heads = rec.headings
    n = pos.shape[1]
    colours = robot_colours(n, rec.uid_role)
    alive = ~np.isnan(pos[:, :, 0])
    first_of, last_of = _first_last(alive)
    lw, alpha, ms = (1.0, 0.85, 6) if n <= FAINT_PATH_TEAM else (0.4, 0.35, 3)
    for i in range(n):
        if first_of[i] < 0:
            continue
        first, last = int(first_of[i]), int(last_of[i])
        c = colours[i]
        if n <= MAX_PATH_TEAM:
            ax.plot(pos[:, i, 0], pos[:, i, 1], "-", color=c, lw=lw, alpha=alpha)
        ax.plot(*pos[first, i], "o", mfc="none", mec=c, ms=ms)
        ended = last < pos.shape[0] - 1
        ax.plot(*pos[last, i], "x" if ended else "o", color=c, ms=ms)
        if heads is not None and not ended:  # heading of a two-wheeled robot
            h = heads[last, i]
            ax.quiver(
                *pos[last, i],
                np.cos(h),
                np.sin(h),
                color=c,
                angles="xy",
                scale_units="width",
                scale=18,
                width=0.005,
                zorder=3,
            )
        if labels and n <= 30:
            claim = int(pts[last, i])
            tag = f"{i + 1}({claim + 1})" if claim >= 0 else f"{i + 1}"
            ax.annotate(tag, pos[last, i], textcoords="offset points", xytext=(4, 4), fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.3)
    if legend:
        _paths_legend(ax, rec)
    if title:
        ax.set_title(title)


def plot_objective_map(D: np.ndarray, ax, *, r: float | None = None) -> None:
    """Figure 2.3 style: the objective map with point labels (and control-range links)."""
    if r is not None:
        for a in range(D.shape[0]):
            for b in range(a + 1, D.shape[0]):
                if np.linalg.norm(D[a] - D[b]) <= r:
                    ax.plot(*zip(D[a], D[b], strict=True), "-", color="0.8", lw=0.8, zorder=0)
    ax.plot(D[:, 0], D[:, 1], "s", color="k", ms=6)
    if D.shape[0] <= 60:
        for k, d in enumerate(D):
            ax.annotate(f"d{k + 1}", d, textcoords="offset points", xytext=(4, 4), fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.3)
    ax.set_title("objective map")


def plot_degree(rec: Recording, ax, *, label: str | None = None) -> None:
    """Figure 2.4 style: degree of d(X) (distinct points held) over time."""
    ax.step(rec.step_times, rec.degree, where="post", label=label)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(series_label("degree"))
    integer_ticks(ax.yaxis)
    ax.grid(alpha=0.3)


def _paths_legend(ax: Any, rec: Recording, *, map_points: bool = False, extra=()) -> None:
    """The legend of :func:`plot_paths`'s markers, a label example, and ``extra`` entries."""
    from matplotlib.lines import Line2D

    pts = rec.points
    _, last = _first_last(~np.isnan(rec.positions[:, :, 0]))
    left = bool(((last >= 0) & (last < rec.n_samples - 1)).any())
    example = None
    if rec.n_uids <= 30:
        for i in range(rec.n_uids):
            if last[i] >= 0 and pts[last[i], i] >= 0:
                example = f"{i + 1}({int(pts[last[i], i]) + 1})"
                break
    handles = marker_handles(left=left, label_example=example)
    if map_points:
        handles.append(
            Line2D(
                [], [], ls="", marker="s", mfc="none", mec="0.6", ms=8, label="map point (fitted)"
            )
        )
    ax.legend(handles=[*handles, *extra], loc="best", fontsize=7, framealpha=0.85)


def run_title(rec: Recording, metrics: dict | None = None) -> str:
    """``scenario: protocol, seed s``, and the outcome when the metrics are given."""
    m = rec.meta
    seed = m.get("seed")
    title = display_text(
        f"{m.get('scenario', '')}: {m.get('protocol', '')}"
        + ("" if seed is None or seed == "" else f", seed {seed}")
    )
    if metrics:
        done = "converged" if metrics.get("converged") else "NOT converged"
        outcome = metrics.get("outcome")
        title += f"; {done}" + (f" ({outcome})" if outcome and outcome != "converged" else "")
        if metrics.get("sim_time") is not None:
            title += f" at t = {float(metrics['sim_time']):.1f} s"
    return title


def save_png(fig: Any, path: Any) -> Any:
    """Write ``fig`` as PNG (120 dpi) to a path or a binary file object; close it."""
    plt = _plt()
    if hasattr(path, "write"):
        fig.savefig(path, dpi=120, format="png")
    else:
        path = Path(path)
        fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_series(rec: Recording, name: str, ax: Any, *, log: bool = False, **kw: Any) -> bool:
    """A recorded per-step series over time, labelled with its unit; False if absent."""
    if name not in rec.series:
        return False
    t = rec.step_times
    v = np.asarray(rec.series[name], dtype=float)
    if name in INTEGER_SERIES:
        ax.step(t, v, where="post", **kw)
        integer_ticks(ax.yaxis)
    elif log and _wide(v):
        ax.semilogy(t, np.maximum(np.nan_to_num(v, nan=1e-6), 1e-6), **kw)
    else:
        ax.plot(t, v, **kw)
    ax.set_ylabel(series_label(name))
    ax.set_xlabel("t (s)")
    ax.grid(alpha=0.3)
    return True


def _wide(v: np.ndarray) -> bool:
    """Positive values spanning more than two decades (worth a log axis)."""
    f = v[np.isfinite(v) & (v > 0)]
    return bool(f.size) and float(f.max()) / float(f.min()) > 100


def _team_changes(rec: Recording) -> bool:
    return "n_alive" in rec.series and np.ptp(rec.series["n_alive"]) > 0


def plot_map_run(rec: Recording, metrics: dict | None, path: Any) -> Any:
    """The run figure of a map objective (Chapters 2 and 4): paths, formation error and
    degree of d(X) over time.

    Parameters
    ----------
    rec
        The run's recording.
    metrics
        The run's JSON summary (:func:`swarmshaper.runner.result_of`), or None;
        gives the title its outcome.
    path
        A file path or a binary file object (written as PNG).

    Returns
    -------
    The ``path`` written.

    Runs without map points show the mean command and the team size (or the
    closest pair) instead.
    """
    plt = _plt()
    fig = plt.figure(figsize=(12, 5.5), constrained_layout=True)
    gs = fig.add_gridspec(2, 2, width_ratios=[1.4, 1])
    ax = fig.add_subplot(gs[:, 0])
    fig.suptitle(run_title(rec, metrics), fontsize=11)
    from swarmshaper.analysis.animate import targets_of

    targets = targets_of(rec)
    if 0 < targets.shape[0] <= 200:
        ax.plot(*targets.T, "s", mfc="none", mec="0.6", ms=9, zorder=0)
    plot_paths(rec, ax, legend=False)
    _paths_legend(ax, rec, map_points=0 < targets.shape[0] <= 200)
    ax1 = fig.add_subplot(gs[0, 1])
    if not plot_series(rec, "formation_error", ax1, log=True):
        plot_series(rec, "mean_control", ax1)
    ax1.set_xlabel("")
    ax2 = fig.add_subplot(gs[1, 1], sharex=ax1)
    if "degree" in rec.series:
        plot_degree(rec, ax2)
    elif _team_changes(rec) or "min_distance" not in rec.series:
        if not plot_series(rec, "n_alive", ax2):
            ax2.step(rec.step_times, np.full(rec.step_times.size, rec.n_uids), where="post")
            ax2.set_ylabel(series_label("n_alive"))
            integer_ticks(ax2.yaxis)
            ax2.set_xlabel("t (s)")
    else:
        plot_series(rec, "min_distance", ax2)
        ax2.set_ylabel("closest pair (m)")
    return save_png(fig, path)


def plot_run(rec: Recording, path: Any) -> Any:
    """One figure per run (``trajectories.png``): :func:`plot_map_run` without metrics.

    ``path`` is a file path or a binary file object (written as PNG).
    """
    return plot_map_run(rec, None, path)


def plot_goal_run(
    rec: Recording,
    metrics: dict | None,
    path: Any,
    *,
    planned: list[np.ndarray] | None = None,
    obstacles: np.ndarray | None = None,
) -> Any:
    """The run figure of a goal objective (Chapter 6 path following).

    Left: the obstacle discs and the planned path (from ``rec.meta``'s
    ``"obstacles"`` ``[[x, y, r], ...]`` and ``"paths"`` ``[[[x, y], ...], ...]``
    unless given), each robot's path with its start (hollow), end (filled) and
    heading.  Right: the distance to the goal (or the mean command) and the
    wheel speeds over time.

    Parameters
    ----------
    rec
        The run's recording.
    metrics
        The run's JSON summary, or None (gives the title its outcome and
        time to the goal).
    path
        A file path or a binary file object (written as PNG).
    planned
        Planned polylines ``(k, 2)`` instead of the meta's ``"paths"``.
    obstacles
        ``(m, 3)`` discs instead of the meta's ``"obstacles"``.

    Returns
    -------
    The ``path`` written.
    """
    from matplotlib.collections import PatchCollection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Patch

    plt = _plt()
    meta = rec.meta
    if planned is None:
        planned = [np.asarray(p, float).reshape(-1, 2) for p in meta.get("paths", [])]
    if obstacles is None:
        obstacles = np.asarray(meta.get("obstacles", []), float).reshape(-1, 3)
    fig = plt.figure(figsize=(12, 5.5), constrained_layout=True)
    gs = fig.add_gridspec(2, 2, width_ratios=[1.5, 1])
    ax = fig.add_subplot(gs[:, 0])
    title = run_title(rec, metrics)
    if metrics and metrics.get("time_to_goal") is not None:
        title += f"; goal reached in {float(metrics['time_to_goal']):.2f} s"
    fig.suptitle(title, fontsize=11)
    plot_paths(rec, ax, legend=False)
    extra: list[Any] = []
    if obstacles.shape[0]:
        ax.add_collection(
            PatchCollection(
                [Circle((x, y), r) for x, y, r in obstacles],
                facecolor="0.85",
                edgecolor="0.45",
                lw=0.8,
                zorder=0.5,
            )
        )
        extra.append(Patch(facecolor="0.85", edgecolor="0.45", label="obstacle"))
    for k, poly in enumerate(planned):
        ax.plot(*poly.T, "--", color="tab:red", lw=1.2, alpha=0.8, zorder=0.6)
        if k == 0:
            ax.plot(*poly[-1], "*", color="gold", mec="k", ms=14, zorder=1.5)
            extra += [
                Line2D([], [], ls="--", color="tab:red", label="planned path"),
                Line2D([], [], ls="", marker="*", color="gold", mec="k", ms=10, label="goal"),
            ]
    ax.autoscale_view()
    _paths_legend(ax, rec, extra=extra)
    ax1 = fig.add_subplot(gs[0, 1])
    if not plot_series(rec, "goal_distance", ax1):
        plot_series(rec, "mean_control", ax1)
    ax1.set_xlabel("")
    ax2 = fig.add_subplot(gs[1, 1], sharex=ax1)
    wheels = rec.wheel_speeds
    if wheels is not None and np.isfinite(wheels).any():
        colours = robot_colours(rec.n_uids, rec.uid_role)
        for u in range(rec.n_uids):  # forward speed: the mean of the two wheels' speeds
            ax2.plot(rec.times, wheels[:, u].mean(axis=1), "-", color=colours[u], lw=1.0)
        ax2.set_ylabel("forward speed (m/s)")
        ax2.set_xlabel("t (s)")
        ax2.grid(alpha=0.3)
    else:
        plot_series(rec, "mean_control", ax2)
    return save_png(fig, path)
