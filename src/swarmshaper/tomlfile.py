"""Reading and validating TOML input files, with the one-line errors of :mod:`.errors`."""

from __future__ import annotations

import tomllib
import typing
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from swarmshaper.errors import InputError, suggest

__all__ = ["input_error", "read_text_file", "read_toml"]


def read_text_file(path: Path, field: str, file: str | None = None) -> str:
    """The text of a UTF-8 file of at most :data:`~swarmshaper.limits.MAX_FILE_BYTES`.

    Parameters
    ----------
    path
        The file.
    field
        The field blamed for problems (``"(file)"`` for the scenario itself).
    file
        The file named in errors (None: let the caller attribute them).

    Raises
    ------
    InputError
        Unreadable, too large, or not UTF-8 text (binary, UTF-16, Latin-1).
    """
    from swarmshaper.limits import MAX_FILE_BYTES

    name = path.name or str(path)
    limit = MAX_FILE_BYTES.value
    try:
        with open(path, "rb") as f:
            data = f.read(limit + 1)  # bounded: a device or a huge file cannot stall us
    except OSError as e:
        raise InputError(field, f"cannot read '{name}': {e.strerror or e}", file) from None
    except ValueError as e:  # e.g. a NUL character in the path
        raise InputError(field, f"cannot read '{name}': {e}", file) from None
    if len(data) > limit:
        raise InputError(field, f"'{name}' is too large {MAX_FILE_BYTES.hint()}", file)
    if data[:2] in (b"\xff\xfe", b"\xfe\xff"):
        raise InputError(field, f"'{name}' is UTF-16 text; save it as UTF-8", file)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise InputError(
            field,
            f"'{name}' is not UTF-8 text (byte 0x{data[e.start]:02x} at offset {e.start})",
            file,
        ) from None


def read_toml(path: Path) -> dict[str, Any]:
    """Parse a TOML file; an unreadable file or malformed TOML is an :class:`InputError`.

    The file must be UTF-8 text within :data:`~swarmshaper.limits.MAX_FILE_BYTES`;
    nesting too deep for the parser is malformed TOML too.
    """
    text = read_text_file(path, "(file)", str(path))
    if text.startswith("\ufeff"):
        raise InputError("(toml)", "starts with a byte-order mark (U+FEFF); remove it", str(path))
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError("(toml)", f"malformed TOML: {e}", str(path)) from None
    except RecursionError:
        raise InputError(
            "(toml)", "malformed TOML: arrays or tables nested too deeply", str(path)
        ) from None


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
        # look through Optional[...] and list[...] to the nested model
        args = (ann, *typing.get_args(ann))
        inner = [a for a in args if isinstance(a, type) and typing.get_origin(a) is None]
        nested = [a for a in inner if issubclass(a, BaseModel)]
        if nested:
            model = nested[0]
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
