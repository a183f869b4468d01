"""Figures drawn from recordings.  matplotlib is imported inside each function."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from swarmshaper.engine.recorder import Recording

__all__ = ["plot_run", "plot_paths", "plot_objective_map", "plot_degree"]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_paths(rec: Recording, ax, *, title: str | None = None, labels: bool = True) -> None:
    """Figure 2.2 style: paths, start (hollow) and end (filled), labels ``robot(point)``."""
    pos = rec.positions
    n = pos.shape[1]
    cmap = _plt().get_cmap("tab10" if n <= 10 else "viridis")
    for i in range(n):
        c = cmap(i % 10) if n <= 10 else cmap(i / max(1, n - 1))
        ax.plot(pos[:, i, 0], pos[:, i, 1], "-", color=c, lw=1.0, alpha=0.85)
        ax.plot(*pos[0, i], "o", mfc="none", mec=c, ms=6)
        ax.plot(*pos[-1, i], "o", color=c, ms=6)
        if labels and n <= 30:
            ax.annotate(
                f"{i + 1}({int(rec.points[-1, i]) + 1})",
                pos[-1, i],
                textcoords="offset points",
                xytext=(4, 4),
                fontsize=8,
            )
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


def plot_run(rec: Recording, path: str | Path) -> Path:
    """One figure per run: paths, formation error and degree of d(X) over time."""
    plt = _plt()
    fig = plt.figure(figsize=(12, 5.5), constrained_layout=True)
    gs = fig.add_gridspec(2, 2, width_ratios=[1.4, 1])
    ax = fig.add_subplot(gs[:, 0])
    m = rec.meta
    plot_paths(
        rec, ax, title=f"{m.get('scenario', '')}: {m.get('protocol', '')}, seed {m.get('seed', '')}"
    )
    ax1 = fig.add_subplot(gs[0, 1])
    ax1.semilogy(rec.step_times, np.maximum(rec.formation_error, 1e-6))
    ax1.set_ylabel("formation error (m)")
    ax1.grid(alpha=0.3, which="both")
    ax2 = fig.add_subplot(gs[1, 1], sharex=ax1)
    plot_degree(rec, ax2)
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
