"""The lab bridge's pose extraction: rendered frames against the emulator's true poses."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import cli_in_process

cv2 = pytest.importorskip("cv2")

from swarmshaper.errors import InputError  # noqa: E402
from swarmshaper.lab.config import aruco_dictionary, lab_from_dict  # noqa: E402
from swarmshaper.lab.poses import (  # noqa: E402
    PoseTracker,
    calibrate,
    detect_markers,
    load_homography,
    save_homography,
)
from swarmshaper.lab.render import FrameCamera, marker_corners, render_frame  # noqa: E402

DICT = aruco_dictionary("DICT_4X4_50")
REF = {40: (0.05, 0.05), 41: (1.95, 0.05), 42: (1.95, 1.45), 43: (0.05, 1.45)}
SIZE = 0.08


def _robots(rng, k=5):
    out: list[tuple[int, float, float, float]] = []
    while len(out) < k:
        p = rng.uniform([0.3, 0.3], [1.7, 1.2])
        if all(np.hypot(p[0] - q[1], p[1] - q[2]) > 0.2 for q in out):
            out.append((len(out) + 1, float(p[0]), float(p[1]), float(rng.uniform(-np.pi, np.pi))))
    return out


def _errors(camera: FrameCamera, trials: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    pos, head, missed, total = [], [], 0, 0
    for _ in range(trials):
        robots = _robots(rng)
        frame = render_frame(
            camera, [(i, x, y, 0.0) for i, (x, y) in REF.items()] + robots, SIZE, DICT, rng
        )
        dets = detect_markers(frame, DICT)
        h = calibrate(dets, REF)
        poses = {p.id: p for p in PoseTracker(0.5, reference=set(REF)).update(dets, h, 0.0)}
        for i, x, y, hd in robots:
            total += 1
            if i not in poses:
                missed += 1
                continue
            p = poses[i]
            pos.append(np.hypot(p.x - x, p.y - y))
            head.append(abs((p.heading - hd + np.pi) % (2 * np.pi) - np.pi))
    return np.array(pos), np.degrees(np.array(head)), missed / total


# the stated bounds (docs/lab.md): largest position error in pixels and metres,
# largest heading error in degrees, and the share of markers found
CASES = {
    "default 1280 x 960, noise 2, blur 0.8": (FrameCamera(), 2.0, 1.5, 1.0),
    "640 x 480, noise 4, blur 1.0": (
        FrameCamera(width=640, height=480, px_per_m=280.0, noise=4.0, blur=1.0),
        2.0,
        7.0,
        0.9,
    ),
    "1920 x 1440, noise 6, blur 1.2": (
        FrameCamera(width=1920, height=1440, px_per_m=840.0, noise=6.0, blur=1.2),
        2.0,
        1.0,
        1.0,
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_poses_of_rendered_frames_are_within_the_stated_bounds(case):
    camera, px_bound, deg_bound, found = CASES[case]
    pos, head, miss = _errors(camera, trials=12)
    assert 1.0 - miss >= found, miss
    assert pos.max() * camera.px_per_m <= px_bound, pos.max() * camera.px_per_m
    assert pos.max() <= px_bound / camera.px_per_m
    assert head.max() <= deg_bound, head.max()


def test_heading_is_along_the_markers_own_x_axis():
    camera = FrameCamera(noise=0.0)
    rng = np.random.default_rng(1)
    for hd in (0.0, 0.5 * np.pi, np.pi - 0.1, -2.0):
        frame = render_frame(
            camera,
            [*[(i, x, y, 0.0) for i, (x, y) in REF.items()], (7, 1.0, 0.7, hd)],
            SIZE,
            DICT,
            rng,
        )
        dets = detect_markers(frame, DICT)
        h = calibrate(dets, REF)
        (p,) = PoseTracker(1.0, reference=set(REF)).update(dets, h, 0.0)
        assert abs((p.heading - hd + np.pi) % (2 * np.pi) - np.pi) < np.radians(1.0)
        # and the detected top-left -> top-right corners are the printed ones
        d = next(d for d in dets if d.id == 7)
        want = camera.to_pixel(marker_corners(1.0, 0.7, hd, SIZE))
        np.testing.assert_allclose(d.corners, want, atol=1.5)


def test_a_robot_not_seen_keeps_its_pose_then_is_lost():
    camera = FrameCamera()
    rng = np.random.default_rng(2)
    refs = [(i, x, y, 0.0) for i, (x, y) in REF.items()]
    f0 = render_frame(camera, [*refs, (3, 1.0, 0.7, 0.3)], SIZE, DICT, rng)
    f1 = render_frame(camera, refs, SIZE, DICT, rng)
    h = calibrate(detect_markers(f0, DICT), REF)
    tr = PoseTracker(0.5, reference=set(REF))
    (a,) = tr.update(detect_markers(f0, DICT), h, 0.0)
    (b,) = tr.update(detect_markers(f1, DICT), h, 0.4)
    (c,) = tr.update(detect_markers(f1, DICT), h, 0.6)
    assert a.seen and not a.lost
    assert not b.seen and not b.lost and (b.x, b.y, b.time) == (a.x, a.y, 0.0)
    assert not c.seen and c.lost


def test_calibration_refuses_missing_and_collinear_references():
    camera = FrameCamera()
    rng = np.random.default_rng(3)
    three = [(i, x, y, 0.0) for i, (x, y) in list(REF.items())[:3]]
    dets = detect_markers(render_frame(camera, three, SIZE, DICT, rng), DICT)
    with pytest.raises(InputError, match=r"\[43\] are missing"):
        calibrate(dets, REF)
    line = {40: (0.2, 0.2), 41: (0.6, 0.6), 42: (1.0, 1.0), 43: (1.4, 1.4)}
    dets = detect_markers(
        render_frame(camera, [(i, x, y, 0.0) for i, (x, y) in line.items()], SIZE, DICT, rng), DICT
    )
    with pytest.raises(InputError, match="collinear"):
        calibrate(dets, line)


def test_saved_calibration_round_trip(tmp_path):
    h = np.array([[0.002, 0.0, -1.0], [0.0, -0.002, 1.0], [0.0, 0.0, 1.0]])
    f = tmp_path / "calib.json"
    f.write_text(save_homography(h))
    np.testing.assert_array_equal(load_homography(f), h)
    f.write_text('{"pixel_to_world": [[1, 0], [0, 1]]}')
    with pytest.raises(InputError, match="3 x 3"):
        load_homography(f)


@pytest.mark.parametrize(
    ("table", "field"),
    [
        (
            {
                "camera": {"source": "f"},
                "markers": {"dictionary": "DICT_9X9_1"},
                "calibration": {"reference": {}},
            },
            "markers.dictionary",
        ),
        ({"camera": {"source": "f"}}, "calibration"),
        ({"camera": {"source": "f", "fps": "30"}, "calibration": {"file": "c.json"}}, "camera.fps"),
        (
            {"camera": {"source": "f"}, "calibration": {"reference": {"40": [0.0, 0.0]}}},
            "calibration.reference",
        ),
        (
            {"camera": {"source": "f"}, "calibration": {"reference": {"x": [0.0, 0.0]}}},
            "calibration.reference.x",
        ),
        ({"calibration": {"file": "c.json"}}, "camera"),
    ],
)
def test_bad_lab_tables(table, field):
    with pytest.raises(InputError) as e:
        lab_from_dict(table)
    assert e.value.field == field, e.value


def _lab(tmp_path: Path, source: str, **extra) -> Path:
    ref = ", ".join(f"{i} = [{x}, {y}]" for i, (x, y) in REF.items())
    text = (
        f'[camera]\nsource = "{source}"\nfps = 10.0\n'
        f'[markers]\ndictionary = "DICT_4X4_50"\nsize_m = {SIZE}\n'
        f"[calibration]\nreference = {{ {ref} }}\n"
    )
    for k, v in extra.items():
        text = text.replace(k, v)
    f = tmp_path / "lab.toml"
    f.write_text(text)
    return f


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "swarmshaper.cli", *map(str, args)], capture_output=True, text=True
    )


def test_lab_poses_prints_one_json_object_per_frame(tmp_path):
    camera = FrameCamera()
    rng = np.random.default_rng(4)
    folder = tmp_path / "frames"
    folder.mkdir()
    truth = []
    for k in range(3):
        robots = [(1, 0.5 + 0.1 * k, 0.6, 0.2 * k), (2, 1.4, 0.9 - 0.05 * k, -1.0)]
        truth.append(robots)
        frame = render_frame(
            camera, [(i, x, y, 0.0) for i, (x, y) in REF.items()] + robots, SIZE, DICT, rng
        )
        cv2.imwrite(str(folder / f"f{k:03d}.png"), frame)
    lab = _lab(tmp_path, "frames")
    p = _cli(
        "lab", "poses", folder, "--lab", lab, "--json", "--save-calibration", tmp_path / "c.json"
    )
    assert p.returncode == 0, p.stderr
    lines = [json.loads(s) for s in p.stdout.splitlines()]
    assert [r["frame"] for r in lines] == [0, 1, 2]
    assert [r["time"] for r in lines] == [0.0, 0.1, 0.2]
    for rec, robots in zip(lines, truth, strict=True):
        got = {r["id"]: r for r in rec["robots"]}
        assert set(got) == {1, 2}  # the reference markers are not robots
        for i, x, y, hd in robots:
            assert abs(got[i]["x"] - x) < 0.004 and abs(got[i]["y"] - y) < 0.004
            assert abs((got[i]["heading"] - hd + np.pi) % (2 * np.pi) - np.pi) < np.radians(1.5)
    assert load_homography(tmp_path / "c.json").shape == (3, 3)


@pytest.mark.parametrize(
    ("setup", "problem"),
    [
        ("empty-folder", "holds no image"),
        ("no-video", "cannot be opened as a video"),
        ("missing-refs", "are missing from the first frames"),
        ("bad-dictionary", "unknown marker dictionary"),
    ],
)
def test_lab_poses_bad_input_is_one_line_and_exit_2(tmp_path, setup, problem):
    folder = tmp_path / "frames"
    folder.mkdir()
    source = folder
    lab = _lab(tmp_path, "frames")
    if setup == "no-video":
        source = tmp_path / "clip.mp4"
        source.write_bytes(b"not a video")
    elif setup == "missing-refs":
        frame = render_frame(
            FrameCamera(), [(40, 0.05, 0.05, 0.0)], SIZE, DICT, np.random.default_rng(0)
        )
        cv2.imwrite(str(folder / "a.png"), frame)
    elif setup == "bad-dictionary":
        lab = _lab(tmp_path, "frames", DICT_4X4_50="DICT_4X4_77")
    p = cli_in_process("lab", "poses", source, "--lab", lab, "--json")
    assert p.returncode == 2, p.stderr
    assert p.stdout == ""
    err = p.stderr.strip().splitlines()
    assert len(err) == 1 and problem in err[0], err


def test_marker_sheet_prints_every_marker_at_its_size(tmp_path):
    lab = _lab(tmp_path, "frames")
    out = tmp_path / "sheet.png"
    p = _cli("lab", "markers", "--lab", lab, "--robots", "3", "--dpi", "200", "--out", out)
    assert p.returncode == 0, p.stderr
    dets = detect_markers(cv2.imread(str(out), cv2.IMREAD_GRAYSCALE), DICT)
    assert [d.id for d in dets] == [1, 2, 3, 40, 41, 42, 43]
    want = SIZE / 0.0254 * 200  # dots for the black square at 200 dpi
    assert all(abs(d.size_px - want) < 2.0 for d in dets), [d.size_px for d in dets]
    p = _cli("lab", "markers", "--lab", lab, "--out", tmp_path / "sheet.pdf")
    assert p.returncode == 2 and "must end in .png" in p.stderr
