"""Hostile input on the lab, viewer and recording side (issue 22, part 3).

The promise: one line on stderr, ``error: FILE: FIELD: PROBLEM``, exit code 2,
nothing written; the Python API raises :class:`InputError` naming the argument.
One class of bad input per section, numbered as in the issue.  The CLI runs in
this process (``conftest.cli_in_process``) except where what a C library
writes to file descriptor 2 is the point: those run in a real subprocess.
"""

from __future__ import annotations

import importlib.util
import json
import os
import struct
import subprocess
import sys
import warnings
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest
from conftest import cli_in_process
from PIL import Image

from swarmshaper.engine.recorder import Recording
from swarmshaper.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
EX = ROOT / "examples"
REF = {40: (0.05, 0.05), 41: (1.95, 0.05), 42: (1.95, 1.45), 43: (0.05, 1.45)}
SIZE = 0.08  # marker side (m): 22 px in the small test camera

needs_cv2 = pytest.mark.skipif(
    importlib.util.find_spec("cv2") is None, reason="the lab needs opencv (pip install '.[lab]')"
)


# -- helpers ----------------------------------------------------------------------------------
def refused(res, field: str, file: str | None = None, *, stdout: str | None = "") -> str:
    """Check the bad-input contract on a CLI result; return the error line."""
    assert res.returncode == 2, (res.returncode, res.stdout, res.stderr)
    lines = res.stderr.splitlines()
    assert len(lines) == 1, res.stderr
    line = lines[0]
    assert line.startswith("error: ") and "Traceback" not in res.stderr, line
    assert f": {field}: " in line or line.startswith(f"error: {field}: "), line
    if file is not None:
        assert line.startswith(f"error: {file}: {field}: "), line
    if stdout is not None:
        assert res.stdout == stdout
    return line


def run_cli(*args, env: dict | None = None) -> subprocess.CompletedProcess:
    """``swarmshaper ARGS`` in a real process: what C libraries write to fd 2 shows."""
    full = dict(os.environ, **(env or {}))
    return subprocess.run(
        [sys.executable, "-m", "swarmshaper.cli", *map(str, args)],
        capture_output=True,
        text=True,
        env=full,
        timeout=120,
    )


def tree(d: Path) -> list[str]:
    return sorted(str(p.relative_to(d)) for p in d.rglob("*"))


def recording(n_samples: int = 6, formation=None, t_end: float = 1.0) -> Recording:
    """Two robots moving right; ``n_samples`` samples from 0 to ``t_end``."""
    times = np.linspace(0.0, t_end, n_samples) if n_samples > 1 else np.zeros(1)
    pos = np.concatenate([[[t, 0.0], [t, 1.0]] for t in times]).reshape(-1, 2)
    return Recording(
        dt=0.1,
        times=times,
        sample_offsets=np.arange(n_samples + 1, dtype=np.int64) * 2,
        sample_uid=np.tile(np.arange(2, dtype=np.int64), n_samples),
        sample_pos=pos,
        sample_claim=np.tile(np.array([0, 1], np.int64), n_samples),
        sample_heading=np.empty(0),
        sample_wheels=np.empty((0, 2)),
        uid_role=np.zeros(2, np.int8),
        uid_radius=np.full(2, 0.1),
        series={"step_times": times.copy(), "formation_error": np.exp(-times)},
        events=np.empty((0, 5), np.int64),
        formation=np.array([[0.0, 0.0], [0.0, 1.0]]) if formation is None else formation,
        meta={"scenario": "hostile", "protocol": "none", "seed": 0, "sensing_range": 5.0},
    )


def npz_with(path: Path, good: Path, **arrays) -> Path:
    """``good`` with some arrays replaced (None: removed)."""
    with np.load(good) as z:
        data = {k: z[k] for k in z.files}
    for k, v in arrays.items():
        if v is None:
            data.pop(k, None)
        else:
            data[k] = v
    np.savez_compressed(path, **data)
    return path


def meta_of(good: Path) -> dict:
    with np.load(good) as z:
        return json.loads(str(z["meta"]))


def png_claiming(path: Path, width: int, height: int) -> None:
    """A tiny PNG whose header claims ``width`` x ``height`` pixels."""
    Image.new("L", (1, 1), 255).save(path)
    data = bytearray(path.read_bytes())
    ihdr = struct.pack(">II", width, height) + bytes(data[24:29])
    data[16:29] = ihdr
    data[29:33] = struct.pack(">I", zlib.crc32(b"IHDR" + ihdr))
    path.write_bytes(bytes(data))


def render_frames(folder: Path, count: int, robots=((1, 0.6, 0.7, 0.0),)) -> list[Path]:
    """``count`` PNG frames of the reference markers and ``robots`` (a small camera)."""
    import cv2

    from swarmshaper.lab.config import aruco_dictionary
    from swarmshaper.lab.render import FrameCamera, render_frame

    folder.mkdir(parents=True, exist_ok=True)
    cam = FrameCamera(width=640, height=480, px_per_m=280.0)
    markers = [(i, x, y, 0.0) for i, (x, y) in REF.items()] + list(robots)
    rng = np.random.default_rng(0)
    out = []
    for k in range(count):
        f = folder / f"f{k:03d}.png"
        cv2.imwrite(str(f), render_frame(cam, markers, SIZE, aruco_dictionary("DICT_4X4_50"), rng))
        out.append(f)
    return out


def lab_file(d: Path, name: str = "lab.toml", extra: str = "", frames: int = 10) -> Path:
    ref = ", ".join(f"{i} = [{x}, {y}]" for i, (x, y) in REF.items())
    text = (
        '[camera]\nsource = "frames"\nfps = 10.0\n'
        f'[markers]\ndictionary = "DICT_4X4_50"\nsize_m = {SIZE}\n'
        f"[calibration]\nreference = {{ {ref} }}\nframes = {frames}\n" + extra
    )
    f = d / name
    f.write_text(text)
    return f


def live_lab(d: Path, name: str, link_lines: str = "", address: str = "127.0.0.1") -> Path:
    """The rehearsal lab on camera device 63 (never opened: the link is refused first)."""
    text = (EX / "lab-live-rehearsal.toml").read_text()
    text = text.replace('source = "http://127.0.0.1:8090/stream.mjpg"', "source = 63")
    text = text.replace('"lab-scenario1.toml"', json.dumps(str(EX / "lab-scenario1.toml")))
    text = text.replace('address = "127.0.0.1"', f"address = {json.dumps(address)}")
    text = text.replace("watchdog_s = 0.5\n", "watchdog_s = 0.5\n" + link_lines)
    f = d / name
    f.write_text(text)
    return f


@pytest.fixture(scope="module")
def good_npz(tmp_path_factory) -> Path:
    return recording().save(tmp_path_factory.mktemp("rec") / "good.npz")


# -- 1. animate on a recording whose formation array has an odd shape --------------------------
ODD_FORMATIONS = {
    "flat": np.arange(3.0),
    "three_columns": np.zeros((2, 3)),
    "three_dimensional": np.zeros((2, 2, 2)),
    "text": np.array(["a", "b"]),
    "not_finite": np.array([[0.0, np.nan], [1.0, 1.0]]),
}


@pytest.mark.parametrize("name", sorted(ODD_FORMATIONS))
@pytest.mark.parametrize("command", ["animate", "replay"])
def test_odd_formation_is_one_line_exit_2(tmp_path, good_npz, name, command):
    rec = npz_with(tmp_path / "odd.npz", good_npz, formation=ODD_FORMATIONS[name])
    out = tmp_path / ("odd.gif" if command == "animate" else "odd.html")
    before = tree(tmp_path)
    line = refused(cli_in_process(command, rec, "--out", out), "recording", str(rec))
    assert "'formation'" in line
    assert tree(tmp_path) == before


def test_odd_formation_in_memory_is_refused_by_animate_and_replay(tmp_path):
    from swarmshaper.analysis.animate import animate
    from swarmshaper.analysis.replay import replay

    rec = recording(formation=np.zeros((2, 3)))
    for fn, out in ((animate, tmp_path / "a.gif"), (replay, tmp_path / "a.html")):
        with pytest.raises(InputError) as e:
            fn(rec, out)
        assert e.value.field == "recording" and "'formation'" in e.value.problem
    assert list(tmp_path.iterdir()) == []


# -- 2. lab poses on an image whose header claims a huge size --------------------------------
@needs_cv2
@pytest.mark.parametrize(("w", "h"), [(100_000, 100_000), (10_000, 5_000)], ids=["bomb", "large"])
def test_image_claiming_a_huge_size_is_refused_before_decoding(tmp_path, w, h):
    frames = tmp_path / "frames"
    frames.mkdir()
    png_claiming(frames / "big.png", w, h)
    lab = lab_file(tmp_path)
    line = refused(cli_in_process("lab", "poses", frames, "--lab", lab), "FRAMES")
    assert line.startswith(f"error: {frames / 'big.png'}: FRAMES: ")
    assert "too many" in line and "SWARMSHAPER_MAX_IMAGE_PIXELS" in line


@needs_cv2
def test_the_pixel_limit_is_read_from_the_header_of_real_images_and_videos(tmp_path, monkeypatch):
    import cv2

    render_frames(tmp_path / "frames", 1)  # 640 x 480
    clip = tmp_path / "clip.avi"
    w = cv2.VideoWriter(str(clip), cv2.VideoWriter_fourcc(*"MJPG"), 10, (64, 48))
    for _ in range(3):
        w.write(np.zeros((48, 64, 3), np.uint8))
    w.release()
    lab = lab_file(tmp_path)
    monkeypatch.setenv("SWARMSHAPER_MAX_IMAGE_PIXELS", "1000")
    line = refused(cli_in_process("lab", "poses", tmp_path / "frames", "--lab", lab), "FRAMES")
    assert "640 x 480 = 307200 pixels, too many (limit 1000 pixels" in line
    line = refused(cli_in_process("lab", "poses", clip, "--lab", lab), "FRAMES", str(clip))
    assert "64 x 48 = 3072 pixels, too many" in line


# -- 3. lab poses --save-calibration into a missing folder ------------------------------------
@needs_cv2
def test_save_calibration_into_a_missing_folder_writes_nothing(tmp_path):
    render_frames(tmp_path / "frames", 2)
    lab = lab_file(tmp_path)
    before = tree(tmp_path)
    target = tmp_path / "no" / "such" / "calib.json"
    res = cli_in_process(
        "lab", "poses", tmp_path / "frames", "--lab", lab, "--json", "--save-calibration", target
    )
    line = refused(res, "--save-calibration", str(target))
    assert "does not exist" in line
    assert tree(tmp_path) == before
    # a folder there: refused the same way
    (tmp_path / "adir").mkdir()
    res = cli_in_process(
        "lab", "poses", tmp_path / "frames", "--lab", lab, "--save-calibration", tmp_path / "adir"
    )
    assert "is a directory" in refused(res, "--save-calibration", str(tmp_path / "adir"))


@needs_cv2
def test_save_calibration_is_written_once_every_frame_was_reported(tmp_path):
    from swarmshaper.lab.poses import load_homography

    render_frames(tmp_path / "frames", 3)
    lab = lab_file(tmp_path)
    target = tmp_path / "calib.json"
    res = cli_in_process(
        "lab", "poses", tmp_path / "frames", "--lab", lab, "--json", "--save-calibration", target
    )
    assert res.returncode == 0, res.stderr
    assert [json.loads(s)["frame"] for s in res.stdout.splitlines()] == [0, 1, 2]
    assert load_homography(target).shape == (3, 3)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["calib.json", "frames", "lab.toml"]


@needs_cv2
def test_lab_markers_into_a_missing_folder_names_the_path(tmp_path):
    lab = lab_file(tmp_path)
    before = tree(tmp_path)
    target = tmp_path / "no" / "sheet.png"
    res = cli_in_process("lab", "markers", "--lab", lab, "--robots", "2", "--out", target)
    assert "does not exist" in refused(res, "--out", str(target))
    assert tree(tmp_path) == before


# -- 4. [link] robot addresses that do not resolve, and IPv6 -----------------------------------
@pytest.mark.parametrize(
    ("robots", "problem"),
    [
        ({"1": "[::1]:47000"}, "is an IPv6 address: the link speaks IPv4 only"),
        ({"1": "fe80::1:47000"}, "is an IPv6 address"),
        ({"1": "robot-7.invalid:47000"}, "does not resolve to an IPv4 address"),
        ({"1": "lab..robot:47000"}, "does not resolve to an IPv4 address"),
        ({"1": "1.2.3:47000"}, "is not an IPv4 address (a.b.c.d)"),
        ({"1": "300.1.1.1:47000"}, "is not an IPv4 address"),
        ({"1": "10.0.0.1:47000", "01": "10.0.0.2:47000"}, "robot 1 is given twice"),
        ({"\u00b2": "10.0.0.1:47000"}, "is not a robot uid"),
        ({"1": "10.0.0.1:\u00b2"}, "is not host:port"),
    ],
    ids=[
        "ipv6",
        "ipv6-bare",
        "unresolved",
        "empty-label",
        "short-quad",
        "octet",
        "twice",
        "superscript-uid",
        "superscript-port",
    ],
)
def test_robot_addresses_that_cannot_be_sent_to_are_refused(robots, problem):
    from swarmshaper.lab.run import LinkModel, robot_addresses

    with pytest.raises(InputError) as e:
        robot_addresses(LinkModel(robots=robots))
    assert e.value.field.startswith("link.robots.") and problem in e.value.problem, e.value


def test_robot_addresses_are_resolved_once_to_ipv4():
    from swarmshaper.lab.run import LinkModel, ipv4_host, robot_addresses

    got = robot_addresses(LinkModel(robots={"3": "localhost:5000", "4": "10.0.0.7:5001"}))
    assert got == {3: ("127.0.0.1", 5000), 4: ("10.0.0.7", 5001)}
    for bad in ("::1", "[::1]", "", " 10.0.0.1", "robot-7.invalid"):
        with pytest.raises(InputError) as e:
            ipv4_host(bad, "link.address")
        assert e.value.field == "link.address"


@needs_cv2
@pytest.mark.parametrize(
    ("name", "lines", "address", "field"),
    [
        ("v6", 'robots = { 2 = "[fe80::2]:47000" }\n', "127.0.0.1", "link.robots.2"),
        ("unresolved", 'robots = { 2 = "robot-2.invalid:47000" }\n', "127.0.0.1", "link.robots.2"),
        ("address-v6", "", "::1", "link.address"),
    ],
)
def test_lab_run_refuses_the_address_naming_the_lab_file_and_field(
    tmp_path, name, lines, address, field
):
    lab = live_lab(tmp_path, f"{name}.toml", lines, address)
    out = tmp_path / "out"
    line = refused(cli_in_process("lab", "run", lab, "--out", out), field, str(lab))
    assert "IPv" in line
    assert not out.exists()


# -- 5. error lines that break the promise ------------------------------------------------------
@needs_cv2
def test_ffmpeg_says_nothing_while_a_damaged_video_is_read(tmp_path):
    """A video damaged in its middle: FFmpeg's own decode errors (on fd 2) would come
    before our line."""
    import cv2

    clip = tmp_path / "clip.avi"
    w = cv2.VideoWriter(str(clip), cv2.VideoWriter_fourcc(*"MJPG"), 10, (320, 240))
    rng = np.random.default_rng(0)
    for _ in range(20):
        w.write(rng.integers(0, 255, (240, 320, 3), dtype=np.uint8))
    w.release()
    data = bytearray(clip.read_bytes())
    mid = len(data) // 3
    data[mid : mid + 4000] = bytes(b ^ 0x5A for b in data[mid : mid + 4000])
    clip.write_bytes(bytes(data))
    # the check can fail: read by OpenCV alone, the clip makes FFmpeg talk on stderr
    env = {k: v for k, v in os.environ.items() if k != "OPENCV_FFMPEG_LOGLEVEL"}
    read = "import cv2, sys\ncap = cv2.VideoCapture(sys.argv[1])\nwhile cap.read()[0]: pass\n"
    bare = subprocess.run(
        [sys.executable, "-c", read, str(clip)], capture_output=True, text=True, env=env
    )
    assert "[mjpeg @" in bare.stderr, bare.stderr
    lab = lab_file(tmp_path, frames=20)
    res = run_cli("lab", "poses", clip, "--lab", lab, "--json")
    line = refused(res, "calibration.reference", str(lab))  # noise: no reference marker
    assert "are missing from the first frames" in line


@needs_cv2
def test_a_frame_damaged_past_its_header_fails_mid_stream_as_documented(tmp_path):
    """libpng's own line is silenced; the frames before it are on stdout, each a whole
    JSON line; the error names the image; the calibration is not written."""
    files = render_frames(tmp_path / "frames", 4)
    data = files[2].read_bytes()
    files[2].write_bytes(data[: len(data) // 2])  # the header is intact: Pillow reads it
    lab = lab_file(tmp_path)
    target = tmp_path / "calib.json"
    res = run_cli(
        "lab", "poses", tmp_path / "frames", "--lab", lab, "--json", "--save-calibration", target
    )
    line = refused(res, "FRAMES", str(files[2]), stdout=None)
    assert "is not a readable image" in line
    assert [json.loads(s)["frame"] for s in res.stdout.splitlines()] == [0, 1]
    assert not target.exists()
    # without --json nothing is printed before the error
    res = cli_in_process("lab", "poses", tmp_path / "frames", "--lab", lab)
    refused(res, "FRAMES", str(files[2]))


@needs_cv2
def test_everything_checkable_is_checked_before_the_first_frame_is_printed(tmp_path):
    files = render_frames(tmp_path / "frames", 3)
    lab = lab_file(tmp_path)
    # the last image: a header claiming too much, then one of another size
    png_claiming(tmp_path / "frames" / "f999.png", 100_000, 100_000)
    res = cli_in_process("lab", "poses", tmp_path / "frames", "--lab", lab, "--json")
    refused(res, "FRAMES", str(tmp_path / "frames" / "f999.png"))
    Image.new("L", (320, 240), 170).save(tmp_path / "frames" / "f999.png")
    res = cli_in_process("lab", "poses", tmp_path / "frames", "--lab", lab, "--json")
    line = refused(res, "FRAMES", str(tmp_path / "frames" / "f999.png"))
    assert f"is 320 x 240 pixels, the first image {files[0].name!r} 640 x 480" in line
    # not an image at all, though named like one
    (tmp_path / "frames" / "f999.png").write_bytes(b"not a png")
    res = cli_in_process("lab", "poses", tmp_path / "frames", "--lab", lab, "--json")
    assert "not a readable image" in refused(res, "FRAMES", str(tmp_path / "frames" / "f999.png"))


@needs_cv2
def test_lab_poses_errors_name_their_file(tmp_path):
    (tmp_path / "frames").mkdir()
    lab = lab_file(tmp_path)
    # a folder with no image: the folder
    res = cli_in_process("lab", "poses", tmp_path / "frames", "--lab", lab)
    assert "holds no image" in refused(res, "FRAMES", str(tmp_path / "frames"))
    # a file that is not a video: the file
    bad = tmp_path / "clip.mp4"
    bad.write_bytes(b"not a video")
    res = cli_in_process("lab", "poses", bad, "--lab", lab)
    assert "cannot be opened as a video" in refused(res, "FRAMES", str(bad))
    # reference markers missing from the frames: the lab file, as under lab run
    render_frames(tmp_path / "frames", 1)
    lab2 = lab_file(tmp_path, "lab2.toml")
    lab2.write_text(lab2.read_text().replace("43 = [0.05, 1.45]", "44 = [0.05, 1.45]"))
    res = cli_in_process("lab", "poses", tmp_path / "frames", "--lab", lab2, "--json")
    assert "[44] are missing" in refused(res, "calibration.reference", str(lab2))
    # a device that is not one: named, not taken for a path
    res = cli_in_process("lab", "poses", "99999999999999999999", "--lab", lab)
    assert "is not a device number" in refused(res, "FRAMES")


# -- 6. bad input accepted in silence --------------------------------------------------------------
@needs_cv2
@pytest.mark.parametrize(
    ("extra", "field", "problem"),
    [
        ("[trackng]\nlost_after_s = 1.0\n", "trackng", "unknown table (did you mean 'tracking'?)"),
        ("[lnk]\naddress = '10.0.0.1'\n", "lnk", "unknown table (did you mean 'link'?)"),
        ("[zzz]\n", "zzz", "unknown table (the tables are camera, markers"),
    ],
)
def test_misspelt_tables_are_refused(tmp_path, extra, field, problem):
    render_frames(tmp_path / "frames", 1)
    lab = lab_file(tmp_path, extra=extra)
    line = refused(
        cli_in_process("lab", "poses", tmp_path / "frames", "--lab", lab), field, str(lab)
    )
    assert problem in line


@pytest.mark.parametrize(
    ("table", "field", "problem"),
    [
        (
            {
                "calibration": {
                    "reference": {
                        "40": [0, 0],
                        "040": [1, 0],
                        "41": [1, 1],
                        "42": [0, 1],
                        "43": [2, 2],
                    }
                }
            },
            "calibration.reference.040",
            "marker id 40 is given twice ('40' and '040')",
        ),
        (
            {"markers": {"robots": {"1": 0, "01": 1}}},
            "markers.robots.01",
            "marker id 1 is given twice",
        ),
        ({"markers": {"robots": {"1": 0, "2": 0}}}, "markers.robots.2", "robot 0 already carries"),
        ({"markers": {"robots": {"60": 0}}}, "markers.robots.60", "has marker ids 0..49, not 60"),
        ({"markers": {"robots": {"\u0664": 0}}}, "markers.robots.\u0664", "is not a marker id"),
        ({"tracking": 3}, "tracking", "must be a table"),
        ({"markers": []}, "markers", "must be a table"),
    ],
    ids=[
        "reference-040",
        "robots-01",
        "two-markers-one-robot",
        "beyond-dictionary",
        "arabic-digit",
        "tracking-number",
        "markers-list",
    ],
)
def test_ids_given_twice_and_tables_that_are_not_tables(table, field, problem):
    pytest.importorskip("cv2")
    from swarmshaper.lab.config import lab_from_dict

    data = {
        "camera": {"source": "f"},
        "calibration": {"reference": {str(k): list(v) for k, v in REF.items()}},
    }
    data.update(table)
    with pytest.raises(InputError) as e:
        lab_from_dict(data)
    assert e.value.field == field and problem in e.value.problem, e.value


# -- 7. damaged recordings, through every entry point --------------------------------------------
def _damaged(d: Path, good: Path) -> dict[str, tuple[Path, str]]:
    raw = good.read_bytes()
    trunc = d / "truncated.npz"
    trunc.write_bytes(raw[: len(raw) // 2])
    text = d / "text.npz"
    text.write_text("not an archive\n")
    empty = d / "empty.npz"
    empty.write_bytes(b"")
    foreign = d / "foreign.npz"
    with zipfile.ZipFile(foreign, "w") as z:
        z.writestr("readme.txt", "a zip, not a recording")
    nopos = d / "nopos.npz"
    with zipfile.ZipFile(good) as z, zipfile.ZipFile(nopos, "w") as out:
        for name in z.namelist():
            if name != "sample_pos.npy":
                out.writestr(name, z.read(name))
    crc = d / "crc.npz"  # a member's data damaged: the archive's directory is intact
    with zipfile.ZipFile(good) as z, zipfile.ZipFile(crc, "w", zipfile.ZIP_STORED) as out:
        for name in z.namelist():
            out.writestr(name, z.read(name))
    data = bytearray(crc.read_bytes())
    at = data.find(b"sample_pos.npy") + 200
    data[at : at + 16] = bytes(16)
    crc.write_bytes(bytes(data))
    meta = meta_of(good)
    cases = {
        "truncated": (trunc, "not a swarmshaper recording (BadZipFile"),
        "text": (text, "not a swarmshaper recording (not an .npz archive)"),
        "empty": (empty, "not an .npz archive"),
        "zip_without_arrays": (foreign, "no 'meta' array"),
        "missing_array": (nopos, "missing array 'sample_pos'"),
        "damaged_member": (crc, "not a swarmshaper recording (BadZipFile"),
        "no_dt": (
            npz_with(d / "nodt.npz", good, meta=np.array(json.dumps({"schema": 2}))),
            "meta has no 'dt'",
        ),
        "meta_not_table": (npz_with(d / "list.npz", good, meta=np.array("[1]")), "not a table"),
        "uid_float": (
            npz_with(d / "uid.npz", good, sample_uid=np.zeros(12)),
            "'sample_uid' must hold whole numbers",
        ),
        "times_2d": (npz_with(d / "t2.npz", good, times=np.zeros((6, 2))), "'times' must be one"),
    }
    for version, problem in (
        (3, "schema version 3 is newer than this swarmshaper reads (2); upgrade"),
        (0, "schema version 0 is not one this swarmshaper reads (1-2)"),
        ("2", "schema version '2' is not one"),
        (True, "schema version True is not one"),
        (1.5, "schema version 1.5 is not one"),
    ):
        m = np.array(json.dumps(dict(meta, schema=version)))
        cases[f"schema_{version!r}"] = (npz_with(d / f"s{version!r}.npz", good, meta=m), problem)
    return cases


DAMAGED = [
    "truncated", "text", "empty", "zip_without_arrays", "missing_array", "damaged_member",
    "no_dt", "meta_not_table", "uid_float", "times_2d",
    "schema_3", "schema_0", "schema_'2'", "schema_True", "schema_1.5",
]  # fmt: skip


@pytest.mark.parametrize("name", DAMAGED)
def test_damaged_recordings_are_one_clear_input_error_everywhere(tmp_path, good_npz, name):
    cases = _damaged(tmp_path, good_npz)
    assert set(cases) == set(DAMAGED)
    path, problem = cases[name]
    with pytest.raises(InputError) as e:
        Recording.load(path)
    assert e.value.field == "recording" and e.value.file == str(path)
    assert problem in e.value.problem, e.value
    before = tree(tmp_path)
    for command, suffix in (("animate", ".gif"), ("replay", ".html")):
        res = cli_in_process(command, path, "--out", tmp_path / f"out{suffix}")
        assert problem in refused(res, "recording", str(path))
    assert tree(tmp_path) == before


def test_recording_sizes_are_read_from_the_archive_before_decompressing(
    tmp_path, good_npz, monkeypatch
):
    monkeypatch.setenv("SWARMSHAPER_MAX_RECORDING_BYTES", "1000")
    with pytest.raises(InputError) as e:
        Recording.load(good_npz)
    assert "too many (limit 1000 bytes" in e.value.problem and e.value.file == str(good_npz)
    monkeypatch.delenv("SWARMSHAPER_MAX_RECORDING_BYTES")
    assert Recording.load(good_npz).n_samples == 6  # and a good one still loads


def test_schema_1_recordings_still_load_and_their_damage_is_named(tmp_path):
    old = ROOT / "tests" / "data" / "recording_schema1.npz"
    assert Recording.load(old).positions.shape == (51, 9, 2)
    bad = npz_with(tmp_path / "v1.npz", old, points=np.zeros((51, 8), np.int32))
    with pytest.raises(InputError) as e:
        Recording.load(bad)
    assert "'points' must be whole numbers of shape (51, 9)" in e.value.problem


# -- 8. the first corpus leftovers ---------------------------------------------------------------
def test_a_file_name_with_a_newline_is_named_escaped(tmp_path):
    bad = tmp_path / "run\nof today.npz"
    bad.write_bytes(b"PK\x03\x04 damaged")
    res = cli_in_process("animate", bad, "--out", tmp_path / "a.gif")
    escaped = str(tmp_path) + "/run\\nof today.npz"
    line = refused(res, "recording", escaped)
    assert "\n" not in line
    with pytest.raises(InputError) as e:
        Recording.load(bad)
    assert e.value.line().startswith(f"{escaped}: recording: ")


@needs_cv2
def test_an_image_or_lab_file_name_with_a_newline_is_named_escaped(tmp_path):
    frames = tmp_path / "frames"
    render_frames(frames, 1)
    png_claiming(frames / "z\nbig.png", 100_000, 100_000)
    lab = lab_file(tmp_path, "lab\n1.toml")
    res = cli_in_process("lab", "poses", frames, "--lab", lab)
    refused(res, "FRAMES", f"{frames}/z\\nbig.png")
    (frames / "z\nbig.png").unlink()
    lab.write_text(lab.read_text() + "[trakcing]\n")
    res = cli_in_process("lab", "poses", frames, "--lab", lab)
    refused(res, "trakcing", str(tmp_path) + "/lab\\n1.toml")


@pytest.mark.parametrize(
    ("n_samples", "t_end"), [(1, 0.0), (2, 1e-300)], ids=["one-sample", "t_max-1e-300"]
)
def test_a_run_that_ended_at_once_animates_without_a_warning(tmp_path, n_samples, t_end):
    from swarmshaper.analysis.animate import animate

    rec = recording(n_samples=n_samples, t_end=t_end)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        info = animate(rec, tmp_path / "run.gif", fps=10.0, speed=1.0)
    assert info.n_frames == 1 and (tmp_path / "run.gif").stat().st_size > 0


SCENARIO = """name = "at-once"
protocol = "ch2-conflict"
seed = 0
[sensing]
range = 20.0
[comms]
range = 20.0
[control]
range = 18.0
dt = 0.01
[formation]
points = POINTS
[robots]
count = COUNT
init = "positions"
positions = POINTS
CLAIMS
[stop]
rule = "RULE"
t_max = T_MAX
tolerance = 0.1
"""


@pytest.mark.parametrize(
    ("points", "claims", "rule", "t_max"),
    [
        ("[[0.0, 0.0]]", "points = [0]", "converged", "60.0"),
        ("[[0.0, 0.0], [3.0, 0.0]]", "points = [0, 1]", "converged", "60.0"),
        ("[[0.0, 0.0], [3.0, 0.0]]", "", "t-max", "1e-300"),
    ],
    ids=["one-point", "on-their-points", "t_max-1e-300"],
)
def test_simulate_out_of_a_run_that_ends_at_once_writes_run_gif_without_a_warning(
    tmp_path, points, claims, rule, t_max
):
    """The run's own animation (runner.short_video -> animate) of a run that ends at
    once: one sample, one frame, and no matplotlib warning on stderr."""
    text = SCENARIO.replace("POINTS", points).replace("COUNT", str(len(json.loads(points))))
    text = text.replace("CLAIMS", claims).replace("RULE", rule).replace("T_MAX", t_max)
    scen = tmp_path / "at-once.toml"
    scen.write_text(text)
    out = tmp_path / "out"
    res = cli_in_process("simulate", scen, "--out", out)
    assert res.returncode == 0, res.stderr
    assert res.stderr == "", res.stderr  # no warning reached stderr
    assert (out / "run.gif").stat().st_size > 0
    assert Recording.load(out / "recording.npz").n_samples == 1
