"""Forged wheel-command datagrams, from a sender that knows the documented formats
but not the key (imported by the lab tests; not a test module).

The datagrams are built here from the layouts in docs/lab.md, not by
``swarmshaper.lab.protocol``, so the same forger runs against the version 1
link (which it drives) and the version 2 link (which drops all of it).
"""

from __future__ import annotations

import binascii
import hashlib
import hmac
import socket
import struct
import threading
import time

WHEELS, STOP, RESUME = 1, 2, 3
WRONG_KEY = b"not the lab's key, but 32 bytes!"


def v1(kind: int, robot: int, seq: int, left: float = 0.0, right: float = 0.0) -> bytes:
    """A version 1 datagram (28 bytes, CRC-16/CCITT-FALSE)."""
    body = struct.pack("<2sBBHIdff", b"SW", 1, kind, robot, seq, 0.0, left, right)
    return body + struct.pack("<H", binascii.crc_hqx(body, 0xFFFF))


def v2(
    kind: int,
    robot: int,
    seq: int,
    key: bytes = WRONG_KEY,
    nonce: bytes = bytes(8),
    left: float = 0.0,
    right: float = 0.0,
) -> bytes:
    """A version 2 datagram (50 bytes) tagged under ``key`` (by default not the lab's)."""
    body = struct.pack("<2sBBHI8sdff", b"SW", 2, kind, robot, seq, nonce, 0.0, left, right)
    return body + hmac.new(key, body, hashlib.sha256).digest()[:16]


def forgeries(robot: int) -> list[bytes]:
    """What a sender without the key tries on one robot: drive it at full speed,
    stop it, resume it after the controller's stop, and lock the controller out
    with the largest sequence number; in both formats (12 datagrams)."""
    out = []
    for seq in (7, 2**31, 0xFFFFFFFF):
        out.append(v1(WHEELS, robot, seq, 1.0, -1.0))
        out.append(v2(WHEELS, robot, seq, left=1.0, right=-1.0))
    for kind in (STOP, RESUME):
        out.append(v1(kind, robot, 0xFFFFFFFF - kind))
        out.append(v2(kind, robot, 0xFFFFFFFF - kind))
    out.append(v1(RESUME, robot, 2**32 - 10))
    out.append(v2(RESUME, robot, 2**32 - 10, nonce=b"forged!!"))
    return out


class Forger:
    """A third socket on loopback sending datagrams to every robot's port, a round
    every ``period`` seconds, and counting the replies (acks) it gets back.

    Parameters
    ----------
    targets
        ``(host, port)`` of each robot, by robot id.
    per_robot
        ``robot -> list of datagrams`` sent each round.
    period
        Seconds between rounds.
    """

    def __init__(self, targets: dict[int, tuple[str, int]], per_robot, period: float = 0.25):
        self.targets = targets
        self.per_robot = per_robot
        self.period = float(period)
        self.sent = 0
        self.replies: list[bytes] = []
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.01)
        self._run = True
        self._thread = threading.Thread(target=self._loop, daemon=True)

    def start(self) -> Forger:
        self._thread.start()
        return self

    def _loop(self) -> None:
        nxt = time.monotonic()
        while self._run:
            if time.monotonic() >= nxt:
                for robot, to in self.targets.items():
                    for d in self.per_robot(robot):
                        self.sock.sendto(d, to)
                        self.sent += 1
                nxt += self.period
            try:
                data, _ = self.sock.recvfrom(256)
                self.replies.append(data)
            except (TimeoutError, BlockingIOError):
                pass

    def stop(self) -> None:
        time.sleep(0.2)  # the replies to the last round
        self._run = False
        self._thread.join()
        self.sock.close()
