"""Small argument checks shared by the formation builders.

Every check raises :class:`~swarmshaper.errors.InputError` naming the scenario
field, so a bad number in a scenario file is reported as one clear line.
"""

from __future__ import annotations

import math
import numbers

from swarmshaper.errors import InputError

__all__ = ["check_count", "check_nonnegative", "check_positive", "fmt", "parent"]


def fmt(x: float) -> str:
    """Format a number compactly for an error message (``2``, ``0.5``, ``1e-06``)."""
    return f"{float(x):.6g}"


def parent(field: str) -> str:
    """The dotted parent of ``field`` (``"robots.region"`` -> ``"robots"``)."""
    return field.rsplit(".", 1)[0] if "." in field else field


def check_count(n: object, field: str, minimum: int = 1) -> int:
    """Return ``n`` as an ``int`` after checking it is an integer >= ``minimum``."""
    if isinstance(n, bool) or not isinstance(n, numbers.Integral):
        raise InputError(field, f"must be an integer, got {n!r}")
    value = int(n)
    if value < minimum:
        raise InputError(field, f"must be at least {minimum}, got {value}")
    return value


def _as_real(x: object, field: str) -> float:
    if isinstance(x, bool) or not isinstance(x, numbers.Real):
        raise InputError(field, f"must be a number, got {x!r}")
    value = float(x)
    if not math.isfinite(value):
        raise InputError(field, f"must be finite, got {value}")
    return value


def check_positive(x: object, field: str) -> float:
    """Return ``x`` as a ``float`` after checking it is finite and > 0."""
    value = _as_real(x, field)
    if value <= 0.0:
        raise InputError(field, f"must be positive, got {fmt(value)}")
    return value


def check_nonnegative(x: object, field: str) -> float:
    """Return ``x`` as a ``float`` after checking it is finite and >= 0."""
    value = _as_real(x, field)
    if value < 0.0:
        raise InputError(field, f"must not be negative, got {fmt(value)}")
    return value
