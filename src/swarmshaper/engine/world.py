"""The world: a struct of arrays over the alive robots, each with a stable id.

Rows are kept in ascending ``uid`` order, so ``uid -> row`` is a binary search
and every row-aligned array keeps its order when robots join (new uids are
larger than every uid before them) or leave (rows are dropped).  A uid is
never reused.  Besides the dynamics state, the world carries row-aligned
*columns* (numeric arrays such as the robots' claimed map points) and
*objects* (Python lists such as the brains' memories), which it extends and
trims on every :meth:`World.add` / :meth:`World.remove`, so that no part of
the engine has to track rows itself.

The world is the engine's omniscient state.  It is never handed to a brain.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["ROLES", "World", "role_code"]

#: Robot roles (stored as int8 codes, the index in this tuple).
ROLES = ("robot", "leader", "follower")


def role_code(name: str) -> int:
    """The int8 code of a role name."""
    return ROLES.index(name)


class World:
    """Alive robots and their row-aligned data.

    Parameters
    ----------
    state
        ``(n, state_dim)`` initial dynamics states; columns 0-1 are the position.
    role
        ``(n,)`` role codes (default all ``"robot"``).
    radius
        ``(n,)`` body radii in m (default 0: points).

    Attributes
    ----------
    uid
        ``(n,)`` int64 stable robot ids, ascending.
    role, radius, state
        Row-aligned arrays.
    version
        Incremented by every add or remove, so caches keyed by rows can tell
        whether the team changed.
    """

    def __init__(
        self,
        state: np.ndarray,
        role: np.ndarray | None = None,
        radius: np.ndarray | None = None,
    ) -> None:
        state = np.array(state, dtype=float)
        if state.ndim != 2 or state.shape[1] < 2:
            raise ValueError(f"state must be (n, d >= 2), got {state.shape}")
        n = state.shape[0]
        self.state = state
        self.uid = np.arange(n, dtype=np.int64)
        self.role = np.zeros(n, np.int8) if role is None else np.asarray(role, np.int8).copy()
        self.radius = np.zeros(n) if radius is None else np.asarray(radius, float).copy()
        self.version = 0
        self._next_uid = n
        self._columns: dict[str, tuple[np.ndarray, Any]] = {}
        self._objects: dict[str, tuple[list[Any], Callable[[], Any]]] = {}
        #: role and radius of every uid ever alive (the recorder's legend)
        self.ever_role: list[int] = self.role.tolist()
        self.ever_radius: list[float] = self.radius.tolist()

    # -- size and lookup --------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of alive robots."""
        return int(self.uid.shape[0])

    @property
    def positions(self) -> np.ndarray:
        """``(n, 2)`` true positions (a view into the state)."""
        return self.state[:, :2]

    @property
    def next_uid(self) -> int:
        """The uid the next joining robot gets."""
        return self._next_uid

    def rows_of(self, uids: np.ndarray, name: str = "uids") -> np.ndarray:
        """Rows of the given alive uids.

        Parameters
        ----------
        uids
            Robot ids (integers).
        name
            The argument to blame in an error.

        Raises
        ------
        ValueError
            Naming ``name`` and the first uid that is not alive (one that left
            the team, or one never given).
        """
        uids = np.asarray(uids).reshape(-1)
        if uids.size and not np.issubdtype(uids.dtype, np.integer):
            raise ValueError(f"{name}: robot ids must be integers, got {uids.dtype} values")
        uids = uids.astype(np.int64)
        pos = np.searchsorted(self.uid, uids)
        ok = (pos < self.n) & (self.uid[np.minimum(pos, max(self.n - 1, 0))] == uids)
        if self.n == 0:
            ok = np.zeros(uids.shape, bool)
        if not ok.all():
            u = int(uids[~ok][0])
            why = (
                "has left the team"
                if 0 <= u < self._next_uid
                else f"was never in the team (uids 0..{self._next_uid - 1} so far)"
            )
            raise ValueError(f"{name}: robot {u} {why}")
        return pos

    def alive(self, uids: np.ndarray) -> np.ndarray:
        """``(k,)`` bool: which of the uids are alive."""
        uids = np.asarray(uids, dtype=np.int64).reshape(-1)
        if self.n == 0:
            return np.zeros(uids.shape, bool)
        pos = np.minimum(np.searchsorted(self.uid, uids), self.n - 1)
        return self.uid[pos] == uids

    # -- row-aligned data -------------------------------------------------------
    def add_column(self, name: str, fill: Any, dtype: Any = float, shape: tuple = ()) -> np.ndarray:
        """Register a row-aligned array filled with ``fill`` (new robots get ``fill`` too)."""
        arr = np.full((self.n, *shape), fill, dtype=dtype)
        self._columns[name] = (arr, fill)
        return arr

    def column(self, name: str) -> np.ndarray:
        return self._columns[name][0]

    def add_objects(self, name: str, factory: Callable[[], Any]) -> list[Any]:
        """Register a row-aligned list whose new entries come from ``factory()``."""
        lst = [factory() for _ in range(self.n)]
        self._objects[name] = (lst, factory)
        return lst

    def objects(self, name: str) -> list[Any]:
        return self._objects[name][0]

    # -- joining and leaving (between steps) -------------------------------------
    def add(
        self,
        state: np.ndarray,
        role: np.ndarray | int = 0,
        radius: np.ndarray | float = 0.0,
    ) -> np.ndarray:
        """Append robots; returns their fresh uids ``(k,)``."""
        state = np.atleast_2d(np.asarray(state, dtype=float))
        k = state.shape[0]
        if state.shape[1] != self.state.shape[1]:
            raise ValueError(f"state must have {self.state.shape[1]} columns")
        new = np.arange(self._next_uid, self._next_uid + k, dtype=np.int64)
        self._next_uid += k
        role_a = np.broadcast_to(np.asarray(role, np.int8), (k,))
        radius_a = np.broadcast_to(np.asarray(radius, float), (k,))
        self.state = np.concatenate([self.state, state])
        self.uid = np.concatenate([self.uid, new])
        self.role = np.concatenate([self.role, role_a])
        self.radius = np.concatenate([self.radius, radius_a])
        for name, (arr, fill) in list(self._columns.items()):
            ext = np.full((k, *arr.shape[1:]), fill, dtype=arr.dtype)
            self._columns[name] = (np.concatenate([arr, ext]), fill)
        for name, (lst, factory) in self._objects.items():
            lst.extend(factory() for _ in range(k))
            self._objects[name] = (lst, factory)
        self.ever_role.extend(role_a.tolist())
        self.ever_radius.extend(radius_a.tolist())
        self.version += 1
        return new

    def remove(self, uids: np.ndarray, name: str = "uids") -> np.ndarray:
        """Drop robots by uid; returns the rows they had (before removal).

        Raises
        ------
        ValueError
            For a uid that is not alive (see :meth:`rows_of`).
        """
        rows = self.rows_of(uids, name)
        keep = np.ones(self.n, bool)
        keep[rows] = False
        self.state = self.state[keep]
        self.uid = self.uid[keep]
        self.role = self.role[keep]
        self.radius = self.radius[keep]
        for name, (arr, fill) in list(self._columns.items()):
            self._columns[name] = (arr[keep], fill)
        for name, (lst, factory) in list(self._objects.items()):
            lst[:] = [v for v, k in zip(lst, keep, strict=True) if k]
            self._objects[name] = (lst, factory)
        self.version += 1
        return rows
