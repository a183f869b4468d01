"""The wheel-command message: a small, versioned, authenticated binary datagram (UDP).

Every message is 50 bytes, little-endian::

    offset size type     field
    0      2    char[2]  magic, the bytes "SW"
    2      1    uint8    version, 2
    3      1    uint8    kind: 1 wheels, 2 emergency stop, 3 resume, 4 ack
    4      2    uint16   robot id
    6      4    uint32   sequence number (per robot, increasing)
    10     8    bytes    the run's nonce (chosen at random by the controller)
    18     8    float64  send time (s, the sender's clock)
    26     4    float32  left wheel speed (m/s; 0 for stop/resume)
    30     4    float32  right wheel speed (m/s)
    34     16   bytes    tag: HMAC-SHA256 of bytes 0..33 under the shared key,
                         its first 16 bytes

The computer sends ``wheels``, ``stop`` and ``resume`` to the robot; the
robot answers each accepted message with an ``ack`` that echoes its sequence
number, nonce and send time (so the computer measures loss and round-trip
latency without synchronised clocks), its speeds the wheel speeds it now
applies.  Acks are tagged under the same key.

The robot side (:class:`RobotReceiver`, and the firmware docs/lab.md
describes) checks, in this order: the length, magic and version; the tag
(a bad one is dropped before anything else is read, counted ``bad_tag``);
the kind and the numbers; the robot id; the sequence number, which must be
above the last one accepted (stale, duplicated and out-of-order messages are
dropped); and the nonce.  A message of another run (another nonce) is
accepted only when it is a ``resume`` with a fresh sequence number: that
starts the new run's session.  ``stop`` latches: the robot stops and ignores
wheel commands until an authenticated ``resume``.  With no accepted message
for ``watchdog`` seconds the robot stops by itself.
"""

from __future__ import annotations

import hmac
import math
import struct
from dataclasses import dataclass

import numpy as np

__all__ = [
    "KEY_MIN_BYTES",
    "KIND",
    "MESSAGE_SIZE",
    "NONCE_SIZE",
    "TAG_SIZE",
    "VERSION",
    "Message",
    "RobotReceiver",
    "check",
    "decode",
    "encode",
    "tag",
]

VERSION = 2
MAGIC = b"SW"
KIND = {"wheels": 1, "stop": 2, "resume": 3, "ack": 4}
_NAMES = {v: k for k, v in KIND.items()}
_BODY = struct.Struct("<2sBBHI8sdff")
#: bytes of the truncated HMAC-SHA256 tag
TAG_SIZE = 16
#: bytes of the per-run nonce
NONCE_SIZE = 8
#: the shortest key accepted (128 bits)
KEY_MIN_BYTES = 16
MESSAGE_SIZE = _BODY.size + TAG_SIZE  # 50


def tag(key: bytes, body: bytes) -> bytes:
    """The first :data:`TAG_SIZE` bytes of HMAC-SHA256(``key``, ``body``)."""
    return hmac.digest(key, body, "sha256")[:TAG_SIZE]


@dataclass(frozen=True)
class Message:
    """One decoded message.

    Attributes
    ----------
    kind
        ``"wheels"``, ``"stop"``, ``"resume"`` or ``"ack"``.
    robot
        The robot's id.
    seq
        The sequence number.
    time
        The send time (s, the sender's clock; an ack echoes it).
    left, right
        Wheel speeds (m/s).
    nonce
        The run's :data:`NONCE_SIZE` bytes.
    """

    kind: str
    robot: int
    seq: int
    time: float
    left: float = 0.0
    right: float = 0.0
    nonce: bytes = bytes(NONCE_SIZE)


def encode(msg: Message, key: bytes) -> bytes:
    """The 50 bytes of ``msg``, tagged under ``key`` (the layout in the module docstring)."""
    if msg.kind not in KIND:
        raise ValueError(f"unknown kind {msg.kind!r}")
    if not (0 <= msg.robot <= 0xFFFF and 0 <= msg.seq <= 0xFFFFFFFF):
        raise ValueError("robot id or sequence number out of range")
    if len(msg.nonce) != NONCE_SIZE:
        raise ValueError(f"the nonce must be {NONCE_SIZE} bytes")
    body = _BODY.pack(
        MAGIC,
        VERSION,
        KIND[msg.kind],
        msg.robot,
        msg.seq,
        bytes(msg.nonce),
        msg.time,
        msg.left,
        msg.right,
    )
    return body + tag(key, body)


def check(data: bytes, key: bytes) -> tuple[Message | None, str]:
    """Validate one datagram: ``(message, "ok")``, or ``(None, why)``.

    ``why`` is ``"malformed"`` (wrong length, magic or version, which a
    version 1 datagram has; or, under a good tag, an unknown kind or a
    non-finite number) or ``"bad_tag"``.  The tag is checked (in constant
    time) before any field but the framing is read.
    """
    if len(data) != MESSAGE_SIZE or data[:2] != MAGIC or data[2] != VERSION:
        return None, "malformed"
    body, got = data[:-TAG_SIZE], data[-TAG_SIZE:]
    if not hmac.compare_digest(tag(key, body), got):
        return None, "bad_tag"
    _, _, kind, robot, seq, nonce, t, left, right = _BODY.unpack(body)
    if kind not in _NAMES or not all(map(math.isfinite, (t, left, right))):
        return None, "malformed"
    return Message(_NAMES[kind], robot, seq, t, float(left), float(right), nonce), "ok"


def decode(data: bytes, key: bytes) -> Message | None:
    """The message in ``data``, or None when it is malformed or its tag is not
    ``key``'s (:func:`check`)."""
    return check(data, key)[0]


class RobotReceiver:
    """The robot side of the protocol (what the firmware does), for one robot.

    Parameters
    ----------
    robot
        This robot's id.
    key
        The key shared with the controller.
    watchdog
        Seconds without an accepted message after which the robot stops.
    max_speed
        The robot clips wheel speeds to this (m/s).
    saved_seq
        The sequence number the robot saved (in non-volatile memory) when it
        last accepted a ``resume``, restored at start-up: a robot that
        restarts still refuses the ``resume`` messages of earlier runs.  0 for
        a robot that never saw a run.

    Attributes
    ----------
    nonce
        The current run's nonce (None before the first ``resume``).
    saved_seq
        What the robot would write to non-volatile memory: the sequence
        number of the last ``resume`` it accepted.
    counts
        ``accepted``, ``malformed``, ``bad_tag``, ``other_robot``, ``stale``
        and ``other_session`` (an authenticated message of another run that
        is not a fresh ``resume``).
    """

    def __init__(
        self,
        robot: int,
        key: bytes,
        watchdog: float = 0.5,
        max_speed: float = 1.0,
        saved_seq: int = 0,
    ) -> None:
        self.robot = int(robot)
        self.key = bytes(key)
        self.watchdog = float(watchdog)
        self.max_speed = float(max_speed)
        self.last_seq = int(saved_seq)
        self.saved_seq = int(saved_seq)
        self.nonce: bytes | None = None
        self.last_accept: float | None = None
        self.stopped = False  # emergency stop latched
        self.wheels = np.zeros(2)
        self.counts = {
            "accepted": 0,
            "malformed": 0,
            "bad_tag": 0,
            "other_robot": 0,
            "stale": 0,
            "other_session": 0,
        }

    def receive(self, data: bytes, now: float) -> Message | None:
        """Handle one datagram at local time ``now``; the ack to send back, or None."""
        msg, why = check(data, self.key)
        if msg is None or msg.kind == "ack":
            self.counts["malformed" if msg is not None else why] += 1
            return None
        if msg.robot != self.robot:
            self.counts["other_robot"] += 1
            return None
        if msg.seq <= self.last_seq:  # duplicated, stale, out of order, or replayed
            self.counts["stale"] += 1
            return None
        if msg.nonce != self.nonce:
            if msg.kind != "resume":  # only a fresh, authenticated resume starts a session
                self.counts["other_session"] += 1
                return None
            self.nonce = msg.nonce
        self.last_seq = msg.seq
        self.last_accept = now
        self.counts["accepted"] += 1
        if msg.kind == "stop":
            self.stopped = True
            self.wheels = np.zeros(2)
        elif msg.kind == "resume":
            self.stopped = False
            self.saved_seq = msg.seq
        elif not self.stopped:
            self.wheels = np.clip([msg.left, msg.right], -self.max_speed, self.max_speed)
        return Message("ack", self.robot, msg.seq, msg.time, *map(float, self.wheels), msg.nonce)

    def reply(self, data: bytes, now: float) -> bytes | None:
        """:meth:`receive`, with the ack encoded under the key (the datagram to send back)."""
        ack = self.receive(data, now)
        return None if ack is None else encode(ack, self.key)

    def tick(self, now: float) -> np.ndarray:
        """The wheel speeds to apply at ``now``: zero once the watchdog expired."""
        if self.last_accept is None or now - self.last_accept > self.watchdog:
            self.wheels = np.zeros(2)
        return self.wheels.copy()
