"""Every robot's remembered control edges, stacked for the team (Chapters 3 and 4).

The edge controllers (3.8) and (4.8) sum, per robot, a term per remembered
control edge ``(track label, desired displacement)`` whose neighbour is still
sensed.  :class:`EdgeStack` keeps those edges for the whole team in one
array, so the brains of both chapters evaluate the controllers vectorised.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from swarmshaper.engine.keys import find_sorted
from swarmshaper.engine.localview import ViewBatch

__all__ = ["EdgeStack"]


class EdgeStack:
    """Every robot's remembered control edges, stacked for the vectorised (3.8) and (4.8).

    A team-wide cache in the engine's :class:`~swarmshaper.engine.brain.Workspace`:
    rows ``(observer uid, track label, desired d_j - d_i)``, ordered by
    observer uid and, within one robot, in its memory's order.  After each
    decision phase only the robots whose memory changed are re-read
    (:meth:`update`), so a quiet step costs no Python work per robot.
    """

    def __init__(self) -> None:
        self.obs_uid = np.empty(0, dtype=np.int64)
        self.labels = np.empty(0, dtype=np.int64)
        self.desired = np.empty((0, 2))
        self.built = False

    def update(self, uid: np.ndarray, rows: np.ndarray, memories: list[Any]) -> None:
        """Replace the edges of ``rows`` (``uid`` the batch's uids) by their memories'."""
        if not self.built:
            rows = np.arange(uid.size)
            self.built = True
        if rows.size == 0:
            return
        mems = [memories[int(r)] for r in rows]
        counts = [0 if m is None else m.labels.size for m in mems]
        new_obs = np.repeat(uid[rows], counts)
        new_lab = np.concatenate([m.labels for m in mems if m is not None] or [new_obs])
        new_des = np.concatenate(
            [m.desired for m in mems if m is not None] or [np.empty((0, 2))]
        ).reshape(-1, 2)
        keep = ~np.isin(self.obs_uid, uid[rows])
        obs = np.concatenate([self.obs_uid[keep], new_obs])
        order = np.argsort(obs, kind="stable")
        self.obs_uid = obs[order]
        self.labels = np.concatenate([self.labels[keep], new_lab.astype(np.int64)])[order]
        self.desired = np.concatenate([self.desired[keep], new_des])[order]

    def match(self, batch: ViewBatch) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The stacked edges still sensed this step.

        Returns
        -------
        obs, rows, desired
            ``(h,)`` observer row and batch link row of each edge whose
            neighbour (by track label) is still sensed, and its desired displacement.
        """
        if self.obs_uid.size == 0 or batch.observer.size == 0:
            return np.empty(0, np.intp), np.empty(0, np.intp), np.empty((0, 2))
        big = np.int64(1) << 40
        obs_row = np.searchsorted(batch.uid, self.obs_uid)
        row_keys = batch.observer.astype(np.int64) * big + batch.neighbour_ids
        order = np.argsort(row_keys, kind="stable")
        hit, pos = find_sorted(row_keys[order], obs_row * big + self.labels)
        return obs_row[hit], order[pos[hit]], self.desired[hit]
