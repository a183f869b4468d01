"""``swarmshaper animate``: frame counts, pixels where the recording says, bad input."""

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from swarmshaper.analysis.animate import animate, default_speed, frame_times, targets_of
from swarmshaper.engine.recorder import Recording

iio = pytest.importorskip("imageio.v3")
imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")

T_END = 4.0
DT = 0.1
RED = np.array([214, 39, 40])  # tab10 red: leaders
WHITE = np.array([255, 255, 255])

# world positions off the grid lines (ticks are at round numbers)
LEADER = np.array([0.3, 0.3])
STATIC = np.array([-5.3, 3.7])  # leaves after t = 2 s
JOINER = np.array([-5.3, -3.3])  # joins at t = 1 s
MOVER_FROM, MOVER_TO = np.array([6.3, -3.7]), np.array([6.3, 4.3])


def mover_at(t: float) -> np.ndarray:
    return MOVER_FROM + (MOVER_TO - MOVER_FROM) * (t / T_END)


def synthetic(formation=None, claims_final=None) -> Recording:
    """A leader, a robot moving straight up at constant speed, one leaving, one joining."""
    times = np.round(np.arange(0.0, T_END + DT / 2, DT), 10)
    uid, pos, claim, offsets = [], [], [], [0]
    for t in times:
        rows = [(0, LEADER), (1, mover_at(t))]
        if t <= 2.0 + 1e-9:
            rows.append((2, STATIC))
        if t >= 1.0 - 1e-9:
            rows.append((3, JOINER))
        for u, p in rows:
            uid.append(u)
            pos.append(p)
            claim.append(-1)
        offsets.append(len(uid))
    claim = np.array(claim, dtype=np.int64)
    if claims_final is not None:
        claim[offsets[-2] : offsets[-1]] = claims_final
    err = np.exp(-times)
    return Recording(
        dt=DT,
        times=times,
        sample_offsets=np.array(offsets, dtype=np.int64),
        sample_uid=np.array(uid, dtype=np.int64),
        sample_pos=np.array(pos, dtype=float),
        sample_claim=claim,
        sample_heading=np.empty(0),
        sample_wheels=np.empty((0, 2)),
        uid_role=np.array([1, 0, 0, 0], dtype=np.int8),
        uid_radius=np.full(4, 0.5),
        series={"step_times": times.copy(), "formation_error": err},
        events=np.empty((0, 5), dtype=np.int64),
        formation=np.zeros((0, 2)) if formation is None else np.asarray(formation, float),
        meta={"scenario": "synthetic", "protocol": "none", "seed": 0},
    )


@pytest.fixture(scope="module")
def rec_path(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("rec") / "recording.npz"
    synthetic().save(path)
    return path


@pytest.fixture(scope="module")
def gif(rec_path, tmp_path_factory):
    out = tmp_path_factory.mktemp("gif") / "run.gif"
    info = animate(rec_path, out, fps=10, speed=1.0, trail=1.0)
    return info, iio.imread(out, index=None, plugin="pillow")


def px(info, xy) -> tuple[int, int]:
    col, row = info.to_pixel(np.asarray(xy, float))
    return int(round(row)), int(round(col))


def near(a, b, tol=40) -> bool:
    return bool(np.abs(np.asarray(a, int)[:3] - np.asarray(b, int)[:3]).max() <= tol)


def test_frame_count_is_duration_times_fps(gif):
    info, frames = gif
    assert info.n_frames == round(T_END * 10) == 40
    assert frames.shape[0] == 40
    assert frames.shape[1:3] == (info.size[1], info.size[0])
    assert info.duration == pytest.approx(4.0)
    assert info.frame_times[0] == 0.0 and info.frame_times[-1] == pytest.approx(T_END)


def test_robots_drawn_where_recorded(gif):
    info, frames = gif
    for j in (0, 13, 27, 39):
        f, t = frames[j], info.frame_times[j]
        assert near(f[px(info, LEADER)], RED), j
        # the moving robot is where its straight line puts it, in its colour
        assert near(f[px(info, mover_at(t))], 255 * info.colors[1]), j
        assert not near(f[px(info, mover_at(t))], WHITE, tol=60), j
    # discs of the recorded body radius (0.5 m): inside at 0.8 r, outside at 1.3 r
    r_px = 0.5 * info.world_to_pixel[0, 0]
    assert r_px > 8
    f = frames[20]
    for d in ([1, 0], [-1, 0], [0, 1], [0, -1]):
        d = np.array(d, float) * 0.5
        assert near(f[px(info, LEADER + 0.8 * d)], RED), d
        assert near(f[px(info, LEADER + 1.3 * d)], WHITE, tol=25), d
    # the joiner is absent before t = 1 s and present after
    assert near(frames[0][px(info, JOINER)], WHITE, tol=10)
    assert near(frames[20][px(info, JOINER)], 255 * info.colors[3])
    # the leaving robot: present, then a black cross for a second, then nothing
    assert near(frames[10][px(info, STATIC)], 255 * info.colors[2])
    j_cross = int(np.flatnonzero((info.frame_times > 2.15) & (info.frame_times < 3.0))[0])
    assert frames[j_cross][px(info, STATIC)].max() < 90
    assert near(frames[-1][px(info, STATIC)], WHITE, tol=10)


def test_frames_change_where_robots_moved_and_not_elsewhere(gif):
    info, frames = gif
    a, b = frames[5].astype(int), frames[35].astype(int)
    diff = np.abs(a - b).max(axis=2)
    # where the mover was and is: changed
    for t in (info.frame_times[5], info.frame_times[35]):
        r, c = px(info, mover_at(t))
        assert diff[r - 2 : r + 3, c - 2 : c + 3].min() > 50
    # the static leader: unchanged
    r, c = px(info, LEADER)
    assert diff[r - 3 : r + 4, c - 3 : c + 4].max() <= 8
    # far from every robot, trail and label (inside the axes): unchanged
    for xy in ([3.0, -2.0], [-2.0, -1.0], [2.5, 2.5], [-2.5, 5.0]):
        r, c = px(info, xy)
        assert diff[r - 6 : r + 7, c - 6 : c + 7].max() <= 8, xy


def test_mp4_frame_count_and_pixels(rec_path, tmp_path):
    out = tmp_path / "run.mp4"
    info = animate(rec_path, out, fps=8, speed=0.5, trail=0.0)
    assert info.n_frames == round(T_END / 0.5 * 8) == 64
    n, _ = imageio_ffmpeg.count_frames_and_secs(str(out))
    assert n == 64
    f = iio.imread(out, index=40, plugin="FFMPEG")
    assert near(f[px(info, LEADER)], RED, tol=45)
    assert near(f[px(info, mover_at(info.frame_times[40]))], 255 * info.colors[1], tol=45)


def test_failure_midway_writes_nothing(rec_path, tmp_path):
    def boom(i, frame):
        if i == 5:
            raise RuntimeError("stop")

    with pytest.raises(RuntimeError):
        animate(rec_path, tmp_path / "x.gif", fps=10, on_frame=boom)
    assert list(tmp_path.iterdir()) == []


def test_default_speed_and_frames():
    assert default_speed(8.0) == 1.0
    assert default_speed(60.0) == 3.0
    ts = frame_times(0.0, 60.0, 20.0, default_speed(60.0))
    assert ts.size == 400 and ts[-1] == 60.0
    assert frame_times(1.0, 1.0, 20.0, 1.0).tolist() == [1.0]


def test_targets_fitted_by_translation():
    D = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 4.0], [4.0, 4.0]])
    # final claims: mover holds 3, leader 0, joiner 1 (the leaving robot is gone)
    rec = synthetic(formation=D, claims_final=[0, 3, 1])
    final = {0: LEADER, 3: mover_at(T_END), 1: JOINER}
    shift = np.mean([final[c] - D[c] for c in final], axis=0)
    np.testing.assert_allclose(targets_of(rec), D + shift)


# -- the command ---------------------------------------------------------------------------------
def cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "swarmshaper.cli", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
    )


def test_cli_default_out_is_the_recording_as_gif(rec_path, tmp_path):
    rec = tmp_path / "run.npz"
    rec.write_bytes(rec_path.read_bytes())
    p = cli("animate", rec, "--fps", "5", "--trail", "0")
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "run.gif").stat().st_size > 0
    assert iio.improps(tmp_path / "run.gif", plugin="pillow").n_images == 20
    assert p.stdout.strip().startswith("wrote") and len(p.stdout.strip().splitlines()) == 1
    assert sorted(f.name for f in tmp_path.iterdir()) == ["run.gif", "run.npz"]


def _npz_with_meta(path: Path, meta: dict) -> Path:
    good = dict(np.load(BAD_SOURCE[0]))
    good["meta"] = np.array(json.dumps(meta))
    np.savez_compressed(path, **good)
    return path


BAD_SOURCE: list[Path] = []


def _bad_cases(d: Path, good: Path) -> dict[str, tuple[list, str]]:
    BAD_SOURCE[:] = [good]
    trunc = d / "truncated.npz"
    trunc.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    foreign = d / "foreign.npz"
    foreign.write_text("name = 'not an archive'\n")
    nokeys = d / "nokeys.npz"
    np.savez(nokeys, a=np.arange(3))
    missing = d / "missing.npz"
    with zipfile.ZipFile(good) as z, zipfile.ZipFile(missing, "w") as out:
        for name in z.namelist():
            if name != "sample_pos.npy":
                out.writestr(name, z.read(name))
    newer = _npz_with_meta(d / "newer.npz", {"dt": DT, "schema": 3})
    older = _npz_with_meta(d / "older.npz", {"dt": DT, "schema": 0})
    return {
        "newer_schema": ([newer], "schema version 3"),
        "older_schema": ([older], "schema version 0"),
        "truncated": ([trunc], "recording: not a swarmshaper recording"),
        "foreign": ([foreign], "recording: not a swarmshaper recording"),
        "npz_without_keys": ([nokeys], "recording: not a swarmshaper recording"),
        "npz_missing_array": ([missing], "missing array"),
        "no_such_file": ([d / "absent.npz"], "recording: no such file"),
        "unknown_extension": ([good, "--out", d / "run.avi"], "--out: unknown video extension"),
        "no_extension": ([good, "--out", d / "run"], "--out: unknown video extension"),
        "fps_zero": ([good, "--out", d / "a.gif", "--fps", "0"], "--fps: must be a positive"),
        "fps_negative": ([good, "--out", d / "a.gif", "--fps", "-2"], "--fps: must be a positive"),
        "speed_zero": ([good, "--out", d / "a.gif", "--speed", "0"], "--speed: must be a positive"),
        "speed_nan": ([good, "--out", d / "a.gif", "--speed", "nan"], "--speed: must be"),
        "trail_negative": ([good, "--out", d / "a.gif", "--trail", "-1"], "--trail: must be zero"),
        "out_dir_missing": ([good, "--out", d / "no" / "a.gif"], "--out: directory"),
    }


BAD_NAMES = [
    "newer_schema",
    "older_schema",
    "truncated",
    "foreign",
    "npz_without_keys",
    "npz_missing_array",
    "no_such_file",
    "unknown_extension",
    "no_extension",
    "fps_zero",
    "fps_negative",
    "speed_zero",
    "speed_nan",
    "trail_negative",
    "out_dir_missing",
]


def _main(args, capsys) -> tuple[int, str, str]:
    """The console entry point in this process: exit code, stdout, stderr."""
    from swarmshaper.cli import main

    with pytest.raises(SystemExit) as e:
        main(["animate", *map(str, args)])
    out, err = capsys.readouterr()
    return e.value.code, out, err


@pytest.mark.parametrize("name", BAD_NAMES)
def test_bad_input_exit_2_one_line_nothing_written(name, rec_path, tmp_path, capsys):
    good = tmp_path / "good.npz"
    good.write_bytes(rec_path.read_bytes())
    cases = _bad_cases(tmp_path, good)
    assert set(cases) == set(BAD_NAMES)
    args, expected = cases[name]
    before = sorted(tmp_path.rglob("*"))
    code, out, err = _main(args, capsys)
    assert code == 2, (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ") and expected in lines[0], lines[0]
    assert out == ""
    assert sorted(tmp_path.rglob("*")) == before


def test_bad_input_in_a_real_process(tmp_path):
    """The same contract through ``python -m swarmshaper.cli`` (one case)."""
    p = cli("animate", tmp_path / "absent.npz", "--out", tmp_path / "x.mp4")
    assert p.returncode == 2
    assert p.stderr.strip() == f"error: {tmp_path / 'absent.npz'}: recording: no such file"
    assert list(tmp_path.iterdir()) == []


def _frames(rec, tmp_path, **kw) -> tuple:
    got = {}

    # 9 frames at 0, 0.5, ..., 4 s
    def keep(i, frame):  # a view of the canvas: copy it now
        got[i] = frame.copy()

    info = animate(rec, tmp_path / "v.gif", fps=2.25, speed=1.0, **kw, on_frame=keep)
    return info, got


@pytest.mark.parametrize("painted", [False, True], ids=["polyline", "numpy"])
def test_links_within_the_sensing_range_only(tmp_path, monkeypatch, painted):
    if painted:  # the path of large teams: links painted 1 px wide into the buffer
        import swarmshaper.analysis.animate as animate_module

        monkeypatch.setattr(animate_module, "MAX_POLYLINE_LINKS", 0)
    # at t = 2 s the mover is level with the leader, 6 m away; every other pair is > 6.5 m
    mid = (LEADER + mover_at(2.0)) / 2
    info, frames = _frames(synthetic(), tmp_path, trail=0.0, sensing_range=6.5)
    j = int(np.argmin(np.abs(info.frame_times - 2.0)))
    assert info.links and info.frame_times[j] == pytest.approx(2.0)
    link = frames[j][px(info, mid)]
    assert not near(link, WHITE, tol=20) and np.ptp(link.astype(int)) < 20  # grey
    off_grid = LEADER + 0.4 * (STATIC - LEADER)  # on the way to a robot out of range
    assert near(frames[j][px(info, off_grid)], WHITE, tol=10)
    info, frames = _frames(synthetic(), tmp_path, trail=0.0)
    assert not info.links and near(frames[j][px(info, mid)], WHITE, tol=10)


def test_heading_ticks(tmp_path):
    rec = synthetic()
    heading = np.where(rec.sample_uid == 0, np.pi / 2, 0.0)  # the leader faces +y
    rec.sample_heading = heading
    rec.sample_wheels = np.zeros((heading.size, 2))
    info, frames = _frames(rec, tmp_path, trail=0.0)
    f = frames[4]
    up, side = LEADER + [0.0, 0.65], LEADER + [0.65, 0.0]  # just outside the 0.5 m disc
    assert f[px(info, up)].max() < 90  # the black tick
    assert near(f[px(info, side)], WHITE, tol=25)
