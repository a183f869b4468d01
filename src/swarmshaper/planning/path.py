"""Paths made of straight segments and circular arcs."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Arc", "Path", "Segment"]


@dataclass(frozen=True, eq=False)
class Segment:
    """Straight piece from ``start`` to ``end`` (each ``(2,)``)."""

    start: np.ndarray
    end: np.ndarray

    @property
    def length(self) -> float:
        """Euclidean length (m)."""
        return float(np.hypot(*(self.end - self.start)))

    def sample(self, spacing: float) -> np.ndarray:
        """Points ``(k, 2)`` from start to end inclusive, at most ``spacing`` apart."""
        k = max(int(np.ceil(self.length / spacing)), 1)
        t = np.linspace(0.0, 1.0, k + 1)[:, None]
        return self.start + t * (self.end - self.start)


@dataclass(frozen=True, eq=False)
class Arc:
    """Circular arc on the circle ``center``, ``radius``.

    Starts at polar angle ``theta0`` and turns by the signed angle ``sweep``
    (positive counter-clockwise).
    """

    center: np.ndarray
    radius: float
    theta0: float
    sweep: float

    @property
    def length(self) -> float:
        """Arc length ``r |sweep|`` (m)."""
        return float(self.radius * abs(self.sweep))

    @property
    def start(self) -> np.ndarray:
        """First point ``(2,)``."""
        return self.point(self.theta0)

    @property
    def end(self) -> np.ndarray:
        """Last point ``(2,)``."""
        return self.point(self.theta0 + self.sweep)

    def point(self, theta: float | np.ndarray) -> np.ndarray:
        """Point(s) of the circle at polar angle(s) ``theta``."""
        th = np.asarray(theta, dtype=float)
        return self.center + self.radius * np.stack([np.cos(th), np.sin(th)], axis=-1)

    def sample(self, spacing: float) -> np.ndarray:
        """Points ``(k, 2)`` along the arc inclusive, at most ``spacing`` apart."""
        k = max(int(np.ceil(self.length / spacing)), 1)
        return self.point(self.theta0 + np.linspace(0.0, self.sweep, k + 1))


@dataclass(frozen=True, eq=False)
class Path:
    """A planned path: a chain of :class:`Segment` and :class:`Arc` pieces.

    Attributes
    ----------
    pieces
        The pieces in order; consecutive pieces share end points.
    start, goal
        ``(2,)`` end points.
    spacing
        Sample spacing (m) of :attr:`polyline`.
    """

    pieces: tuple[Segment | Arc, ...]
    start: np.ndarray
    goal: np.ndarray
    spacing: float = 0.05
    _poly: list = field(default_factory=list, repr=False, compare=False)

    @property
    def length(self) -> float:
        """Total length (m)."""
        return float(sum(p.length for p in self.pieces))

    @property
    def n_segments(self) -> int:
        """Number of straight pieces."""
        return sum(isinstance(p, Segment) for p in self.pieces)

    @property
    def n_arcs(self) -> int:
        """Number of arcs."""
        return sum(isinstance(p, Arc) for p in self.pieces)

    def sample(self, spacing: float | None = None) -> np.ndarray:
        """Dense polyline ``(k, 2)`` from start to goal, samples at most ``spacing`` apart."""
        spacing = self.spacing if spacing is None else float(spacing)
        if not self.pieces:
            return np.array([self.start, self.goal], dtype=float)
        parts = [self.pieces[0].sample(spacing)]
        for p in self.pieces[1:]:
            parts.append(p.sample(spacing)[1:])
        return np.concatenate(parts)

    @property
    def polyline(self) -> np.ndarray:
        """:meth:`sample` at :attr:`spacing`, computed once."""
        if not self._poly:
            self._poly.append(self.sample())
        return self._poly[0]
