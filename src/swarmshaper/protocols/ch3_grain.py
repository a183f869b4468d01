"""The grain repair of ``ch3-scalable-plus`` (ours, beyond Chapter 3).

Patches of the lattice that nucleate apart settle on different phases;
:class:`GrainRule` is the local rule that lets a robot at such a grain
boundary change phase (option ``grain = "majority"`` of
:class:`~swarmshaper.protocols.ch3_scalable.ScalablePlusProtocol`, where what
it assumes is listed).
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from swarmshaper.formations.scalable import ScalableFormation

__all__ = ["GrainRule"]

#: A generic direction that orders two lattice phases the same way at both ends.
_YIELD_DIR = np.array([math.cos(0.3), math.sin(0.3)])
_BLOCK3 = np.array(list(itertools.product(range(-1, 2), repeat=2)), dtype=np.int64)


class GrainRule:
    """Local repair of grain boundaries between patches of different lattice phase.

    Pure functions of one robot's sensed displacements (no IDs, no messages,
    no positions); see
    :class:`~swarmshaper.protocols.ch3_scalable.ScalablePlusProtocol` for what they assume.

    Parameters
    ----------
    lattice
        The scalable formation (its reduced generators and R).
    tolerance
        Largest error (m) of a good link.
    site_weight
        Metres of distance to a free site worth one more neighbour adjacent to it.
    phase_width
        Largest distance (m) between two phases that count as the same (their
        robots are then pulled onto one lattice by the edges).
    """

    def __init__(
        self,
        lattice: ScalableFormation,
        tolerance: float,
        site_weight: float,
        phase_width: float = 2.5,
    ) -> None:
        self.basis = np.asarray(lattice.generators, dtype=float)
        self.inv = np.linalg.inv(self.basis)
        self.R = float(lattice.R)
        self.tol = float(tolerance)
        self.width = float(phase_width)
        self.weight = float(site_weight)
        self.shortest = float(np.hypot(*self.basis.T).min())
        span = int(math.ceil(self.R / self.shortest)) + 2
        ii, jj = np.meshgrid(np.arange(-span, span + 1), np.arange(-span, span + 1), indexing="ij")
        off = np.column_stack([ii.ravel(), jj.ravel()]) @ self.basis
        self.sites = off[np.hypot(*off.T) <= self.R + self.shortest]  # includes 0

    def wrap(self, v: np.ndarray) -> np.ndarray:
        """``v`` minus its nearest lattice point (0 included): the phase offset."""
        v = np.asarray(v, dtype=float)
        flat = v.reshape(-1, 2)
        base = np.rint(flat @ self.inv)
        cand = (base[:, None, :] + _BLOCK3[None]) @ self.basis  # (m, 9, 2)
        diff = flat[:, None, :] - cand
        k = np.argmin(np.einsum("mkj,mkj->mk", diff, diff), axis=1)
        return diff[np.arange(flat.shape[0]), k].reshape(v.shape)

    def bad_links(self, d: np.ndarray) -> np.ndarray:
        """``(k,)`` bool: sensed displacements off every nonzero lattice vector
        by more than the tolerance, or near 0 (a shared site)."""
        r = np.hypot(*self.wrap(d).reshape(-1, 2).T)
        return (r > self.tol) | (np.hypot(*np.asarray(d).reshape(-1, 2).T) < 0.5 * self.shortest)

    def lone_still(self, d: np.ndarray) -> np.ndarray:
        """``(k,)`` bool: neighbours with a bad link that are the only robot of
        their phase among the robot's neighbours (a phase of one)."""
        d = np.asarray(d, dtype=float).reshape(-1, 2)
        if d.shape[0] == 0:
            return np.zeros(0, dtype=bool)
        r = self.wrap(d)
        gap = np.hypot(*self.wrap(r[:, None, :] - r[None, :, :]).transpose(2, 0, 1))
        alone = (gap <= self.width).sum(axis=1) == 1
        own = np.hypot(*r.T) <= self.width
        return alone & ~own & self.bad_links(d)

    def plan(
        self, d: np.ndarray, anchors: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, bool] | None:
        """The repaired edges of a robot with displacements ``d`` (``(k, 2)``).

        1. Phases: each neighbour's offset ``wrap(d_j)`` from the robot's own
           lattice; the support of a phase is the number of neighbours within
           the tolerance of it.
        2. The robot keeps its own phase unless a foreign phase has more
           support, or as much and lies on the yielding side
           (``wrap(c) . e > 0`` for a fixed direction e, so of two robots
           across a boundary with equal support exactly one yields).
        3. Its site: among the sites of that phase within R that no neighbour
           is nearer to than the robot (and none within ``0.4 x`` the
           shortest displacement), adjacent to at least one neighbour of the
           phase, the one minimising ``|s| - site_weight * adjacency``.  A
           robot that leaves its phase ignores the neighbours of its old
           phase (they leave too) except within ``0.4 x`` the shortest
           displacement of the new phase's robots.  With no such site, a
           robot sharing a site with a neighbour ahead of it (``d_j . e > 0``)
           heads outwards (away from its neighbours' centroid) to the
           farthest site of its phase within R, and re-plans as its
           neighbours change (a surplus robot migrates to the patch edge).
        4. Edges: to the neighbours of the phase, each wanting the lattice
           vector ``d_j - s``; neighbours of other phases pull nothing.

        With ``anchors`` (``(k,)`` bool, ``ch3-scalable-anchored``), a phase
        holding an anchor wins step 2: the robot keeps its own phase if an
        anchor is in it, else joins the anchored phase with the most support.

        Returns
        -------
        (partners, desired, switched) or None
            Local indices (>= 1) and desired displacements of the edges, and
            whether the robot left its phase; None when no phase has the
            support of two neighbours or no site qualifies (keep the plan).
        """
        d = np.asarray(d, dtype=float).reshape(-1, 2)
        k = d.shape[0]
        if k < 2:
            return None
        r = self.wrap(d)  # (k, 2)
        cand = np.vstack([np.zeros((1, 2)), r])  # candidate phases: own, then each neighbour's
        gap = np.hypot(*self.wrap(cand[:, None, :] - r[None, :, :]).transpose(2, 0, 1))
        same = gap <= self.width  # (k + 1, k)
        support = same.sum(axis=1)
        own_phase = np.hypot(*cand.T) <= self.width
        foreign = np.flatnonzero(~own_phase)
        choice = 0
        held = None
        if anchors is not None and np.any(anchors):
            held = same[:, np.asarray(anchors, dtype=bool)].any(axis=1)  # phases with an anchor
        if held is not None and held[0]:
            pass  # an anchor shares the robot's phase: stay
        elif held is not None and held[foreign].any():
            fa = foreign[held[foreign]]
            choice = int(fa[np.argmax(support[fa])])
        else:
            ahead = foreign[(cand[foreign] @ _YIELD_DIR > 0.0) & (support[foreign] >= 2)]
            if ahead.size:
                choice = int(ahead[np.argmax(support[ahead])])
        if support[choice] < 2 and not (held is not None and held[choice]):
            return None
        members = np.flatnonzero(same[choice])
        c = cand[choice] + self.wrap(r[members] - cand[choice]).mean(axis=0)
        s = c + self.sites  # (m, 2) the sites of the phase around the robot
        dist = np.hypot(*s.T)
        gaps = np.hypot(*(d[None, :, :] - s[:, None, :]).transpose(2, 0, 1))  # (m, k)
        if choice == 0:  # no neighbour nearer the site than the robot
            free = gaps.min(axis=1) > np.maximum(dist, 0.4 * self.shortest)
        else:  # robots of its old phase are leaving too: only the others can block
            others = ~same[0] & ~same[choice]
            near = np.full(dist.shape, np.inf)
            if others.any():
                near = gaps[:, others].min(axis=1)
            free = (gaps[:, members].min(axis=1) > 0.4 * self.shortest) & (near > dist)
        free &= dist <= self.R
        to_members = gaps[:, members]
        adjacency = ((to_members <= self.R * (1 + 1e-9)) & (to_members > self.tol)).sum(axis=1)
        ok = free & (adjacency >= 1)
        if ok.any():
            score = np.where(ok, dist - self.weight * np.minimum(adjacency, 3), np.inf)
            site = s[int(np.argmin(score))]
        else:
            # a surplus robot on a shared site with no free site in range: of
            # the pair, the one with its partner ahead leaves, outwards (away
            # from its neighbours' centroid), to a site of its phase
            close = np.hypot(*d.T) < 0.4 * self.shortest
            if not np.any(close & (d @ _YIELD_DIR > 0.0)):
                return None
            out = -d.mean(axis=0)
            norm = math.hypot(*out)
            out = out / norm if norm > 1e-9 else _YIELD_DIR
            reach = np.where(dist <= self.R, s @ out, -np.inf)
            site = s[int(np.argmax(reach))]
        rel = d[members] - site
        desired = np.rint(rel @ self.inv) @ self.basis
        keep = np.hypot(*desired.T) > 0.0
        return members[keep] + 1, desired[keep], bool(choice != 0)
