"""``lab run --emulate``: the whole loop on loopback (camera, poses, controller, UDP)."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("cv2")

from udp_ports import free_port_base

from swarmshaper.errors import InputError  # noqa: E402
from swarmshaper.lab.config import lab_from_dict  # noqa: E402
from swarmshaper.lab.run import run_emulated  # noqa: E402
from swarmshaper.tomlfile import read_toml  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
EX = ROOT / "examples"


def _free_port_base(n: int = 4) -> int:
    return free_port_base(n, start=49100, step=37)


def _config(controller: str, n: int, **emulator):
    raw = read_toml(EX / "lab-emulated.toml")
    raw["link"]["port_base"] = _free_port_base(n)
    raw["controller"]["scenario"] = str(EX / controller)
    raw["emulator"].update(emulator)
    return lab_from_dict(raw, EX)


def test_emulated_scenario_1_reaches_the_formation_with_no_collision():
    m = run_emulated(_config("lab-scenario1.toml", 5)).metrics
    assert m["converged"] and m["collisions"] == 0 and m["border_violations"] == 0
    assert m["min_separation"] > 0
    # the poses the controller saw, against the emulator's truth
    assert m["poses"]["pose_error_rms_m"] < 0.002
    assert m["poses"]["pose_error_max_m"] < 0.005
    assert m["poses"]["robot_frames_unseen"] == 0
    # 5 % of the command datagrams are lost on the way
    assert 0.02 < m["link"]["loss"] < 0.1 and m["link"]["acked"] > 0
    # the true followers end within their tolerance of the polygon around the leader
    true = np.array(m["final_true_positions"])
    d = np.hypot(*(true[1:] - true[0]).T)
    assert np.all(np.abs(d - 0.35) < 0.05), d


def test_emulated_path_following_reaches_its_goal():
    # a 640 x 480 camera on the same table (the poses' precision at full size is the
    # Scenario 1 test's; here the follower's path): 2.6x faster, measured
    cam = {"width": 640, "height": 480, "px_per_m": 300.0}
    m = run_emulated(_config("lab-follow.toml", 1, loss=0.0, latency_s=0.0, **cam)).metrics
    assert m["reached"] is True
    true = np.array(m["final_true_positions"])
    assert np.hypot(*(true[0] - [0.5, 1.1])) < 0.05


def test_a_controller_that_does_not_validate_is_refused(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(
        (EX / "lab-scenario1.toml").read_text().replace("corner_range = 0.35", "corner_range = -1")
    )
    raw = read_toml(EX / "lab-emulated.toml")
    raw["controller"]["scenario"] = str(bad)
    with pytest.raises(InputError) as e:
        run_emulated(lab_from_dict(raw, EX))
    assert e.value.field.startswith("controller.scenario (bad.toml): formation.corner_range")


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "swarmshaper.cli", *map(str, args)], capture_output=True, text=True
    )


def test_lab_run_cli_json_and_bad_input(tmp_path):
    base = _free_port_base(5)
    text = (EX / "lab-emulated.toml").read_text()
    text = text.replace("port_base = 47000", f"port_base = {base}")
    text = text.replace(
        'scenario = "lab-scenario1.toml"', f'scenario = "{EX / "lab-scenario1.toml"}"'
    )
    lab = tmp_path / "lab.toml"
    lab.write_text(text)
    p = _cli("lab", "run", lab, "--emulate", "--json", "--out", tmp_path / "run")
    assert p.returncode == 0, p.stderr
    m = json.loads(p.stdout)
    for f in ("summary.json", "recording.npz", "trajectories.png", "run.gif"):
        assert (tmp_path / "run" / f).stat().st_size > 0
    assert m["converged"] and m["collisions"] == 0 and "link" in m and "poses" in m
    assert m["resume_acked"] == [0, 1, 2, 3, 4] and m["link"]["bad_tag"] == 0
    # without --emulate: the live loop, whose camera (device 0 here) cannot be opened
    from swarmshaper.lab.keyfile import write_key

    write_key(tmp_path / "lab.key")  # where lab emulate writes one, for --insecure-loopback
    p = _cli("lab", "run", lab, "--out", tmp_path / "live", "--insecure-loopback")
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert "camera device 0 cannot be opened" in p.stderr and not (tmp_path / "live").exists()
    # a port in use
    hold = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    hold.bind(("127.0.0.1", base))
    try:
        p = _cli("lab", "run", lab, "--emulate", "--json")
    finally:
        hold.close()
    assert p.returncode == 2 and p.stdout == ""
    assert "cannot bind" in p.stderr and len(p.stderr.strip().splitlines()) == 1


def test_markers_robots_map_the_markers_to_robots(tmp_path):
    raw = read_toml(EX / "lab-emulated.toml")
    raw["link"]["port_base"] = _free_port_base(5)
    raw["controller"]["scenario"] = str(EX / "lab-scenario1.toml")
    raw["markers"]["robots"] = {"7": 0, "8": 1, "9": 2, "10": 3}  # robot 4 has none
    with pytest.raises(InputError, match="no marker for robot 4"):
        run_emulated(lab_from_dict(raw, EX))
    # one robot carrying marker 12: seen in every frame of a short run
    follow = (EX / "lab-follow.toml").read_text().replace("t_max = 120.0", "t_max = 2.0")
    assert "t_max = 2.0" in follow
    (tmp_path / "follow-short.toml").write_text(follow)
    raw["controller"]["scenario"] = str(tmp_path / "follow-short.toml")
    raw["markers"]["robots"] = {"12": 0}
    raw["emulator"].update(loss=0.0, latency_s=0.0)
    m = run_emulated(lab_from_dict(raw, EX)).metrics
    assert m["sim_time"] == pytest.approx(2.0, abs=0.1)
    assert m["poses"]["robot_frames_unseen"] == 0
    assert m["poses"]["pose_error_max_m"] < 0.005
