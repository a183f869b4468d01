"""Keep every robot within range of its map-nearest sensed neighbour (improvement).

The guard of the Chapter 2 ``-plus`` variants, as a stage.  Each robot picks,
among its sensed neighbours with a known map point, the one whose point is
nearest its own (its anchor).  Past ``rho R`` a radial pull toward the anchor
is added that grows to twice the robot's own command plus 1 m/s at R, so the
robot's motion points back toward the anchor before the link breaks.  In the
objective formation the anchor lies at the map-nearest distance (within r of
a connected map), so the guard is silent there.  It reads only the robot's own
view: its claim, its neighbours' announced points and their displacements.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from swarmshaper.engine.safety import SAFETY, SafetyStage
from swarmshaper.options import StrictModel

__all__ = ["AnchorGuard"]


class AnchorGuardOptions(StrictModel):
    rho: float = Field(0.9, gt=0, lt=1)


@SAFETY.register("anchor-guard")
class AnchorGuard(SafetyStage):
    """Options: ``rho`` (fraction of R where the pull starts, default 0.9)."""

    name = "anchor-guard"
    Options = AnchorGuardOptions

    def apply(self, batch, command, rng):
        D = np.asarray(self.context.objective, dtype=float).reshape(-1, 2)
        R = self.context.sensing_range
        rho = float(self.options.rho)
        changed = np.zeros(batch.n, dtype=bool)
        own = batch.own_claims[batch.observer]
        pts = batch.messages
        rows = np.flatnonzero((pts >= 0) & (own >= 0))
        if rows.size == 0 or D.shape[0] == 0:
            return command, changed
        dd = D[pts[rows]] - D[own[rows]]
        mapdist = np.einsum("ij,ij->i", dd, dd)
        obs = batch.observer[rows]
        order = np.lexsort((mapdist, obs))
        first = order[np.r_[True, obs[order][1:] != obs[order][:-1]]]
        a_rows = rows[first]
        a_obs = obs[first]
        disp = batch.displacements[a_rows]
        dist = np.sqrt(np.einsum("ij,ij->i", disp, disp))
        excess = (dist - rho * R) / ((1.0 - rho) * R)
        act = excess > 0
        if not act.any():
            return command, changed
        out = command.copy()
        i = a_obs[act]
        speed = np.sqrt(np.einsum("ij,ij->i", command[i], command[i]))
        gain = np.minimum(excess[act], 1.0) * 2.0 * (speed + 1.0)
        out[i] += (gain / np.maximum(dist[act], 1e-12))[:, None] * disp[act]
        changed[i] = True
        return out, changed
