"""Protocol 2.3.1: conflict checking, locating and resolving (Section 2.3.1)."""

from __future__ import annotations

import numpy as np

from swarmshaper.engine.localview import LocalView
from swarmshaper.protocols.base import PROTOCOLS, Decision
from swarmshaper.protocols.ch2_common import Ch2Memory, Ch2Protocol, c_norm

__all__ = ["ConflictProtocol", "locate_conflict", "resolve_conflict"]


def locate_conflict(view: LocalView, D: np.ndarray, alpha: float) -> int | None:
    """Conflict Locating (2.11)-(2.13) for one robot.

    Returns
    -------
    int | None
        ``None`` when no conflict or no reference robots (X' empty); ``-1``
        when the robot itself is the best-fitting holder of its point
        (x'' = x_i); otherwise the row in ``view`` of the neighbour x'' that
        fits best and keeps the point.  Ties go to the lowest robot ID.
    """
    pts = view.messages
    own = view.own_claim
    known = pts >= 0
    w = known & (pts == own)  # (2.10) W
    if not w.any():
        return None
    xp = np.flatnonzero(known & (pts != own))  # (2.11) X'
    if xp.size == 0:
        return None
    xpp = np.flatnonzero(w)  # (2.12) X'' (with x_i itself)
    cand_disp = np.vstack([np.zeros((1, 2)), view.displacements[xpp]])
    cand_ids = np.concatenate([[view.own_id], view.neighbour_ids[xpp]])
    # (2.13) I_ne(x'') = sum_{x' in X'} |(x' - x'') - (d(x') - d(x''))|_c
    resid = (
        view.displacements[xp][None, :, :]
        - cand_disp[:, None, :]
        - (D[pts[xp]] - D[own])[None, :, :]
    )
    same = np.broadcast_to((pts[xp] == own)[None, :], resid.shape[:2])
    ine = c_norm(resid, same, alpha).sum(axis=1)
    best = int(np.lexsort((cand_ids, ine))[0])
    return -1 if best == 0 else int(xpp[best - 1])


def resolve_conflict(
    view: LocalView,
    D: np.ndarray,
    memory_points: set[int],
    control_range: float,
) -> list[int]:
    """(2.17) the admissible set E: unremembered points within r of a point held in X'."""
    pts = view.messages
    xp = (pts >= 0) & (pts != view.own_claim)
    ref = D[np.unique(pts[xp])]
    free = np.array([d for d in range(D.shape[0]) if d not in memory_points], dtype=np.intp)
    if free.size == 0:
        return []
    diff = D[free][:, None, :] - ref[None, :, :]
    near = (np.einsum("ijk,ijk->ij", diff, diff) <= control_range**2).any(axis=1)
    return [int(d) for d in free[near]]


@PROTOCOLS.register("ch2-conflict")
class ConflictProtocol(Ch2Protocol):
    """Protocol 2.3.1 as written: the best-fitting holder keeps a contested point,
    every other holder remaps by (2.16) to an unremembered point near its neighbours."""

    name = "ch2-conflict"

    def decide(self, view: LocalView, memory: Ch2Memory) -> Decision:
        winner = locate_conflict(view, self.D, self.options.alpha)
        if winner is None:
            return Decision(None, "no-reference")
        if winner == -1:
            return Decision(None, "kept")
        pts = view.messages
        own = view.own_claim
        xp = np.flatnonzero((pts >= 0) & (pts != own))
        # (2.14) X''' = X' + {x''}; (2.15) memory update with their points
        rows = np.concatenate([xp, [winner]])
        held_now = {int(p) for p in pts[rows]}
        memory.points |= held_now

        def admissible() -> list[int]:
            return resolve_conflict(view, self.D, memory.points, self.context.control_range)

        cand, exhausted = self._fallback(memory, held_now, admissible)
        if not cand:
            return Decision(None, "memory-exhausted-stay", memory_exhausted=True)
        cand_arr = np.asarray(cand, dtype=np.intp)
        # (2.16) argmin_d sum_{x''' in X'''} |(x''' - x_i) - (d(x''') - d)|^2
        rel = view.displacements[rows]
        tgt = self.D[pts[rows]]
        diff = rel[None, :, :] - (tgt[None, :, :] - self.D[cand_arr][:, None, :])
        score = np.einsum("ijk,ijk->i", diff, diff)
        new = int(cand_arr[np.lexsort((cand_arr, score))[0]])
        return Decision(new, "remap", memory_exhausted=exhausted)


@PROTOCOLS.register("ch2-conflict-plus")
class ConflictPlusProtocol(ConflictProtocol):
    """Protocol 2.3.1 with the controller over every sensed neighbour and an anchor guard.

    The faithful controller ignores sensed neighbours whose map points are
    farther than r apart, so two parts of the team can each settle into a
    consistent sub-formation with a hidden conflict (two robots on one
    point, never within range) or a rigid offset between them.  Using every
    sensed neighbour (link type a) makes the whole sensing graph one rigid
    constraint: duplicates are driven together until conflict checking
    sees them.  Links whose map distance exceeds R push robots apart, which
    can strand a robot early on; the ``anchor-guard`` safety stage
    (:mod:`swarmshaper.engine.safety.anchor_guard`) keeps each robot within
    range of its map-nearest neighbour.  Mapping decisions are Protocol
    2.3.1's, unchanged.
    """

    name = "ch2-conflict-plus"
    all_neighbours = True
    default_safety = ("anchor-guard",)
