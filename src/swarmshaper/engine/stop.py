"""Stop rules, registered by the names scenario files use (``[stop] rule``)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from swarmshaper.engine.monitor import Monitor
from swarmshaper.registry import Registry

__all__ = ["STOP_RULES", "StopParams"]


@dataclass(frozen=True)
class StopParams:
    """When a run ends.

    Attributes
    ----------
    rule
        Name in :data:`STOP_RULES`.
    t_max
        Hard limit on simulated time (s).
    tolerance
        Formation-error tolerance (m) for ``converged``.
    rest_speed
        Largest robot speed (m/s) counted as at rest.
    force_threshold
        Section 2.4's threshold on the mean control force (t_s).
    """

    rule: str = "converged"
    t_max: float = 60.0
    tolerance: float = 0.1
    rest_speed: float = 0.05
    force_threshold: float = 10.0


StopRule = Callable[[Monitor, StopParams], bool]
STOP_RULES: Registry[StopRule] = Registry("stop rule", "stop.rule")


@STOP_RULES.register("converged")
def _converged_at_rest(mon: Monitor, p: StopParams) -> bool:
    """One-to-one, formation error within tolerance and every robot at rest."""
    return mon.converged and mon.last is not None and mon.last.max_control <= p.rest_speed


@STOP_RULES.register("thesis-ch2")
def _thesis_ch2(mon: Monitor, p: StopParams) -> bool:
    """Section 2.4: every map point taken and the mean control force below the threshold."""
    return mon.t_s is not None


@STOP_RULES.register("t-max")
def _t_max(mon: Monitor, p: StopParams) -> bool:
    """Run until t_max."""
    return False
