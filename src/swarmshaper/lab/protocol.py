"""The wheel-command message: a small, versioned binary datagram (UDP).

Every message is 28 bytes, little-endian::

    offset size type     field
    0      2    char[2]  magic, the bytes "SW"
    2      1    uint8    version, 1
    3      1    uint8    kind: 1 wheels, 2 emergency stop, 3 resume, 4 ack
    4      2    uint16   robot id
    6      4    uint32   sequence number (per robot, from 1, increasing)
    10     8    float64  send time (s, the sender's clock)
    18     4    float32  left wheel speed (m/s; 0 for stop/resume)
    22     4    float32  right wheel speed (m/s)
    26     2    uint16   CRC-16/CCITT-FALSE of bytes 0..25

The computer sends ``wheels``, ``stop`` and ``resume`` to the robot; the
robot answers each accepted message with an ``ack`` that echoes its sequence
number and send time (so the computer measures loss and round-trip latency
without synchronised clocks), its speeds the wheel speeds it now applies.

The robot side (:class:`RobotReceiver`, and the firmware docs/lab.md
describes) accepts a message only when the magic, version, length, CRC and
robot id are right and the sequence number is above the last one accepted:
stale, duplicated and out-of-order messages are dropped.  ``stop`` latches:
the robot stops and ignores wheel commands until ``resume``.  With no
accepted message for ``watchdog`` seconds the robot stops by itself.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import numpy as np

__all__ = [
    "KIND",
    "MESSAGE_SIZE",
    "VERSION",
    "Message",
    "RobotReceiver",
    "crc16",
    "decode",
    "encode",
]

VERSION = 1
MAGIC = b"SW"
KIND = {"wheels": 1, "stop": 2, "resume": 3, "ack": 4}
_NAMES = {v: k for k, v in KIND.items()}
_BODY = struct.Struct("<2sBBHIdff")
MESSAGE_SIZE = _BODY.size + 2  # 28


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (polynomial 0x1021, initial 0xFFFF, no reflection)."""
    crc = 0xFFFF
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


@dataclass(frozen=True)
class Message:
    """One decoded message."""

    kind: str
    robot: int
    seq: int
    time: float
    left: float = 0.0
    right: float = 0.0


def encode(msg: Message) -> bytes:
    """The 28 bytes of ``msg`` (the layout in the module docstring)."""
    if msg.kind not in KIND:
        raise ValueError(f"unknown kind {msg.kind!r}")
    if not (0 <= msg.robot <= 0xFFFF and 0 <= msg.seq <= 0xFFFFFFFF):
        raise ValueError("robot id or sequence number out of range")
    body = _BODY.pack(
        MAGIC, VERSION, KIND[msg.kind], msg.robot, msg.seq, msg.time, msg.left, msg.right
    )
    return body + struct.pack("<H", crc16(body))


def decode(data: bytes) -> Message | None:
    """The message in ``data``, or None when it is malformed (wrong length, magic,
    version, kind or CRC, or a non-finite number)."""
    if len(data) != MESSAGE_SIZE:
        return None
    body, (crc,) = data[:-2], struct.unpack("<H", data[-2:])
    if crc16(body) != crc:
        return None
    magic, version, kind, robot, seq, t, left, right = _BODY.unpack(body)
    if magic != MAGIC or version != VERSION or kind not in _NAMES:
        return None
    if not (math.isfinite(t) and math.isfinite(left) and math.isfinite(right)):
        return None
    return Message(_NAMES[kind], robot, seq, t, float(left), float(right))


class RobotReceiver:
    """The robot side of the protocol (what the firmware does), for one robot.

    Parameters
    ----------
    robot
        This robot's id.
    watchdog
        Seconds without an accepted message after which the robot stops.
    max_speed
        The robot clips wheel speeds to this (m/s).
    """

    def __init__(self, robot: int, watchdog: float = 0.5, max_speed: float = 1.0) -> None:
        self.robot = int(robot)
        self.watchdog = float(watchdog)
        self.max_speed = float(max_speed)
        self.last_seq = 0
        self.last_accept: float | None = None
        self.stopped = False  # emergency stop latched
        self.wheels = np.zeros(2)
        self.counts = {"accepted": 0, "malformed": 0, "stale": 0, "other_robot": 0}

    def receive(self, data: bytes, now: float) -> Message | None:
        """Handle one datagram at local time ``now``; the ack to send back, or None."""
        msg = decode(data)
        if msg is None or msg.kind == "ack":
            self.counts["malformed"] += 1
            return None
        if msg.robot != self.robot:
            self.counts["other_robot"] += 1
            return None
        if msg.seq <= self.last_seq:  # duplicated, stale or out of order
            self.counts["stale"] += 1
            return None
        self.last_seq = msg.seq
        self.last_accept = now
        self.counts["accepted"] += 1
        if msg.kind == "stop":
            self.stopped = True
            self.wheels = np.zeros(2)
        elif msg.kind == "resume":
            self.stopped = False
        elif not self.stopped:
            self.wheels = np.clip([msg.left, msg.right], -self.max_speed, self.max_speed)
        return Message("ack", self.robot, msg.seq, msg.time, *map(float, self.wheels))

    def tick(self, now: float) -> np.ndarray:
        """The wheel speeds to apply at ``now``: zero once the watchdog expired."""
        if self.last_accept is None or now - self.last_accept > self.watchdog:
            self.wheels = np.zeros(2)
        return self.wheels.copy()
