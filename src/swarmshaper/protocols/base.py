"""The protocol plug-in interface and its registry.

A protocol is the brain every robot runs.  The engine hands robot i only
``batch.view(i)`` (a :class:`~swarmshaper.engine.localview.LocalView`) and
robot i's own memory object; the protocol returns robot i's decision.
Controllers may be evaluated for all robots at once from the stacked views
(:class:`~swarmshaper.engine.localview.ViewBatch`), because each row of the
batch is one robot's view.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from swarmshaper.engine.localview import LocalView, ViewBatch
from swarmshaper.registry import Registry

__all__ = ["PROTOCOLS", "Protocol", "Decision", "ProtocolOptions", "conflict_flags"]

PROTOCOLS: Registry[type[Protocol]] = Registry("protocol", "protocol")

MEMORY_EXHAUSTED_POLICIES = ("reset", "stay")


@dataclass(frozen=True)
class ProtocolOptions:
    """Options shared by the Chapter 2 protocols.

    Attributes
    ----------
    sensing_range
        R (m), used by (2.9) and the set H of Protocol 2.3.2.
    control_range
        r (m) of the control neighbourhood and of (2.17).
    alpha
        The large constant of the ``|.|_c`` norm (2.13).
    on_memory_exhausted
        What a robot does when its memory set leaves it no admissible point
        (the thesis is silent): ``"reset"`` forgets its history except the
        points its neighbours hold now and chooses again; ``"stay"`` keeps
        its current point.  Occurrences are counted either way.
    extra
        Protocol-specific options from the scenario's ``[protocol_options]``.
    """

    sensing_range: float
    control_range: float
    alpha: float = 1.0e6
    on_memory_exhausted: str = "reset"
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class Decision:
    """A robot's protocol outcome for one activation.

    Attributes
    ----------
    point
        The new map point, or ``None`` to keep the current one.
    event
        Short name of what happened (``"remap"``, ``"kept"``, ...).
    memory_exhausted
        True when the memory set left no admissible point.
    """

    point: int | None
    event: str
    memory_exhausted: bool = False


class Protocol(ABC):
    """Base class of the robots' brains.

    Parameters
    ----------
    formation
        ``(m, 2)`` the objective map D, stored by every robot (Remark 2.3.1).
    options
        Protocol options.
    """

    name: ClassVar[str] = ""
    #: True only for the centralised baseline, which is given the world.
    centralised: ClassVar[bool] = False
    #: True when the robots broadcast their map points (Chapter 2).
    uses_comms: ClassVar[bool] = True
    #: True when the team must have exactly as many robots as formation points
    #: and the formation must satisfy Assumption 4.3.1 (Chapter 4).
    fixed_size_formation: ClassVar[bool] = False

    def __init__(self, formation: np.ndarray, options: ProtocolOptions) -> None:
        self.D = np.asarray(formation, dtype=float)
        self.options = options

    @abstractmethod
    def initialise(self, view: LocalView) -> int:
        """A robot's first map-point decision from its view at t0."""

    def init_memory(self, view: LocalView) -> Any:
        """A robot's memory at t0 (after the first broadcasts)."""
        return None

    def triggered(self, batch: ViewBatch, rng: np.random.Generator) -> np.ndarray:
        """``(n,)`` which robots run their protocol this step (each from its own row).

        ``rng`` serves protocols that trigger at random (Protocol 4.4.1).
        """
        return np.zeros(batch.n, dtype=bool)

    def decide(self, view: LocalView, memory: Any) -> Decision:
        """One activation of robot ``view.own_id``; may update its ``memory``."""
        return Decision(None, "none")

    @abstractmethod
    def control(self, batch: ViewBatch, memories: list[Any]) -> np.ndarray:
        """``(n, 2)`` every robot's command; robot i's row uses only its own rows of
        ``batch`` and ``memories[i]``."""


def conflict_flags(batch: ViewBatch) -> np.ndarray:
    """(2.10) ``W_{x_i} != {}``: some sensed neighbour announces robot i's own point.

    Returns
    -------
    np.ndarray
        ``(n,)`` bool.
    """
    own = batch.own_points[batch.observer]
    hit = (batch.neighbour_points == own) & (own >= 0)
    return np.bincount(batch.observer[hit], minlength=batch.n) > 0
