"""Compact blobs cut from the square and the hexagonal (triangular) lattice.

``square_lattice(n, spacing)`` and ``hexagonal_lattice(n, spacing)`` return the
``n`` lattice points nearest to a *lattice origin*, scaled so that the
nearest-neighbour distance is ``spacing`` and centred at their mean.

Choice of the origin
    Taking the origin at a lattice point gives the natural odd blobs (9 points
    of the square lattice = a 3 x 3 square, 7 points of the hexagonal lattice =
    a centre and its hexagon) but an ugly "T" for 4 square-lattice points.  So
    the origin is chosen among the lattice's centres of symmetry -- a lattice
    point, the midpoint of an edge, the centre of a cell (square: centre of a
    square cell; hexagonal: centroid of a triangle) -- as the one whose ``n``
    nearest points have the smallest moment of inertia about their mean.  Ties
    go to the earlier candidate in that list.  4 square-lattice points are then
    a unit square and 3 hexagonal-lattice points a triangle.

Tie-breaking
    Points are ordered by distance to the origin, then by polar angle about the
    origin in ``[0, 2 pi)`` measured from the +x axis.  Distances are compared
    after rounding (lattice distances are square roots of integers or thirds,
    so rounding to 1e-9 is exact), so the result is deterministic and the same
    on every platform.
"""

from __future__ import annotations

import math

import numpy as np

from swarmshaper.formations._checks import check_count, check_positive

__all__ = ["hexagonal_lattice", "square_lattice"]

_SQRT3 = math.sqrt(3.0)


def _nearest_blob(
    n: int, basis: np.ndarray, origins: np.ndarray, inradius_per_k: float
) -> np.ndarray:
    """The most compact set of ``n`` lattice points nearest one of ``origins``.

    Parameters
    ----------
    n
        Number of points.
    basis
        Lattice basis vectors as rows, shape (2, 2), nearest-neighbour distance 1.
    origins
        Candidate origins, shape (k, 2), in lattice-plane coordinates.
    inradius_per_k
        Radius of the largest origin-centred disc inside the generated patch
        ``{i b0 + j b1 : |i|, |j| <= K}``, per unit of ``K``.

    Returns
    -------
    numpy.ndarray
        Shape (n, 2), not yet centred.
    """
    k = max(2, math.ceil(math.sqrt(n)) + 2)
    while True:
        idx = np.arange(-k, k + 1, dtype=np.float64)
        ii, jj = np.meshgrid(idx, idx, indexing="ij")
        grid = np.column_stack([ii.ravel(), jj.ravel()]) @ basis
        safe = inradius_per_k * k - 1.0  # every origin is within distance 1 of 0
        best: np.ndarray | None = None
        best_inertia = math.inf
        complete = True
        for origin in origins:
            rel = grid - origin
            d2 = np.round(np.einsum("ij,ij->i", rel, rel), 9)
            ang = np.round(np.mod(np.arctan2(rel[:, 1], rel[:, 0]), 2.0 * math.pi), 9)
            order = np.lexsort((ang, d2))[:n]
            if math.sqrt(d2[order[-1]]) >= safe:
                complete = False
                break
            pts = grid[order]
            inertia = float(((pts - pts.mean(axis=0)) ** 2).sum())
            if inertia < best_inertia - 1e-9 * max(1.0, inertia):
                best, best_inertia = pts, inertia
        if complete and best is not None:
            return best
        k *= 2


def _finish(pts: np.ndarray, spacing: float) -> np.ndarray:
    out = (pts - pts.mean(axis=0)) * spacing
    out[np.abs(out) < 1e-12 * spacing] = 0.0  # clean -0.0 and round-off at the centre
    return out


def square_lattice(n: int, spacing: float) -> np.ndarray:
    """The ``n`` points of a square lattice nearest its origin, centred at their mean.

    Parameters
    ----------
    n
        Number of points, >= 1.
    spacing
        Nearest-neighbour distance (side of a lattice cell), > 0.

    Returns
    -------
    numpy.ndarray
        Shape (n, 2), float64, mean (0, 0).

    Examples
    --------
    4 points form the square with corners (+-spacing/2, +-spacing/2); 9 points
    the 3 x 3 square.
    """
    n = check_count(n, "formation.n")
    spacing = check_positive(spacing, "formation.spacing")
    basis = np.array([[1.0, 0.0], [0.0, 1.0]])
    origins = np.array([[0.0, 0.0], [0.5, 0.0], [0.5, 0.5]])
    return _finish(_nearest_blob(n, basis, origins, 1.0), spacing)


def hexagonal_lattice(n: int, spacing: float) -> np.ndarray:
    """The ``n`` points of a hexagonal (triangular) lattice nearest its origin, centred.

    Each interior point has six neighbours at distance ``spacing``; rows run
    along the x axis.

    Parameters
    ----------
    n
        Number of points, >= 1.
    spacing
        Nearest-neighbour distance, > 0.

    Returns
    -------
    numpy.ndarray
        Shape (n, 2), float64, mean (0, 0).

    Examples
    --------
    7 points are a centre and the regular hexagon of radius ``spacing``
    around it; 3 points an equilateral triangle.
    """
    n = check_count(n, "formation.n")
    spacing = check_positive(spacing, "formation.spacing")
    basis = np.array([[1.0, 0.0], [0.5, _SQRT3 / 2.0]])
    origins = np.array([[0.0, 0.0], [0.5, 0.0], [0.5, _SQRT3 / 6.0]])
    return _finish(_nearest_blob(n, basis, origins, _SQRT3 / 2.0), spacing)
