"""The protocol registry and the map-point brain of Chapters 2 and 4.

A protocol is a :class:`~swarmshaper.engine.brain.Brain` registered under the
name scenario files use.  :class:`MapPointBrain` is the brain of the chapters
whose robots each map themselves to a point of a finite objective map D: its
claim is a map point, which Chapter 2 brains broadcast (their payload) and
Chapter 4 brains keep to themselves.
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal

import numpy as np

from swarmshaper.engine.brain import Brain, BrainContext, Decision, Workspace
from swarmshaper.engine.localview import LocalView, ViewBatch
from swarmshaper.options import Positive, StrictModel, validate_options
from swarmshaper.registry import Registry

__all__ = [
    "PROTOCOLS",
    "ROLE_BRAINS",
    "Brain",
    "BrainContext",
    "Ch2Options",
    "Decision",
    "MapPointBrain",
    "Workspace",
    "conflict_flags",
]

PROTOCOLS: Registry[type[Brain]] = Registry("protocol", "protocol")
#: brains of the extra roles an objective brings (Chapter 5's leaders), by name;
#: not protocols a scenario can name, so kept apart from :data:`PROTOCOLS`
ROLE_BRAINS: Registry[type[Brain]] = Registry("role brain", "protocol")


class Ch2Options(StrictModel):
    """Options of the Chapter 2 protocols (``[protocol_options]``).

    Attributes
    ----------
    alpha
        The large constant of the ``|.|_c`` norm (2.13).
    on_memory_exhausted
        What a robot does when its memory set leaves it no admissible point
        (the thesis is silent): ``"reset"`` forgets its history except the
        points its neighbours hold now and chooses again; ``"stay"`` keeps
        its current point.  Occurrences are counted either way.
    """

    alpha: Positive = 1.0e6
    on_memory_exhausted: Literal["reset", "stay"] = "reset"


class MapPointBrain(Brain):
    """A brain whose claim is a point of the objective map ``context.objective`` (``(m, 2)``)."""

    claims: ClassVar[str | None] = "map point"
    objective: ClassVar[str] = "map"

    def __init__(self, context: BrainContext, options: StrictModel | None = None) -> None:
        super().__init__(context, options)
        self.D = np.asarray(
            np.empty((0, 2)) if context.objective is None else context.objective, dtype=float
        ).reshape(-1, 2)

    @classmethod
    def build(
        cls,
        formation: np.ndarray,
        *,
        sensing_range: float,
        control_range: float = 18.0,
        dt: float = 0.01,
        **options: Any,
    ) -> MapPointBrain:
        """Construct from plain values (Python use and tests); options are validated."""
        ctx = BrainContext(
            sensing_range=float(sensing_range),
            control_range=float(control_range),
            dt=float(dt),
            objective=np.asarray(formation, dtype=float),
        )
        return cls(ctx, validate_options(cls.Options, options, "protocol_options"))

    def arrive(self, view: LocalView) -> int:
        """The robot's first map point (each protocol its own reading)."""
        raise NotImplementedError

    def control(self, batch: ViewBatch, memories: list[Any], workspace: Workspace) -> np.ndarray:
        raise NotImplementedError


def conflict_flags(batch: ViewBatch) -> np.ndarray:
    """(2.10) ``W_{x_i} != {}``: some sensed neighbour announces robot i's own point.

    Returns
    -------
    np.ndarray
        ``(n,)`` bool.
    """
    own = batch.own_claims[batch.observer]
    hit = (batch.messages == own) & (own >= 0)
    return np.bincount(batch.observer[hit], minlength=batch.n) > 0
