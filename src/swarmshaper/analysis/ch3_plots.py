"""Figures of Chapter 3 runs (scalable formations).  matplotlib is imported lazily.

All of this is measurement code: it uses absolute positions (the fitted
lattice, the free sites next to the team), which no robot ever sees.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from swarmshaper.engine.recorder import Recording
from swarmshaper.formations.scalable import ScalableFormation, fit_lattice

__all__ = [
    "extension_sites",
    "neighbour_counts",
    "plot_lattice_formation",
    "plot_neighbour_counts",
    "plot_team_size",
]


def extension_sites(positions: np.ndarray, lattice: ScalableFormation) -> tuple[np.ndarray, Any]:
    """Free sites of the best-fitting lattice next to the team (Figure 3.2).

    The lattice is fitted to ``positions`` ``(n, 2)``; a site is an
    extension position when nobody holds it and it lies within the two
    shortest lattice vectors' length (times 1.01) of a held site.

    Returns
    -------
    sites : np.ndarray
        ``(k, 2)`` extension positions.
    fit : tuple
        ``(translation, rms, coords)`` from :func:`fit_lattice`.
    """
    t, rms, coords = fit_lattice(positions, lattice)
    held = coords @ lattice.generators + t
    lengths = np.sort(np.hypot(*np.asarray(lattice.generators).T))
    reach = 1.01 * float(lengths[-1])
    lo, hi = held.min(axis=0) - reach, held.max(axis=0) + reach
    sites, _ = lattice.sites_in_box(lo, hi, t)
    d_held, _ = cKDTree(held).query(sites, k=1)
    free = (d_held > 1e-6 * max(reach, 1.0)) & (d_held <= reach)
    return sites[free], (t, rms, coords)


def neighbour_counts(rec: Recording, R: float) -> np.ndarray:
    """``(K, U)`` robots within ``R`` of each robot at each sample (NaN: not alive)."""
    pos = rec.positions
    out = np.full(pos.shape[:2], np.nan)
    for k in range(pos.shape[0]):
        alive = np.flatnonzero(~np.isnan(pos[k, :, 0]))
        if alive.size == 0:
            continue
        tree = cKDTree(pos[k, alive])
        counts = np.array([len(v) - 1 for v in tree.query_ball_point(pos[k, alive], R)])
        out[k, alive] = counts
    return out


def plot_lattice_formation(
    positions: np.ndarray,
    lattice: ScalableFormation,
    ax: Any,
    *,
    labels: bool = True,
    title: str | None = None,
) -> None:
    """Figure 3.2: robots (filled) and some extension positions (hollow) of the fitted lattice."""
    ext, (t, _, coords) = extension_sites(positions, lattice)
    n = positions.shape[0]
    size = 36 if n <= 100 else max(2.0, 3000.0 / n)
    ax.scatter(
        *ext.T, s=size, facecolors="none", edgecolors="goldenrod", label="extension positions"
    )
    ax.scatter(*positions.T, s=size, color="tab:blue", zorder=3, label="robots")
    if labels and n <= 30:
        for i, p in enumerate(positions):
            ax.annotate(str(i + 1), p, textcoords="offset points", xytext=(4, 4), fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    if title:
        ax.set_title(title)


def plot_neighbour_counts(rec: Recording, R: float, ax: Any, *, title: str | None = None) -> None:
    """Figure 3.3: the number of robots each robot senses, over time."""
    counts = neighbour_counts(rec, R)
    for i in range(counts.shape[1]):
        ax.step(rec.times, counts[:, i], where="post", lw=1.0, label=f"{i + 1}")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("neighbours in range R")
    ax.grid(alpha=0.3)
    if counts.shape[1] <= 12:
        ax.legend(ncol=3, fontsize=7, title="robot")
    if title:
        ax.set_title(title)


def plot_team_size(rec: Recording, ax: Any, series: str = "formation_error") -> None:
    """Team size over time (left axis) and a per-step series (right axis)."""
    alive = (~np.isnan(rec.positions[:, :, 0])).sum(axis=1)
    ax.step(rec.times, alive, where="post", color="tab:green")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("robots in the team", color="tab:green")
    ax.grid(alpha=0.3)
    if series in rec.series:
        ax2 = ax.twinx()
        ax2.plot(rec.series["step_times"], rec.series[series], color="tab:red", lw=0.8)
        ax2.set_ylabel(series.replace("_", " ") + " (m)", color="tab:red")
        ax2.set_yscale("log")
