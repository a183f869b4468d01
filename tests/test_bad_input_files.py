"""Hostile input files for `swarmshaper plan` (and the shared readers), run in-process.

Every case must give exit code 2, exactly one line on stderr that starts with
``error:`` and names the field, no traceback, no warning, and leave ``--out``
uncreated (or untouched).
"""

from __future__ import annotations

import json
import math
import os
import struct
import time
import warnings
import zlib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from swarmshaper.cli import main
from swarmshaper.errors import InputError, one_line
from swarmshaper.limits import COORD_LIMIT, check_finite_coordinates

BASE = "start = [-5.0, 0.0]\ngoal = [5.0, 0.0]\n"
DISC = "[[obstacles]]\nx = 0.0\ny = 0.5\nr = 1.0\n"


def run_cli(capsys, *args) -> tuple[int, str, str, list]:
    """Run the CLI in this process: exit code, stdout, stderr and the warnings raised."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with pytest.raises(SystemExit) as ex:
            main([str(a) for a in args])
    out, err = capsys.readouterr()
    return ex.value.code, out, err, list(caught)


def assert_refused(capsys, scen: Path, field: str, *, out: Path | None = None, extra=()) -> str:
    """Run ``plan SCEN --json --out OUT`` and check the bad-input contract; return the line."""
    out = out if out is not None else scen.parent / "out"
    existed = out.exists()
    before = sorted(p.name for p in out.iterdir()) if existed and out.is_dir() else None
    code, stdout, stderr, caught = run_cli(capsys, "plan", scen, "--json", "--out", out, *extra)
    assert code == 2, (stdout, stderr)
    lines = stderr.splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith("error: "), stderr
    assert "Traceback" not in stderr
    assert f": {field}: " in lines[0], lines[0]
    assert stdout == ""
    assert not caught, [str(w.message) for w in caught]
    if existed:
        if before is not None:
            assert sorted(p.name for p in out.iterdir()) == before
    else:
        assert not out.exists()
    return lines[0]


def scenario(tmp_path: Path, text: str, name: str = "bad.toml") -> Path:
    f = tmp_path / name
    f.write_text(text, encoding="utf-8")
    return f


def png_claiming(path: Path, width: int, height: int) -> None:
    """A tiny PNG whose header claims ``width`` x ``height`` pixels."""
    Image.new("L", (1, 1), 255).save(path)
    data = bytearray(path.read_bytes())
    ihdr = struct.pack(">II", width, height) + bytes(data[24:29])
    data[16:29] = ihdr
    data[29:33] = struct.pack(">I", zlib.crc32(b"IHDR" + ihdr))
    path.write_bytes(bytes(data))


def grid_png(path: Path, size: tuple[int, int] = (20, 20)) -> None:
    img = np.full(size[::-1], 255, dtype=np.uint8)
    img[5:8, 5:8] = 0
    Image.fromarray(img).save(path)


# 1. lax types -----------------------------------------------------------------

LAX = {
    "string_radius": (BASE + DISC + '[follow]\nradius = "3"\n', "follow.radius"),
    "int_prune": (BASE + "prune = 1\n", "prune"),
    "yes_brake": (BASE + '[follow]\nbrake = "yes"\n', "follow.brake"),
    "string_start": (BASE.replace("[-5.0, 0.0]", '["-5", 0.0]'), "start[0]"),
    "three_numbers": (BASE.replace("[-5.0, 0.0]", "[-5.0, 0.0, 1.0]"), "start"),
    "bool_coordinate": (BASE.replace("[-5.0, 0.0]", "[true, 0.0]"), "start[0]"),
    "string_disc_radius": (BASE + '[[obstacles]]\nx = 0.0\ny = 3.0\nr = "1"\n', "obstacles[0].r"),
    "number_name": (BASE + "name = 5\n", "name"),
    "string_points_radius": (
        BASE + '[points]\nfile = "p.csv"\nmax_radius = "1"\n',
        "points.max_radius",
    ),
    "string_origin": (
        BASE + '[points]\nimage = "g.png"\nresolution = 0.1\norigin = [0.0, "1"]\n',
        "points.origin[1]",
    ),
    "int_file": (BASE + "obstacles_file = 3\n", "obstacles_file"),
    "table_follow": (BASE + "follow = 1\n", "follow"),
}


@pytest.mark.parametrize("case", sorted(LAX))
def test_lax_types_are_refused(tmp_path, capsys, case):
    text, field = LAX[case]
    assert_refused(capsys, scenario(tmp_path, text), field)


def test_toml_integers_are_still_numbers(tmp_path, capsys):
    f = scenario(
        tmp_path,
        "start = [-5, 0]\ngoal = [5, 0]\nrobot_radius = 0\n"
        "[[obstacles]]\nx = 0\ny = 1\nr = 1\n[follow]\nradius = 3\nmax_time = 30\n",
    )
    code, out, err, caught = run_cli(capsys, "plan", f, "--json")
    assert code == 0, err
    assert err == "" and not caught
    assert '"reachable": true' in out


# 2. not UTF-8 text -------------------------------------------------------------


@pytest.mark.parametrize(
    ("data", "what"),
    [
        (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "not UTF-8"),
        ((BASE + 'name = "x"\n').encode("utf-16"), "UTF-16"),
        ((BASE + 'name = "caf\xe9"\n').encode("latin-1"), "not UTF-8"),
    ],
    ids=["binary", "utf16", "latin1"],
)
def test_scenario_not_utf8(tmp_path, capsys, data, what):
    f = tmp_path / "bad.toml"
    f.write_bytes(data)
    line = assert_refused(capsys, f, "(file)")
    assert what in line


@pytest.mark.parametrize(
    ("key", "columns", "field"),
    [
        ("obstacles_file", "x,y,r\n1,2,3\n", "obstacles_file"),
        ("points", "x,y\n1,2\n", "points.file"),
    ],
)
@pytest.mark.parametrize("encoding", ["utf-16", "latin-1"])
def test_csv_not_utf8(tmp_path, capsys, key, columns, field, encoding):
    (tmp_path / "f.csv").write_bytes(("\xe9" + columns.replace("1,2", "1,2\xe9")).encode(encoding))
    text = BASE + (
        'obstacles_file = "f.csv"\n' if key == "obstacles_file" else '[points]\nfile = "f.csv"\n'
    )
    line = assert_refused(capsys, scenario(tmp_path, text), field)
    assert "f.csv" in line and "UTF" in line


def test_csv_with_byte_order_mark_is_read(tmp_path, capsys):
    (tmp_path / "f.csv").write_bytes("\ufeffx,y,r\n0,3,1\n".encode())
    f = scenario(tmp_path, BASE + 'obstacles_file = "f.csv"\n')
    code, out, err, _ = run_cli(capsys, "plan", f, "--json")
    assert code == 0, err and '"n_discs_in": 1' in out


# 3. deep nesting ---------------------------------------------------------------


@pytest.mark.parametrize(
    "text",
    [
        "start = " + "[" * 5000 + "]" * 5000 + "\n",
        "x = " + "{a = " * 3000 + "1" + "}" * 3000 + "\n",
    ],
    ids=["arrays", "inline-tables"],
)
def test_deep_nesting(tmp_path, capsys, text):
    line = assert_refused(capsys, scenario(tmp_path, text), "(toml)")
    assert "nested too deeply" in line


# 4. images ---------------------------------------------------------------------


@pytest.mark.parametrize(("w", "h"), [(100_000, 100_000), (10_000, 5_000)], ids=["bomb", "large"])
def test_image_claiming_a_giant_size(tmp_path, capsys, w, h):
    png_claiming(tmp_path / "g.png", w, h)
    text = BASE + '[points]\nimage = "g.png"\nresolution = 0.001\n'
    line = assert_refused(capsys, scenario(tmp_path, text), "points.image")
    assert "SWARMSHAPER_MAX_IMAGE_PIXELS" in line


def test_image_pixel_limit_is_checked_before_decoding(tmp_path, capsys, monkeypatch):
    grid_png(tmp_path / "g.png")
    monkeypatch.setenv("SWARMSHAPER_MAX_IMAGE_PIXELS", "100")
    text = BASE + '[points]\nimage = "g.png"\nresolution = 0.1\n'
    line = assert_refused(capsys, scenario(tmp_path, text), "points.image")
    assert "400 pixels" in line and "limit 100" in line


@pytest.mark.parametrize("kind", ["truncated", "garbage", "directory"])
def test_broken_images(tmp_path, capsys, kind):
    grid_png(tmp_path / "full.png", (200, 200))
    data = (tmp_path / "full.png").read_bytes()
    if kind == "truncated":
        (tmp_path / "g.png").write_bytes(data[: len(data) // 2])
    elif kind == "garbage":
        (tmp_path / "g.png").write_bytes(data[:40] + os.urandom(200))
    else:
        (tmp_path / "g.png").mkdir()
    text = BASE + '[points]\nimage = "g.png"\nresolution = 0.05\n'
    assert_refused(capsys, scenario(tmp_path, text), "points.image")


def test_formation_image_bomb(tmp_path):
    from swarmshaper.formations.image import from_image

    png_claiming(tmp_path / "g.png", 100_000, 100_000)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(InputError) as err:
            from_image(tmp_path / "g.png", 5, rng=np.random.default_rng(0))
    assert err.value.field == "formation.image"
    png_claiming(tmp_path / "h.png", 6_000, 6_000)
    with pytest.raises(InputError) as err:
        from_image(tmp_path / "h.png", 5, rng=np.random.default_rng(0))
    assert "36000000 pixels" in err.value.problem


# 5. CSV fields too large, NUL bytes ---------------------------------------------


@pytest.mark.parametrize(
    "body",
    ["x,y,r\n" + "1" * 200_000 + ",2,3\n", "x,y,r\n1,2\x00,3\n", 'x,y,r\n"1,2,3\n'],
    ids=["huge-field", "nul", "open-quote"],
)
def test_csv_parse_errors(tmp_path, capsys, body):
    (tmp_path / "f.csv").write_text(body)
    assert_refused(
        capsys, scenario(tmp_path, BASE + 'obstacles_file = "f.csv"\n'), "obstacles_file"
    )


# 6. non-finite follower parameters ----------------------------------------------


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("omega_0", "inf"),
        ("sigma_l_1", "nan"),
        ("sigma_r_2", "-inf"),
        ("initial_heading", "inf"),
        ("max_time", "inf"),
        ("tau", "nan"),
        ("v_up", "inf"),
        ("radius", "-inf"),
    ],
)
def test_non_finite_follow_parameters(tmp_path, capsys, key, value):
    f = scenario(tmp_path, BASE + DISC + f"[follow]\n{key} = {value}\n")
    assert_refused(capsys, f, f"follow.{key}")


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ('[points]\nfile = "p.csv"\nmax_radius = inf\n', "points.max_radius"),
        ('[points]\nimage = "g.png"\nresolution = nan\n', "points.resolution"),
        ("robot_radius = inf\n", "robot_radius"),
        ("[[obstacles]]\nx = nan\ny = 0.0\nr = 1.0\n", "obstacles[0].x"),
    ],
)
def test_non_finite_elsewhere(tmp_path, capsys, text, field):
    assert_refused(capsys, scenario(tmp_path, BASE + text), field)


def test_negative_gain_is_refused(tmp_path, capsys):
    assert_refused(
        capsys, scenario(tmp_path, BASE + "[follow]\nsigma_l_2 = -1.0\n"), "follow.sigma_l_2"
    )


# 7. coordinates near the float limit ---------------------------------------------


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("start = [-1e200, 0.0]\ngoal = [1e200, 0.0]\n" + DISC, "start"),
        ("start = [-1e308, 0.0]\ngoal = [1e308, 0.0]\n", "start"),
        ("start = [0.0, 0.0]\ngoal = [0.0, -1.7e308]\n", "goal"),
        (BASE + "[[obstacles]]\nx = 1e7\ny = 3.0\nr = 1.0\n", "obstacles[0].x"),
        (BASE + "[[obstacles]]\nx = 0.0\ny = 3.0\nr = 1e7\n", "obstacles[0].r"),
        (BASE + "robot_radius = 2e6\n", "robot_radius"),
        (BASE + "[points]\nfile = 'p.csv'\nmax_radius = 1e7\n", "points.max_radius"),
        (
            BASE + "[points]\nimage = 'g.png'\nresolution = 0.1\norigin = [1e7, 0.0]\n",
            "points.origin",
        ),
        (BASE + "[points]\nimage = 'g.png'\nresolution = 1e5\n", "points.image"),
        (BASE + "[points]\nfile = 'big.csv'\n", "points.file"),
        (BASE + "obstacles_file = 'bigr.csv'\n", "obstacles_file"),
    ],
)
def test_coordinates_beyond_the_limit(tmp_path, capsys, text, field):
    (tmp_path / "p.csv").write_text("x,y\n1,1\n")
    (tmp_path / "big.csv").write_text("x,y\n1,1\n1e300,2\n")
    (tmp_path / "bigr.csv").write_text("x,y,r\n1,1,1\n5,5,1e9\n")
    grid_png(tmp_path / "g.png")
    line = assert_refused(capsys, scenario(tmp_path, text), field)
    assert "limit" in line


def test_coordinates_within_the_limit_plan(tmp_path, capsys):
    lim = COORD_LIMIT
    f = scenario(
        tmp_path,
        f"start = [{-lim}, 0.0]\ngoal = [{lim}, 0.0]\n[[obstacles]]\nx = 0.0\ny = 0.0\nr = 10.0\n",
    )
    code, out, err, caught = run_cli(capsys, "plan", f, "--json", "--out", tmp_path / "o")
    assert code == 0, err
    assert not caught and err == ""
    arc = 10.0 * (math.pi - 2 * math.acos(10.0 / lim))
    assert json.loads(out)["length"] == pytest.approx(2 * math.sqrt(lim**2 - 100.0) + arc, rel=1e-9)
    rows = (tmp_path / "o" / "path.csv").read_text().count("\n")
    assert rows <= 1_000_010  # the polyline is bounded (limits.MAX_PATH_SAMPLES)


def test_check_finite_coordinates():
    check_finite_coordinates([[1.0, 2.0, 3.0]], "obstacles", columns=("x", "y", "r"))
    with pytest.raises(InputError) as err:
        check_finite_coordinates([[1.0, 2.0, 3.0], [0.0, 2e6, 1.0]], "d", columns=("x", "y", "r"))
    assert err.value.field == "d[1].y"
    with pytest.raises(InputError) as err:
        check_finite_coordinates(np.nan, "robot_radius")
    assert err.value.problem == "must be finite"


# 8. one line, whatever the text --------------------------------------------------


def test_keys_values_and_paths_with_control_characters(tmp_path, capsys):
    line = assert_refused(
        capsys, scenario(tmp_path, BASE + '"a\\nb\\u001b[31m" = 1\n'), "a\\nb\\x1b[31m"
    )
    assert "\x1b" not in line
    line = assert_refused(
        capsys, scenario(tmp_path, BASE + 'obstacles_file = "no\\nsuch\\r.csv"\n'), "obstacles_file"
    )
    assert "no\\nsuch\\r.csv" in line
    odd = scenario(tmp_path, BASE + "robot_radius = -1.0\n", name="odd\nname\u2028.toml")
    line = assert_refused(capsys, odd, "robot_radius", out=tmp_path / "o\nut")
    assert "odd\\nname\\u2028.toml" in line


def test_one_line_escapes_everything():
    e = InputError("f\ni\teld", "pro\rblem\x00\x85", "fi\u2029le\udc80")
    assert e.line() == "fi\\u2029le\\udc80: f\\ni\\teld: pro\\rblem\\x00\\x85"
    assert one_line("x" * 10_000, 50).endswith("...") and len(one_line("x" * 10_000, 50)) == 50
    assert one_line("\U0001f916 机器人") == "\U0001f916 机器人"


def test_emoji_and_huge_names_are_quiet_and_quick(tmp_path, capsys):
    f = scenario(tmp_path, 'name = "\U0001f916 机器人\\n二"\n' + BASE + DISC + "[follow]\n")
    code, out, err, caught = run_cli(capsys, "plan", f, "--out", tmp_path / "o")
    assert code == 0 and err == "" and not caught, err
    assert out.splitlines()[0].startswith("\U0001f916 机器人\\n二: length")
    big = scenario(tmp_path, f'name = "{"n" * 1_000_000}"\n' + BASE + DISC, name="big.toml")
    t0 = time.perf_counter()
    code, out, err, caught = run_cli(capsys, "plan", big, "--out", tmp_path / "o2")
    assert code == 0 and err == "" and not caught
    assert time.perf_counter() - t0 < 10.0
    assert len(out.splitlines()) == 2 and len(out.splitlines()[0]) < 300


# 9. --out unusable, files left on error ------------------------------------------


def test_out_is_a_regular_file(tmp_path, capsys):
    f = scenario(tmp_path, BASE + DISC)
    target = tmp_path / "out.txt"
    target.write_text("keep me")
    assert_refused(capsys, f, "--out", out=target)
    assert target.read_text() == "keep me"


def test_out_under_a_file(tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    assert_refused(capsys, scenario(tmp_path, BASE + DISC), "--out", out=tmp_path / "afile" / "o")


@pytest.mark.parametrize("where", ["/proc/swarmshaper-out", "/sys/swarmshaper/out"])
def test_out_in_a_system_folder(tmp_path, capsys, where):
    if not Path(where).parent.parent.exists():
        pytest.skip("no such system folder here")
    line = assert_refused(capsys, scenario(tmp_path, BASE + DISC), "--out", out=Path(where))
    assert where in line


def test_out_checked_before_the_work(tmp_path, capsys, monkeypatch):
    import swarmshaper.planning.report as report

    def boom(*a, **k):
        raise AssertionError("planned although --out is unusable")

    monkeypatch.setattr(report, "run_plan", boom)
    (tmp_path / "afile").write_text("x")
    assert_refused(capsys, scenario(tmp_path, BASE + DISC), "--out", out=tmp_path / "afile")


def test_failing_render_writes_nothing(tmp_path, capsys, monkeypatch):
    import swarmshaper.planning.plots as plots

    def boom(*a, **k):
        raise RuntimeError("renderer broke")

    monkeypatch.setattr(plots, "plot_wheel_speeds", boom)
    out = tmp_path / "deep" / "er" / "out"
    code, _, err, _ = run_cli(
        capsys, "plan", scenario(tmp_path, BASE + DISC + "[follow]\n"), "--out", out
    )
    assert code == 1 and "renderer broke" in err
    assert not (tmp_path / "deep").exists()


def test_existing_out_keeps_other_files_and_is_not_half_written(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    (out / "plan.png").mkdir()  # a name the run needs is taken by a directory
    assert_refused(capsys, scenario(tmp_path, BASE + DISC), "--out", out=out)
    assert (out / "notes.txt").read_text() == "mine"
    (out / "plan.png").rmdir()
    code, _, err, _ = run_cli(capsys, "plan", scenario(tmp_path, BASE + DISC), "--out", out)
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == [
        "notes.txt",
        "path.csv",
        "plan.png",
        "summary.json",
    ]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary left


# 11. sizes that could never finish ------------------------------------------------


def test_obstacle_count_limit(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("SWARMSHAPER_MAX_OBSTACLES", "3")
    many = "".join(f"[[obstacles]]\nx = {4 * k}.0\ny = 9.0\nr = 1.0\n" for k in range(4))
    line = assert_refused(capsys, scenario(tmp_path, BASE + many), "obstacles")
    assert "SWARMSHAPER_MAX_OBSTACLES" in line and "limit 3" in line
    (tmp_path / "f.csv").write_text("x,y,r\n" + "".join(f"{4 * k},9,1\n" for k in range(4)))
    assert_refused(
        capsys, scenario(tmp_path, BASE + 'obstacles_file = "f.csv"\n'), "obstacles_file"
    )
    (tmp_path / "g.csv").write_text("x,y,r\n" + "".join(f"{4 * k},9,1\n" for k in range(2)))
    two = "".join(f"[[obstacles]]\nx = {4 * k}.0\ny = -9.0\nr = 1.0\n" for k in range(2))
    line = assert_refused(
        capsys, scenario(tmp_path, BASE + 'obstacles_file = "g.csv"\n' + two), "obstacles"
    )
    assert "in all" in line


def test_point_count_limit(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("SWARMSHAPER_MAX_POINTS", "5")
    (tmp_path / "p.csv").write_text("x,y\n" + "".join(f"{k},9\n" for k in range(6)))
    assert_refused(capsys, scenario(tmp_path, BASE + '[points]\nfile = "p.csv"\n'), "points.file")
    grid_png(tmp_path / "g.png")  # 9 occupied cells
    text = BASE + '[points]\nimage = "g.png"\nresolution = 0.1\n'
    line = assert_refused(capsys, scenario(tmp_path, text), "points.image")
    assert "9 occupied cells" in line


@pytest.mark.parametrize(
    ("follow", "env"),
    [("max_time = 1e9\n", None), ("tau = 1e-12\nmax_time = 10.0\n", None), ("", "100")],
    ids=["max_time", "tiny-tau", "default-time-limit"],
)
def test_follower_step_limit(tmp_path, capsys, monkeypatch, follow, env):
    if env:
        monkeypatch.setenv("SWARMSHAPER_MAX_FOLLOW_STEPS", env)
    line = assert_refused(
        capsys, scenario(tmp_path, BASE + DISC + "[follow]\n" + follow), "follow.max_time"
    )
    assert "SWARMSHAPER_MAX_FOLLOW_STEPS" in line


def test_file_size_limit_and_bad_limit_values(tmp_path, capsys, monkeypatch):
    f = scenario(tmp_path, BASE + "# " + "x" * 2000 + "\n")
    monkeypatch.setenv("SWARMSHAPER_MAX_FILE_BYTES", "1000")
    line = assert_refused(capsys, f, "(file)")
    assert "too large" in line
    monkeypatch.setenv("SWARMSHAPER_MAX_FILE_BYTES", "lots")
    line = assert_refused(capsys, f, "SWARMSHAPER_MAX_FILE_BYTES")
    assert line.startswith("error: (environment): ")


def test_device_is_not_read_forever(tmp_path, capsys, monkeypatch):
    if not Path("/dev/zero").exists():
        pytest.skip("no /dev/zero")
    monkeypatch.setenv("SWARMSHAPER_MAX_FILE_BYTES", "4096")
    code, _, err, _ = run_cli(capsys, "plan", "/dev/zero", "--json")
    assert code == 2 and err.count("\n") == 1 and "/dev/zero" in err


@pytest.mark.parametrize("method", ["greedy", "grid"])
def test_covering_that_needs_too_many_discs(tmp_path, capsys, monkeypatch, method):
    monkeypatch.setenv("SWARMSHAPER_MAX_OBSTACLES", "4")
    (tmp_path / "p.csv").write_text("x,y\n" + "".join(f"{3 * k},9\n" for k in range(6)))
    text = BASE + f'[points]\nfile = "p.csv"\nmax_radius = 1.0\nmethod = "{method}"\n'
    line = assert_refused(capsys, scenario(tmp_path, text), "points.max_radius")
    assert "SWARMSHAPER_MAX_OBSTACLES" in line


def test_grid_cells_too_small(tmp_path, capsys):
    (tmp_path / "p.csv").write_text("x,y\n0,9\n1000,9\n")
    text = BASE + '[points]\nfile = "p.csv"\nmax_radius = 1e-300\nmethod = "grid"\n'
    assert_refused(capsys, scenario(tmp_path, text), "points.max_radius")
