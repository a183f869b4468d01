"""Objective formations: validation, lattices, rings, random sets and images.

Every builder returns a float64 array of shape ``(n, 2)``; bad arguments raise
:class:`~swarmshaper.errors.InputError` naming the scenario field.
"""

from swarmshaper.formations.image import from_image, ink_pixel_centres
from swarmshaper.formations.lattices import hexagonal_lattice, square_lattice
from swarmshaper.formations.random import (
    grow_connected_points,
    is_connected,
    random_connected_points,
    random_formation,
    repaired_connected_points,
)
from swarmshaper.formations.rings import ring
from swarmshaper.formations.validate import validate_formation

__all__ = [
    "from_image",
    "grow_connected_points",
    "hexagonal_lattice",
    "ink_pixel_centres",
    "is_connected",
    "random_connected_points",
    "repaired_connected_points",
    "random_formation",
    "ring",
    "square_lattice",
    "validate_formation",
]
