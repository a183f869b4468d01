"""Validation of objective formations given as point lists.

A formation is a float64 array of shape ``(m, 2)``: ``m`` distinct, finite
points of the plane.  :func:`validate_formation` is the single gate every
user-supplied formation passes through; it names the offending entry by its
0-based index so the user can find it in the scenario file.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from swarmshaper.errors import InputError
from swarmshaper.formations._checks import check_count, check_nonnegative, fmt

__all__ = ["validate_formation"]


def validate_formation(
    points: ArrayLike,
    *,
    n_robots: int | None = None,
    field: str = "formation.points",
    tol: float = 1e-9,
) -> np.ndarray:
    """Check a formation and return it as a new float64 array of shape ``(m, 2)``.

    Parameters
    ----------
    points
        Anything convertible to a float array of shape ``(m, 2)``.
    n_robots
        Team size; the formation must have at least this many points.
    field
        Dotted scenario path used in error messages.
    tol
        Two points closer than or exactly ``tol`` apart count as duplicates.

    Returns
    -------
    numpy.ndarray
        A fresh float64 array of shape ``(m, 2)`` (never a view of ``points``).

    Raises
    ------
    InputError
        On a wrong shape, an empty formation, a non-finite coordinate, two
        duplicate points (the first pair by index is named), or fewer points
        than robots.
    """
    tol = check_nonnegative(tol, "tol")
    try:
        arr = np.array(points, dtype=np.float64, copy=True)
    except (TypeError, ValueError):
        raise InputError(field, "expected a list of [x, y] number pairs") from None
    if arr.ndim == 1 and arr.size == 0:
        arr = arr.reshape(0, 2)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise InputError(
            field, f"expected a list of [x, y] points (shape (m, 2)), got shape {arr.shape}"
        )
    m = arr.shape[0]
    if m == 0:
        raise InputError(field, "formation has no points")
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(field, f"point {i} is not finite: ({fmt(arr[i, 0])}, {fmt(arr[i, 1])})")
    if m > 1:
        pairs = cKDTree(arr).query_pairs(r=tol, output_type="ndarray")
        if len(pairs):
            pairs = np.sort(pairs, axis=1)
            order = np.lexsort((pairs[:, 1], pairs[:, 0]))
            i, j = (int(k) for k in pairs[order[0]])
            raise InputError(
                field,
                f"duplicate points {i} and {j} at ({fmt(arr[i, 0])}, {fmt(arr[i, 1])})",
            )
    if n_robots is not None:
        n_robots = check_count(n_robots, "robots.count", minimum=0)
        if m < n_robots:
            raise InputError(field, f"formation has {m} points but the team has {n_robots} robots")
    return arr
