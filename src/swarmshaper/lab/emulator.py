"""The lab emulator: robots as UDP endpoints running the two-wheeled model, seen by a
synthetic camera.

Each emulated robot listens for wheel commands on its own loopback port
(:class:`~swarmshaper.lab.link.RobotEndpoint`, the protocol's robot side
with its tag check, watchdog and stop latch), applies what it accepted ``latency``
seconds later, and moves by the engine's ``two-wheeled`` model (6.1) with
its dead zone.  Its marker, along its heading, is drawn into the frames of
:class:`~swarmshaper.lab.render.FrameCamera` with the calibration markers at
the table's corners.  The emulator keeps the true poses, against which the
measured ones are scored.  Time is the emulator's own (one call to
:meth:`EmulatedLab.advance` per control period), so a run is repeatable.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from swarmshaper.engine.dynamics.two_wheeled import TwoWheeled
from swarmshaper.lab.link import RobotEndpoint
from swarmshaper.lab.render import FrameCamera, render_frame

__all__ = ["EmulatedLab"]


class EmulatedLab:
    """Robots, their endpoints and the camera (see the module docstring).

    Parameters
    ----------
    poses
        ``(n, 3)`` true start poses ``[x, y, heading]``.
    marker_ids
        ``(n,)`` each robot's marker id; robot ``i`` listens on
        ``port_base + i``.
    reference
        Calibration marker id -> world position.
    camera
        The synthetic camera.
    marker_size
        Marker side (m).
    dictionary
        The ArUco dictionary.
    wheel_base, max_wheel_speed, dead_zone
        The robots' two-wheeled model.
    latency
        Seconds between a robot accepting a command and its motors running it.
    watchdog
        The robots' watchdog (s).
    rng
        Camera noise.
    drop
        ``() -> bool``: whether a robot loses the datagram it is reading
        (the link's loss, on the robots' side; None: no loss).
    key
        The key the robots share with the controller: they check every
        datagram's tag (:mod:`swarmshaper.lab.protocol`).
    saved_seq
        The sequence number the robots start from, as if saved when they
        were given the key (0: new robots).
    """

    def __init__(
        self,
        poses: np.ndarray,
        marker_ids: list[int],
        reference: dict[int, tuple[float, float]],
        camera: FrameCamera,
        marker_size: float,
        dictionary,
        *,
        wheel_base: float,
        max_wheel_speed: float | None,
        dead_zone: float,
        latency: float,
        watchdog: float,
        port_base: int,
        rng: np.random.Generator,
        drop=None,
        key: bytes,
        saved_seq: int = 0,
    ) -> None:
        self.t = 0.0
        self.dyn = TwoWheeled(
            TwoWheeled.Options(
                wheel_base=wheel_base, max_wheel_speed=max_wheel_speed, dead_zone=dead_zone
            )
        )
        p = np.asarray(poses, dtype=float).reshape(-1, 3)
        self.state = self.dyn.initial_state(p[:, :2], p[:, 2])
        self.marker_ids = list(marker_ids)
        self.reference = reference
        self.camera = camera
        self.marker_size = float(marker_size)
        self.dictionary = dictionary
        self.latency = float(latency)
        self.rng = rng
        self._clock = lambda: self.t
        speed = 1e9 if max_wheel_speed is None else float(max_wheel_speed)
        self.endpoints: list[RobotEndpoint] = []
        try:
            for i in range(p.shape[0]):
                self.endpoints.append(
                    RobotEndpoint(
                        i,
                        port_base=port_base,
                        watchdog=watchdog,
                        max_speed=speed,
                        clock=self._clock,
                        drop=drop,
                        key=key,
                        saved_seq=saved_seq,
                    )
                )
        except Exception:
            self.close()
            raise
        self._queues = [deque() for _ in range(p.shape[0])]

    @property
    def poses(self) -> np.ndarray:
        """``(n, 3)`` true poses."""
        return self.state[:, :3].copy()

    def markers(self, state: np.ndarray | None = None) -> list[tuple[int, float, float, float]]:
        """``(id, x, y, heading)`` of the references and of the robots (now, or in ``state``)."""
        state = self.state if state is None else state
        markers = [(i, x, y, 0.0) for i, (x, y) in self.reference.items()]
        markers += [
            (m, float(s[0]), float(s[1]), float(s[2]))
            for m, s in zip(self.marker_ids, state, strict=True)
        ]
        return markers

    def frame(self) -> np.ndarray:
        """The camera's view now."""
        return render_frame(
            self.camera, self.markers(), self.marker_size, self.dictionary, self.rng
        )

    def receive(self) -> None:
        """Every robot reads its socket (acks what it accepts) and queues its wheels."""
        for ep, q in zip(self.endpoints, self._queues, strict=True):
            q.append((self.t, ep.poll()))

    def advance(self, dt: float) -> None:
        """Move every robot one period with the wheels it accepted ``latency`` ago."""
        wheels = np.zeros((len(self.endpoints), 2))
        for i, q in enumerate(self._queues):
            while len(q) > 1 and q[1][0] <= self.t - self.latency + 1e-12:
                q.popleft()
            if q and q[0][0] <= self.t - self.latency + 1e-12:
                wheels[i] = q[0][1]
        self.state = self.dyn.step(self.state, wheels, dt, self.rng)
        self.t += dt

    def close(self) -> None:
        for ep in self.endpoints:
            ep.close()
