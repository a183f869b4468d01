"""Recording of a run: a ragged, uid-tagged team over time, series, events.

Schema 2 (this module).  Trajectory samples are stored ragged: sample k holds
the robots alive at that time, ``sample_uid[sample_offsets[k]:sample_offsets[k+1]]``,
with their positions, claims and, where the dynamics has them, headings and
wheel speeds.  Per-step series (one value per step, from the measures) and
protocol and team events (``init``, ``remap``, ``join``, ``leave``, ...) are
stored as arrays; the role and radius of every uid ever alive once.  Saved as
one compressed ``.npz`` with a JSON metadata string carrying the schema
version.  Schema 1 files (the fixed-team recordings of swarmshaper 0.1) are
read and converted; a newer schema is refused with a clear error.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from swarmshaper.errors import InputError

__all__ = ["Recording", "Recorder", "EVENT_KINDS", "SCHEMA_VERSION"]

#: the schema this module writes
SCHEMA_VERSION = 2

#: event kinds, stored as small integers (schema 1 used the first six)
EVENT_KINDS = (
    "init",
    "remap",
    "kept",
    "no-reference",
    "none",
    "memory-exhausted-stay",
    "join",
    "leave",
)

_V1_SERIES = (
    "step_times",
    "degree",
    "formation_error",
    "mean_control",
    "max_control",
    "connected",
    "edge_norm_sum",
)


@dataclass
class Recording:
    """Everything recorded in one run.

    Attributes
    ----------
    dt
        Step (s).
    times
        ``(K,)`` times of the trajectory samples.
    sample_offsets
        ``(K + 1,)``: sample k is rows ``sample_offsets[k]:sample_offsets[k+1]``
        of the ``sample_*`` arrays.
    sample_uid, sample_pos, sample_claim
        ``(S,)``, ``(S, 2)``, ``(S,)``: uid, true position and claim (-1 none)
        of each alive robot at each sample.
    sample_heading, sample_wheels
        ``(S,)`` and ``(S, 2)``, or empty when the dynamics has no heading.
    uid_role, uid_radius
        ``(U,)`` role code and body radius of every uid ever alive (uids are
        ``0..U-1``).
    series
        Per-step series by name, each ``(steps,)``; ``step_times`` is the
        time of every step.  Also readable as attributes
        (``rec.formation_error``).
    events
        ``(N, 5)`` int rows ``(step, uid, kind, old, new)``; ``kind`` indexes
        :data:`EVENT_KINDS`; for ``join``/``leave`` old and new are -1.
    formation
        ``(m, 2)`` objective map, or ``(0, 2)``.
    meta
        Scenario name, protocol, seed and other JSON-able facts.
    """

    dt: float
    times: np.ndarray
    sample_offsets: np.ndarray
    sample_uid: np.ndarray
    sample_pos: np.ndarray
    sample_claim: np.ndarray
    sample_heading: np.ndarray
    sample_wheels: np.ndarray
    uid_role: np.ndarray
    uid_radius: np.ndarray
    series: dict[str, np.ndarray]
    events: np.ndarray
    formation: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)

    _ARRAYS = (
        "times",
        "sample_offsets",
        "sample_uid",
        "sample_pos",
        "sample_claim",
        "sample_heading",
        "sample_wheels",
        "uid_role",
        "uid_radius",
        "events",
        "formation",
    )

    def __getattr__(self, name: str) -> np.ndarray:
        series = self.__dict__.get("series", {})
        if name in series:
            return series[name]
        raise AttributeError(name)

    # -- shapes ---------------------------------------------------------------
    @property
    def n_uids(self) -> int:
        """Number of robots ever alive."""
        return int(self.uid_role.shape[0])

    @property
    def n_samples(self) -> int:
        return int(self.times.shape[0])

    @property
    def fixed_team(self) -> bool:
        """True when every sample holds every uid."""
        counts = np.diff(self.sample_offsets)
        return bool((counts == self.n_uids).all())

    def _dense(self, values: np.ndarray, fill: Any) -> np.ndarray:
        k = self.n_samples
        out = np.full((k, self.n_uids, *values.shape[1:]), fill, dtype=values.dtype)
        sample = np.repeat(np.arange(k), np.diff(self.sample_offsets))
        out[sample, self.sample_uid] = values
        return out

    @property
    def positions(self) -> np.ndarray:
        """``(K, U, 2)`` positions by uid; NaN where a robot was not alive."""
        return self._dense(self.sample_pos, np.nan)

    @property
    def points(self) -> np.ndarray:
        """``(K, U)`` claims by uid; -1 where none or not alive."""
        return self._dense(self.sample_claim.astype(np.int32), -1)

    @property
    def headings(self) -> np.ndarray | None:
        """``(K, U)`` headings by uid (NaN where not alive), or None."""
        if self.sample_heading.size == 0 and self.sample_pos.size:
            return None
        return self._dense(self.sample_heading, np.nan)

    @property
    def wheel_speeds(self) -> np.ndarray | None:
        """``(K, U, 2)`` wheel speeds by uid, or None."""
        if self.sample_wheels.size == 0 and self.sample_pos.size:
            return None
        return self._dense(self.sample_wheels, np.nan)

    # -- files ----------------------------------------------------------------
    def save(self, path: str | Path | Any) -> Path | Any:
        """Write the recording to ``path`` (``.npz``), or to a binary file object."""
        path = path if hasattr(path, "write") else Path(path)
        arrays = {k: getattr(self, k) for k in self._ARRAYS}
        arrays.update({f"series_{k}": v for k, v in self.series.items()})
        meta = dict(self.meta, dt=self.dt, schema=SCHEMA_VERSION)
        np.savez_compressed(path, meta=np.array(json.dumps(meta)), **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> Recording:
        """Read a recording written by :meth:`save` (schema 1 or 2).

        Raises
        ------
        InputError
            Not a recording, or a schema newer than this version reads.
        """
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
            meta = json.loads(str(data.pop("meta")))
        except (OSError, ValueError, KeyError, EOFError) as e:
            raise InputError("recording", f"not a swarmshaper recording ({e})", str(path)) from None
        version = meta.pop("schema", 1)
        if not isinstance(version, int) or version > SCHEMA_VERSION:
            raise InputError(
                "recording",
                f"schema version {version!r} is newer than this swarmshaper reads "
                f"({SCHEMA_VERSION}); upgrade swarmshaper",
                str(path),
            )
        dt = float(meta.pop("dt"))
        try:
            if version == 1:
                return cls._from_v1(dt, meta, data)
            series = {k[len("series_") :]: v for k, v in data.items() if k.startswith("series_")}
            return cls(dt=dt, meta=meta, series=series, **{k: data[k] for k in cls._ARRAYS})
        except KeyError as e:
            raise InputError("recording", f"missing array {e}", str(path)) from None

    @classmethod
    def _from_v1(cls, dt: float, meta: dict[str, Any], z: dict[str, np.ndarray]) -> Recording:
        pos = z["positions"]
        k, n = pos.shape[:2]
        return cls(
            dt=dt,
            times=z["times"],
            sample_offsets=np.arange(k + 1) * n,
            sample_uid=np.tile(np.arange(n), k),
            sample_pos=pos.reshape(-1, 2),
            sample_claim=z["points"].reshape(-1).astype(np.int64),
            sample_heading=np.empty(0),
            sample_wheels=np.empty((0, 2)),
            uid_role=np.zeros(n, np.int8),
            uid_radius=np.zeros(n),
            series={s: z[s] for s in _V1_SERIES if s in z},
            events=z["events"],
            formation=z["formation"],
            meta=dict(meta, converted_from_schema=1),
        )

    def event_counts(self) -> dict[str, int]:
        """How many events of each kind."""
        kinds = self.events[:, 2] if self.events.size else np.empty(0, dtype=int)
        return {k: int((kinds == i).sum()) for i, k in enumerate(EVENT_KINDS)}


class Recorder:
    """Accumulates a :class:`Recording` during a run.

    Parameters
    ----------
    record_every
        Trajectory sample interval in steps (per-step series are always kept).
    """

    def __init__(self, record_every: int = 1) -> None:
        self.record_every = max(1, int(record_every))
        self._times: list[float] = []
        self._uid: list[np.ndarray] = []
        self._pos: list[np.ndarray] = []
        self._claim: list[np.ndarray] = []
        self._heading: list[np.ndarray] = []
        self._wheels: list[np.ndarray] = []
        self._series: dict[str, list[float]] = {}
        self._events: list[tuple[int, int, int, int, int]] = []

    def sample(self, step: int, t: float, uid, positions, claims, heading=None, wheels=None):
        if step % self.record_every == 0:
            self.force_sample(t, uid, positions, claims, heading, wheels)

    def force_sample(self, t, uid, positions, claims, heading=None, wheels=None) -> None:
        if self._times and self._times[-1] == t:
            return
        self._times.append(t)
        self._uid.append(uid.copy())
        self._pos.append(positions.copy())
        self._claim.append(claims.copy())
        if heading is not None:
            self._heading.append(heading.copy())
        if wheels is not None:
            self._wheels.append(wheels.copy())

    def series(self, values: dict[str, float]) -> None:
        for k, v in values.items():
            self._series.setdefault(k, []).append(v)

    def event(self, step: int, uid: int, kind: str, old: int, new: int) -> None:
        self._events.append((step, uid, EVENT_KINDS.index(kind), old, new))

    def finish(
        self,
        dt: float,
        formation: np.ndarray,
        meta: dict[str, Any],
        uid_role: list[int],
        uid_radius: list[float],
    ) -> Recording:
        counts = [u.size for u in self._uid]
        offsets = np.zeros(len(counts) + 1, dtype=np.int64)
        np.cumsum(counts, out=offsets[1:])

        def cat(parts, shape, dtype=float):
            return np.concatenate(parts).astype(dtype) if parts else np.empty(shape, dtype)

        series = {}
        for k, v in self._series.items():
            arr = np.asarray(v)
            if arr.dtype == np.bool_:
                arr = arr.astype(bool)
            series[k] = arr
        return Recording(
            dt=dt,
            times=np.asarray(self._times, dtype=float),
            sample_offsets=offsets,
            sample_uid=cat(self._uid, (0,), np.int64),
            sample_pos=cat(self._pos, (0, 2)).reshape(-1, 2),
            sample_claim=cat(self._claim, (0,), np.int64),
            sample_heading=cat(self._heading, (0,)),
            sample_wheels=cat(self._wheels, (0, 2)).reshape(-1, 2),
            uid_role=np.asarray(uid_role, dtype=np.int8),
            uid_radius=np.asarray(uid_radius, dtype=float),
            series=series,
            events=np.array(self._events, dtype=np.int64).reshape(-1, 5),
            formation=np.asarray(formation, dtype=float).reshape(-1, 2),
            meta=meta,
        )
