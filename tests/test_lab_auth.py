"""The authenticated robot link (issue 22): forged, replayed, truncated and bit-flipped
datagrams are dropped and counted; a forged resume cannot undo a stop; a spoofed
sequence number cannot lock the controller out; the key file and the refusal of a
keyless live run; and an end-to-end rehearsal under a forger on loopback."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from lab_forge import RESUME, STOP, WHEELS, WRONG_KEY, Forger, forgeries, v1, v2
from udp_ports import free_port_base

from swarmshaper.errors import InputError
from swarmshaper.lab.keyfile import default_key_path, read_key, write_key
from swarmshaper.lab.link import CommandLink, RobotEndpoint, session_first_seq
from swarmshaper.lab.protocol import MESSAGE_SIZE, Message, RobotReceiver, encode

ROOT = Path(__file__).resolve().parents[1]
EX = ROOT / "examples"
KEY = bytes(range(1, 33))
RUN_A, RUN_B = b"run-AAAA", b"run-BBBB"


def _msg(kind, robot, seq, nonce, left=0.0, right=0.0, key=KEY):
    return encode(Message(kind, robot, seq, 0.0, left, right, nonce), key)


def _in_session(robot=0, seq=1, nonce=RUN_A, **kw) -> RobotReceiver:
    r = RobotReceiver(robot, KEY, **kw)
    assert r.receive(_msg("resume", robot, seq, nonce), 0.0) is not None
    return r


def _state(r: RobotReceiver):
    return (r.last_seq, r.nonce, r.stopped, tuple(r.wheels), r.last_accept, r.saved_seq)


# -- the robot side -------------------------------------------------------------------
def test_a_wrong_key_is_dropped_as_bad_tag_before_the_sequence_number_is_read():
    r = _in_session(seq=10)
    before = _state(r)
    for kind in ("wheels", "stop", "resume"):
        for seq in (11, 2**31, 0xFFFFFFFF):
            forged = _msg(kind, 0, seq, RUN_A, 1.0, 1.0, key=WRONG_KEY)
            assert r.receive(forged, 0.1) is None
    assert r.counts["bad_tag"] == 9 and r.counts["stale"] == 0 and _state(r) == before
    # the forger's format-only datagrams too (lab_forge builds them from the docs)
    for d in forgeries(0):
        assert r.receive(d, 0.2) is None
    assert r.counts["bad_tag"] == 9 + 6 and r.counts["malformed"] == 6  # 6 are version 1
    assert _state(r) == before


def test_a_spoofed_largest_sequence_number_cannot_lock_the_controller_out():
    r = _in_session(seq=10)
    assert r.receive(v2(WHEELS, 0, 0xFFFFFFFF, nonce=RUN_A, left=1.0, right=1.0), 0.1) is None
    assert r.receive(v1(WHEELS, 0, 0xFFFFFFFF, 1.0, 1.0), 0.1) is None  # the old format
    assert r.last_seq == 10
    ack = r.receive(_msg("wheels", 0, 11, RUN_A, 0.2, 0.3), 0.2)  # the controller's next
    assert ack is not None and ack.seq == 11
    np.testing.assert_allclose(r.tick(0.2), [0.2, 0.3])


def test_version_1_datagrams_are_refused_cleanly():
    r = _in_session()
    for kind in (WHEELS, STOP, RESUME):
        assert r.receive(v1(kind, 0, 99, 0.5, 0.5), 0.0) is None
    assert r.counts["malformed"] == 3 and r.counts["accepted"] == 1


def test_truncated_and_bit_flipped_datagrams_are_dropped_and_counted():
    r = _in_session()
    good = _msg("wheels", 0, 2, RUN_A, 0.4, 0.4)
    before = _state(r)
    for n in range(MESSAGE_SIZE):  # every truncation, and one byte too many
        assert r.receive(good[:n], 0.1) is None
    assert r.receive(good + b"\0", 0.1) is None
    assert r.counts["malformed"] == MESSAGE_SIZE + 1
    flips = 0
    for i in range(MESSAGE_SIZE):
        for bit in range(8):
            bad = bytearray(good)
            bad[i] ^= 1 << bit
            assert r.receive(bytes(bad), 0.1) is None
            flips += 1
    # a flip in the magic or version is malformed; any other is a bad tag
    assert r.counts["bad_tag"] == flips - 3 * 8
    assert r.counts["malformed"] == MESSAGE_SIZE + 1 + 3 * 8
    assert _state(r) == before and r.counts["accepted"] == 1
    assert r.receive(good, 0.2) is not None  # the intact one still goes through


def test_replays_within_a_run_are_stale():
    r = RobotReceiver(0, KEY)
    run = [_msg("resume", 0, 1, RUN_A)]
    run += [_msg("wheels", 0, k, RUN_A, 0.01 * k, 0.01 * k) for k in range(2, 40)]
    run += [_msg("stop", 0, 40, RUN_A)]
    for d in run:
        assert r.receive(d, 0.0) is not None
    before = _state(r)
    for d in run + run[::-1]:  # the whole run replayed, in order and backwards
        assert r.receive(d, 0.1) is None
    assert r.counts["stale"] == 2 * len(run) and _state(r) == before and r.stopped


def test_an_earlier_runs_datagrams_are_refused_even_after_a_restart():
    t0 = 1_800_000_000.0
    a, b = session_first_seq(t0), session_first_seq(t0 + 3600)  # run A, an hour before B
    run_a = [_msg("resume", 0, a, RUN_A)] + [
        _msg("wheels", 0, a + k, RUN_A, 0.5, 0.5) for k in range(1, 50)
    ]
    r = RobotReceiver(0, KEY)
    for d in run_a:
        assert r.receive(d, 0.0) is not None
    assert r.receive(_msg("resume", 0, b, RUN_B), 1.0) is not None and r.nonce == RUN_B
    assert r.receive(_msg("wheels", 0, b + 1, RUN_B, 0.1, 0.1), 1.0) is not None
    for d in run_a:  # run A replayed during run B: every number is below B's
        assert r.receive(d, 1.1) is None
    assert r.counts["stale"] == len(run_a) and r.nonce == RUN_B
    np.testing.assert_allclose(r.wheels, [0.1, 0.1])
    # the robot restarts: it restores the number it saved with B's resume
    r2 = RobotReceiver(0, KEY, saved_seq=r.saved_seq)
    assert r2.saved_seq == b
    for d in run_a:
        assert r2.receive(d, 0.0) is None
    assert r2.counts["stale"] == len(run_a)
    # run B's own later wheels are fresh numbers, but of a session it no longer holds
    assert r2.receive(_msg("wheels", 0, b + 5, RUN_B, 0.9, 0.9), 0.0) is None
    assert r2.counts["other_session"] == 1 and r2.nonce is None
    np.testing.assert_array_equal(r2.tick(0.0), [0.0, 0.0])
    # the next run's session start is accepted
    c = session_first_seq(t0 + 7200)
    assert r2.receive(_msg("resume", 0, c, b"run-CCCC"), 0.1) is not None
    assert r2.saved_seq == c


def test_an_authenticated_message_of_another_run_starts_nothing_unless_it_is_a_resume():
    r = _in_session(seq=10, nonce=RUN_A)
    for kind in ("wheels", "stop"):
        assert r.receive(_msg(kind, 0, 20, RUN_B, 0.5, 0.5), 0.1) is None
    assert r.counts["other_session"] == 2 and r.nonce == RUN_A and not r.stopped
    assert r.receive(_msg("resume", 0, 21, RUN_B), 0.2) is not None and r.nonce == RUN_B


def test_a_forged_resume_cannot_undo_the_stop():
    r = _in_session(seq=1)
    r.receive(_msg("wheels", 0, 2, RUN_A, 0.5, 0.5), 0.0)
    assert r.receive(_msg("stop", 0, 3, RUN_A), 0.1) is not None and r.stopped
    old_resume = _msg("resume", 0, 1, RUN_A)  # the run's own, replayed
    forged = [
        _msg("resume", 0, 4, RUN_A, key=WRONG_KEY),
        _msg("resume", 0, 0xFFFFFFFF, b"forged!!", key=WRONG_KEY),
        v2(RESUME, 0, 0xFFFFFFFE, nonce=RUN_A),
        v1(RESUME, 0, 0xFFFFFFFE),
        old_resume,
    ]
    for d in forged:
        assert r.receive(d, 0.2) is None
        assert r.receive(_msg("wheels", 0, r.last_seq + 1, RUN_A, 0.5, 0.5), 0.2) is not None
        assert r.stopped
        np.testing.assert_array_equal(r.tick(0.2), [0.0, 0.0])  # still latched
    assert r.counts["bad_tag"] == 3 and r.counts["malformed"] == 1 and r.counts["stale"] == 1
    # the controller's authenticated resume releases it
    assert r.receive(_msg("resume", 0, r.last_seq + 1, RUN_A), 0.3) is not None
    assert r.receive(_msg("wheels", 0, r.last_seq + 1, RUN_A, 0.2, 0.2), 0.3) is not None
    np.testing.assert_allclose(r.tick(0.3), [0.2, 0.2])


# -- the controller side and the session start ---------------------------------------
def test_forged_and_earlier_runs_acks_are_not_counted_as_acks():
    base = free_port_base(1, start=51100, step=23)
    link = CommandLink(port_base=base, key=KEY, nonce=RUN_B)
    robot = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    robot.bind(("127.0.0.1", base))
    try:
        link.resume([0])
        data, to = robot.recvfrom(256)
        seq = int.from_bytes(data[6:10], "little")
        for d in (
            _msg("ack", 0, seq, RUN_B, key=WRONG_KEY),  # forged
            _msg("ack", 0, seq, RUN_A),  # of another run
            data,  # a command, not an ack
        ):
            robot.sendto(d, to)
        time.sleep(0.05)
        assert link.poll() == []
        s = link.stats
        assert (s.bad_tag, s.other_session, s.malformed, s.acked) == (1, 1, 1, 0)
        robot.sendto(_msg("ack", 0, seq, RUN_B), to)
        time.sleep(0.05)
        assert len(link.poll()) == 1 and link.stats.acked == 1
    finally:
        robot.close()
        link.close()


def test_the_session_start_reaches_robots_that_lose_most_resumes():
    base = free_port_base(4, start=51200, step=29)
    rng = np.random.default_rng(3)
    eps = [
        RobotEndpoint(i, port_base=base, key=KEY, drop=lambda: rng.random() < 0.6) for i in range(3)
    ]
    eps.append(RobotEndpoint(3, port_base=base, key=WRONG_KEY))  # holds another key
    link = CommandLink(port_base=base, key=KEY)
    try:

        def wait():
            time.sleep(0.003)
            for ep in eps:
                ep.poll()

        # 60 % of the resumes are lost: resent until acked; robot 3 never joins
        assert link.start_session([0, 1, 2, 3], wait, rounds=30, polls=3) == [0, 1, 2]
        assert all(ep.receiver.nonce == link.nonce for ep in eps[:3])
        assert eps[3].receiver.counts["bad_tag"] == 30 and eps[3].receiver.nonce is None
        assert sum(ep.receiver.counts["accepted"] for ep in eps) == 3
    finally:
        link.close()
        for ep in eps:
            ep.close()


# -- the key file ---------------------------------------------------------------------
def test_key_files_are_checked(tmp_path):
    good = tmp_path / "lab.key"
    key = write_key(good)
    assert good.stat().st_mode & 0o777 == 0o600 and len(key) == 32
    assert read_key(good) == key == bytes.fromhex(good.read_text())

    def bad(name, text, mode=0o600):
        p = tmp_path / name
        if text is not None:
            p.write_text(text)
            p.chmod(mode)
        with pytest.raises(InputError) as e:
            read_key(p)
        assert e.value.field == "link.key_file" and str(p) in e.value.problem
        return e.value.problem

    assert "does not exist" in bad("missing.key", None)
    assert "is empty" in bad("empty.key", "  \n")
    assert "is not hex" in bad("nothex.key", "zz" * 32)
    assert "holds a 8-byte key; at least 16 bytes" in bad("short.key", "ab" * 8)
    if os.name == "posix":
        assert "mode 0644" in bad("open.key", "ab" * 32, 0o644)
        assert "mode 0640" in bad("group.key", "ab" * 32, 0o640)
    assert default_key_path(tmp_path / "my-lab.toml") == tmp_path / "my-lab.key"


def _live_lab(tmp_path: Path, name: str, address: str = "127.0.0.1", extra: str = "") -> Path:
    """A live lab on camera device 63 (which cannot be opened); ``extra``: more
    ``[link]`` lines."""
    text = (EX / "lab-live-rehearsal.toml").read_text()
    text = text.replace('source = "http://127.0.0.1:8090/stream.mjpg"', "source = 63")
    text = text.replace('"lab-scenario1.toml"', json.dumps(str(EX / "lab-scenario1.toml")))
    text = text.replace('address = "127.0.0.1"', f"address = {json.dumps(address)}")
    text = text.replace("watchdog_s = 0.5\n", "watchdog_s = 0.5\n" + extra)
    p = tmp_path / f"{name}.toml"
    p.write_text(text)
    return p


def _fails(args, out: Path) -> str:
    from swarmshaper.lab.cli import lab

    res = CliRunner().invoke(lab, [str(a) for a in args])
    assert res.exit_code == 2, (res.output, res.exception)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr
    assert res.stdout == "" and not out.exists()
    return lines[0]


def test_a_live_run_without_a_key_is_refused_unless_insecure_loopback(tmp_path):
    pytest.importorskip("cv2")
    out = tmp_path / "out"
    lab = _live_lab(tmp_path, "lab")
    line = _fails(["run", lab, "--out", out], out)
    assert line.startswith(f"error: {lab}: link.key_file: a live run needs the robots' key")
    assert "--insecure-loopback" in line
    # --insecure-loopback: the key lab emulate writes beside the lab file, not there yet
    line = _fails(["run", lab, "--out", out, "--insecure-loopback"], out)
    default = tmp_path / "lab.key"
    assert f"link.key_file: not given, and lab emulate wrote no key at {default}" in line
    write_key(tmp_path / "lab.key")
    line = _fails(["run", lab, "--out", out, "--insecure-loopback"], out)
    assert "camera device 63 cannot be opened" in line  # past the key: the run went on
    # never for a robot off loopback
    far = _live_lab(tmp_path, "far", extra='robots = { 2 = "192.168.1.20:47000" }\n')
    line = _fails(["run", far, "--out", out, "--insecure-loopback"], out)
    assert f"{far}: link.robots.2: robot 2 is at 192.168.1.20" in line
    far = _live_lab(tmp_path, "far2", address="10.0.0.5")
    write_key(tmp_path / "far2.key")
    assert "link.address: robot 0 is at 10.0.0.5" in _fails(
        ["run", far, "--out", out, "--insecure-loopback"], out
    )


def test_bad_key_files_are_one_line_and_exit_2_for_run_and_emulate(tmp_path):
    pytest.importorskip("cv2")
    out = tmp_path / "out"
    cases = {"missing.key": None, "empty.key": "", "short.key": "00" * 15, "hex.key": "0x1234"}
    for name, text in cases.items():
        if text is not None:
            (tmp_path / name).write_text(text)
            (tmp_path / name).chmod(0o600)
        lab = _live_lab(tmp_path, name.split(".")[0], extra=f'key_file = "{name}"\n')
        for cmd in (["run", lab, "--out", out], ["emulate", lab, "--duration", 1]):
            line = _fails(cmd, out)
            assert f"{lab}: link.key_file: {tmp_path / name}" in line, line
    assert not list(tmp_path.glob("*.tmp")) and not (tmp_path / "missing.key").exists()


# -- end to end -----------------------------------------------------------------------
def test_rehearsal_under_a_forger_every_forgery_is_dropped_and_the_run_converges(tmp_path):
    """``lab emulate`` of examples/lab-live-rehearsal.toml with a shared key_file, the
    live loop here, and a third socket sending forged datagrams (no key), an earlier
    run's datagrams under the right key (replayed), and truncated and bit-flipped
    copies of them, to every robot throughout."""
    pytest.importorskip("cv2")
    from swarmshaper.lab.config import load_lab
    from swarmshaper.lab.live import run_live

    base = free_port_base(5, start=51400, step=67)
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    key = write_key(tmp_path / "shared.key")
    text = (EX / "lab-live-rehearsal.toml").read_text()
    text = text.replace("port_base = 47000", f"port_base = {base}")
    text = text.replace("127.0.0.1:8090", f"127.0.0.1:{port}")
    text = text.replace('"lab-scenario1.toml"', json.dumps(str(EX / "lab-scenario1.toml")))
    text = text.replace("watchdog_s = 0.5\n", 'watchdog_s = 0.5\nkey_file = "shared.key"\n')
    lab_file = tmp_path / "lab.toml"
    lab_file.write_text(text)

    # an earlier run under the same key (recorded ten minutes ago): resume, wheels, stop
    captured: dict[int, list[bytes]] = {r: [] for r in range(5)}
    old = CommandLink(
        port_base=base,
        key=key,
        first_seq=session_first_seq(time.time() - 600),
        rate_hz=1000.0,
        send_filter=lambda d, to: captured[to[1] - base].append(d) or [],
    )
    old.resume(list(range(5)))
    for _ in range(20):
        for r in range(5):
            old._last_sent.clear()
            old.send_wheels(r, 0.1, -0.1)
    old.emergency_stop(list(range(5)))
    old.close()

    def attack(robot: int) -> list[bytes]:
        rec = captured[robot]
        flipped = [bytes([*d[:20], d[20] ^ 0x10, *d[21:]]) for d in rec[:5]]
        return forgeries(robot) + rec + [d[:-1] for d in rec[:5]] + flipped

    emu = subprocess.Popen(
        [sys.executable, "-m", "swarmshaper.cli", "lab", "emulate", str(lab_file), "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    forger = None
    try:
        line = emu.stderr.readline()  # a key_file is given: no key is written
        assert line.startswith(f"serving http://127.0.0.1:{port}/stream.mjpg"), line
        forger = Forger({r: ("127.0.0.1", base + r) for r in range(5)}, attack).start()
        time.sleep(0.5)  # the robots get forgeries before the run starts, too
        m = run_live(load_lab(lab_file)).metrics
    finally:
        if forger is not None:
            forger.stop()
        emu.send_signal(signal.SIGINT)
        out, err = emu.communicate(timeout=30)
    assert emu.returncode == 0, err
    assert forger.sent >= 5 * len(attack(0)) * 2 and forger.replies == []  # 0 acked
    assert m["end_reason"] == "stop_rule" and m["converged"] is True and m["collisions"] == 0
    assert m["resume_acked"] == [0, 1, 2, 3, 4] and m["stop_acked"] == [0, 1, 2, 3, 4]
    lk = m["link"]
    assert lk["acked"] > 100 and 0.01 < lk["loss"] < 0.12 and lk["bad_tag"] == 0
    emulator = json.loads(out)
    counts = emulator["robots"]
    for c in counts:  # each robot saw (most of) every kind of attack, and dropped it
        assert c["bad_tag"] > 0 and c["malformed"] > 0 and c["stale"] > 0, c
    assert emulator["stopped"] == [True] * 5
    true = np.array(emulator["final_true_poses"])[:, :2]
    d = np.hypot(*(true[1:] - true[0]).T)
    assert np.all(np.abs(d - 0.35) < 0.05), d
