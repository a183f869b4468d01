"""``lab emulate``: an emulated lab in real time, to rehearse the live loop.

The emulator's robots (:class:`~swarmshaper.lab.emulator.EmulatedLab`: the
protocol's robot side on UDP, the ``two-wheeled`` model with its dead zone
and motor latency) advance on the wall clock, and its synthetic camera is
served as an MJPEG stream over HTTP (``multipart/x-mixed-replace`` of JPEG
frames) at ``/stream.mjpg``, one frame at ``/frame.jpg``.  ``lab run``
without ``--emulate``, with ``[camera] source`` the stream's URL, then runs
the real code path end to end: real sockets, real time, a real stream
decode (FFmpeg, through ``cv2.VideoCapture``).

Three threads: the robots (every ``1 / physics_hz`` s they read their
sockets, ack, and move), the camera (a frame of the robots' true poses
every ``1 / fps`` s, JPEG-encoded) and the HTTP server (a thread per
client).  ``[emulator] loss`` drops that share of the datagrams the robots
read.  Everything binds to loopback by default.  The robots check every
datagram's tag under the key they share with ``lab run``
(:func:`~swarmshaper.lab.run.emulator_key`), as real robots do.
"""

from __future__ import annotations

import dataclasses
import http.server
import socketserver
import threading
import time
from typing import Any

import numpy as np

from swarmshaper.errors import InputError
from swarmshaper.lab.config import LabConfig
from swarmshaper.lab.link import session_first_seq
from swarmshaper.lab.run import emulated_lab, lab_setup

__all__ = ["Rehearsal", "STREAM_PATH"]

STREAM_PATH = "/stream.mjpg"
_BOUNDARY = "swarmshaperframe"


class _Server(socketserver.ThreadingMixIn, http.server.HTTPServer):
    daemon_threads = True
    allow_reuse_address = True


class Rehearsal:
    """The real-time emulated lab (module docstring).

    Parameters
    ----------
    cfg
        The lab: ``[controller]`` (the robots and their start poses),
        ``[link]`` (their UDP ports), ``[emulator]`` (camera, latency, loss,
        dead zone), ``[camera] fps`` (the stream's frame rate).
    host, port
        Where the stream is served.
    physics_hz
        How often the robots read their sockets and move.
    jpeg_quality
        The stream's JPEG quality (0-100).
    key
        The key the robots share with the controller; None: a fresh one
        (:attr:`key`).
    """

    def __init__(
        self,
        cfg: LabConfig,
        host: str = "127.0.0.1",
        port: int = 8090,
        physics_hz: float = 200.0,
        jpeg_quality: int = 90,
        key: bytes | None = None,
    ) -> None:
        from swarmshaper.lab.keyfile import new_key

        setup = lab_setup(cfg)
        self.key = new_key() if key is None else bytes(key)
        self._loss_rng = np.random.default_rng(
            int((cfg.extra.get("emulator") or {}).get("seed", 0)) + 1
        )
        # the robots are given the key now: like real robots provisioned now, they
        # start from the wall clock's sequence number, so that no datagram of a run
        # before this moment (recorded under the same key) is fresh to them
        self.lab, self.emu = emulated_lab(
            cfg, setup, self.key, drop=self._drop, saved_seq=session_first_seq()
        )
        self.fps = float(cfg.fps)
        self.physics_dt = 1.0 / float(physics_hz)
        self.quality = int(jpeg_quality)
        self.host, self.port = host, int(port)
        self._lock = threading.Lock()  # the robots' state
        self._cond = threading.Condition()  # the newest JPEG
        self._jpeg: bytes | None = None
        self.frames = 0
        self.clients = 0
        self._running = False
        self._threads: list[threading.Thread] = []
        self._t0 = time.monotonic()
        try:
            self.server = _Server((host, self.port), self._handler())
        except OSError as e:
            self.lab.close()
            raise InputError(
                "--port", f"cannot bind {host}:{self.port} ({e.strerror or e})"
            ) from None

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}{STREAM_PATH}"

    def _drop(self) -> bool:
        return bool(self.emu.loss) and self._loss_rng.random() < self.emu.loss

    def _now(self) -> float:
        return time.monotonic() - self._t0

    # -- the threads ---------------------------------------------------------------
    def _robots(self) -> None:
        lab = self.lab
        nxt = time.monotonic()
        while self._running:
            with self._lock:
                now = self._now()
                if now > lab.t:
                    lab.advance(now - lab.t)  # with the wheels accepted `latency` ago
                lab.t = now
                lab.receive()
            nxt += self.physics_dt
            time.sleep(max(0.0, nxt - time.monotonic()))

    def _camera(self) -> None:
        import cv2

        from swarmshaper.lab.render import render_frame

        lab = self.lab
        # the camera's noise by OpenCV's generator: numpy's takes 20 ms a frame at
        # 1280 x 960, which would hold the stream below 20 fps on a small machine
        camera = dataclasses.replace(lab.camera, noise=0.0)
        cv2.setRNGSeed(int(self.emu.seed))
        noise = np.empty((camera.height, camera.width), np.float32)
        period = 1.0 / self.fps
        nxt = time.monotonic()
        while self._running:
            with self._lock:
                state = lab.state.copy()
            img = render_frame(camera, lab.markers(state), lab.marker_size, lab.dictionary, None)
            if self.emu.noise > 0:
                cv2.randn(noise, 0.0, float(self.emu.noise))
                img = np.clip(np.rint(img + noise), 0, 255).astype(np.uint8)
            ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, self.quality])
            if ok:
                with self._cond:
                    self._jpeg = buf.tobytes()
                    self.frames += 1
                    self._cond.notify_all()
            nxt += period
            left = nxt - time.monotonic()
            if left > 0:
                time.sleep(left)
            else:
                nxt = time.monotonic()

    def _next_jpeg(self, after: int, timeout: float = 2.0) -> tuple[int, bytes | None]:
        with self._cond:
            self._cond.wait_for(lambda: self.frames > after or not self._running, timeout)
            return self.frames, self._jpeg

    def _handler(self):
        rehearsal = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self) -> None:  # noqa: N802 (http.server's name)
                path = self.path.split("?", 1)[0]
                if path == "/frame.jpg":
                    _, jpeg = rehearsal._next_jpeg(0)
                    if jpeg is None:
                        self.send_error(503, "no frame yet")
                        return
                    self.send_response(200)
                    self.send_header("Content-Type", "image/jpeg")
                    self.send_header("Content-Length", str(len(jpeg)))
                    self.end_headers()
                    self.wfile.write(jpeg)
                    return
                if path != STREAM_PATH:
                    self.send_error(404, f"the stream is at {STREAM_PATH}")
                    return
                self.send_response(200)
                self.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={_BOUNDARY}")
                self.send_header("Cache-Control", "no-cache")
                self.end_headers()
                rehearsal.clients += 1
                seen = 0
                try:
                    while rehearsal._running:
                        seen, jpeg = rehearsal._next_jpeg(seen)
                        if jpeg is None:
                            continue
                        head = (
                            f"--{_BOUNDARY}\r\nContent-Type: image/jpeg\r\n"
                            f"Content-Length: {len(jpeg)}\r\n\r\n"
                        ).encode()
                        self.wfile.write(head + jpeg + b"\r\n")
                except (BrokenPipeError, ConnectionResetError):
                    pass

            def log_message(self, format: str, *args: Any) -> None:  # noqa: A002
                pass

        return Handler

    # -- running -------------------------------------------------------------------
    def start(self) -> None:
        """Start the robots, the camera and the server (the first frame is ready on return)."""
        self._running = True
        self._t0 = time.monotonic()
        self.lab.t = 0.0
        for name, target in (
            ("lab-robots", self._robots),
            ("lab-camera", self._camera),
            ("lab-http", self.server.serve_forever),
        ):
            t = threading.Thread(target=target, name=name, daemon=True)
            t.start()
            self._threads.append(t)
        self._next_jpeg(0, timeout=10.0)

    def stop(self) -> None:
        """Stop every thread and close the sockets."""
        self._running = False
        with self._cond:
            self._cond.notify_all()
        self.server.shutdown()
        for t in self._threads:
            t.join(timeout=5.0)
        self.server.server_close()
        self.lab.close()

    def summary(self) -> dict:
        """The run so far: time, frames served, what each robot accepted, the true poses."""
        with self._lock:
            poses = self.lab.poses
            counts = [dict(ep.receiver.counts) for ep in self.lab.endpoints]
            stopped = [bool(ep.receiver.stopped) for ep in self.lab.endpoints]
        return {
            "time_s": round(self._now(), 3),
            "frames": self.frames,
            "clients": self.clients,
            "robots": counts,
            "stopped": stopped,
            "final_true_poses": np.round(poses, 6).tolist(),
        }
