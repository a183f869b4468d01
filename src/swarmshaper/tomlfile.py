"""Reading TOML input files with the one-line errors of :mod:`swarmshaper.errors`."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from swarmshaper.errors import InputError

__all__ = ["read_toml"]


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
