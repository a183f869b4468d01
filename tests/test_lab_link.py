"""The wheel-command protocol and the UDP link: layout, validation, loss, reordering,
watchdog, clipping, rate limit and the emergency stop, on loopback."""

from __future__ import annotations

import hashlib
import hmac
import socket
import struct
import time

import numpy as np
import pytest
from udp_ports import free_port_base

from swarmshaper.errors import InputError
from swarmshaper.lab.link import CommandLink, RobotEndpoint
from swarmshaper.lab.protocol import (
    MESSAGE_SIZE,
    Message,
    RobotReceiver,
    check,
    decode,
    encode,
)

KEY = bytes(range(32))
NONCE = b"run-0001"


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def _msg(kind, robot, seq, left=0.0, right=0.0, nonce=NONCE, t=0.0):
    return encode(Message(kind, robot, seq, t, left, right, nonce), KEY)


def test_layout_is_the_documented_50_bytes():
    m = Message("wheels", 7, 42, 1.5, 0.25, -0.5, NONCE)
    data = encode(m, KEY)
    assert len(data) == MESSAGE_SIZE == 50
    assert data[:2] == b"SW" and data[2] == 2 and data[3] == 1
    robot, seq, nonce, t, left, right = struct.unpack("<HI8sdff", data[4:34])
    assert (robot, seq, nonce, t, left, right) == (7, 42, NONCE, 1.5, 0.25, -0.5)
    # the tag: HMAC-SHA256 of bytes 0..33, its first 16 bytes, by the standard library
    assert data[34:] == hmac.new(KEY, data[:34], hashlib.sha256).digest()[:16]
    assert decode(data, KEY) == m


def test_every_corruption_is_rejected_and_nothing_raises():
    data = _msg("wheels", 1, 5, 0.1, 0.1)
    for i in range(len(data)):
        for bit in (0, 3, 7):
            bad = bytearray(data)
            bad[i] ^= 1 << bit
            msg, why = check(bytes(bad), KEY)
            # the framing (magic, version) is refused as malformed, anything else by the tag
            assert msg is None and why == ("malformed" if i < 3 else "bad_tag"), (i, bit)
    rng = np.random.default_rng(0)
    for n in (0, 1, 28, 49, 50, 51, 200):
        assert decode(rng.bytes(n), KEY) is None
    # a right tag on a wrong kind or a non-finite number is still refused
    for off, val in ((3, struct.pack("B", 9)), (26, struct.pack("<f", float("nan")))):
        body = bytearray(data[:34])
        body[off : off + len(val)] = val
        good = hmac.new(KEY, bytes(body), hashlib.sha256).digest()[:16]
        assert check(bytes(body) + good, KEY) == (None, "malformed")


def _started(robot=3, **kw) -> RobotReceiver:
    """A robot that accepted the session start (resume, seq 1) of run NONCE."""
    r = RobotReceiver(robot, KEY, **kw)
    assert r.receive(_msg("resume", robot, 1), 0.0) is not None and r.nonce == NONCE
    return r


def test_receiver_drops_stale_duplicated_and_out_of_order():
    r = _started(3, watchdog=0.5, max_speed=1.0)
    assert r.receive(_msg("wheels", 3, 2, 0.2, 0.2), 0.0) is not None
    assert r.receive(_msg("wheels", 3, 2, 0.9, 0.9), 0.0) is None  # duplicate
    assert r.receive(_msg("wheels", 3, 1, 0.9, 0.9), 0.0) is None  # out of order
    assert r.receive(_msg("wheels", 4, 9, 0.9, 0.9), 0.0) is None  # not ours
    np.testing.assert_allclose(r.tick(0.1), [0.2, 0.2])
    r.receive(_msg("wheels", 3, 5, 3.0, 3.0), 0.2)
    np.testing.assert_allclose(r.tick(0.2), [1.0, 1.0])  # clipped by the robot too
    assert r.counts == {
        "accepted": 3,
        "malformed": 0,
        "bad_tag": 0,
        "other_robot": 1,
        "stale": 2,
        "other_session": 0,
    }


def test_watchdog_stops_a_robot_that_hears_nothing():
    r = RobotReceiver(0, KEY, watchdog=0.5)
    np.testing.assert_array_equal(r.tick(0.0), [0, 0])  # nothing heard yet
    r.receive(_msg("resume", 0, 1), 10.0)
    r.receive(_msg("wheels", 0, 2, 0.4, 0.6), 10.0)
    np.testing.assert_allclose(r.tick(10.4), [0.4, 0.6])
    np.testing.assert_array_equal(r.tick(10.51), [0.0, 0.0])


def test_emergency_stop_latches_until_resume():
    r = _started(0)
    r.receive(_msg("wheels", 0, 2, 0.5, 0.5), 0.0)
    r.receive(_msg("stop", 0, 3), 0.1)
    r.receive(_msg("wheels", 0, 4, 0.5, 0.5), 0.2)
    np.testing.assert_array_equal(r.tick(0.2), [0.0, 0.0])
    r.receive(_msg("resume", 0, 5), 0.3)
    r.receive(_msg("wheels", 0, 6, 0.3, 0.3), 0.3)
    np.testing.assert_allclose(r.tick(0.3), [0.3, 0.3])


def _free_port_base(n: int = 4) -> int:
    return free_port_base(n, start=47100, step=17)


def _robots_read(robots):
    """A wait for :meth:`CommandLink.start_session`: the robots read (and ack)."""

    def wait():
        time.sleep(0.002)
        for ep in robots:
            ep.poll()
        time.sleep(0.002)

    return wait


def _drain(link, robots, rounds=20):
    for _ in range(rounds):
        for ep in robots:
            ep.poll()
        link.poll()
        time.sleep(0.002)


def test_loopback_under_loss_duplication_and_reordering():
    base = _free_port_base(2)
    rng = np.random.default_rng(1)
    held: list = []

    def impair(data, dest):
        out = []
        if rng.random() < 0.2:  # lost
            return out
        out.append((data, dest))
        if rng.random() < 0.2:  # duplicated
            out.append((data, dest))
        if rng.random() < 0.3:  # held back and sent after the next one: reordered
            held.append(out.pop())
            return out
        out += held
        held.clear()
        return out

    clock = Clock()
    link = CommandLink(port_base=base, rate_hz=1e6, clock=clock, send_filter=impair, key=KEY)
    eps = [RobotEndpoint(i, port_base=base, watchdog=1e9, clock=clock, key=KEY) for i in range(2)]
    try:
        # the session start gets through the impaired link: resent until acked
        assert link.start_session([0, 1], _robots_read(eps), rounds=20) == [0, 1]
        first = link._seq[0], link._seq[1]  # the last resume each robot was sent
        sent = {0: [], 1: []}
        for k in range(200):
            clock.t += 0.01
            for i in range(2):
                v = 0.001 * k + 0.1 * i
                link.send_wheels(i, v, -v)
                sent[i].append(v)
            if k % 10 == 0:
                _drain(link, eps, rounds=3)
        _drain(link, eps)
        for i, ep in enumerate(eps):
            r = ep.receiver
            # what the robot applies is the newest command it accepted, never an older one
            assert r.counts["stale"] > 0 and r.counts["accepted"] < 200
            applied = r.wheels[0]
            assert applied in np.float32(sent[i]) or np.isclose(applied, sent[i]).any()
            accepted_last = r.last_seq - first[i]
            assert np.isclose(applied, sent[i][accepted_last - 1], atol=1e-6)
        s = link.stats.summary()
        assert s["sent"] == 400 + first[0] + first[1]
        # about a fifth lost, plus the held-back ones still unsent at the end
        assert 0.1 < s["loss"] < 0.45
        assert s["latency_median_ms"] is not None and s["latency_median_ms"] >= 0
    finally:
        link.close()
        for ep in eps:
            ep.close()


def test_clipping_rate_limit_and_emergency_stop_on_loopback():
    base = _free_port_base(1)
    clock = Clock()
    link = CommandLink(port_base=base, rate_hz=10.0, max_speed=0.5, clock=clock, key=KEY)
    ep = RobotEndpoint(0, port_base=base, watchdog=0.3, max_speed=2.0, clock=clock, key=KEY)
    try:
        assert link.start_session([0], _robots_read([ep])) == [0]
        assert link.send_wheels(0, 3.0, -3.0)
        assert not link.send_wheels(0, 0.1, 0.1)  # 0 s later: faster than 10 Hz
        clock.t += 0.05
        assert not link.send_wheels(0, 0.1, 0.1)
        _drain(link, [ep])
        np.testing.assert_allclose(ep.poll(), [0.5, -0.5])  # clipped by the link
        assert link.stats.clipped == 1 and link.stats.rate_limited == 2
        link.emergency_stop([0])
        _drain(link, [ep])
        clock.t += 0.1
        link.send_wheels(0, 0.2, 0.2)
        _drain(link, [ep])
        np.testing.assert_array_equal(ep.poll(), [0.0, 0.0])  # latched
        clock.t += 0.5  # and the watchdog
        np.testing.assert_array_equal(ep.poll(), [0.0, 0.0])
    finally:
        link.close()
        ep.close()


def test_malformed_packets_are_counted_never_raised():
    base = _free_port_base(1)
    ep = RobotEndpoint(0, port_base=base, key=KEY)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        junk = (b"", b"x" * 50, b"SW" + bytes(48), np.random.default_rng(2).bytes(500))
        for j in junk:
            s.sendto(j, ("127.0.0.1", base))
        s.sendto(b"SW\x02" + bytes(47), ("127.0.0.1", base))  # framed right, no tag
        time.sleep(0.05)
        np.testing.assert_array_equal(ep.poll(), [0.0, 0.0])
        assert ep.receiver.counts["malformed"] == 4 and ep.receiver.counts["bad_tag"] == 1
    finally:
        s.close()
        ep.close()


def test_a_port_in_use_is_a_clear_error():
    base = _free_port_base(1)
    ep = RobotEndpoint(0, port_base=base, key=KEY)
    try:
        with pytest.raises(InputError, match=f"cannot bind 127.0.0.1:{base}"):
            RobotEndpoint(0, port_base=base, key=KEY)
    finally:
        ep.close()


def test_a_robot_at_its_own_address():
    from swarmshaper.lab.run import LinkModel, robot_addresses

    base = _free_port_base(2)
    clock = Clock()
    # robot 0 is reached at the port robot 1 would have: the map wins
    link = CommandLink(port_base=base, clock=clock, addresses={0: ("127.0.0.1", base + 1)}, key=KEY)
    ep = RobotEndpoint(1, port_base=base, clock=clock, key=KEY)
    ep.receiver.robot = 0  # the robot at that port is robot 0
    try:
        assert link.start_session([0], _robots_read([ep])) == [0]
        link.send_wheels(0, 0.2, 0.3)
        _drain(link, [ep])
        np.testing.assert_allclose(ep.poll(), [0.2, 0.3])
    finally:
        link.close()
        ep.close()
    got = robot_addresses(LinkModel(robots={"3": "10.0.0.7:5000"}))
    assert got == {3: ("10.0.0.7", 5000)}
    for bad in ({"x": "h:1"}, {"1": "nohost"}, {"1": "h:0"}, {"1": "h:99999"}):
        with pytest.raises(InputError, match="link.robots"):
            robot_addresses(LinkModel(robots=bad))


def test_a_live_session_numbers_from_the_clock_so_a_robot_that_saw_the_last_run_accepts_it():
    from swarmshaper.lab.link import session_first_seq

    rx = RobotReceiver(3, KEY, watchdog=0.5)
    first = session_first_seq(1_800_000_000.0)
    assert rx.receive(_msg("resume", 3, first, nonce=b"run-aaaa"), now=0.0)
    # a run of 60 s at 1 kHz (the rate cap) sends at most 60,000 numbers
    for k in range(1, 3):
        assert rx.receive(_msg("wheels", 3, first + k, 0.1, 0.1, nonce=b"run-aaaa"), now=0.0)
    last = first + 60_000
    assert rx.receive(_msg("wheels", 3, last, 0.1, 0.1, nonce=b"run-aaaa"), now=0.0)
    nxt = session_first_seq(1_800_000_060.5)  # the next run, started after the last ended
    assert nxt > last
    assert rx.receive(_msg("resume", 3, nxt, nonce=b"run-bbbb"), now=0.1)
    assert rx.receive(_msg("wheels", 3, nxt + 1, 0.1, 0.1, nonce=b"run-bbbb"), now=0.1)
    assert not rx.receive(_msg("wheels", 3, first, 0.1, 0.1, nonce=b"run-aaaa"), now=0.2)
