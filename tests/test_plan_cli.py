"""`swarmshaper plan` and `reproduce ch6`: JSON contract, exact lengths, bad input."""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import cli_in_process

ROOT = Path(__file__).resolve().parents[1]
KEYS = {
    "length",
    "n_discs_in",
    "n_discs_kept",
    "n_clusters",
    "n_segments",
    "n_arcs",
    "plan_time_s",
    "reachable",
}
FOLLOW_KEYS = {"reached", "follow_time_s", "max_tracking_error"}


def cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "swarmshaper.cli", *map(str, args)], capture_output=True, text=True
    )


def test_one_disc_exact_length_and_follow():
    p = cli("plan", ROOT / "examples" / "plan-one-disc.toml", "--json")
    assert p.returncode == 0, p.stderr
    m = json.loads(p.stdout)
    assert KEYS | FOLLOW_KEYS <= set(m)
    # two tangents of length sqrt(10^2 - 4^2) and the arc between the tangent points
    arc = 4.0 * (math.pi - 2.0 * math.acos(0.4))
    assert m["length"] == pytest.approx(2 * math.sqrt(84.0) + arc, rel=1e-9)
    assert (m["n_segments"], m["n_arcs"]) == (2, 1)
    assert m["reached"] and m["max_tracking_error"] < 1.0


def test_csv_scene_with_out(tmp_path):
    p = cli("plan", ROOT / "examples" / "plan-csv.toml", "--out", tmp_path / "o")
    assert p.returncode == 0, p.stderr
    for f in ("summary.json", "path.csv", "plan.png", "follow.png"):
        assert (tmp_path / "o" / f).stat().st_size > 0
    m = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert m["n_discs_in"] == 10 and m["reachable"] and m["reached"]


def test_enclosed_goal_is_unreachable(tmp_path):
    rows = "\n".join(
        f"[[obstacles]]\nx = {10 * math.cos(a):.6f}\ny = {10 * math.sin(a):.6f}\nr = 2.5"
        for a in [2 * math.pi * k / 16 for k in range(16)]
    )
    f = tmp_path / "ring.toml"
    f.write_text(f"start = [30.0, 0.0]\ngoal = [0.0, 0.0]\n{rows}\n[follow]\n")
    p = cli("plan", f, "--json")
    assert p.returncode == 0, p.stderr
    m = json.loads(p.stdout)
    assert m["reachable"] is False and m["length"] is None
    assert m["reached"] is False


def test_duplicate_discs_are_filtered_not_an_error(tmp_path):
    f = tmp_path / "dup.toml"
    disc = "[[obstacles]]\nx = 0.0\ny = 0.0\nr = 2.0\n"
    f.write_text("start = [-5.0, 0.0]\ngoal = [5.0, 0.0]\n" + disc + disc)
    m = json.loads(cli("plan", f, "--json").stdout)
    assert m["n_discs_in"] == 2 and m["n_discs_kept"] == 1


BASE = "start = [-5.0, 0.0]\ngoal = [5.0, 0.0]\n"
BAD = {
    "zero_radius": (BASE + "[[obstacles]]\nx = 0.0\ny = 3.0\nr = 0.0\n", "obstacles[0].r"),
    "negative_radius": (BASE + "[[obstacles]]\nx = 0.0\ny = 3.0\nr = -1.0\n", "obstacles[0].r"),
    "nan_coordinate": (BASE + "[[obstacles]]\nx = nan\ny = 3.0\nr = 1.0\n", "obstacles[0].x"),
    "inf_start": ("start = [inf, 0.0]\ngoal = [5.0, 0.0]\n", "start"),
    "start_inside": (BASE + "[[obstacles]]\nx = -5.0\ny = 0.5\nr = 1.0\n", "start"),
    "goal_inside_inflated": (
        BASE + "robot_radius = 1.0\n[[obstacles]]\nx = 5.0\ny = 1.5\nr = 1.0\n",
        "goal",
    ),
    "unknown_key": (BASE + "robot_raduis = 1.0\n", "robot_raduis: unknown key"),
    "missing_goal": ("start = [0.0, 0.0]\n", "goal: required key is missing"),
    "empty_file": (BASE + 'obstacles_file = "empty.csv"\n', "obstacles_file: 'empty.csv' is empty"),
    "malformed_file": (BASE + 'obstacles_file = "bad.csv"\n', "obstacles_file: 'bad.csv' line 3"),
    "no_header": (BASE + 'obstacles_file = "nohead.csv"\n', "needs a header"),
    "file_zero_radius": (BASE + 'obstacles_file = "zero.csv"\n', "radius must be positive"),
    "missing_file": (BASE + 'obstacles_file = "nope.csv"\n', "cannot read 'nope.csv'"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_plan_input(tmp_path, case):
    (tmp_path / "empty.csv").write_text("")
    (tmp_path / "bad.csv").write_text("x,y,r\n1,2,3\n4,five,6\n")
    (tmp_path / "nohead.csv").write_text("1,2,3\n")
    (tmp_path / "zero.csv").write_text("x,y,r\n0,9,0\n")
    text, expected = BAD[case]
    f = tmp_path / "bad.toml"
    f.write_text(text)
    out = tmp_path / "out"
    p = cli_in_process("plan", f, "--json", "--out", out)
    assert p.returncode == 2, (p.stdout, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in p.stderr
    assert str(f) in lines[0] and expected in lines[0], lines[0]
    assert p.stdout == "" and not out.exists()


def test_reproduce_ch6(tmp_path):
    p = cli("reproduce", "ch6", "--out", tmp_path)
    assert p.returncode == 0, p.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    assert len(s["filtering"]["removed"]) == 7 and len(s["filtering"]["kept"]) == 8
    assert s["filtering"]["relative_area_change"] <= 1e-9
    assert len(s["clusters"]["convex_clusters"]) == 3
    assert s["clusters"]["path_length"] == pytest.approx(s["clusters"]["path_length_unpruned"])
    assert s["following"]["reached"]
    for f in (
        "fig_6_6_6_7_filtering.png",
        "fig_6_13_6_15_clusters_path.png",
        "fig_6_16_6_18_following.png",
        "fig_6_19_wheel_speeds.png",
        "summary.md",
    ):
        assert (tmp_path / f).stat().st_size > 0


BAD_MORE = {
    "string_number": (BASE + '[follow]\nradius = "3"\n', "follow.radius: input should be a valid"),
    "int_bool": (BASE + "prune = 1\n", "prune: input should be a valid boolean"),
    "inf_gain": (BASE + "[follow]\nomega_0 = inf\n", "follow.omega_0"),
    "nan_heading": (BASE + "[follow]\ninitial_heading = nan\n", "follow.initial_heading"),
    "huge_start": ("start = [-1e200, 0.0]\ngoal = [1e200, 0.0]\n", "start: -1e+200 is beyond"),
    "deep": ("start = " + "[" * 3000 + "]" * 3000 + "\n", "(toml): malformed TOML: arrays"),
    "control_key": (BASE + '"x\\ny" = 1\n', "x\\ny: unknown key"),
    "endless_follow": (BASE + "[follow]\nmax_time = 1e12\n", "follow.max_time"),
}


@pytest.mark.parametrize("case", sorted(BAD_MORE))
def test_more_bad_plan_input(tmp_path, case):
    text, expected = BAD_MORE[case]
    f = tmp_path / "bad.toml"
    f.write_text(text)
    out = tmp_path / "out"
    p = cli_in_process("plan", f, "--json", "--out", out)
    assert p.returncode == 2, (p.stdout, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in p.stderr
    assert lines[0].startswith(f"error: {f}: ") and expected in lines[0], lines[0]
    assert p.stdout == "" and not out.exists()


def test_unusable_out_is_refused_before_planning(tmp_path):
    target = tmp_path / "file"
    target.write_text("keep")
    p = cli("plan", ROOT / "examples" / "plan-one-disc.toml", "--out", target)
    assert p.returncode == 2
    assert p.stderr == f"error: {target}: --out: exists and is not a directory\n"
    assert target.read_text() == "keep" and p.stdout == ""


def test_progress_only_on_a_terminal_and_never_with_json(tmp_path, monkeypatch, capsys):
    import io

    import swarmshaper.planning.report as report
    from swarmshaper.cli import main

    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    monkeypatch.setattr(report, "PROGRESS_DELAY_S", 0.0)
    scen = ROOT / "examples" / "plan-csv.toml"
    for args, shown in (((), True), (("--json",), False)):
        tty = Tty()
        monkeypatch.setattr(sys, "stderr", tty)
        with pytest.raises(SystemExit) as ex:
            main(["plan", str(scen), *args])
        assert ex.value.code == 0
        out = capsys.readouterr().out
        assert ("plan: search" in tty.getvalue()) == shown
        if not shown:
            json.loads(out)  # stdout is exactly the JSON object
        assert "plan: search" not in out
