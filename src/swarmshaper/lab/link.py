"""The computer side of the wheel-command link, and emulated robots, over UDP.

:class:`CommandLink` sends each robot its wheel speeds
(:mod:`swarmshaper.lab.protocol`), tagged under the key it shares with the
robots and bound to this run's random nonce, clipped to the configured limit
and rate limited per robot, and reads the robots' acks to report loss and
round-trip latency.  A run starts with :meth:`CommandLink.start_session`
(``resume`` until acked), which is how the robots learn the run's nonce.
Robot ``i`` listens on ``port_base + i`` at ``address`` (loopback by
default).  :class:`RobotEndpoint` is one emulated robot's socket running
:class:`~swarmshaper.lab.protocol.RobotReceiver`: every received packet is
validated; malformed, forged and replayed ones are counted and ignored,
never raised.
"""

from __future__ import annotations

import secrets
import socket
import time as _time
from collections.abc import Callable

import numpy as np

from swarmshaper.errors import InputError
from swarmshaper.lab.protocol import (
    KEY_MIN_BYTES,
    MESSAGE_SIZE,
    NONCE_SIZE,
    Message,
    RobotReceiver,
    check,
    encode,
)

__all__ = ["CommandLink", "LinkStats", "RobotEndpoint", "session_first_seq"]


class LinkStats:
    """Counts and latencies of a :class:`CommandLink`."""

    def __init__(self) -> None:
        self.sent = 0
        self.rate_limited = 0
        self.clipped = 0
        self.acked = 0
        self.malformed = 0
        self.bad_tag = 0
        self.other_session = 0
        self.rtt: list[float] = []

    @property
    def loss(self) -> float:
        """Share of sent messages never acked (0 when nothing was sent)."""
        return 0.0 if self.sent == 0 else 1.0 - self.acked / self.sent

    def summary(self) -> dict:
        rtt = np.array(self.rtt) if self.rtt else np.array([np.nan])
        return {
            "sent": self.sent,
            "acked": self.acked,
            "loss": round(self.loss, 6),
            "rate_limited": self.rate_limited,
            "clipped": self.clipped,
            "malformed": self.malformed,
            "bad_tag": self.bad_tag,
            "other_session": self.other_session,
            "latency_median_ms": None if not self.rtt else round(1e3 * float(np.median(rtt)), 3),
            "latency_max_ms": None if not self.rtt else round(1e3 * float(rtt.max()), 3),
        }


def session_first_seq(now: float | None = None) -> int:
    """A live session's first sequence number: the wall clock in milliseconds,
    modulo 2**32.

    A robot accepts only numbers above the last it accepted, and keeps that
    across runs (and, saved with each accepted ``resume``, across restarts).
    A session that sends fewer than 1000 messages a second to a robot ends
    below the next session's start, so a new ``lab run`` is accepted by
    robots that saw the last one, and an earlier run's session start,
    replayed, is stale.  The count wraps every 49.7 days; the first run after
    a wrap needs the robots' saved numbers reset.
    """
    t = _time.time() if now is None else float(now)
    return max(1, int(t * 1000.0) % (2**32))


def _bind(address: str, port: int, field: str) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind((address, port))
    except OSError as e:
        s.close()
        raise InputError(field, f"cannot bind {address}:{port} ({e.strerror or e})") from None
    s.setblocking(False)
    return s


class CommandLink:
    """Wheel commands to robots over UDP (the module docstring).

    Parameters
    ----------
    address
        The robots' address (default loopback).
    port_base
        Robot ``i`` listens on ``port_base + i``.
    rate_hz
        Largest command rate per robot; faster sends are dropped (counted).
    max_speed
        Wheel speeds are clipped to this (m/s).
    clock
        The time source (s), ``time.monotonic`` by default.
    send_filter
        For tests: called with each datagram and its destination; it returns
        the list of (datagram, destination) actually sent (loss, duplication
        and reordering on loopback).
    addresses
        Robot -> ``(host, port)`` for robots not at ``address:port_base + id``.
    first_seq
        Every robot's first sequence number (:func:`session_first_seq` for a
        live run, so that robots that remember the last run's numbers accept
        the new run's without a restart).
    key
        The key shared with the robots (at least 16 bytes).
    nonce
        This run's nonce (:data:`~swarmshaper.lab.protocol.NONCE_SIZE`
        bytes); None: drawn from :mod:`secrets`.
    """

    def __init__(
        self,
        address: str = "127.0.0.1",
        port_base: int = 47000,
        rate_hz: float = 50.0,
        max_speed: float = 1.0,
        clock: Callable[[], float] = _time.monotonic,
        send_filter: Callable[[bytes, tuple], list] | None = None,
        addresses: dict[int, tuple[str, int]] | None = None,
        first_seq: int = 1,
        *,
        key: bytes,
        nonce: bytes | None = None,
    ) -> None:
        if not 1 <= int(first_seq) < 2**32:
            raise ValueError("first_seq must be in 1 .. 2**32 - 1")
        if len(key) < KEY_MIN_BYTES:
            raise ValueError(f"the key must be at least {KEY_MIN_BYTES} bytes")
        self.key = bytes(key)
        self.nonce = secrets.token_bytes(NONCE_SIZE) if nonce is None else bytes(nonce)
        if len(self.nonce) != NONCE_SIZE:
            raise ValueError(f"the nonce must be {NONCE_SIZE} bytes")
        self.first_seq = int(first_seq)
        self.address = address
        self.port_base = int(port_base)
        self.addresses = dict(addresses or {})
        self.min_interval = 1.0 / float(rate_hz)
        self.max_speed = float(max_speed)
        self.clock = clock
        self.send_filter = send_filter
        self.sock = _bind(address if address.startswith("127.") else "0.0.0.0", 0, "link.address")
        self.stats = LinkStats()
        self._seq: dict[int, int] = {}
        self._last_sent: dict[int, float] = {}
        self._pending: dict[tuple[int, int], float] = {}

    def _send(self, robot: int, kind: str, left: float = 0.0, right: float = 0.0) -> int:
        now = self.clock()
        seq = self._seq.get(robot, self.first_seq - 1) + 1
        if seq >= 2**32:
            raise OverflowError(f"robot {robot}: the uint32 sequence numbers ran out")
        self._seq[robot] = seq
        data = encode(Message(kind, robot, seq, now, left, right, self.nonce), self.key)
        dest = self.addresses.get(robot, (self.address, self.port_base + robot))
        out = [(data, dest)] if self.send_filter is None else self.send_filter(data, dest)
        for d, to in out:
            self.sock.sendto(d, to)
        self.stats.sent += 1
        self._pending[(robot, seq)] = now
        return seq

    def ready_at(self) -> float | None:
        """The clock time from which every robot may take a command again under
        ``rate_hz`` (the latest robot's last send plus the interval), or None
        before the first command."""
        if not self._last_sent:
            return None
        return max(self._last_sent.values()) + self.min_interval

    def send_wheels(self, robot: int, left: float, right: float) -> bool:
        """Send one command (clipped; dropped when faster than ``rate_hz``)."""
        now = self.clock()
        last = self._last_sent.get(robot)
        if last is not None and now - last < self.min_interval - 1e-12:
            self.stats.rate_limited += 1
            return False
        self._last_sent[robot] = now
        w = np.clip([left, right], -self.max_speed, self.max_speed)
        if w[0] != left or w[1] != right:
            self.stats.clipped += 1
        self._send(robot, "wheels", float(w[0]), float(w[1]))
        return True

    def emergency_stop(self, robots: list[int], repeats: int = 3) -> dict[int, set[int]]:
        """Stop every robot (sent ``repeats`` times against loss; the robots latch it).
        Returns each robot's sequence numbers of the stop messages."""
        seqs: dict[int, set[int]] = {r: set() for r in robots}
        for _ in range(repeats):
            for r in robots:
                self._send(r, "stop")
                seqs[r].add(self._seq[r])
        return seqs

    def resume(self, robots: list[int]) -> None:
        """Send every robot one ``resume`` (no retry; see :meth:`start_session`)."""
        for r in robots:
            self._send(r, "resume")

    def start_session(
        self, robots: list[int], wait: Callable[[], None], rounds: int = 6, polls: int = 20
    ) -> list[int]:
        """Start this run on every robot: ``resume`` (carrying the run's nonce)
        until the robot acks one.

        A robot accepts the run's other messages only after it accepted this
        run's ``resume``, so a lost one would leave it out of the run.

        Parameters
        ----------
        robots
            The robots.
        wait
            Called between reads of the acks: a short sleep on the wall
            clock, or the emulated robots reading their sockets.
        rounds
            Sends of ``resume`` to a robot that has not acked one yet.
        polls
            Reads of the acks (each after one ``wait``) per round.

        Returns
        -------
        list of int
            The robots that acked (all of them, unless some are unreachable,
            run an older firmware or hold another key).
        """
        sent: dict[int, set[int]] = {r: set() for r in robots}
        acked: set[int] = set()
        for _ in range(rounds):
            todo = [r for r in robots if r not in acked]
            if not todo:
                break
            for r in todo:
                sent[r].add(self._send(r, "resume"))
            for _ in range(polls):
                wait()
                for msg in self.poll():
                    if msg.seq in sent.get(msg.robot, ()):
                        acked.add(msg.robot)
                if acked >= set(robots):
                    break
        return sorted(acked)

    def poll(self) -> list[Message]:
        """Read every ack waiting; malformed, forged (``bad_tag``) and other runs'
        (``other_session``) datagrams are counted and ignored."""
        got = []
        while True:
            try:
                data, _ = self.sock.recvfrom(2 * MESSAGE_SIZE)
            except BlockingIOError:
                break
            except OSError:
                break
            msg, why = check(data, self.key)
            if why == "bad_tag":
                self.stats.bad_tag += 1
                continue
            if msg is None or msg.kind != "ack":
                self.stats.malformed += 1
                continue
            if msg.nonce != self.nonce:
                self.stats.other_session += 1
                continue
            t0 = self._pending.pop((msg.robot, msg.seq), None)
            if t0 is None:
                continue  # a duplicate ack
            self.stats.acked += 1
            self.stats.rtt.append(self.clock() - t0)
            got.append(msg)
        return got

    def close(self) -> None:
        self.sock.close()


class RobotEndpoint:
    """One emulated robot's UDP socket and protocol state.

    Parameters
    ----------
    robot
        Its id; it listens on ``port_base + robot``.
    key
        The key shared with the controller.
    watchdog, max_speed
        As :class:`~swarmshaper.lab.protocol.RobotReceiver`.
    drop
        ``() -> bool`` called for every datagram read: True loses it (an
        emulated lossy link; None: nothing is lost).
    key, saved_seq
        As :class:`~swarmshaper.lab.protocol.RobotReceiver`.
    """

    def __init__(
        self,
        robot: int,
        address: str = "127.0.0.1",
        port_base: int = 47000,
        watchdog: float = 0.5,
        max_speed: float = 1.0,
        clock: Callable[[], float] = _time.monotonic,
        drop: Callable[[], bool] | None = None,
        *,
        key: bytes,
        saved_seq: int = 0,
    ) -> None:
        self.receiver = RobotReceiver(robot, key, watchdog, max_speed, saved_seq)
        self.clock = clock
        self.drop = drop
        self.sock = _bind(address, port_base + robot, "link.port_base")

    def poll(self) -> np.ndarray:
        """Handle every waiting datagram (acking the accepted ones); the wheel
        speeds to apply now (zero after the watchdog)."""
        while True:
            try:
                data, sender = self.sock.recvfrom(2 * MESSAGE_SIZE)
            except (BlockingIOError, OSError):
                break
            if self.drop is not None and self.drop():
                continue
            ack = self.receiver.reply(data, self.clock())
            if ack is not None:
                self.sock.sendto(ack, sender)
        return self.receiver.tick(self.clock())

    def close(self) -> None:
        self.sock.close()
