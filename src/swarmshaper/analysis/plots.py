"""Figures drawn from recordings.  matplotlib is imported inside each function."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from swarmshaper.engine.recorder import Recording
from swarmshaper.limits import display_text

__all__ = ["plot_run", "plot_paths", "plot_objective_map", "plot_degree"]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_paths(rec: Recording, ax, *, title: str | None = None, labels: bool = True) -> None:
    """Figure 2.2 style: paths, start (hollow) and end (filled), labels ``robot(point)``.

    Robots that joined start where they joined; robots that left end where
    they left (marked with a cross).  Two-wheeled robots get a heading tick.
    """
    pos = rec.positions
    pts = rec.points
    heads = rec.headings
    n = pos.shape[1]
    cmap = _plt().get_cmap("tab10" if n <= 10 else "viridis")
    alive = ~np.isnan(pos[:, :, 0])
    for i in range(n):
        ks = np.flatnonzero(alive[:, i])
        if ks.size == 0:
            continue
        first, last = int(ks[0]), int(ks[-1])
        c = cmap(i % 10) if n <= 10 else cmap(i / max(1, n - 1))
        ax.plot(pos[:, i, 0], pos[:, i, 1], "-", color=c, lw=1.0, alpha=0.85)
        ax.plot(*pos[first, i], "o", mfc="none", mec=c, ms=6)
        ended = last < pos.shape[0] - 1
        ax.plot(*pos[last, i], "x" if ended else "o", color=c, ms=6)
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
    ax.set_ylabel("degree of d(X)")
    ax.grid(alpha=0.3)


def plot_run(rec: Recording, path):
    """One figure per run: paths, formation error and degree of d(X) over time.

    ``path`` is a file path or a binary file object (written as PNG).

    Runs without map points show the mean command and the team size instead.
    """
    plt = _plt()
    fig = plt.figure(figsize=(12, 5.5), constrained_layout=True)
    gs = fig.add_gridspec(2, 2, width_ratios=[1.4, 1])
    ax = fig.add_subplot(gs[:, 0])
    m = rec.meta
    title = f"{m.get('scenario', '')}: {m.get('protocol', '')}, seed {m.get('seed', '')}"
    plot_paths(rec, ax, title=display_text(title))
    ax1 = fig.add_subplot(gs[0, 1])
    t = rec.step_times
    if "formation_error" in rec.series:
        err = np.nan_to_num(rec.formation_error, nan=1e-6)
        ax1.semilogy(t, np.maximum(err, 1e-6))
        ax1.set_ylabel("formation error (m)")
    else:
        ax1.plot(t, rec.mean_control)
        ax1.set_ylabel("mean |command|")
    ax1.grid(alpha=0.3, which="both")
    ax2 = fig.add_subplot(gs[1, 1], sharex=ax1)
    if "degree" in rec.series:
        plot_degree(rec, ax2)
    else:
        ax2.step(t, rec.n_alive if "n_alive" in rec.series else np.full(t.size, rec.n_uids))
        ax2.set_ylabel("robots")
        ax2.set_xlabel("t (s)")
        ax2.grid(alpha=0.3)
    if hasattr(path, "write"):
        fig.savefig(path, dpi=120, format="png")
    else:
        path = Path(path)
        fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
