"""Section 5.5's collision avoidance: forbidden heading cones and the mode switch iv)-vii).

For a two-wheeled robot D and every robot A it senses within the avoidance
range R' (followers and leaders alike), the directions of motion that would
take D's body into A's form the cone around ``DA`` of half-angle
``asin((R_A + R_D) / |DA|)`` (the printed ``angle(A_r D A_l) / 2``).  A wall
within R' is a cone too: the foot of the perpendicular on the wall, taken as
a body of D's own radius (so a robot whose gap to the wall falls to one body
radius may not approach it at all).  ``margin`` widens every cone.

With ``m`` the robot's direction of motion (its heading, or the reverse when
it drives backward; both the motion it has and the motion its brain
commands are tested, the thesis's "theory" case with e(k+1) known), the
avoidance set gamma is the union of the edges of the cones that contain
``m`` (i)-iii)).  Then:

* iv) gamma empty and in avoidance mode: stop, ``v(k + 1) = 0`` (a robot
  that neither moves nor commands a move keeps turning: it has no motion
  to test, as when it holds its wheel speeds between its instants under
  unsynchronised control);
* v) gamma empty, normal mode: the brain's command passes;
* vi) gamma not empty, normal mode (moving): enter avoidance, ``v(k + 1) = 0``;
* vii) gamma not empty, in avoidance mode: turn in place toward gamma*, the
  edge of gamma closest to the direction of the robot's goal (its desired
  position, which its brain reports under ``goal``; the commanded direction
  of motion when there is none), ``v_l += eta a s``, ``v_r -= eta a s``.

Readings (docs/ch5.md): the mode is read from the robot's own wheels, as
the thesis's switch leaves them: in avoidance mode the robot turns in place
(``v_l = -v_r != 0``), so a robot at rest is in normal mode and one that is
already at rest when its motion would enter a cone turns at once (vii).  In
vii) the printed turn ``a = acos((kappa - x)^T gamma* / |kappa - x|)`` is zero
when kappa lies along gamma*, which would leave the robot in the cone for
ever; we turn by the angle from the motion direction to gamma*, in the sense
that closes it.  gamma* is chosen among the edges that lie in no cone when
there are such (the thesis chooses among all edges of gamma).  The stage sees
only the robot's own view: sensed displacements, walls, heading and wheels.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from swarmshaper.engine.safety import SAFETY, SafetyStage
from swarmshaper.options import NonNegative, Positive, StrictModel

__all__ = ["HeadingCones", "cone_edges", "in_cones"]

_TINY = 1e-9


class HeadingConesOptions(StrictModel):
    """``range``: the avoidance range R' (m; default four body radii);
    ``margin`` (m) added to the sum of radii; ``turn_gain``: eta of vii) (m/s
    per rad, ``eta_l = eta_r``); ``escape_angle`` (rad): vii) aims this far
    beyond the edge gamma*, so that the turn leaves the cone instead of
    approaching its edge for ever; ``borders``: avoid the walls the
    ``borders`` sensor reports."""

    range: Positive | None = None
    margin: NonNegative = 0.0
    turn_gain: Positive = 1.0
    escape_angle: float = Field(0.05, ge=0, le=0.5)
    borders: bool = True


def in_cones(direction: np.ndarray, units: np.ndarray, half: np.ndarray) -> np.ndarray:
    """``(m,)`` bool: which cones (axes ``units`` ``(m, 2)``, half-angles ``half``)
    contain the unit ``direction`` ``(2,)`` strictly inside.

    The edges are the escape directions gamma of Section 5.5, so motion along
    an edge is allowed (a robot beside a wall may drive along it).
    """
    return units @ direction > np.cos(half) + 1e-9


def cone_edges(units: np.ndarray, half: np.ndarray) -> np.ndarray:
    """``(2 m, 2)`` the two edges of each cone: its axis turned by ``-+ half``."""
    c, s = np.cos(half), np.sin(half)
    ux, uy = units[:, 0], units[:, 1]
    right = np.stack([c * ux + s * uy, -s * ux + c * uy], axis=1)  # clockwise
    left = np.stack([c * ux - s * uy, s * ux + c * uy], axis=1)  # counter-clockwise
    return np.concatenate([right, left])


@SAFETY.register("heading-cones")
class HeadingCones(SafetyStage):
    """Forbidden heading cones toward robots and walls within R' (Section 5.5)."""

    name = "heading-cones"
    Options = HeadingConesOptions
    acts_on = "wheels"
    reads_reports = True

    @property
    def avoidance_range(self) -> float:
        """R' (m)."""
        o = self.options
        return 4.0 * float(self.context.radius) if o.range is None else float(o.range)

    def _obstacles(self, batch, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Axes and half-angles of the cones of row i's obstacles within R'."""
        o = self.options
        r = float(self.context.radius)
        a, b = int(batch.offsets[i]), int(batch.offsets[i + 1])
        parts = [batch.displacements[a:b]]
        if o.borders:
            off = batch.extra.get("border_offsets")
            if off is not None:
                parts.append(batch.extra["borders"][off[i] : off[i + 1]])
        d = np.concatenate(parts) if len(parts) > 1 else parts[0]
        dist = np.hypot(d[:, 0], d[:, 1])
        keep = (dist <= self.avoidance_range) & (dist > _TINY)
        d, dist = d[keep], dist[keep]
        half = np.arcsin(np.minimum(1.0, (2.0 * r + o.margin) / dist))
        return d / dist[:, None], half

    def apply(self, batch, command, rng, reports=None):
        n = batch.n
        changed = np.zeros(n, dtype=bool)
        if batch.heading is None or batch.wheels is None:
            raise ValueError("the heading-cones stage needs two-wheeled robots")
        goal = None if reports is None else reports.get("goal")
        eta = float(self.options.turn_gain)
        out = np.array(command, dtype=float, copy=True)
        for i in range(n):
            units, half = self._obstacles(batch, i)
            vl, vr = (float(v) for v in batch.wheels[i])
            v_now = 0.5 * (vl + vr)
            v_cmd = 0.5 * float(command[i, 0] + command[i, 1])
            spinning = abs(vl + vr) <= _TINY * max(1.0, abs(vl)) and abs(vl) > _TINY
            e = np.array([np.cos(batch.heading[i]), np.sin(batch.heading[i])])
            motions = [np.sign(v) * e for v in (v_now, v_cmd) if abs(v) > _TINY]
            if not motions:  # no translation, had or wanted: nothing to avoid
                continue
            active = np.zeros(units.shape[0], dtype=bool)
            for m in motions:
                active |= in_cones(m, units, half)
            if not active.any():
                if spinning:  # iv) leave avoidance mode
                    out[i] = 0.0
                    changed[i] = True
                continue
            changed[i] = True
            if abs(v_now) > _TINY:  # vi) enter avoidance mode: brake
                out[i] = 0.0
                continue
            # vii) turn in place toward gamma*
            m = np.sign(v_cmd) * e if abs(v_cmd) > _TINY else e
            edges = cone_edges(units[active], half[active] + self.options.escape_angle)
            free = np.array([not in_cones(g, units, half).any() for g in edges])
            cand = edges[free] if free.any() else edges
            want = m
            if goal is not None and np.all(np.isfinite(goal[i])):
                gn = float(np.hypot(goal[i, 0], goal[i, 1]))
                if gn > _TINY:
                    want = goal[i] / gn
            g_star = cand[int(np.argmax(cand @ want))]
            angle = float(np.arccos(np.clip(m @ g_star, -1.0, 1.0)))
            cross = m[0] * g_star[1] - m[1] * g_star[0]
            # a counter-clockwise turn (cross > 0) needs v_r > v_l
            s = -1.0 if cross > 0 else 1.0
            out[i, 0] = vl + s * eta * angle
            out[i, 1] = vr - s * eta * angle
        return out, changed
