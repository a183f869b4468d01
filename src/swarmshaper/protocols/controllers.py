"""Controllers evaluated for all robots at once from their stacked views."""

from __future__ import annotations

import numpy as np

from swarmshaper.engine.localview import ViewBatch

__all__ = ["displacement_consensus", "sum_rows", "unit_edge_control"]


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
    obs = batch.observer
    own = np.take(batch.own_claims, obs)
    pts = batch.messages
    ok = (pts >= 0) & (own >= 0)
    if ok.all():  # the common case: every neighbour heard, no row gathers needed
        rows = None
        dd = np.take(D, pts, axis=0) - np.take(D, own, axis=0)
    else:
        rows = np.flatnonzero(ok)
        dd = np.take(D, pts[rows], axis=0) - np.take(D, own[rows], axis=0)
    disp = batch.displacements if rows is None else np.take(batch.displacements, rows, axis=0)
    if control_range is not None:
        near = dd[:, 0] * dd[:, 0] + dd[:, 1] * dd[:, 1] <= control_range**2
        if not near.all():
            rows = np.flatnonzero(near) if rows is None else rows[near]
            dd = dd[near]
            disp = disp[near]
    err = disp - dd
    return sum_rows(obs if rows is None else obs[rows], err, n)


def unit_edge_control(
    observer: np.ndarray, phi: np.ndarray, n: int, eps: float = 1e-9
) -> tuple[np.ndarray, float]:
    """(4.8) ``u_i = sum phi / |phi|`` over robot i's control edges.

    The one implementation of (4.8): the Chapter 4 brains call it on their
    stacked edges, and :func:`~swarmshaper.protocols.ch4_groups.ch4_control`
    on one robot's edges.

    Parameters
    ----------
    observer
        ``(q,)`` the row each edge belongs to.
    phi
        ``(q, 2)`` edge errors ``(x_j - x_i) - (d_j - d_i)``.
    n
        Number of rows.
    eps
        Edges whose error is at most ``eps`` (m) long contribute 0: the guard of
        the zero-length edge (no NaN).

    Returns
    -------
    u, norm_sum
        ``(n, 2)`` commands and the norm sum of the edge errors (Figure 4.6).
    """
    norm = np.sqrt(np.einsum("ij,ij->i", phi, phi))
    live = norm > eps
    unit = np.zeros_like(phi)
    unit[live] = phi[live] / norm[live, None]
    return sum_rows(observer, unit, n), float(norm.sum())
