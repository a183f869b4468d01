"""Protocol 2.3.2: most-neighbour path shortening (Section 2.3.2)."""

from __future__ import annotations

import numpy as np

from swarmshaper.engine.localview import LocalView
from swarmshaper.protocols.base import PROTOCOLS, Decision
from swarmshaper.protocols.ch2_common import Ch2Memory, Ch2Protocol

__all__ = ["MostNeighbourProtocol", "most_neighbour_candidates", "misalignment"]


def most_neighbour_candidates(
    held: np.ndarray, own: int, D: np.ndarray, memory_points: set[int], R: float
) -> list[int]:
    """(2.22) the set K: admissible points with the most held points within R.

    A point is admissible when no neighbour holds it (or it is the robot's
    own) and it is not remembered.  Among admissible points those with the
    largest ``|H_{d'}(d(G))|`` are kept (read as the maximum over the
    admissible points; over all of D the set would usually be empty).

    Parameters
    ----------
    held
        The distinct points of d(G_{x_i}(R)), the robot's own included.
    """
    held_set = {int(p) for p in held}
    adm = np.array(
        [
            d
            for d in range(D.shape[0])
            if (d not in held_set or d == own) and d not in memory_points
        ],
        dtype=np.intp,
    )
    if adm.size == 0:
        return []
    diff = D[adm][:, None, :] - D[held][None, :, :]
    h = (np.einsum("ijk,ijk->ij", diff, diff) <= R**2).sum(axis=1)
    return [int(d) for d in adm[h == h.max()]]


def misalignment(view: LocalView, cand: np.ndarray, D: np.ndarray, r: float) -> np.ndarray:
    """Definition 2.3.3 ``T_{x_i}`` for each candidate own point.

    ``T = sum_{x' in G_i(R, r)} |(x_i - x') - (d - d(x'))|`` over the control
    neighbourhood the robot would have at candidate point d.

    Returns
    -------
    np.ndarray
        ``(len(cand),)``.
    """
    pts = view.messages
    ok = pts >= 0
    disp = view.displacements[ok]
    dp = D[pts[ok]]
    dd = D[cand][:, None, :] - dp[None, :, :]  # d - d(x')
    ctrl = np.einsum("ijk,ijk->ij", dd, dd) <= r**2
    resid = -disp[None, :, :] - dd
    return (np.linalg.norm(resid, axis=-1) * ctrl).sum(axis=1)


@PROTOCOLS.register("ch2-most-neighbour")
class MostNeighbourProtocol(Ch2Protocol):
    """Protocol 2.3.2 as written: every robot in a conflict neighbourhood moves to
    the unremembered free point with the most held points nearby (2.22), ties by
    the smallest misalignment T (2.23)."""

    name = "ch2-most-neighbour"

    def decide(self, view: LocalView, memory: Ch2Memory) -> Decision:
        pts = view.messages
        own = view.own_claim
        if not ((pts >= 0) & (pts == own)).any():
            return Decision(None, "none")
        held = np.unique(np.concatenate([pts[pts >= 0], [own]]))
        held_now = {int(p) for p in held}
        R = self.context.sensing_range

        def admissible() -> list[int]:
            return most_neighbour_candidates(held, own, self.D, memory.points, R)

        cand, exhausted = self._fallback(memory, held_now, admissible)
        memory.points |= held_now  # M(t_l) = M(t_l^-) + d(G_{x_i}(R))
        if not cand:
            return Decision(None, "memory-exhausted-stay", memory_exhausted=True)
        cand_arr = np.asarray(cand, dtype=np.intp)
        t = misalignment(view, cand_arr, self.D, self.context.control_range)  # (2.23)
        new = int(cand_arr[np.lexsort((cand_arr, t))[0]])
        if new == own:
            return Decision(None, "kept", memory_exhausted=exhausted)
        return Decision(new, "remap", memory_exhausted=exhausted)


@PROTOCOLS.register("ch2-most-neighbour-plus")
class MostNeighbourPlusProtocol(MostNeighbourProtocol):
    """Protocol 2.3.2 with the controller of ``ch2-conflict-plus`` (every sensed
    neighbour, ``anchor-guard`` stage); mapping decisions are Protocol 2.3.2's."""

    name = "ch2-most-neighbour-plus"
    all_neighbours = True
    default_safety = ("anchor-guard",)
