"""Figures of Chapter 5 runs (leaders cornered by two-wheeled followers).

Measurement code: it draws true positions, which no follower ever sees.
matplotlib is imported by the caller's ``ax`` (nothing here imports it at
module level).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from swarmshaper.engine.recorder import Recording
from swarmshaper.engine.world import role_code

__all__ = ["plot_corners_run", "plot_cornering", "plot_error_series", "snapshot_times"]


def _bodies(ax: Any, xy: np.ndarray, radius: np.ndarray, heading: np.ndarray | None, **kw) -> None:
    """Discs of the given radii, with a heading tick from the centre to the rim."""
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle

    patches = [
        Circle((float(p[0]), float(p[1])), float(r)) for p, r in zip(xy, radius, strict=True)
    ]
    ax.add_collection(PatchCollection(patches, **kw))
    if heading is not None:
        tip = xy + radius[:, None] * np.stack([np.cos(heading), np.sin(heading)], axis=1)
        for p, q in zip(xy, tip, strict=True):
            ax.plot([p[0], q[0]], [p[1], q[1]], color="k", lw=0.8, zorder=5)


def snapshot_times(rec: Recording, k: int) -> list[int]:
    """``k`` sample indices spread evenly over the recording (first and last included)."""
    n = rec.n_samples
    return sorted({int(round(v)) for v in np.linspace(0, n - 1, max(2, k))})


def plot_cornering(
    rec: Recording,
    ax: Any,
    *,
    kappa: np.ndarray | None = None,
    arena: tuple[float, float, float, float] | None = None,
    snapshots: int = 0,
    title: str | None = None,
) -> None:
    """Trajectories of a leader-follower run (Figures 5.9, 5.12, 5.15).

    Leaders red, followers' starts green and ends blue (the thesis's
    colours), every body drawn to scale with a heading tick, the followers'
    final desired points ``kappa`` ``(f, 2)`` as stars, and ``snapshots``
    intermediate poses (faint) along the way.
    """
    pos = rec.positions  # (samples, uids, 2), NaN where absent
    head = rec.headings
    role = rec.uid_role
    radius = rec.uid_radius
    lead = np.flatnonzero(role == role_code("leader"))
    fol = np.flatnonzero(role == role_code("follower"))
    for u in fol:
        ax.plot(pos[:, u, 0], pos[:, u, 1], lw=1.0, color="0.45", zorder=2)
    for u in lead:
        ax.plot(pos[:, u, 0], pos[:, u, 1], lw=1.0, color="tab:red", alpha=0.6, zorder=2)
    for k in snapshot_times(rec, snapshots + 2)[1:-1] if snapshots else []:
        alive = np.isfinite(pos[k, :, 0])
        idx = np.flatnonzero(alive)
        h = None if head is None else head[k, idx]
        colours = np.where(role[idx] == role_code("leader"), "tab:red", "tab:blue")
        _bodies(ax, pos[k, idx], radius[idx], h, facecolor=colours, alpha=0.18, zorder=3)
    first = np.argmax(np.isfinite(pos[:, :, 0]), axis=0)
    h0 = None if head is None else head[first[fol], fol]
    _bodies(ax, pos[first[fol], fol], radius[fol], h0, facecolor="tab:green", alpha=0.8, zorder=4)
    end = -1
    hl = None if head is None else head[end, lead]
    hf = None if head is None else head[end, fol]
    _bodies(ax, pos[end, lead], radius[lead], hl, facecolor="tab:red", alpha=0.9, zorder=4)
    _bodies(ax, pos[end, fol], radius[fol], hf, facecolor="tab:blue", alpha=0.8, zorder=4)
    for j, u in enumerate(fol):
        ax.annotate(
            str(j + 1), pos[end, u], fontsize=7, ha="center", va="center", color="w", zorder=6
        )
    if kappa is not None and len(kappa):
        k = np.asarray(kappa, dtype=float)
        ax.scatter(
            k[:, 0], k[:, 1], marker="*", s=90, color="gold", edgecolor="k", lw=0.5, zorder=7
        )
    if arena is not None:
        xmin, ymin, xmax, ymax = arena
        ax.plot([xmin, xmax, xmax, xmin, xmin], [ymin, ymin, ymax, ymax, ymin], color="k", lw=1.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.3)
    if title:
        ax.set_title(title)


def plot_error_series(series: dict[str, Any], ax_disp: Any, ax_angle: Any | None = None) -> None:
    """Each follower's displacement error (and view-angle error) over time, with
    their sum as the highest curve (Figures 5.10-5.11)."""
    t = np.asarray(series["t"], dtype=float)
    for key, ax, unit in (("displacement", ax_disp, "m"), ("angle", ax_angle, "rad")):
        if ax is None:
            continue
        v = np.array(
            [[np.nan if e is None else e for e in row] for row in series[key]], dtype=float
        ).reshape(t.size, -1)
        for j in range(v.shape[1]):
            ax.plot(t, v[:, j], lw=1.0, label=f"follower {j + 1}")
        ax.plot(t, np.nansum(v, axis=1), lw=1.6, color="k", label="sum")
        ax.set_xlabel("t (s)")
        ax.set_ylabel(f"{key} error ({unit})")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=2)


def _error_matrix(series: dict[str, Any], key: str) -> tuple[np.ndarray, np.ndarray]:
    """``(t, values)`` of one error of ``metrics["error_series"]``: ``(T,)``, ``(T, f)``."""
    t = np.asarray(series["t"], dtype=float)
    v = np.array(
        [[np.nan if e is None else e for e in row] for row in series.get(key, [])], dtype=float
    )
    return t, v.reshape(t.size, -1) if v.size else np.empty((t.size, 0))


def plot_corners_run(
    rec: Recording,
    metrics: dict[str, Any] | None,
    path: Any,
    arena: tuple[float, float, float, float] | None,
) -> Any:
    """The run figure of a corners objective (Chapter 5 leader-follower).

    Left: the arena's walls, each robot's path in its colour
    (:func:`~swarmshaper.analysis.colours.robot_colours`: leaders red), its
    body at the start (hollow, dashed) and at the end (filled) drawn at its
    true radius (``rec.uid_radius``) with a heading tick from the centre to
    the rim; leaders are labelled ``L1``.., followers ``F1``.. (in
    ``metrics["follower_uids"]`` order).  Right: each follower's
    displacement error |x_i - kappa_i| over time (from
    ``metrics["error_series"]``, see :func:`plot_error_series`), the
    view-angle error, and the smallest gap between two bodies (m).

    Parameters
    ----------
    rec
        The run's recording.
    metrics
        The run's JSON summary (:func:`swarmshaper.runner.result_of`), or None.
    path
        A file path or a binary file object (written as PNG).
    arena
        ``(xmin, ymin, xmax, ymax)`` of the walls, or None.

    Returns
    -------
    The ``path`` written.
    """
    from matplotlib.collections import PatchCollection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Patch

    from swarmshaper.analysis.colours import robot_colours
    from swarmshaper.analysis.plots import (
        _first_last,
        _plt,
        plot_series,
        run_title,
        save_png,
    )

    plt = _plt()
    metrics = metrics or {}
    pos = rec.positions
    head = rec.headings
    role = rec.uid_role
    radius = np.asarray(rec.uid_radius, dtype=float)
    colours = robot_colours(rec.n_uids, role)
    lead = np.flatnonzero(role == role_code("leader"))
    fol = [int(u) for u in metrics.get("follower_uids", np.flatnonzero(role != 1))]
    first, last = _first_last(~np.isnan(pos[:, :, 0]))

    fig = plt.figure(figsize=(12.5, 6.2), constrained_layout=True)
    gs = fig.add_gridspec(3, 2, width_ratios=[1.15, 1])
    fig.suptitle(run_title(rec, metrics), fontsize=11)
    ax = fig.add_subplot(gs[:, 0])
    if arena is not None:
        xmin, ymin, xmax, ymax = arena
        ax.plot([xmin, xmax, xmax, xmin, xmin], [ymin, ymin, ymax, ymax, ymin], color="k", lw=2)
    starts, ticks = [], []
    for u in range(rec.n_uids):
        if first[u] < 0:
            continue
        c = colours[u]
        ax.plot(pos[:, u, 0], pos[:, u, 1], "-", color=c, lw=1.0, alpha=0.7, zorder=2)
        p0, p1 = pos[first[u], u], pos[last[u], u]
        starts.append(Circle((float(p0[0]), float(p0[1])), float(radius[u])))
        body = Circle(
            (float(p1[0]), float(p1[1])),
            max(float(radius[u]), 1e-9),
            facecolor=c,
            edgecolor="k",
            lw=0.8,
            alpha=0.9,
            zorder=4,
            gid=f"body-{u}",
        )
        ax.add_patch(body)
        if head is not None:
            for k in (first[u], last[u]):
                h = head[k, u]
                tip = pos[k, u] + radius[u] * np.array([np.cos(h), np.sin(h)])
                ticks.append((pos[k, u], tip))
        name = f"L{int(np.searchsorted(lead, u)) + 1}" if u in lead else None
        if u in fol:
            name = f"F{fol.index(u) + 1}"
        if name:
            ax.annotate(
                name,
                (float(p1[0]), float(p1[1]) + float(radius[u])),
                textcoords="offset points",
                xytext=(0, 2),
                ha="center",
                fontsize=8,
                fontweight="bold" if u in lead else "normal",
                zorder=6,
            )
    ax.add_collection(
        PatchCollection(
            starts, facecolor="none", edgecolor="0.35", lw=0.8, linestyle="--", zorder=3
        )
    )
    for p, q in ticks:
        ax.plot([p[0], q[0]], [p[1], q[1]], color="k", lw=1.0, zorder=5)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.3)
    handles = [
        Patch(facecolor="none", edgecolor="0.35", linestyle="--", label="start (body to scale)"),
        Patch(facecolor="0.6", edgecolor="k", label="end (body to scale)"),
        Line2D([], [], color="k", lw=1.0, label="heading (centre to rim)"),
    ]
    if lead.size:
        handles.append(Patch(facecolor=colours[lead[0]], edgecolor="k", label="leader L1.."))
    if fol:
        handles.append(
            Patch(facecolor=colours[fol[0]], edgecolor="k", label="followers F1.. (own colours)")
        )
    if arena is not None:
        handles.append(Line2D([], [], color="k", lw=2, label="arena wall"))
    ax.legend(handles=handles, loc="upper left", fontsize=7, framealpha=0.9)

    series = metrics.get("error_series")
    ax1 = fig.add_subplot(gs[0, 1])
    ax2 = fig.add_subplot(gs[1, 1], sharex=ax1)
    ax3 = fig.add_subplot(gs[2, 1], sharex=ax1)
    for ax_, key, unit, label in (
        (ax1, "displacement", "m", "displacement error |x_i - kappa_i|"),
        (ax2, "angle", "rad", "view-angle error"),
    ):
        if not series:
            continue
        t, v = _error_matrix(series, key)
        uids = [int(u) for u in series.get("follower_uids", fol)]
        for j in range(v.shape[1]):
            u = uids[j] if j < len(uids) else None
            c = colours[u] if u is not None and u < rec.n_uids else None
            tag = f"F{fol.index(u) + 1}" if u in fol else f"follower {j + 1}"
            ax_.plot(t, v[:, j], lw=1.2, color=c, label=tag)
        ax_.set_ylabel(f"{label.split(' |')[0]} ({unit})", fontsize=9)
        ax_.set_title(label, fontsize=9, loc="left")
        ax_.grid(alpha=0.3)
    if series:
        ax1.legend(fontsize=7, ncol=min(4, max(1, len(fol))), loc="upper right")
    if not plot_series(rec, "min_distance", ax3):
        ax3.set_xlabel("t (s)")
    else:
        ax3.set_ylabel("closest centres (m)", fontsize=9)
        contact = 2 * float(radius.max()) if radius.size else 0.0
        if contact > 0:
            ax3.axhline(contact, color="tab:red", lw=0.8, ls=":", label="bodies touch")
            ax3.legend(fontsize=7, loc="upper right")
        ax3.set_title("closest pair of robots", fontsize=9, loc="left")
        ax3.set_ylim(bottom=0)
    for a in (ax1, ax2):
        a.tick_params(labelbottom=False)
    return save_png(fig, path)
