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
more.  The optional sensors' arrays ride along in ``ViewBatch.extra``, each
with its declared :class:`Layout` (one row per sensing link, one row per
robot, or a run of rows per robot), so that the batch can be cut into teams
without knowing the sensors.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "OFFSETS",
    "PER_LINK",
    "PER_ROBOT",
    "Layout",
    "LocalView",
    "LocalisedView",
    "ViewBatch",
    "registered_layouts",
]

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


@dataclass(frozen=True, slots=True)
class Layout:
    """How an optional sensor's array is laid out on the stacked views.

    Attributes
    ----------
    kind
        ``"link"``: ``(E, ...)``, one row per sensing link, aligned with
        ``ViewBatch.displacements``; ``"robot"``: ``(n, ...)``, one row per
        robot; ``"offsets"``: ``(n + 1,)`` CSR offsets of ragged arrays;
        ``"ragged"``: robot i's rows are ``a[o[i]:o[i + 1]]``, ``o`` being the
        array named by :attr:`offsets`.
    offsets
        For ``"ragged"`` only: the name of its offsets array.
    """

    kind: str
    offsets: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in ("link", "robot", "offsets", "ragged"):
            raise ValueError(f"unknown layout kind '{self.kind}'")
        if (self.kind == "ragged") != (self.offsets is not None):
            raise ValueError("a ragged layout, and only it, names its offsets array")

    @classmethod
    def ragged(cls, offsets: str) -> Layout:
        """Robot i's rows are ``o[i]:o[i + 1]``, ``o`` the array named ``offsets``."""
        return cls("ragged", offsets)


#: one row per sensing link, aligned with the neighbours' displacements
PER_LINK = Layout("link")
#: one row per robot
PER_ROBOT = Layout("robot")
#: ``(n + 1,)`` CSR offsets of one or more ragged arrays
OFFSETS = Layout("offsets")


def registered_layouts() -> dict[str, Layout]:
    """The layout of every array the registered sensors provide, by name."""
    from swarmshaper.engine.sensors import SENSORS

    return {k: v for name in SENSORS for k, v in SENSORS.get(name).provides.items()}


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
        ``border_offsets``/``borders``, ``pose``, ``motion`` ``(E, 2)``, and
        any other sensor's.
    layout
        The :class:`Layout` of each array of ``extra``, by name (default: the
        registered sensors' declarations,
        :attr:`~swarmshaper.engine.sensors.Sensor.provides`); an array
        without one is refused.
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
        "layout",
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
        layout: Mapping[str, Layout] | None = None,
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
        self.layout = registered_layouts() if layout is None else layout
        self._check_extra()

    def _check_extra(self) -> None:
        """Every optional array has a layout, and the rows that layout needs."""
        n = self.uid.shape[0]
        rows = {"link": self.observer.shape[0], "robot": n, "offsets": n + 1}
        for name, a in self.extra.items():
            lay = self.layout.get(name)
            if lay is None:
                raise ValueError(
                    f"the views' array '{name}' has no layout: declare it in its "
                    "sensor's provides (or pass layout=)"
                )
            if lay.kind == "ragged":
                off = self.extra.get(lay.offsets)
                if off is None or self.layout.get(lay.offsets) != OFFSETS:
                    raise ValueError(f"the views' array '{name}' lacks its offsets '{lay.offsets}'")
                want = int(off[-1])
            else:
                want = rows[lay.kind]
            if a.shape[0] != want:
                raise ValueError(
                    f"the views' array '{name}' has {a.shape[0]} rows; "
                    f"its layout '{lay.kind}' needs {want}"
                )

    @property
    def n(self) -> int:
        return int(self.offsets.shape[0] - 1)

    def _csr(self, name: str, i: int) -> np.ndarray:
        if name not in self.extra:
            return _EMPTY2
        off = self.extra[self.layout[name].offsets]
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
        """The views of the given rows only (for teams with one brain per role).

        Every optional sensor's array is kept, cut by its :attr:`layout`:
        per-link arrays by the rows' links, per-robot arrays by rows, ragged
        arrays by each row's run of rows (their offsets recomputed).
        """
        rows = np.asarray(rows, dtype=np.intp)
        idx, offsets = _runs(self.offsets, rows)
        runs: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        extra: dict[str, np.ndarray] = {}
        for name, a in self.extra.items():
            lay = self.layout[name]
            if lay.kind == "link":
                extra[name] = a[idx]
            elif lay.kind == "robot":
                extra[name] = a[rows]
            else:
                off = name if lay.kind == "offsets" else lay.offsets
                if off not in runs:
                    runs[off] = _runs(self.extra[off], rows)
                extra[name] = runs[off][1] if lay.kind == "offsets" else a[runs[off][0]]
        return ViewBatch(
            uid=self.uid[rows],
            offsets=offsets,
            observer=np.repeat(np.arange(rows.size), np.diff(offsets)),
            displacements=self.displacements[idx],
            neighbour_ids=self.neighbour_ids[idx],
            messages=self.messages[idx],
            own_claims=self.own_claims[rows],
            neighbour_roles=self.neighbour_roles[idx],
            heading=None if self.heading is None else self.heading[rows],
            wheels=None if self.wheels is None else self.wheels[rows],
            extra=extra,
            layout=self.layout,
        )


def _runs(offsets: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The indices of the given rows' runs in a CSR array, and the runs' new offsets."""
    counts = np.diff(offsets)[rows]
    new = np.zeros(rows.size + 1, dtype=np.intp)
    np.cumsum(counts, out=new[1:])
    # each row's run, start to end, in row order: one arange shifted per run
    idx = (np.arange(new[-1], dtype=np.intp) + np.repeat(offsets[rows] - new[:-1], counts)).astype(
        np.intp
    )
    return idx, new
