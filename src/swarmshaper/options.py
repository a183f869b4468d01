"""Strict, frozen option models shared by every plug-in and scenario table.

Every table of a scenario file (``simulate`` and ``plan`` alike), and every
plug-in's own options, is a :class:`StrictModel`: unknown keys are refused,
``inf`` and ``nan`` are refused for every float, and values are never coerced
(``"20"`` is not a number, ``true`` is not ``1``, ``4.0`` is not an integer;
a TOML integer is accepted where a float is expected).  ``Finite``,
``Positive`` and ``NonNegative`` are float types that also refuse ``inf`` and
``nan``, which TOML can spell.
"""

from __future__ import annotations

import math
from typing import Annotated, Any

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError

from swarmshaper.errors import InputError

__all__ = [
    "Finite",
    "NonNegative",
    "Positive",
    "StrictModel",
    "NoOptions",
    "validate_options",
]


def _finite(v: float) -> float:
    if not math.isfinite(v):
        raise ValueError("must be finite")
    return v


Finite = Annotated[float, AfterValidator(_finite)]
Positive = Annotated[float, Field(gt=0), AfterValidator(_finite)]
NonNegative = Annotated[float, Field(ge=0), AfterValidator(_finite)]


class StrictModel(BaseModel):
    """Base of every options model: strict types, unknown keys refused, frozen."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


class NoOptions(StrictModel):
    """A plug-in without options."""


def validate_options(model: type[StrictModel], data: dict[str, Any] | None, field: str) -> Any:
    """Validate a plug-in's options table; problems become one :class:`InputError`.

    Parameters
    ----------
    model
        The plug-in's options model.
    data
        The table (``None``: every default).
    field
        Dotted scenario path of the table, prefixed to the failing key.
    """
    from swarmshaper.tomlfile import input_error

    try:
        return model.model_validate(data or {})
    except ValidationError as err:
        e = input_error(err, model)
        sub = e.field if e.field != "(top level)" else ""
        raise InputError(f"{field}.{sub}" if sub else field, e.problem) from None
