"""Stop rules, registered by the names scenario files use (``[stop] rule``).

A rule reads the run's measures by name (see :mod:`swarmshaper.measures`) and
returns True when the run should end; every run also ends at ``t_max``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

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
    edge_threshold
        Section 3.6's threshold (m) on the average square root of the control
        edges, ``sqrt(delta^T delta) / sum_i kappa_i`` (t_s of Chapter 3).
    """

    rule: str = "converged"
    t_max: float = 60.0
    tolerance: float = 0.1
    rest_speed: float = 0.05
    force_threshold: float = 10.0
    edge_threshold: float = 0.1


StopRule = Callable[[Mapping[str, Any], StopParams], bool]
STOP_RULES: Registry[StopRule] = Registry("stop rule", "stop.rule")


@STOP_RULES.register("converged")
def _converged_at_rest(m: Mapping[str, Any], p: StopParams) -> bool:
    """The objective is reached, as the measures that judge it say (for a map,
    one-to-one within tolerance; for a lattice, every link in Upsilon,
    connected; for leader-follower teams, every follower at its corner; for a
    goal, every robot there), and every robot is at rest."""
    judges = [x for x in m.values() if getattr(x, "judges", False)]
    return bool(judges) and all(j.converged for j in judges) and m["control"].max <= p.rest_speed


@STOP_RULES.register("thesis-ch2")
def _thesis_ch2(m: Mapping[str, Any], p: StopParams) -> bool:
    """Section 2.4: every map point taken and the mean control force below the threshold."""
    a = m.get("assignment")
    return a is not None and a.t_s is not None


@STOP_RULES.register("thesis-ch3")
def _thesis_ch3(m: Mapping[str, Any], p: StopParams) -> bool:
    """Section 3.6: the average square root of the control edges below the threshold."""
    e = m.get("control_edges")
    return e is not None and e.average_edge is not None and e.average_edge < p.edge_threshold


@STOP_RULES.register("t-max")
def _t_max(m: Mapping[str, Any], p: StopParams) -> bool:
    """Run until t_max."""
    return False


@STOP_RULES.register("goal-reached")
def _goal(m: Mapping[str, Any], p: StopParams) -> bool:
    """A path follower reached its goal (the ``goal`` measure)."""
    g = m.get("goal")
    return g is not None and g.reached
