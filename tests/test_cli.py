"""The command-line contract: JSON keys, exit codes, one-line errors, nothing written."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import cli_in_process

from swarmshaper.runner import JSON_KEYS

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "thesis-ch2-conflict.toml"


def cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "swarmshaper.cli", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
    )


def test_simulate_json_has_contract_keys(tmp_path):
    p = cli("simulate", EXAMPLE, "--seed", "3", "--json")
    assert p.returncode == 0, p.stderr
    lines = p.stdout.strip().splitlines()
    assert len(lines) == 1
    m = json.loads(lines[0])
    assert set(JSON_KEYS) <= set(m)
    assert m["seed"] == 3 and m["n_robots"] == 9 and m["protocol"] == "ch2-conflict"


def test_simulate_out_writes_files(tmp_path):
    out = tmp_path / "run"
    p = cli("simulate", EXAMPLE, "--out", out)
    assert p.returncode == 0, p.stderr
    for f in ("summary.json", "recording.npz", "trajectories.png", "run.gif"):
        assert (out / f).stat().st_size > 0
    import imageio.v3 as iio

    # a short video of the whole 60 s run: 10 s at 10 frames a second
    frames = iio.imread(out / "run.gif", index=None)
    assert frames.shape[0] == 100
    assert not np.array_equal(frames[0], frames[-1])  # the robots moved
    p = cli("simulate", EXAMPLE, "--out", tmp_path / "quiet", "--no-video")
    assert p.returncode == 0, p.stderr
    assert not (tmp_path / "quiet" / "run.gif").exists()
    assert (tmp_path / "quiet" / "trajectories.png").exists()


def _base() -> str:
    return EXAMPLE.read_text()


BAD = {
    "malformed": ("name = 'x\nprotocol = ", "(toml): malformed TOML"),
    "unknown_key": (
        _base().replace("[sensing]", "[sensing]\nrnage = 3.0"),
        "sensing.rnage: unknown key",
    ),
    "unknown_protocol": (
        _base().replace('"ch2-conflict"', '"ch2-conflikt"'),
        "protocol: unknown protocol 'ch2-conflikt' (did you mean 'ch2-conflict'?)",
    ),
    "negative_range": (
        _base().replace("range = 20.0\nnoise", "range = -1.0\nnoise"),
        "sensing.range",
    ),
    "nan_dt": (_base().replace("dt = 0.01", "dt = nan"), "control.dt"),
    "inf_range": (_base().replace("range = 18.0", "range = inf"), "control.range"),
    "negative_noise": (_base().replace("noise_std = 0.0", "noise_std = -0.5"), "sensing.noise_std"),
    "loss_one": (_base().replace("loss = 0.0", "loss = 1.0"), "comms.loss"),
    "team_too_large": (_base().replace("count = 9", "count = 12"), "formation.points"),
    "duplicate_points": (
        _base()
        .replace("[29.1, 2.2]]", "[29.1, 2.2], [0.0, 0.0]]")
        .replace("count = 9", "count = 10"),
        "duplicate",
    ),
    "positions_count": (
        _base().replace(
            'init = "random-connected"', 'init = "positions"\npositions = [[0, 0], [1, 1]]'
        ),
        "robots.positions: has 2 positions but the team has 9 robots",
    ),
    "unconnectable": (
        _base().replace("region = 40.0", "region = 4000.0\nmax_tries = 5"),
        "robots.region",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_exit_2_one_line_nothing_written(tmp_path, case):
    text, expected = BAD[case]
    scen = tmp_path / "bad.toml"
    scen.write_text(text)
    out = tmp_path / "out"
    p = cli_in_process("simulate", scen, "--out", out, "--json")
    assert p.returncode == 2, (p.stdout, p.stderr)
    err = p.stderr.strip().splitlines()
    assert len(err) == 1, p.stderr
    assert "Traceback" not in p.stderr
    assert str(scen) in err[0]
    assert expected in err[0], err[0]
    assert p.stdout == ""
    assert not out.exists()


def test_unreadable_image_names_file(tmp_path):
    scen = tmp_path / "img.toml"
    scen.write_text('protocol = "ch2-conflict"\n[formation]\nimage = "nope.png"\nn = 9\n')
    p = cli("simulate", scen, "--json")
    assert p.returncode == 2
    assert "formation.image" in p.stderr and "nope.png" in p.stderr


def test_missing_scenario_file(tmp_path):
    p = cli("simulate", tmp_path / "none.toml")
    assert p.returncode == 2
    assert "none.toml" in p.stderr and "cannot read" in p.stderr
