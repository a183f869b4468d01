"""Controllers evaluated for all robots at once from their stacked views."""

from __future__ import annotations

import numpy as np

from swarmshaper.engine.localview import ViewBatch

__all__ = ["displacement_consensus", "sum_rows"]


def sum_rows(observer: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """``(n, 2)`` per-robot sums of the ``(E, 2)`` row values."""
    out = np.empty((n, 2))
    out[:, 0] = np.bincount(observer, weights=values[:, 0], minlength=n)
    out[:, 1] = np.bincount(observer, weights=values[:, 1], minlength=n)
    return out


def displacement_consensus(
    batch: ViewBatch, D: np.ndarray, control_range: float | None
) -> np.ndarray:
    """(2.6) ``u_i = sum_{x' in G_i(R, r)} (x' - x_i) - (d' - d_i)``.

    The control neighbourhood of robot i is its sensed neighbours whose
    announced map point lies within ``control_range`` of its own
    (``None``: every sensed neighbour with a known point).

    Parameters
    ----------
    batch
        Stacked local views.
    D
        ``(m, 2)`` objective map.
    control_range
        r (m) or ``None``.

    Returns
    -------
    np.ndarray
        ``(n, 2)`` commands.
    """
    n = batch.n
    own = batch.own_points[batch.observer]
    pts = batch.neighbour_points
    ok = (pts >= 0) & (own >= 0)
    rows = np.flatnonzero(ok)
    dd = D[pts[rows]] - D[own[rows]]
    if control_range is not None:
        near = np.einsum("ij,ij->i", dd, dd) <= control_range**2
        rows = rows[near]
        dd = dd[near]
    err = batch.displacements[rows] - dd
    return sum_rows(batch.observer[rows], err, n)


def anchor_guard(
    batch: ViewBatch, D: np.ndarray, u: np.ndarray, sensing_range: float, rho: float = 0.9
) -> np.ndarray:
    """Keep every robot within range of its map-nearest sensed neighbour (improvement).

    Each robot picks, among its sensed neighbours with a known point, the
    one whose map point is nearest its own (its anchor).  Past ``rho * R``
    a radial pull toward the anchor is added that grows to twice the
    robot's consensus command plus 1 m/s at ``R``, so the robot's motion
    points back toward the anchor before the link breaks.  In the
    objective formation the anchor lies at the map-nearest distance (within
    r of a connected map), so the guard is silent there.

    Returns
    -------
    np.ndarray
        ``(n, 2)`` the guarded commands.
    """
    own = batch.own_points[batch.observer]
    pts = batch.neighbour_points
    rows = np.flatnonzero((pts >= 0) & (own >= 0))
    if rows.size == 0:
        return u
    dd = D[pts[rows]] - D[own[rows]]
    mapdist = np.einsum("ij,ij->i", dd, dd)
    obs = batch.observer[rows]
    order = np.lexsort((mapdist, obs))
    first = order[np.r_[True, obs[order][1:] != obs[order][:-1]]]
    a_rows = rows[first]
    a_obs = obs[first]
    disp = batch.displacements[a_rows]
    dist = np.sqrt(np.einsum("ij,ij->i", disp, disp))
    excess = (dist - rho * sensing_range) / ((1.0 - rho) * sensing_range)
    act = excess > 0
    if not act.any():
        return u
    out = u.copy()
    i = a_obs[act]
    speed = np.sqrt(np.einsum("ij,ij->i", u[i], u[i]))
    gain = np.minimum(excess[act], 1.0) * 2.0 * (speed + 1.0)
    out[i] += (gain / np.maximum(dist[act], 1e-12))[:, None] * disp[act]
    return out
