"""``lab run`` without ``--emulate``: the live loop on the wall clock, against
``lab emulate`` (UDP robots and an MJPEG stream), a folder of frames with
recording robots, its bad input and its overrun counter."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("cv2")

from click.testing import CliRunner  # noqa: E402
from udp_ports import free_port_base  # noqa: E402

from swarmshaper.lab.camera import FileFrames, frames  # noqa: E402
from swarmshaper.lab.cli import lab  # noqa: E402
from swarmshaper.lab.config import aruco_dictionary, lab_from_dict, load_lab  # noqa: E402
from swarmshaper.lab.live import Pacer, run_live  # noqa: E402
from swarmshaper.lab.protocol import RobotReceiver, decode  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
EX = ROOT / "examples"
REF = {40: (0.05, 0.05), 41: (1.95, 0.05), 42: (1.95, 1.45), 43: (0.05, 1.45)}
CLIP = 0.03  # [link] max_speed of the open-loop runs (the robots' limit is 0.1 m/s)
KEY = bytes(range(100, 132))  # the link's key in the runs with test robots


def _free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start_poses() -> np.ndarray:
    from swarmshaper.build import build_simulation

    return build_simulation(EX / "lab-scenario1.toml").world.state[:, :3].copy()


def _write_frames(folder: Path, count: int, robots: bool = True, refs=REF) -> Path:
    """``count`` PNGs of the table: the references and (optionally) Scenario 1's
    robots at their start poses, standing still."""
    import cv2

    from swarmshaper.lab.render import FrameCamera, render_frame

    folder.mkdir(parents=True, exist_ok=True)
    d = aruco_dictionary("DICT_4X4_50")
    cam = FrameCamera(width=800, height=600, px_per_m=380.0, centre=(1.0, 0.75), noise=1.0)
    markers = [(i, x, y, 0.0) for i, (x, y) in refs.items()]
    if robots:
        markers += [(u + 1, *map(float, p)) for u, p in enumerate(_start_poses())]
    rng = np.random.default_rng(0)
    for k in range(count):
        cv2.imwrite(str(folder / f"f{k:03d}.png"), render_frame(cam, markers, 0.07, d, rng))
    return folder


def _lab(source, port_base: int, key_file: Path | None = None, **camera) -> dict:
    src = source if isinstance(source, int) else str(source)
    link = {"port_base": port_base, "max_speed": CLIP}
    if key_file is not None:
        link["key_file"] = str(key_file)
    return {
        "camera": {"source": src, "fps": 20.0, "startup_s": 1.0, **camera},
        "markers": {"size_m": 0.07},
        "calibration": {"reference": {str(k): list(v) for k, v in REF.items()}, "frames": 3},
        "link": link,
        "controller": {"scenario": str(EX / "lab-scenario1.toml")},
    }


def _leading_resumes(kinds: list[str]) -> list[str]:
    """``kinds`` with its session start (one resume, or more if one was slow to be
    acked on a busy machine) replaced by one ``"resume"``."""
    k = 0
    while k < len(kinds) and kinds[k] == "resume":
        k += 1
    assert k >= 1, kinds
    return ["resume"] + kinds[k:]


class Robots:
    """Five robots on loopback that record every message and ack it (a thread)."""

    def __init__(self, port_base: int, n: int = 5) -> None:
        self.socks = []
        for i in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", port_base + i))
            self.socks.append(s)
        self.receivers = [RobotReceiver(i, KEY, watchdog=0.5, max_speed=1.0) for i in range(n)]
        self.got: list[list] = [[] for _ in range(n)]
        self._run = True
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        import select

        while self._run:
            ready, _, _ = select.select(self.socks, [], [], 0.01)
            for s in ready:
                i = self.socks.index(s)
                data, sender = s.recvfrom(64)
                self.got[i].append(decode(data, KEY))
                ack = self.receivers[i].reply(data, time.monotonic())
                if ack is not None:
                    s.sendto(ack, sender)

    def close(self) -> None:
        time.sleep(0.1)  # the last stops are on their way
        self._run = False
        self._thread.join()
        for s in self.socks:
            s.close()


@pytest.fixture(scope="module")
def still_frames(tmp_path_factory) -> Path:
    return _write_frames(tmp_path_factory.mktemp("still") / "frames", 24)


def test_rehearsal_scenario_1_live_against_lab_emulate(tmp_path):
    """``lab emulate`` in a subprocess (UDP robots, MJPEG stream), the live loop here:
    real sockets, real time, a real stream decode.  The lab has no key_file:
    ``lab emulate`` writes a fresh key beside it, which the live loop reads
    with --insecure-loopback."""
    base, port = free_port_base(5, start=49300, step=41), _free_tcp_port()
    text = (EX / "lab-live-rehearsal.toml").read_text()
    text = text.replace("port_base = 47000", f"port_base = {base}")
    text = text.replace("127.0.0.1:8090", f"127.0.0.1:{port}")
    text = text.replace('"lab-scenario1.toml"', json.dumps(str(EX / "lab-scenario1.toml")))
    lab_file = tmp_path / "lab.toml"
    lab_file.write_text(text)
    emu = subprocess.Popen(
        [sys.executable, "-m", "swarmshaper.cli", "lab", "emulate", str(lab_file), "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = emu.stderr.readline()
        assert line.startswith(f"wrote a fresh link key to {tmp_path / 'lab.key'} (mode 0600)")
        line = emu.stderr.readline()
        assert line.startswith(f"serving http://127.0.0.1:{port}/stream.mjpg"), line
        assert (tmp_path / "lab.key").stat().st_mode & 0o777 == 0o600
        m = run_live(load_lab(lab_file), insecure_loopback=True).metrics
    finally:
        emu.send_signal(signal.SIGINT)
        out, err = emu.communicate(timeout=20)
    assert emu.returncode == 0, err
    assert m["emulated"] is False and m["end_reason"] == "stop_rule"
    assert m["converged"] is True and m["collisions"] == 0 and m["border_violations"] == 0
    assert m["min_body_gap"] > 0.01
    # the controller started from the measured poses: the emulator's start, to 5 mm
    start = np.array(m["start_poses"])
    assert np.abs(start[:, :2] - _start_poses()[:, :2]).max() < 0.005
    # the emulator's robots lose 5 % of the datagrams they read; acks come in ms
    lk = m["link"]
    assert 0.01 < lk["loss"] < 0.12 and lk["acked"] > 100 and lk["malformed"] == 0
    assert lk["bad_tag"] == 0 and m["resume_acked"] == [0, 1, 2, 3, 4]
    # bounds a loaded machine keeps too (the same run has a 10-14 ms step when idle)
    assert lk["latency_median_ms"] < 100.0
    steps = m["steps"]
    # overruns and the wall time depend on the machine's load: counted, and paced on
    # the wall clock (never faster than its 50 ms period)
    assert 0 <= m["overruns"] <= steps and m["camera"]["live"] is True
    assert m["wall_time_s"] >= steps * 0.05 * 0.95
    emulator = json.loads(out)
    # the emergency stop arrived: acked, and latched by every emulated robot
    assert m["stop_acked"] == [0, 1, 2, 3, 4]
    assert emulator["clients"] == 1 and emulator["stopped"] == [True] * 5
    true = np.array(emulator["final_true_poses"])[:, :2]
    d = np.hypot(*(true[1:] - true[0]).T)
    assert np.all(np.abs(d - 0.35) < 0.05), d


def test_folder_open_loop_commands_are_clipped_and_end_with_the_stop(still_frames):
    base = free_port_base(5, start=49500, step=43)
    robots = Robots(base)
    try:
        m = run_live(lab_from_dict(_lab(still_frames, base)), key=KEY).metrics
    finally:
        robots.close()
    assert m["end_reason"] == "source_ended" and m["emulated"] is False
    cam = m["camera"]
    # 24 frames: one calibrates, one finds the robots, 22 are the run's
    assert (cam["calibration_frames"], cam["startup_frames"], cam["frames"]) == (1, 1, 22)
    # every robot is seen in every frame; the 5 are the last tick's, which found no frame
    assert cam["live"] is False and cam["robot_frames_unseen"] == 5
    assert m["converged"] is False  # the robots in the frames never move
    # overruns depend on the machine's load (a test must not): only counted, within range
    assert 0 <= m["overruns"] <= m["steps"]
    assert m["link"]["clipped"] > 0 and m["link"]["loss"] == 0.0
    assert m["link"]["rate_limited"] == 0  # a quick step after a slow one waits instead
    assert m["stop_acked"] == [0, 1, 2, 3, 4]
    for i, got in enumerate(robots.got):
        kinds = _leading_resumes([g.kind for g in got])
        assert kinds[0] == "resume" and kinds[-3:] == ["stop"] * 3, kinds
        wheels = np.array([(g.left, g.right) for g in got if g.kind == "wheels"])
        assert len(wheels) == 23  # one per step, the last one's step ending the run
        assert np.abs(wheels).max() <= CLIP + 1e-7
        if i > 0:  # the followers drive at the clip limit; the leader stands
            assert np.isclose(np.abs(wheels).max(), CLIP, atol=1e-7)
        else:
            assert np.abs(wheels).max() < 1e-6
        assert robots.receivers[i].stopped  # latched


class SlowFrames(FileFrames):
    """A folder read 80 ms a frame: slower than the 50 ms control period."""

    def next(self, timeout=None):
        time.sleep(0.08)
        return super().next(timeout)


def test_a_slow_frame_source_counts_overruns(still_frames):
    base = free_port_base(5, start=49700, step=47)
    src = SlowFrames(frames(str(still_frames)))
    m = run_live(lab_from_dict(_lab(still_frames, base)), source=src, key=KEY).metrics
    assert m["end_reason"] == "source_ended" and m["camera"]["frames"] == 22
    assert m["resume_acked"] == []  # no robot listens
    # every step but the first finds its tick already past
    assert m["overruns"] >= 21


def test_pacer_counts_overruns_and_never_sleeps_negative():
    t = [0.0]
    slept = []

    class Frames:
        live, ended = False, False

        def __init__(self, costs):
            self.costs = list(costs)

        def next(self, timeout=None):
            t[0] += self.costs.pop(0)
            return np.zeros((2, 2))

    def sleep(s):
        assert s >= 0
        slept.append(s)
        t[0] += s

    # frames cost 10, 70 (the step overruns its 50 ms period), 10 and 10 ms
    p = Pacer(Frames([0.01, 0.07, 0.01, 0.01]), clock=lambda: t[0], sleep=sleep)
    p.start()
    ticks = []
    for _ in range(4):
        p(0.05)
        ticks.append(round(p.next_tick, 6))
    assert p.overruns == 1 and p.steps == 4
    # on time: sleep to the tick; late: start again from then, no catching up
    assert ticks == [0.05, 0.1, 0.17, 0.22]
    assert slept == pytest.approx([0.05, 0.04, 0.04])
    # commands closer than the link's rate limit allows wait for it
    sent = []  # the link's last send; every robot free again 20 ms after it

    def ready_at():
        return sent[-1] + 0.02 if sent else None

    p = Pacer(Frames([]), clock=lambda: t[0], sleep=sleep, ready_at=ready_at)
    t[0], slept[:] = 1.0, []
    p.before_send()
    sent.append(t[0])
    t[0] += 0.005
    p.before_send()
    assert p.send_waits == 1 and t[0] == pytest.approx(1.0201)
    sent.append(t[0])
    t[0] += 0.05
    p.before_send()
    assert p.send_waits == 1


def _fails(args, out: Path) -> str:
    res = CliRunner().invoke(lab, [str(a) for a in args])
    assert res.exit_code == 2, (res.output, res.exception)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr
    assert res.stdout == "" and not out.exists()
    return lines[0]


def _lab_file(tmp_path: Path, name: str, raw: dict) -> Path:
    """``raw`` (tables of strings, numbers and one level of inline tables) as TOML."""

    def value(v):
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + " }"
        return json.dumps(v)  # strings, numbers and lists of numbers are TOML too

    lines = []
    for table, keys in raw.items():
        lines += [f"[{table}]", *(f"{k} = {value(v)}" for k, v in keys.items()), ""]
    p = tmp_path / f"{name}.toml"
    p.write_text("\n".join(lines))
    return p


def test_bad_input_is_one_line_and_exit_2(tmp_path, still_frames):
    from swarmshaper.lab.keyfile import write_key

    base = free_port_base(5, start=49900, step=53)
    out = tmp_path / "out"
    key_file = tmp_path / "link.key"
    write_key(key_file)

    def run(name, source, **camera):
        f = _lab_file(tmp_path, name, _lab(source, base, key_file, **camera))
        return _fails(["run", f, "--json", "--out", out], out)

    assert "camera device 63 cannot be opened" in run("device", 63)
    (tmp_path / "bad.mp4").write_bytes(b"not a video at all" * 100)
    assert "'bad.mp4' cannot be opened as a video" in run("video", tmp_path / "bad.mp4")
    (tmp_path / "empty").mkdir()
    assert "'empty' holds no image" in run("empty", tmp_path / "empty")
    url = f"http://127.0.0.1:{_free_tcp_port()}/stream.mjpg"
    assert f"the stream {url} cannot be opened" in run("stream", url)
    no43 = {k: v for k, v in REF.items() if k != 43}
    _write_frames(tmp_path / "no43", 4, refs=no43)
    assert "reference markers [43] are missing from the first frames" in run(
        "missing", tmp_path / "no43"
    )
    _write_frames(tmp_path / "norobots", 12, robots=False)
    line = run("unseen", tmp_path / "norobots", startup_s=0.25)
    assert "robots [0, 1, 2, 3, 4] (markers [1, 2, 3, 4, 5]) were not seen within 0.25 s" in line
    line = run("ran-out", tmp_path / "norobots", startup_s=5.0)
    assert "were not seen before the source ran out of frames" in line
    # lab emulate: a robot's UDP port, or the stream's port, in use
    raw = _lab(still_frames, base)
    raw["camera"]["source"] = f"http://127.0.0.1:{_free_tcp_port()}/stream.mjpg"
    f = _lab_file(tmp_path, "emulate", raw)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as hold:
        hold.bind(("127.0.0.1", base + 2))
        assert f"cannot bind 127.0.0.1:{base + 2}" in _fails(["emulate", f], out)
    assert not (tmp_path / "emulate.key").exists()  # no key written on bad input
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as hold:
        hold.bind(("127.0.0.1", 0))
        hold.listen()
        busy = hold.getsockname()[1]
        line = _fails(["emulate", f, "--port", busy, "--duration", 1], out)
        assert f"--port: cannot bind 127.0.0.1:{busy}" in line


class InterruptedFrames(FileFrames):
    """Ctrl-C arrives while the 8th frame is read."""

    def next(self, timeout=None):
        if self.count == 7:
            raise KeyboardInterrupt
        return super().next(timeout)


def test_ctrl_c_ends_the_run_with_the_emergency_stop(still_frames):
    base = free_port_base(5, start=50100, step=59)
    robots = Robots(base)
    try:
        src = InterruptedFrames(frames(str(still_frames)))
        m = run_live(lab_from_dict(_lab(still_frames, base)), source=src, key=KEY).metrics
    finally:
        robots.close()
    assert m["end_reason"] == "interrupted" and m["stop_acked"] == [0, 1, 2, 3, 4]
    # calibration and start-up took frames 1 and 2; steps on frames 3..7, then Ctrl-C
    assert m["camera"]["frames"] == 5
    for i, got in enumerate(robots.got):
        kinds = _leading_resumes([g.kind for g in got])
        assert kinds == ["resume"] + ["wheels"] * 6 + ["stop"] * 3, (i, kinds)
        assert robots.receivers[i].stopped


def test_a_slow_send_loop_never_has_the_next_step_dropped_by_the_rate_limit():
    """The pacer waits for the link's latest robot, not its first: last step the
    send loop reached robot 4 later (a loaded machine) than it will this step."""
    from swarmshaper.lab.link import CommandLink

    now = [0.0]
    clock = lambda: now[0]  # noqa: E731

    def sleep(dt):
        now[0] += dt

    link = CommandLink(
        port_base=free_port_base(5, start=50400, step=61), rate_hz=20.0, clock=clock, key=KEY
    )
    try:
        pacer = Pacer(None, clock, sleep, ready_at=link.ready_at)
        pacer.before_send()  # nothing sent yet: no wait
        assert pacer.send_waits == 0 and now[0] == 0.0
        for robot in range(5):  # a slow loop: 4 ms from robot 0 to robot 4
            assert link.send_wheels(robot, 0.1, 0.1)
            now[0] += 0.001
        now[0] = 0.05  # the next tick, exactly one period after robot 0's send
        pacer.before_send()
        assert pacer.send_waits == 1 and now[0] >= 0.004 + 0.05
        assert all(link.send_wheels(robot, 0.1, 0.1) for robot in range(5))  # a fast loop
        assert link.stats.rate_limited == 0
    finally:
        link.close()
