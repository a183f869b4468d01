"""Pieces the scenario tables share: field types, coordinate bounds, key checks."""

from __future__ import annotations

from typing import Annotated, Any

import numpy as np
from pydantic import Field

from swarmshaper.errors import InputError
from swarmshaper.limits import COORD_LIMIT
from swarmshaper.options import Finite, NonNegative, Positive, StrictModel, validate_options

__all__ = [
    "Bounds",
    "Finite",
    "Gap",
    "Length",
    "Point",
    "check_coords",
    "foreign_keys",
    "validate_table",
]

#: lengths (ranges, spacings, radii, noise) share the coordinates' bound
Length = Annotated[Positive, Field(le=COORD_LIMIT)]
Gap = Annotated[NonNegative, Field(le=COORD_LIMIT)]
Point = Annotated[list[Finite], Field(min_length=2, max_length=2)]
Bounds = Annotated[list[Finite], Field(min_length=4, max_length=4)]


def check_coords(arr: np.ndarray, field: str) -> None:
    """Refuse coordinates beyond :data:`~swarmshaper.limits.COORD_LIMIT` (precision)."""
    if arr.size and float(np.max(np.abs(arr))) > COORD_LIMIT:
        k = int(np.argmax(np.abs(arr).max(axis=-1))) if arr.ndim > 1 else 0
        raise InputError(
            f"{field}[{k}]",
            f"coordinate beyond the supported bound of {COORD_LIMIT:g} m "
            "(distances would lose the precision the geometry needs; use a local frame)",
        )


def validate_table(model: type[StrictModel], table: Any, field: str) -> Any:
    """A scenario table validated strictly by ``model`` (one :class:`InputError`)."""
    if not isinstance(table, dict):
        raise InputError(field, f"must be a table, not {type(table).__name__}")
    return validate_options(model, table, field)


def foreign_keys(objective: Any, table: Any, protocol: str) -> None:
    """Refuse a ``[formation]`` key that belongs to another kind of objective, with
    a line that says which kind the protocol takes (``"takes a finite formation,
    not a lattice"``).  Unknown keys are left to the strict model."""
    from swarmshaper.objectives.base import OBJECTIVES

    if not isinstance(table, dict):
        return
    own = set(objective.Table.model_fields)
    for key in table:
        if key in own:
            continue
        for kind in OBJECTIVES:
            other = OBJECTIVES.get(kind)
            model = getattr(other, "Table", None)
            if other is not objective and model is not None and key in model.model_fields:
                raise InputError(
                    f"formation.{key}",
                    f"protocol '{protocol}' takes {objective.describe}, not {other.describe}",
                )
