"""What one robot knows: the only input a robot's decision code receives.

A :class:`LocalView` holds the robot's own id, its sensed displacements to its
neighbours, what it received from them, what it feels of itself (heading and
wheel speeds, where the dynamics has them), and what its optional sensors say
about leaders and borders.  A robot's memory is kept separately by the
engine.  No view holds a position, the world, or another robot's state.
:class:`LocalisedView` adds the robot's own pose, and is given only to brains
that declare the ``localisation`` sensor (Chapter 6's path follower).

:class:`ViewBatch` stacks every robot's view (CSR, grouped by observer) so that
controllers can be vectorised; each row of it is one robot's view and nothing
more.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["LocalView", "LocalisedView", "ViewBatch"]

_EMPTY2 = np.empty((0, 2))
_EMPTY2.setflags(write=False)


@dataclass(frozen=True, slots=True)
class LocalView:
    """Robot ``own_id``'s view at one step.

    Attributes
    ----------
    own_id
        The robot's own identification number (its uid).
    own_claim
        What the robot itself currently claims and broadcasts (for map-point
        brains, its map point; -1 none).
    displacements
        ``(k, 2)`` sensed ``x_j - x_i`` to its k sensed neighbours.
    neighbour_ids
        ``(k,)`` IDs announced by those neighbours (-1 where nothing was heard);
        for brains without communication, the sensor's track labels
        (:mod:`~swarmshaper.engine.tracking`): opaque, per observer, kept
        while the neighbour stays in range.
    messages
        ``(k,)`` payloads received from them (-1 where unknown); their meaning
        is the brain's (:attr:`~swarmshaper.engine.brain.Brain.payload`).
    neighbour_roles
        ``(k,)`` role codes of the neighbours (:data:`~swarmshaper.engine.world.ROLES`),
        as a robot tells a leader from a follower by its marking.
    heading
        Own heading (rad), NaN when the dynamics has none.
    wheels
        ``(2,)`` own wheel speeds, or ``(0,)``.
    leaders
        ``(L, 2)`` displacements to the leaders (``leaders`` sensor), or ``(0, 2)``.
    borders
        ``(B, 2)`` displacements to the walls within range (``borders`` sensor).
    motion
        ``(k, 2)`` how each displacement changed since the previous sample
        (``motion`` sensor; NaN for a neighbour just come into range), or
        ``(0, 2)`` without that sensor.
    """

    own_id: int
    own_claim: int
    displacements: np.ndarray
    neighbour_ids: np.ndarray
    messages: np.ndarray
    neighbour_roles: np.ndarray
    heading: float
    wheels: np.ndarray
    leaders: np.ndarray
    borders: np.ndarray
    motion: np.ndarray = field(default_factory=lambda: _EMPTY2)

    @property
    def k(self) -> int:
        return int(self.displacements.shape[0])

    @classmethod
    def make(
        cls,
        displacements: np.ndarray,
        *,
        own_id: int = 0,
        own_claim: int = -1,
        neighbour_ids: np.ndarray | None = None,
        messages: np.ndarray | None = None,
        neighbour_roles: np.ndarray | None = None,
        heading: float = float("nan"),
        wheels: np.ndarray | None = None,
        leaders: np.ndarray | None = None,
        borders: np.ndarray | None = None,
        motion: np.ndarray | None = None,
    ) -> LocalView:
        """A view built by hand (tests, and brains used outside the engine).

        Unknown IDs default to track labels ``0..k-1`` and messages to -1.
        """
        disp = np.asarray(displacements, dtype=float).reshape(-1, 2)
        k = disp.shape[0]
        return cls(
            own_id=int(own_id),
            own_claim=int(own_claim),
            displacements=disp,
            neighbour_ids=np.arange(k) if neighbour_ids is None else np.asarray(neighbour_ids),
            messages=np.full(k, -1) if messages is None else np.asarray(messages),
            neighbour_roles=(
                np.zeros(k, np.int8) if neighbour_roles is None else np.asarray(neighbour_roles)
            ),
            heading=float(heading),
            wheels=np.empty(0) if wheels is None else np.asarray(wheels, dtype=float),
            leaders=_EMPTY2 if leaders is None else np.asarray(leaders, dtype=float),
            borders=_EMPTY2 if borders is None else np.asarray(borders, dtype=float),
            motion=_EMPTY2 if motion is None else np.asarray(motion, dtype=float).reshape(-1, 2),
        )


@dataclass(frozen=True, slots=True)
class LocalisedView(LocalView):
    """A :class:`LocalView` plus the robot's own pose ``[x, y, heading]`` in the
    arena frame, from the ``localisation`` sensor."""

    pose: np.ndarray = field(default_factory=lambda: np.zeros(3))


class ViewBatch:
    """All robots' local views of one step, stacked by observer.

    Attributes
    ----------
    uid
        ``(n,)`` each row's robot id.
    offsets
        ``(n + 1,)``; row i's neighbours are ``offsets[i]:offsets[i+1]``.
    observer
        ``(E,)`` the row each link belongs to.
    displacements
        ``(E, 2)`` sensed displacements.
    neighbour_ids, messages
        ``(E,)`` received IDs (or track labels) and payloads (-1 unknown).
    neighbour_roles
        ``(E,)`` role codes of the sensed neighbours.
    own_claims
        ``(n,)`` each robot's own current claim.
    heading, wheels
        ``(n,)`` and ``(n, 2)`` proprioception, or None.
    extra
        Optional sensors' arrays: ``leader_offsets``/``leaders``,
        ``border_offsets``/``borders``, ``pose``, ``motion`` ``(E, 2)``.
    """

    __slots__ = (
        "uid",
        "offsets",
        "observer",
        "displacements",
        "neighbour_ids",
        "messages",
        "neighbour_roles",
        "own_claims",
        "heading",
        "wheels",
        "extra",
    )

    def __init__(
        self,
        uid: np.ndarray,
        offsets: np.ndarray,
        observer: np.ndarray,
        displacements: np.ndarray,
        neighbour_ids: np.ndarray,
        messages: np.ndarray,
        own_claims: np.ndarray,
        neighbour_roles: np.ndarray | None = None,
        heading: np.ndarray | None = None,
        wheels: np.ndarray | None = None,
        extra: dict[str, np.ndarray] | None = None,
    ) -> None:
        self.uid = uid
        self.offsets = offsets
        self.observer = observer
        self.displacements = displacements
        self.neighbour_ids = neighbour_ids
        self.messages = messages
        self.own_claims = own_claims
        self.neighbour_roles = (
            np.zeros(observer.shape[0], np.int8) if neighbour_roles is None else neighbour_roles
        )
        self.heading = heading
        self.wheels = wheels
        self.extra = extra or {}

    @property
    def n(self) -> int:
        return int(self.offsets.shape[0] - 1)

    def _csr(self, name: str, i: int) -> np.ndarray:
        off = self.extra.get(f"{name[:-1]}_offsets")
        if off is None:
            return _EMPTY2
        return self.extra[name][off[i] : off[i + 1]].copy()

    def view(self, i: int) -> LocalView:
        """Row ``i``'s own view (copies, so a brain cannot alter the batch)."""
        a, b = self.offsets[i], self.offsets[i + 1]
        kw = dict(
            own_id=int(self.uid[i]),
            own_claim=int(self.own_claims[i]),
            displacements=self.displacements[a:b].copy(),
            neighbour_ids=self.neighbour_ids[a:b].copy(),
            messages=self.messages[a:b].copy(),
            neighbour_roles=self.neighbour_roles[a:b].copy(),
            heading=float(self.heading[i]) if self.heading is not None else float("nan"),
            wheels=self.wheels[i].copy() if self.wheels is not None else np.empty(0),
            leaders=self._csr("leaders", i),
            borders=self._csr("borders", i),
        )
        motion = self.extra.get("motion")
        if motion is not None:
            kw["motion"] = motion[a:b].copy()
        pose = self.extra.get("pose")
        if pose is not None:
            return LocalisedView(**kw, pose=pose[i].copy())
        return LocalView(**kw)

    def restricted(self, keys: frozenset[str]) -> ViewBatch:
        """The same views with only the optional sensors' arrays named in ``keys``
        (a brain receives only the sensors it declared and the scenario's own)."""
        if all(k in keys for k in self.extra):
            return self
        out = ViewBatch.__new__(ViewBatch)
        for name in self.__slots__:
            setattr(out, name, getattr(self, name))
        out.extra = {k: v for k, v in self.extra.items() if k in keys}
        return out

    def subset(self, rows: np.ndarray) -> ViewBatch:
        """The views of the given rows only (for teams with one brain per role)."""
        rows = np.asarray(rows, dtype=np.intp)
        counts = np.diff(self.offsets)[rows]
        idx = np.concatenate(
            [np.arange(self.offsets[r], self.offsets[r + 1]) for r in rows] or [[]]
        ).astype(np.intp)
        offsets = np.zeros(rows.size + 1, dtype=np.intp)
        np.cumsum(counts, out=offsets[1:])
        extra: dict[str, np.ndarray] = {}
        for name in ("leaders", "borders"):
            off = self.extra.get(f"{name[:-1]}_offsets")
            if off is None:
                continue
            c = np.diff(off)[rows]
            sub = np.concatenate([np.arange(off[r], off[r + 1]) for r in rows] or [[]]).astype(
                np.intp
            )
            o2 = np.zeros(rows.size + 1, dtype=np.intp)
            np.cumsum(c, out=o2[1:])
            extra[f"{name[:-1]}_offsets"] = o2
            extra[name] = self.extra[name][sub]
        if "pose" in self.extra:
            extra["pose"] = self.extra["pose"][rows]
        if "motion" in self.extra:
            extra["motion"] = self.extra["motion"][idx]
        return ViewBatch(
            uid=self.uid[rows],
            offsets=offsets,
            observer=np.repeat(np.arange(rows.size), counts),
            displacements=self.displacements[idx],
            neighbour_ids=self.neighbour_ids[idx],
            messages=self.messages[idx],
            own_claims=self.own_claims[rows],
            neighbour_roles=self.neighbour_roles[idx],
            heading=None if self.heading is None else self.heading[rows],
            wheels=None if self.wheels is None else self.wheels[rows],
            extra=extra,
        )
