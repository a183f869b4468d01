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
    "lattice_defect_robots",
    "plot_lattice_formation",
    "plot_lattice_run",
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
    ax.set_ylabel("neighbours in range R (robots)")
    from swarmshaper.analysis.plots import integer_ticks

    integer_ticks(ax.yaxis)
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
    from swarmshaper.analysis.plots import integer_ticks

    integer_ticks(ax.yaxis)
    ax.grid(alpha=0.3)
    if series in rec.series:
        ax2 = ax.twinx()
        ax2.plot(rec.series["step_times"], rec.series[series], color="tab:red", lw=0.8)
        ax2.set_ylabel(series.replace("_", " ") + " (m)", color="tab:red")
        ax2.set_yscale("log")


def lattice_defect_robots(
    positions: np.ndarray, lattice: ScalableFormation, tolerance: float, R: float | None = None
) -> np.ndarray:
    """Indices of the robots that are lattice defects at ``positions`` ``(n, 2)``.

    The definition of :class:`~swarmshaper.measures.lattice.LatticeMeasure`
    (via :func:`~swarmshaper.measures.lattice.link_lattice_errors`): a robot
    with a neighbour within the sensing range ``R`` (default the lattice's R)
    whose displacement is farther than ``tolerance`` (m) from every vector of
    Upsilon, or near 0 (a shared site).
    """
    from swarmshaper.measures.lattice import link_lattice_errors

    pairs = cKDTree(positions).query_pairs(float(R or lattice.R), output_type="ndarray")
    if pairs.shape[0] == 0:
        return np.empty(0, np.int64)
    disp = positions[pairs[:, 1]] - positions[pairs[:, 0]]
    err, in_up = link_lattice_errors(disp, np.asarray(lattice.generators, float), lattice.R)
    bad = (err > tolerance) | ~in_up
    return np.unique(pairs[bad].ravel())


def _upsilon_links(
    positions: np.ndarray, lattice: ScalableFormation, tolerance: float, R: float | None
) -> np.ndarray:
    """``(E, 2, 2)`` segments of the sensed links whose displacement is in Upsilon."""
    from swarmshaper.measures.lattice import link_lattice_errors

    pairs = cKDTree(positions).query_pairs(float(R or lattice.R), output_type="ndarray")
    if pairs.shape[0] == 0:
        return np.empty((0, 2, 2))
    disp = positions[pairs[:, 1]] - positions[pairs[:, 0]]
    err, in_up = link_lattice_errors(disp, np.asarray(lattice.generators, float), lattice.R)
    good = pairs[(err <= tolerance) & in_up]
    return np.stack([positions[good[:, 0]], positions[good[:, 1]]], axis=1)


def plot_lattice_run(
    rec: Recording,
    metrics: dict[str, Any] | None,
    path: Any,
    lattice: ScalableFormation,
    *,
    tolerance: float | None = None,
) -> Any:
    """The run figure of a lattice objective (Chapter 3 scalable formations).

    Left: the final positions (filled, in the robots' colours), the sites of
    the best-fitting lattice translate (:func:`fit_lattice`, hollow grey),
    and the lattice defects at the end ringed in red
    (:func:`lattice_defect_robots`); start positions and paths only for
    small teams (faint above 30 robots, none above 120: a 300-robot lattice
    stays readable).  Right: the formation error (RMS edge error, m) and the
    lattice defects (robots) over time, with the team size when it changes.

    Parameters
    ----------
    rec
        The run's recording.
    metrics
        The run's JSON summary (:func:`swarmshaper.runner.result_of`), or None.
    path
        A file path or a binary file object (written as PNG).
    lattice
        The run's :class:`~swarmshaper.formations.scalable.ScalableFormation`.
    tolerance
        Largest edge error (m) of a converged link, the scenario's
        ``[stop] tolerance`` [default: ``rec.meta["tolerance"]``, else 0.1,
        the scenario default].

    Returns
    -------
    The ``path`` written.
    """
    from matplotlib.lines import Line2D

    from swarmshaper.analysis.colours import robot_colours
    from swarmshaper.analysis.plots import (
        FAINT_PATH_TEAM,
        MAX_PATH_TEAM,
        _first_last,
        _plt,
        _team_changes,
        integer_ticks,
        plot_series,
        run_title,
        save_png,
    )

    plt = _plt()
    tol = float(tolerance if tolerance is not None else rec.meta.get("tolerance", 0.1))
    pos = rec.positions
    n = rec.n_uids
    colours = robot_colours(n, rec.uid_role)
    first, last = _first_last(~np.isnan(pos[:, :, 0]))
    end_k = rec.n_samples - 1
    alive = np.flatnonzero(last == end_k)
    final = pos[end_k, alive]

    fig = plt.figure(figsize=(12.5, 6.2), constrained_layout=True)
    gs = fig.add_gridspec(2, 2, width_ratios=[1.3, 1])
    title = run_title(rec, metrics)
    fig.suptitle(title, fontsize=11)
    ax = fig.add_subplot(gs[:, 0])
    size = 30.0 if alive.size <= 100 else max(6.0, 3000.0 / alive.size)
    handles: list[Any] = []
    if alive.size:
        t, _, coords = fit_lattice(final, lattice)
        spacing = float(np.min(np.hypot(*np.asarray(lattice.generators, float).T)))
        lo, hi = final.min(axis=0) - spacing, final.max(axis=0) + spacing
        sites, _ = lattice.sites_in_box(lo, hi, t)
        ax.scatter(*sites.T, s=size * 1.6, facecolors="none", edgecolors="0.6", lw=0.8, zorder=1)
        handles.append(
            Line2D(
                [], [], ls="", marker="o", mfc="none", mec="0.6", ms=7, label="fitted lattice site"
            )
        )
    if n <= MAX_PATH_TEAM:
        lw, a = (1.0, 0.7) if n <= FAINT_PATH_TEAM else (0.4, 0.3)
        for u in range(n):
            if first[u] >= 0:
                ax.plot(pos[:, u, 0], pos[:, u, 1], "-", color=colours[u], lw=lw, alpha=a)
        if n <= FAINT_PATH_TEAM:
            ok = first >= 0
            ax.scatter(
                pos[first[ok], np.flatnonzero(ok), 0],
                pos[first[ok], np.flatnonzero(ok), 1],
                s=size,
                facecolors="none",
                edgecolors=colours[ok],
                zorder=2,
            )
            handles.append(
                Line2D([], [], ls="", marker="o", mfc="none", mec="0.35", ms=6, label="start")
            )
    ax.scatter(*final.T, s=size, c=colours[alive], zorder=3)
    handles.append(Line2D([], [], ls="", marker="o", color="0.35", ms=6, label="robot at the end"))
    gone = np.flatnonzero((last >= 0) & (last < end_k))
    if gone.size:
        ax.scatter(*pos[last[gone], gone].T, s=size, marker="x", c=colours[gone], zorder=3)
        handles.append(Line2D([], [], ls="", marker="x", color="0.35", label="left the team"))
    R_sense = rec.meta.get("sensing_range")
    defects = lattice_defect_robots(final, lattice, tol, R_sense)
    links = _upsilon_links(final, lattice, tol, R_sense)
    if links.shape[0]:
        from matplotlib.collections import LineCollection

        ax.add_collection(LineCollection(links, colors="0.55", linewidths=0.6, zorder=1.5))
        handles.append(Line2D([], [], color="0.55", lw=0.8, label="link in Upsilon"))
    ax.scatter(
        *final[defects].reshape(-1, 2).T,
        s=size * 4,
        facecolors="none",
        edgecolors="tab:red",
        lw=1.5,
        zorder=4,
    )
    handles.append(
        Line2D(
            [],
            [],
            ls="",
            marker="o",
            mfc="none",
            mec="tab:red",
            mew=1.5,
            ms=10,
            label=f"lattice defect: a link off Upsilon by > {tol:g} m ({defects.size} at the end)",
        )
    )
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.3)
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=3, fontsize=7)
    ax.set_title(f"{alive.size} robots at the end", fontsize=9, loc="left")

    ax1 = fig.add_subplot(gs[0, 1])
    plot_series(rec, "formation_error", ax1, log=True, color="tab:blue")
    ax1.set_ylabel("formation error (m)\nRMS edge error", fontsize=9)
    ax1.set_xlabel("")
    ax1.tick_params(labelbottom=False)
    ax2 = fig.add_subplot(gs[1, 1], sharex=ax1)
    if not plot_series(rec, "lattice_defects", ax2, color="tab:red", label="lattice defects"):
        ax2.set_xlabel("t (s)")
    integer_ticks(ax2.yaxis)
    ax2.set_ylim(bottom=0)
    if _team_changes(rec):
        twin = ax2.twinx()
        twin.step(rec.step_times, rec.series["n_alive"], where="post", color="tab:green")
        twin.set_ylabel("robots in the team", color="tab:green")
        integer_ticks(twin.yaxis)
    return save_png(fig, path)
