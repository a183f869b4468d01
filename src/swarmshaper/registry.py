"""Name registries: the names scenario files use, mapped to plug-ins.

A :class:`Registry` maps a name to an object (a protocol class, a formation
builder, a stop rule).  Registering a name twice is an error, and looking up
an unknown name raises :class:`~swarmshaper.errors.InputError` with the
nearest valid name suggested.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Generic, TypeVar

from swarmshaper.errors import InputError, suggest

T = TypeVar("T")

__all__ = ["Registry"]


class Registry(Generic[T]):
    """A name -> plug-in table filled once, at import time, by decorators.

    Parameters
    ----------
    kind
        What the registry holds, used in error messages (``"protocol"``).
    field
        The scenario field that names an entry (``"protocol"``).
    """

    def __init__(self, kind: str, field: str) -> None:
        self.kind = kind
        self.field = field
        self._items: dict[str, T] = {}

    def register(self, name: str) -> Callable[[T], T]:
        """Decorator registering ``obj`` under ``name``; duplicates are refused."""

        def deco(obj: T) -> T:
            self.add(name, obj)
            return obj

        return deco

    def add(self, name: str, obj: T) -> None:
        if name in self._items:
            raise KeyError(f"{self.kind} '{name}' is already registered")
        self._items[name] = obj

    def get(self, name: str) -> T:
        try:
            return self._items[name]
        except KeyError:
            valid = ", ".join(sorted(self._items))
            raise InputError(
                self.field,
                f"unknown {self.kind} '{name}'{suggest(name, self._items)}; valid: {valid}",
            ) from None

    def names(self) -> list[str]:
        return sorted(self._items)

    def __contains__(self, name: object) -> bool:
        return name in self._items

    def __iter__(self) -> Iterator[str]:
        return iter(sorted(self._items))
