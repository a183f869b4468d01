"""Errors raised on bad input.

Every problem with user input (a scenario file, a formation, an obstacle file)
is raised as :class:`InputError`, which knows the file, the field and the
problem, and renders itself as the one line the CLI prints before exiting
with code 2.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

__all__ = ["InputError", "one_line", "suggest"]

#: longest file, field or problem text in an error line (longer ones are elided)
_PART_CHARS = 300


def _escape(c: str) -> str:
    return c if c.isprintable() else c.encode("unicode_escape", "backslashreplace").decode("ascii")


def one_line(text: object, limit: int | None = None) -> str:
    """``text`` as one printable line.

    Every character that is not printable (newline, tab, other control and
    format characters, line separators, the lone surrogates of undecodable file
    names) is written as its Python escape, e.g. ``\\n`` or ``\\x1b``.  With
    ``limit``, longer text keeps its start and ends in ``"..."``.

    Parameters
    ----------
    text
        Anything; ``str(text)`` is used.
    limit
        Largest length of the result (at least 4), or None for no limit.
    """
    s = str(text)
    if s.isprintable() and (limit is None or len(s) <= limit):
        return s
    pieces = [_escape(c) for c in (s if limit is None else s[: limit + 1])]
    if limit is None or (len(s) <= limit and sum(map(len, pieces)) <= limit):
        return "".join(pieces)
    out, used = [], 0
    for e in pieces:  # whole escapes only
        if used + len(e) > limit - 3:
            break
        out.append(e)
        used += len(e)
    return "".join(out) + "..."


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

    def __reduce__(self):  # picklable across worker processes
        return (type(self), (self.field, self.problem, self.file))

    def line(self) -> str:
        """The single line shown to the user (control characters escaped, long parts elided)."""
        where = f"{one_line(self.file, _PART_CHARS)}: " if self.file else ""
        return (
            f"{where}{one_line(self.field, _PART_CHARS)}: {one_line(self.problem, 2 * _PART_CHARS)}"
        )

    def in_file(self, file: str) -> InputError:
        """A copy of this error attributed to ``file``."""
        return InputError(self.field, self.problem, file)


def suggest(name: str, valid: Iterable[str]) -> str:
    """Return ``" (did you mean 'x'?)"`` for the nearest valid name, or ``""``."""
    match = difflib.get_close_matches(name, list(valid), n=1, cutoff=0.5)
    return f" (did you mean '{match[0]}'?)" if match else ""
