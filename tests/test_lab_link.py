"""The wheel-command protocol and the UDP link: layout, validation, loss, reordering,
watchdog, clipping, rate limit and the emergency stop, on loopback."""

from __future__ import annotations

import binascii
import socket
import struct
import time

import numpy as np
import pytest
from udp_ports import free_port_base

from swarmshaper.errors import InputError
from swarmshaper.lab.link import CommandLink, RobotEndpoint
from swarmshaper.lab.protocol import MESSAGE_SIZE, Message, RobotReceiver, crc16, decode, encode


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_layout_is_the_documented_28_bytes():
    m = Message("wheels", 7, 42, 1.5, 0.25, -0.5)
    data = encode(m)
    assert len(data) == MESSAGE_SIZE == 28
    assert data[:2] == b"SW" and data[2] == 1 and data[3] == 1
    robot, seq, t, left, right = struct.unpack("<HIdff", data[4:26])
    assert (robot, seq, t, left, right) == (7, 42, 1.5, 0.25, -0.5)
    # CRC-16/CCITT-FALSE, against the standard library's CRC-CCITT with initial 0xFFFF
    assert struct.unpack("<H", data[26:])[0] == binascii.crc_hqx(data[:26], 0xFFFF)
    assert crc16(b"123456789") == 0x29B1  # the check value of CRC-16/CCITT-FALSE
    assert decode(data) == m


def test_every_corruption_is_rejected_and_nothing_raises():
    data = encode(Message("wheels", 1, 5, 0.0, 0.1, 0.1))
    for i in range(len(data)):
        for bit in (0, 3, 7):
            bad = bytearray(data)
            bad[i] ^= 1 << bit
            assert decode(bytes(bad)) is None
    rng = np.random.default_rng(0)
    for n in (0, 1, 27, 28, 29, 200):
        assert decode(rng.bytes(n)) is None
    # a right CRC on a wrong magic, version or kind is still refused
    for off, val in ((0, ord("X")), (2, 2), (3, 9)):
        body = bytearray(data[:26])
        body[off] = val
        assert decode(bytes(body) + struct.pack("<H", crc16(bytes(body)))) is None


def test_receiver_drops_stale_duplicated_and_out_of_order():
    r = RobotReceiver(3, watchdog=0.5, max_speed=1.0)
    m = lambda seq, v: encode(Message("wheels", 3, seq, 0.0, v, v))  # noqa: E731
    assert r.receive(m(2, 0.2), 0.0) is not None
    assert r.receive(m(2, 0.9), 0.0) is None  # duplicate
    assert r.receive(m(1, 0.9), 0.0) is None  # out of order
    assert r.receive(encode(Message("wheels", 4, 9, 0.0, 0.9, 0.9)), 0.0) is None  # not ours
    np.testing.assert_allclose(r.tick(0.1), [0.2, 0.2])
    r.receive(m(5, 3.0), 0.2)
    np.testing.assert_allclose(r.tick(0.2), [1.0, 1.0])  # clipped by the robot too
    assert r.counts == {"accepted": 2, "malformed": 0, "stale": 2, "other_robot": 1}


def test_watchdog_stops_a_robot_that_hears_nothing():
    r = RobotReceiver(0, watchdog=0.5)
    np.testing.assert_array_equal(r.tick(0.0), [0, 0])  # nothing heard yet
    r.receive(encode(Message("wheels", 0, 1, 0.0, 0.4, 0.6)), 10.0)
    np.testing.assert_allclose(r.tick(10.4), [0.4, 0.6])
    np.testing.assert_array_equal(r.tick(10.51), [0.0, 0.0])


def test_emergency_stop_latches_until_resume():
    r = RobotReceiver(0)
    r.receive(encode(Message("wheels", 0, 1, 0.0, 0.5, 0.5)), 0.0)
    r.receive(encode(Message("stop", 0, 2, 0.0)), 0.1)
    r.receive(encode(Message("wheels", 0, 3, 0.0, 0.5, 0.5)), 0.2)
    np.testing.assert_array_equal(r.tick(0.2), [0.0, 0.0])
    r.receive(encode(Message("resume", 0, 4, 0.0)), 0.3)
    r.receive(encode(Message("wheels", 0, 5, 0.0, 0.3, 0.3)), 0.3)
    np.testing.assert_allclose(r.tick(0.3), [0.3, 0.3])


def _free_port_base(n: int = 4) -> int:
    return free_port_base(n, start=47100, step=17)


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
    link = CommandLink(port_base=base, rate_hz=1e6, clock=clock, send_filter=impair)
    eps = [RobotEndpoint(i, port_base=base, watchdog=1e9, clock=clock) for i in range(2)]
    try:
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
            accepted_last = r.last_seq
            assert np.isclose(applied, sent[i][accepted_last - 1], atol=1e-6)
        s = link.stats.summary()
        assert s["sent"] == 400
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
    link = CommandLink(port_base=base, rate_hz=10.0, max_speed=0.5, clock=clock)
    ep = RobotEndpoint(0, port_base=base, watchdog=0.3, max_speed=2.0, clock=clock)
    try:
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
    ep = RobotEndpoint(0, port_base=base)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for junk in (b"", b"x" * 28, b"SW" + bytes(26), np.random.default_rng(2).bytes(500)):
            s.sendto(junk, ("127.0.0.1", base))
        time.sleep(0.05)
        np.testing.assert_array_equal(ep.poll(), [0.0, 0.0])
        assert ep.receiver.counts["malformed"] == 4
    finally:
        s.close()
        ep.close()


def test_a_port_in_use_is_a_clear_error():
    base = _free_port_base(1)
    ep = RobotEndpoint(0, port_base=base)
    try:
        with pytest.raises(InputError, match=f"cannot bind 127.0.0.1:{base}"):
            RobotEndpoint(0, port_base=base)
    finally:
        ep.close()


def test_a_robot_at_its_own_address():
    from swarmshaper.lab.run import LinkModel, robot_addresses

    base = _free_port_base(2)
    clock = Clock()
    # robot 0 is reached at the port robot 1 would have: the map wins
    link = CommandLink(port_base=base, clock=clock, addresses={0: ("127.0.0.1", base + 1)})
    ep = RobotEndpoint(1, port_base=base, clock=clock)
    ep.receiver.robot = 0  # the robot at that port is robot 0
    try:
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
    from swarmshaper.lab.protocol import Message, RobotReceiver, encode

    rx = RobotReceiver(robot=3, watchdog=0.5)
    first = session_first_seq(1_800_000_000.0)
    # a run of 60 s at 1 kHz (the rate cap) sends at most 60,000 numbers
    for k in range(3):
        assert rx.receive(encode(Message("wheels", 3, first + k, 0.0, 0.1, 0.1)), now=0.0)
    last = first + 60_000
    assert rx.receive(encode(Message("wheels", 3, last, 0.0, 0.1, 0.1)), now=0.0)
    nxt = session_first_seq(1_800_000_060.5)  # the next run, started after the last ended
    assert nxt > last
    assert rx.receive(encode(Message("wheels", 3, nxt, 0.0, 0.1, 0.1)), now=0.1)
    assert not rx.receive(encode(Message("wheels", 3, first, 0.0, 0.1, 0.1)), now=0.2)
