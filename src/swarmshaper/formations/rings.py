"""Regular polygons ("rings") centred at the origin."""

from __future__ import annotations

import math

import numpy as np

from swarmshaper.errors import InputError
from swarmshaper.formations._checks import check_count, check_positive

__all__ = ["ring"]


def ring(n: int, *, radius: float | None = None, spacing: float | None = None) -> np.ndarray:
    """The ``n`` vertices of a regular polygon centred at the origin.

    Vertex ``k`` sits at angle ``2 pi k / n`` from the +x axis, so vertex 0 is
    ``(radius, 0)``.  Give exactly one of ``radius`` (circumradius) and
    ``spacing`` (side length, i.e. the distance between consecutive vertices;
    ``radius = spacing / (2 sin(pi / n))``).  For ``n = 2`` the "polygon" is a
    segment of length ``2 radius`` = ``spacing``.

    Parameters
    ----------
    n
        Number of vertices, >= 2.
    radius
        Circumradius, > 0.
    spacing
        Side length, > 0.

    Returns
    -------
    numpy.ndarray
        Shape (n, 2), float64.
    """
    n = check_count(n, "formation.n", minimum=2)
    if (radius is None) == (spacing is None):
        raise InputError("formation.radius", "give exactly one of radius and spacing")
    if radius is not None:
        r = check_positive(radius, "formation.radius")
    else:
        r = check_positive(spacing, "formation.spacing") / (2.0 * math.sin(math.pi / n))
    theta = 2.0 * math.pi * np.arange(n) / n
    return np.column_stack([r * np.cos(theta), r * np.sin(theta)])
