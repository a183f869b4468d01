"""Recording of a run: trajectories, mapping decisions over time, protocol events.

Saved as one compressed ``.npz`` (arrays plus a JSON metadata string) and
reloaded with :meth:`Recording.load`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["Recording", "Recorder", "EVENT_KINDS"]

#: protocol event kinds, stored as small integers
EVENT_KINDS = ("init", "remap", "kept", "no-reference", "none", "memory-exhausted-stay")


@dataclass
class Recording:
    """Everything recorded in one run.

    Attributes
    ----------
    dt
        Step (s).
    times
        ``(K,)`` times of the trajectory samples.
    positions
        ``(K, n, 2)`` true positions at those times.
    points
        ``(K, n)`` map-point decision of each robot at those times.
    step_times
        ``(S,)`` time of every step.
    degree
        ``(S,)`` number of distinct map points held (the degree of d(X)).
    formation_error, mean_control, max_control
        ``(S,)`` per-step formation error (m), mean and max ``|u_i|``.
    connected
        ``(S,)`` whether the sensing graph (link type a) was connected.
    edge_norm_sum
        ``(S,)`` the norm sum of the robots' control-edge errors, where the
        protocol reports it (Chapter 4, Figure 4.6), else NaN.
    events
        ``(N, 5)`` int rows ``(step, robot, kind, old_point, new_point)``;
        ``kind`` indexes :data:`EVENT_KINDS`.
    formation
        ``(m, 2)`` objective map.
    meta
        Scenario name, protocol, seed and other JSON-able facts.
    """

    dt: float
    times: np.ndarray
    positions: np.ndarray
    points: np.ndarray
    step_times: np.ndarray
    degree: np.ndarray
    formation_error: np.ndarray
    mean_control: np.ndarray
    max_control: np.ndarray
    connected: np.ndarray
    events: np.ndarray
    formation: np.ndarray
    edge_norm_sum: np.ndarray = field(default_factory=lambda: np.empty(0))
    meta: dict[str, Any] = field(default_factory=dict)

    _ARRAYS = (
        "times",
        "positions",
        "points",
        "step_times",
        "degree",
        "formation_error",
        "mean_control",
        "max_control",
        "connected",
        "edge_norm_sum",
        "events",
        "formation",
    )

    def save(self, path: str | Path) -> Path:
        """Write the recording to ``path`` (``.npz``)."""
        path = Path(path)
        arrays = {k: getattr(self, k) for k in self._ARRAYS}
        meta = dict(self.meta, dt=self.dt)
        np.savez_compressed(path, meta=np.array(json.dumps(meta)), **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> Recording:
        """Read a recording written by :meth:`save`."""
        with np.load(Path(path), allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            arrays = {k: z[k] for k in cls._ARRAYS}
        dt = float(meta.pop("dt"))
        return cls(dt=dt, meta=meta, **arrays)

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
        self._pos: list[np.ndarray] = []
        self._pts: list[np.ndarray] = []
        self._series: dict[str, list[float]] = {
            "step_times": [],
            "degree": [],
            "formation_error": [],
            "mean_control": [],
            "max_control": [],
            "connected": [],
            "edge_norm_sum": [],
        }
        self._events: list[tuple[int, int, int, int, int]] = []

    def sample(self, step: int, t: float, positions: np.ndarray, points: np.ndarray) -> None:
        if step % self.record_every == 0:
            self.force_sample(t, positions, points)

    def force_sample(self, t: float, positions: np.ndarray, points: np.ndarray) -> None:
        if self._times and self._times[-1] == t:
            return
        self._times.append(t)
        self._pos.append(positions.copy())
        self._pts.append(points.copy())

    def series(self, **values: float) -> None:
        for k, v in values.items():
            self._series[k].append(v)

    def event(self, step: int, robot: int, kind: str, old: int, new: int) -> None:
        self._events.append((step, robot, EVENT_KINDS.index(kind), old, new))

    def finish(self, dt: float, formation: np.ndarray, meta: dict[str, Any]) -> Recording:
        s = self._series
        ev = np.array(self._events, dtype=np.int64).reshape(-1, 5)
        return Recording(
            dt=dt,
            times=np.array(self._times),
            positions=np.array(self._pos),
            points=np.array(self._pts, dtype=np.int32),
            step_times=np.array(s["step_times"]),
            degree=np.array(s["degree"], dtype=np.int32),
            formation_error=np.array(s["formation_error"]),
            mean_control=np.array(s["mean_control"]),
            max_control=np.array(s["max_control"]),
            connected=np.array(s["connected"], dtype=bool),
            edge_norm_sum=np.array(s["edge_norm_sum"]),
            events=ev,
            formation=np.asarray(formation, dtype=float),
            meta=meta,
        )
