"""Robot dynamics integrated with a fixed step.

Plug-ins are registered by name in :data:`DYNAMICS`; the Chapter 5/6
two-wheeled model lives in :mod:`swarmshaper.engine.two_wheeled`.
"""

from __future__ import annotations

import numpy as np

from swarmshaper.registry import Registry

__all__ = ["DYNAMICS", "single_integrator"]

DYNAMICS: Registry = Registry("dynamics", "dynamics")


@DYNAMICS.register("single-integrator")
def single_integrator(positions: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
    """(2.1) ``x' = u`` by forward Euler, i.e. the discrete model (3.7) with ``tau = dt``.

    Parameters
    ----------
    positions, u
        ``(n, 2)`` positions and velocity commands.
    dt
        Step (s).

    Returns
    -------
    np.ndarray
        ``(n, 2)`` new positions.
    """
    return positions + dt * u
