"""The one colour rule of a run's figures: the PNG, the GIF/MP4 and the HTML replay.

A robot keeps its colour (by uid, the recording's column) in every figure of
a run: leaders are tab10 red; the other robots take, in uid order, the tab10
colours without that red when there are at most 9 of them, else viridis
spread from its dark end to 0.92 (so the last robot is not a faint yellow).
"""

from __future__ import annotations

import numpy as np

__all__ = ["LEADER_RED", "robot_colours"]

#: the leaders' colour (tab10 red), RGBA
LEADER_RED = (0.839, 0.153, 0.157, 1.0)

#: role code of a leader (:func:`swarmshaper.engine.world.role_code`)
_LEADER = 1


def robot_colours(n: int, roles: np.ndarray | None = None) -> np.ndarray:
    """``(n, 4)`` RGBA colour of each of ``n`` robots (uids ``0..n-1``).

    Parameters
    ----------
    n
        Robots ever alive in the run (``Recording.n_uids``).
    roles
        ``(n,)`` role codes (``Recording.uid_role``; 1 is a leader), or None
        (no leaders).

    Returns
    -------
    np.ndarray
        ``(n, 4)`` floats in [0, 1].
    """
    from matplotlib import colormaps

    out = np.zeros((n, 4))
    leader = np.zeros(n, bool) if roles is None else np.asarray(roles).reshape(n) == _LEADER
    out[leader] = LEADER_RED
    others = np.flatnonzero(~leader)
    if others.size <= 9:
        tab = colormaps["tab10"].colors
        palette = [tab[i] for i in range(10) if i != 3]
        for j, uid in enumerate(others):
            out[uid] = (*palette[j], 1.0)
    else:
        out[others] = colormaps["viridis"](np.linspace(0.0, 0.92, others.size))
    return out
