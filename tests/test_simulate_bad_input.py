"""``simulate`` against hostile input: strict types, sizes, coordinates, --out, valid edge cases.

Every bad input gives exit code 2, one ``error:`` line naming the field, and
nothing written; valid edge cases run.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import cli_in_process

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = (ROOT / "examples" / "thesis-ch2-conflict.toml").read_text()


def cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "swarmshaper.cli", *map(str, args)],
        capture_output=True,
        text=True,
    )


def _sub(old: str, new: str) -> str:
    assert old in EXAMPLE, old
    return EXAMPLE.replace(old, new, 1)


def _expect_bad(tmp_path, text: str, field: str):
    f = tmp_path / "s.toml"
    f.write_text(text)
    out = tmp_path / "out"
    p = cli_in_process("simulate", f, "--out", out)
    assert p.returncode == 2, (p.stdout, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), p.stderr
    assert field in lines[0], lines[0]
    assert "Traceback" not in p.stderr
    assert not out.exists()
    return lines[0]


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        # lax types: never coerced
        ("range = 20.0\nnoise_std", 'range = "20"\nnoise_std', "sensing.range"),
        ("range = 20.0\nnoise_std", "range = true\nnoise_std", "sensing.range"),
        ("count = 9", "count = true", "robots.count"),
        ("count = 9", "count = 9.0", "robots.count"),
        ("loss = 0.0", "loss = false", "comms.loss"),
        ("[formation]", '[formation]\nperturb = "yes"', "formation.perturb"),
        ("[stop]", '[protocol_options]\nalpha = "1e6"\n[stop]', "protocol_options.alpha"),
        ("[stop]", "[protocol_options]\nalphas = 1.0\n[stop]", "protocol_options.alphas"),
        ("seed = 1", "seed = 1.5", "seed"),
        # sizes a run could never finish or hold
        ("t_max = 60.0", "t_max = 1e9", "stop.t_max"),
        ("count = 9", "count = 1000000000", "robots.count"),
        ("loss = 0.0", "loss = 0.0\ndelay = 9223372036854775807", "comms.delay"),
        ("[robots]", "[robots]\nmax_tries = 1000000000", "robots.max_tries"),
        # coordinates and lengths beyond the precision bound
        ("range = 20.0\nnoise_std = 0.0", "range = 20.0\nnoise_std = 1e300", "sensing.noise_std"),
        ("range = 20.0\nnoise_std", "range = inf\nnoise_std", "sensing.range"),
        ("region = 40.0", "region = 1e200", "robots.region"),
    ],
)
def test_bad_scenario_values(tmp_path, old, new, field):
    _expect_bad(tmp_path, _sub(old, new), field)


def test_a_recording_too_large_to_hold_is_refused(tmp_path):
    text = EXAMPLE.split("[formation]")[0] + '[formation]\nshape = "hexagonal"\nn = 2000\n'
    text += "[robots]\ncount = 2000\n[record]\nevery = 1\n[stop]\nt_max = 1000.0\n"
    line = _expect_bad(tmp_path, text, "record.every")
    assert "MB" in line


def test_formation_of_a_billion_points_is_refused(tmp_path):
    text = EXAMPLE.split("[formation]")[0] + '[formation]\nshape = "hexagonal"\nn = 1000000000\n'
    text += "[robots]\ncount = 9\n"
    _expect_bad(tmp_path, text, "formation.n")


def test_coordinates_near_the_float_limit(tmp_path):
    pos = json.dumps([[1e300, 0.0]] + [[float(k), 0.0] for k in range(8)])
    text = EXAMPLE.replace('init = "random-connected"', f'init = "positions"\npositions = {pos}')
    _expect_bad(tmp_path, text, "robots.positions[0]")


def test_out_is_checked_before_the_run(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(EXAMPLE)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    for out in (blocker, blocker / "under"):
        p = cli("simulate", f, "--out", out)
        assert p.returncode == 2 and "--out" in p.stderr
        assert len(p.stderr.strip().splitlines()) == 1
    assert blocker.read_text() == "x"


def test_one_line_error_for_a_key_with_a_newline(tmp_path):
    line = _expect_bad(tmp_path, EXAMPLE.replace("[sensing]", '[sensing]\n"a\\nb" = 1'), "sensing")
    assert "unknown key" in line


def test_valid_edge_cases_run_without_json(tmp_path):
    """One robot with one point, and robots starting on their points (null path ratio)."""
    one = (
        'protocol = "ch2-conflict"\n[formation]\npoints = [[0.0, 0.0]]\n'
        "[robots]\npositions = [[5.0, 5.0]]\n[stop]\nt_max = 1.0\n"
    )
    f = tmp_path / "one.toml"
    f.write_text(one)
    p = cli("simulate", f)
    assert p.returncode == 0, p.stderr
    assert "path ratio -" in p.stdout
    still = (
        'protocol = "ch2-conflict"\n[formation]\npoints = [[0.0, 0.0], [10.0, 0.0]]\n'
        "[robots]\npositions = [[0.0, 0.0], [10.0, 0.0]]\n[stop]\nt_max = 1.0\n"
    )
    f.write_text(still)
    p = cli("simulate", f, "--json")
    assert p.returncode == 0, p.stderr
    m = json.loads(p.stdout)
    assert m["converged"] and m["path_ratio"] is None and m["total_path_length"] == 0.0


@pytest.mark.parametrize(
    "protocol",
    [
        "ch2-conflict",
        "ch2-most-neighbour-plus",
        "ch4-arbitrary",
        "ch4-probabilistic",
        "ch4-arbitrary-plus",
    ],
)
def test_every_protocol_accepts_noisy_sensor_data(protocol):
    """Sensor data is never bad input, even a reading beyond R."""
    from swarmshaper.experiments.ch4 import thesis_scenario as ch4
    from swarmshaper.runner import run
    from swarmshaper.scenario import scenario_from_dict

    if protocol.startswith("ch4"):
        raw = dict(ch4(2, protocol).raw)
        raw["sensing"] = {"range": 25.0, "noise_std": 0.5}
    else:
        raw = {
            "protocol": protocol,
            "sensing": {"range": 20.0, "noise_std": 0.5},
            "formation": {"points": [[0, 0], [10, 0], [0, 10], [10, 10]]},
        }
    raw["stop"] = {"t_max": 1.0}
    m = run(scenario_from_dict(raw)).metrics
    assert m["steps"] == 100


def test_noisy_readings_may_lie_beyond_the_range():
    import numpy as np

    from swarmshaper.engine.sensors.neighbours import SensingParams, sense

    x = np.array([[0.0, 0.0], [19.99, 0.0]])
    far = 0
    rng = np.random.default_rng(0)
    for _ in range(200):
        d = sense(x, SensingParams(20.0, 0.5), rng).displacement
        far += int((np.hypot(*d.T) > 20.0).any())
    assert far > 0  # documented: sensed by the true distance, read with noise
