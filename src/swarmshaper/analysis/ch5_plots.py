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

__all__ = ["plot_cornering", "plot_error_series", "snapshot_times"]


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
