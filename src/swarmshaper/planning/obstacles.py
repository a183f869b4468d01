"""From obstacle points to obstacle discs (Section 6.2, first paragraph).

The thesis turns "a cluster of obstacle points" from image processing into a
disc.  :func:`discs_from_points` covers a point set (a LiDAR scan, the occupied
cells of an occupancy grid) with discs of bounded radius so that every point
lies in some disc; :func:`points_from_occupancy_image` reads the occupied cells
of a grey-scale image.
"""

from __future__ import annotations

from pathlib import Path as FsPath

import numpy as np
from scipy.spatial import cKDTree

from swarmshaper.errors import InputError
from swarmshaper.limits import COORD_LIMIT, MAX_OBSTACLES, MAX_POINTS, check_finite_coordinates

__all__ = ["discs_from_points", "points_from_occupancy_image"]


def _enclosing(points: np.ndarray) -> tuple[np.ndarray, float]:
    """A small disc containing ``points`` ``(k, 2)``: bounding-box centre or mean, whichever
    needs the smaller radius."""
    best_c, best_r = None, np.inf
    for c in (0.5 * (points.min(0) + points.max(0)), points.mean(0)):
        r = float(np.max(np.hypot(*(points - c).T)))
        if r < best_r:
            best_c, best_r = c, r
    return best_c, best_r


def discs_from_points(
    points: np.ndarray,
    *,
    max_radius: float,
    min_radius: float = 0.0,
    method: str = "greedy",
    filter_covered: bool = True,
) -> np.ndarray:
    """Cover obstacle points with discs of radius at most ``max_radius``.

    Parameters
    ----------
    points
        ``(k, 2)`` obstacle points.
    max_radius
        Largest disc radius (m).
    min_radius
        Smallest disc radius (m); e.g. half the cell size of an occupancy grid so
        that a lone occupied cell becomes a disc covering the cell.  Must not
        exceed ``max_radius``.
    method
        ``"greedy"``: take the first uncovered point, gather the uncovered points
        within ``max_radius`` of it, and enclose them in a disc centred at their
        bounding-box centre or mean when that is smaller (else at the seed).
        ``"grid"``: one disc per occupied square cell of side
        ``sqrt(2) max_radius``, enclosing the cell's points.
    filter_covered
        Drop discs that the others cover (:func:`~swarmshaper.planning.discs.filter_discs`).

    Returns
    -------
    np.ndarray
        ``(n, 3)`` discs ``[x, y, r]``; every input point lies in at least one.

    Raises
    ------
    InputError
        Bad parameters, more points than :data:`~swarmshaper.limits.MAX_POINTS`,
        or a covering that needs more discs than
        :data:`~swarmshaper.limits.MAX_OBSTACLES` (found before filtering).
    """
    from swarmshaper.planning.discs import filter_discs

    pts = np.asarray(points, dtype=float)
    if pts.size == 0:
        return np.zeros((0, 3))
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise InputError("points", "must be an array of [x, y] rows")
    if not np.all(np.isfinite(pts)):
        raise InputError("points", "must be finite")
    if not (np.isfinite(max_radius) and max_radius > 0):
        raise InputError("max_radius", "must be positive")
    if not (0 <= min_radius <= max_radius):
        raise InputError("min_radius", "must be between 0 and max_radius")
    MAX_POINTS.check(len(pts), "points")
    most = MAX_OBSTACLES.value

    def too_many() -> InputError:
        return InputError(
            "max_radius",
            f"covering the points needs more than {most} discs {MAX_OBSTACLES.hint()}; "
            "use a larger max_radius",
        )

    out = []
    if method == "greedy":
        tree = cKDTree(pts)
        free = np.ones(len(pts), dtype=bool)
        for seed in range(len(pts)):
            if not free[seed]:
                continue
            if len(out) >= most:
                raise too_many()
            near = np.array(tree.query_ball_point(pts[seed], max_radius), dtype=int)
            near = near[free[near]]
            c, r = _enclosing(pts[near])
            if r > max_radius:
                c, r = pts[seed], float(np.max(np.hypot(*(pts[near] - pts[seed]).T)))
            free[near] = False
            out.append((c[0], c[1], max(r, min_radius)))
    elif method == "grid":
        side = np.sqrt(2.0) * max_radius
        cells = np.floor((pts - pts.min(0)) / side)
        if cells.max() >= 2**31:  # the cell keys below must fit in 64 bits
            raise InputError("max_radius", "too small for the extent of the points")
        cell = cells.astype(np.int64)
        key = cell[:, 0] * (int(cell[:, 1].max()) + 1) + cell[:, 1]
        order = np.argsort(key, kind="stable")
        bounds = np.flatnonzero(np.diff(key[order])) + 1
        if len(bounds) + 1 > most:
            raise too_many()
        for grp in np.split(order, bounds):
            c, r = _enclosing(pts[grp])
            out.append((c[0], c[1], max(min(r, max_radius), min_radius)))
    else:
        raise InputError("method", "must be 'greedy' or 'grid'")
    discs = np.array(out, dtype=float)
    # guard against round-off: grow a disc by a hair where a member sits on its rim
    discs[:, 2] = np.where(discs[:, 2] > 0, discs[:, 2] * (1 + 1e-12), min_radius or 1e-12)
    if filter_covered and len(discs) > 1:
        discs = discs[filter_discs(discs).kept]
    return discs


def points_from_occupancy_image(
    path: str | FsPath,
    resolution: float,
    threshold: float = 0.5,
    *,
    origin: tuple[float, float] = (0.0, 0.0),
    occupied_dark: bool = True,
    field: str = "image",
    limit: float = COORD_LIMIT,
) -> np.ndarray:
    """Centres of the occupied cells of an occupancy-grid image.

    Parameters
    ----------
    path
        Image file readable by Pillow (converted to grey scale).
    resolution
        Cell side (m per pixel).
    threshold
        Grey level in ``[0, 1]``: a pixel is occupied when darker than this (or
        lighter, with ``occupied_dark=False``).
    origin
        World coordinates of the image's lower-left corner.
    occupied_dark
        Whether dark pixels are obstacles (the ROS map convention).
    field
        The field blamed for problems with the file.
    limit
        Largest coordinate (m) the image may reach: ``origin`` plus its size
        times ``resolution`` must stay within it.

    Returns
    -------
    np.ndarray
        ``(k, 2)`` cell centres, x to the right and y up (image row 0 is the top).

    Raises
    ------
    InputError
        The file is missing or not a readable image; it has more pixels than
        :data:`~swarmshaper.limits.MAX_IMAGE_PIXELS` (checked from its header,
        before decoding) or more occupied cells than
        :data:`~swarmshaper.limits.MAX_POINTS`; it reaches beyond ``limit``; or
        bad ``resolution`` / ``threshold`` / ``origin``.
    """
    from swarmshaper.formations.image import read_gray

    if not (np.isfinite(resolution) and resolution > 0):
        raise InputError("resolution", "must be positive")
    if not (0.0 <= threshold <= 1.0):
        raise InputError("threshold", "must be between 0 and 1")
    check_finite_coordinates(np.asarray(origin, dtype=float), "origin", limit=limit)
    p = FsPath(path)

    def check_extent(size: tuple[int, int]) -> None:
        reach = np.abs(origin).max() + max(size) * resolution
        if not reach <= limit:
            raise InputError(
                field,
                f"the {size[0]} x {size[1]} pixel image at resolution {resolution:g} m reaches "
                f"{reach:g} m from the origin, beyond the coordinate limit of {limit:g} m",
            )

    grey8 = read_gray(p, field, check_size=check_extent)
    # grey / 255 < threshold, via a table of the 256 grey levels: the same test
    # without a float copy of the image
    lut = np.arange(256) / 255.0
    lut = lut < threshold if occupied_dark else lut > threshold
    occ = lut[grey8]
    MAX_POINTS.check(
        int(np.count_nonzero(occ)), field, f"{int(np.count_nonzero(occ))} occupied cells"
    )
    rows, cols = np.nonzero(occ)
    h = grey8.shape[0]
    x = origin[0] + (cols + 0.5) * resolution
    y = origin[1] + (h - rows - 0.5) * resolution
    return np.column_stack([x, y])
