"""Reading and validating TOML input files, with the one-line errors of :mod:`.errors`."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from swarmshaper.errors import InputError, suggest

__all__ = ["read_toml", "input_error"]


def read_toml(path: Path) -> dict[str, Any]:
    """Parse a TOML file; an unreadable file or malformed TOML is an :class:`InputError`."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise InputError("(file)", f"cannot read: {e.strerror or e}", str(path)) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError("(toml)", f"malformed TOML: {e}", str(path)) from None


def _loc(loc: tuple[Any, ...]) -> str:
    """``("formation", "points", 2)`` -> ``"formation.points[2]"``."""
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else ("." if out else "") + str(part)
    return out or "(top level)"


def _fields_of(model: type[BaseModel], loc: tuple[Any, ...]) -> list[str]:
    """The keys valid where ``loc`` points (for "did you mean" hints)."""
    for part in loc[:-1]:
        if isinstance(part, int):
            continue
        info = model.model_fields.get(str(part))
        ann = getattr(info, "annotation", None) if info else None
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            model = ann
        else:
            return []
    return list(model.model_fields)


def input_error(err: ValidationError, root: type[BaseModel]) -> InputError:
    """The first problem of a pydantic ``ValidationError`` as one :class:`InputError`.

    Unknown keys get the nearest valid key of ``root``'s (nested) model suggested.
    """
    e = err.errors()[0]
    loc = tuple(e["loc"])
    if e["type"] == "extra_forbidden":
        hint = suggest(str(loc[-1]), _fields_of(root, loc))
        return InputError(_loc(loc), f"unknown key{hint}")
    if e["type"] == "missing":
        return InputError(_loc(loc), "required key is missing")
    msg = e["msg"].removeprefix("Value error, ")
    return InputError(_loc(loc), msg[0].lower() + msg[1:])
