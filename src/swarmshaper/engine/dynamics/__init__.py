"""Robot dynamics, registered by the names scenario files use (``[dynamics] model``).

A dynamics plug-in owns the meaning of the state vector (columns 0-1 are
always the position) and advances it by one step.  It declares the kind of
command it takes (``"velocity"``: a planar velocity in m/s; ``"wheels"``: the
wheel speeds for the next period in m/s) and its own validated options.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from swarmshaper.options import NoOptions, StrictModel
from swarmshaper.registry import Registry

__all__ = ["DYNAMICS", "Dynamics"]


class Dynamics:
    """Base of the dynamics plug-ins.

    Parameters
    ----------
    options
        An instance of the plug-in's :attr:`Options`.
    """

    name: ClassVar[str] = ""
    #: pydantic model of the plug-in's ``[dynamics]`` keys (besides ``model``)
    Options: ClassVar[type[StrictModel]] = NoOptions
    #: length of one robot's state vector
    state_dim: ClassVar[int] = 2
    #: ``"velocity"`` or ``"wheels"``
    command: ClassVar[str] = "velocity"

    def __init__(self, options: StrictModel | None = None) -> None:
        self.options = options if options is not None else self.Options()

    def step_period(self, dt: float) -> float:
        """The time one step advances (the sampling period for sampled models)."""
        return dt

    def initial_state(self, positions: np.ndarray, headings: np.ndarray | None) -> np.ndarray:
        """``(n, state_dim)`` states at rest at ``positions`` ``(n, 2)``."""
        return np.array(positions, dtype=float).reshape(-1, 2)

    def step(
        self, state: np.ndarray, command: np.ndarray, dt: float, rng: np.random.Generator
    ) -> np.ndarray:
        """``(n, state_dim)`` states after one step under ``command`` ``(n, 2)``."""
        raise NotImplementedError

    def at_rest(self, state: np.ndarray) -> np.ndarray:
        """``(k, state_dim)`` the same poses at rest (a robot whose motors failed).

        The default copies the states (a model whose state is its pose); a
        model with speeds in its state zeroes them.
        """
        return np.array(state, dtype=float, copy=True)

    @staticmethod
    def position(state: np.ndarray) -> np.ndarray:
        """``(n, 2)`` positions of the states."""
        return state[:, :2]

    def heading(self, state: np.ndarray) -> np.ndarray | None:
        """``(n,)`` heading angles (rad, counter-clockwise from x), or None."""
        return None

    def wheels(self, state: np.ndarray) -> np.ndarray | None:
        """``(n, 2)`` current wheel speeds ``[v_l, v_r]``, or None."""
        return None

    def describe(self) -> dict:
        """JSON-able name and options (the summary's ``dynamics`` key)."""
        return {"model": self.name, **self.options.model_dump()}


DYNAMICS: Registry[type[Dynamics]] = Registry("dynamics model", "dynamics.model")

# importing registers the plug-ins
from swarmshaper.engine.dynamics import discrete, single_integrator, two_wheeled  # noqa: E402, F401
