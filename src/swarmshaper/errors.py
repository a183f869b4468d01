"""Errors raised on bad input.

Every problem with user input (a scenario file, a formation, an obstacle file)
is raised as :class:`InputError`, which knows the file, the field and the
problem, and renders itself as the one line the CLI prints before exiting
with code 2.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

__all__ = ["InputError", "suggest"]


class InputError(ValueError):
    """Bad user input: names the file (if any), the field and the problem.

    Parameters
    ----------
    field
        Dotted path of the offending field, e.g. ``"sensing.range"``.
    problem
        What is wrong, in a few words.
    file
        The file the field came from, if any.
    """

    def __init__(self, field: str, problem: str, file: str | None = None) -> None:
        self.field = field
        self.problem = problem
        self.file = file
        super().__init__(self.line())

    def line(self) -> str:
        """The single line shown to the user."""
        where = f"{self.file}: " if self.file else ""
        return f"{where}{self.field}: {self.problem}"

    def in_file(self, file: str) -> InputError:
        """A copy of this error attributed to ``file``."""
        return InputError(self.field, self.problem, file)


def suggest(name: str, valid: Iterable[str]) -> str:
    """Return ``" (did you mean 'x'?)"`` for the nearest valid name, or ``""``."""
    match = difflib.get_close_matches(name, list(valid), n=1, cutoff=0.5)
    return f" (did you mean '{match[0]}'?)" if match else ""
