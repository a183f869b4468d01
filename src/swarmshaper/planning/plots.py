"""Figures for Chapter 6 (matplotlib is imported inside each function).

Each function draws on the given axes (or a new figure) and returns the axes.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from swarmshaper.planning.follow import FollowResult
from swarmshaper.planning.path import Path

__all__ = [
    "plot_clusters",
    "plot_discs",
    "plot_path",
    "plot_trajectory",
    "plot_wheel_speeds",
]


def _axes(ax: Any) -> Any:
    if ax is not None:
        return ax
    import matplotlib.pyplot as plt

    _, ax = plt.subplots(figsize=(6, 6))
    return ax


def _finish(ax: Any) -> None:
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def plot_discs(
    discs: np.ndarray,
    *,
    removed: Sequence[int] = (),
    labels: bool = False,
    ax: Any = None,
) -> Any:
    """Obstacle discs, kept ones shaded and removed (invalid) ones dashed (Figs 6.6-6.7).

    Parameters
    ----------
    discs
        ``(n, 3)`` discs.
    removed
        Indices of discs removed by filtering.
    labels
        Write each disc's index (1-based, as in the thesis figures) at its centre.
    """
    from matplotlib.patches import Circle

    ax = _axes(ax)
    gone = set(int(i) for i in removed)
    patches = []
    for k, (x, y, r) in enumerate(np.asarray(discs, dtype=float)):
        if k in gone:
            patches.append(Circle((x, y), r, fill=False, ls="--", ec="0.5", lw=1))
        else:
            patches.append(Circle((x, y), r, fc="0.75", ec="k", lw=1, alpha=0.8))
        if labels:
            ax.text(x, y, str(k + 1), ha="center", va="center", fontsize=8)
    _add_patches(ax, patches)
    _finish(ax)
    return ax


def _add_patches(ax: Any, patches: list[Any]) -> None:
    """Add patches as one collection: the same picture, far faster with thousands of discs."""
    from matplotlib.collections import PatchCollection

    if patches:
        ax.add_collection(PatchCollection(patches, match_original=True), autolim=True)


def plot_clusters(
    discs: np.ndarray, clusters: Sequence[Sequence[int]], *, hulls: bool = True, ax: Any = None
) -> Any:
    """Discs coloured by cluster, with each cluster's convex hull outline.

    A disc in several clusters takes the colour of the first.
    """
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    from swarmshaper.planning.clusters import disc_hull

    ax = _axes(ax)
    discs = np.asarray(discs, dtype=float)
    cmap = plt.get_cmap("tab10")
    painted: set[int] = set()
    patches = []
    for c, members in enumerate(clusters):
        colour = cmap(c % 10)
        for i in members:
            if i in painted:
                continue
            painted.add(int(i))
            x, y, r = discs[i]
            patches.append(Circle((x, y), r, fc=colour, ec="k", lw=0.8, alpha=0.6))
        if hulls:
            hull = disc_hull(discs, np.asarray(members, dtype=int))
            pts = []
            for i, a, b in hull.arcs:
                x, y, r = discs[int(i)]
                t = np.linspace(a, b, max(int(np.ceil((b - a) / 0.05)), 2))
                pts.append(np.column_stack([x + r * np.cos(t), y + r * np.sin(t)]))
            ring = np.concatenate(pts + [pts[0][:1]])
            ax.plot(ring[:, 0], ring[:, 1], color=colour, lw=1.2)
    _add_patches(ax, patches)
    _finish(ax)
    return ax


def plot_path(
    path: Path | None,
    *,
    start: np.ndarray | None = None,
    goal: np.ndarray | None = None,
    ax: Any = None,
    color: str = "red",
) -> Any:
    """The planned path (red, as in Figs 6.15-6.18) with start and goal markers."""
    ax = _axes(ax)
    if path is not None:
        poly = path.polyline
        ax.plot(poly[:, 0], poly[:, 1], color=color, lw=2, label="path")
        start = path.start if start is None else start
        goal = path.goal if goal is None else goal
    if start is not None:
        ax.plot(*start, "o", color="green", label="START")
    if goal is not None:
        ax.plot(*goal, "*", color="black", ms=12, label="END")
    _finish(ax)
    return ax


def plot_trajectory(
    result: FollowResult, *, robot_radius: float | None = None, every: int = 0, ax: Any = None
) -> Any:
    """The robot's trajectory; optionally its disc outline every ``every`` samples."""
    from matplotlib.patches import Circle

    ax = _axes(ax)
    xy = result.poses[:, :2]
    ax.plot(xy[:, 0], xy[:, 1], color="tab:blue", lw=1.2, label="robot")
    if robot_radius and every:
        for x, y, psi in result.poses[::every]:
            ax.add_patch(Circle((x, y), robot_radius, fill=False, ec="tab:blue", lw=0.6))
            ax.plot(
                [x, x + robot_radius * np.cos(psi)],
                [y, y + robot_radius * np.sin(psi)],
                color="tab:blue",
                lw=0.6,
            )
    _finish(ax)
    return ax


def plot_wheel_speeds(result: FollowResult, *, ax: Any = None) -> Any:
    """Left and right wheel speeds against time (Figure 6.19)."""
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(7, 3))
    ax.plot(result.t, result.wheel_speeds[:, 0], label="left wheel $v_l$")
    ax.plot(result.t, result.wheel_speeds[:, 1], label="right wheel $v_r$")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("wheel speed (m/s)")
    ax.legend()
    return ax
