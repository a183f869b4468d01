"""swarmshaper report: rates with Wilson intervals, medians with bootstrap intervals."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
from conftest import cli_in_process

from swarmshaper.sweeps import ResultsDB, study_from_dict, sweep
from swarmshaper.sweeps.report import axis_rows, bootstrap_median, flat_trials, wilson


def test_wilson_against_its_closed_form_values():
    # z = 1.959964: k = 0 of 10 gives [0, z^2 / (n + z^2)]; 5 of 10 is symmetric
    lo, hi = wilson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(3.841459 / 13.841459, rel=1e-6)
    lo, hi = wilson(5, 10)
    assert lo == pytest.approx(0.236593, abs=1e-6) and hi == pytest.approx(0.763407, abs=1e-6)
    assert wilson(10, 10)[1] == pytest.approx(1.0) and all(math.isnan(v) for v in wilson(0, 0))


def test_bootstrap_median_is_seeded_and_brackets_the_median():
    x = list(np.random.default_rng(4).exponential(3.0, 40))
    a = bootstrap_median(x, np.random.default_rng(0))
    assert a == bootstrap_median(x, np.random.default_rng(0))
    assert a[0] == float(np.median(x)) and a[1] <= a[0] <= a[2] and a[1] < a[2]
    assert bootstrap_median([2.5], np.random.default_rng(0)) == (2.5, 2.5, 2.5)
    assert all(math.isnan(v) for v in bootstrap_median([], np.random.default_rng(0)))


def _row(protocol, noise, ok, t=None, pr=None, status="done"):
    s = {"converged": ok, "t_converged": t, "path_ratio": pr, "sim_time": 9.0}
    return {
        "key": f"{protocol}{noise}{ok}{t}{status}",
        "seed": 0,
        "params": {"protocol": protocol, "sensing.noise_std": noise},
        "status": status,
        "summary": s if status == "done" else {"error": "X: y"},
        "wall_s": 1.0,
        "host": "h",
        "study": "s",
    }


def test_axis_rows_count_reached_failed_and_take_medians_of_the_reached():
    rows = [
        _row("a", 0.0, True, 2.0, 1.5),
        _row("a", 0.0, True, 4.0, 2.5),
        _row("a", 0.0, False),
        _row("a", 0.0, False, status="failed"),
        _row("a", 0.2, True, 3.0, 1.0),
        _row("b", 0.0, False),
    ]
    table = {(r.protocol, r.value): r for r in axis_rows(rows)}
    a0 = table[("a", 0.0)]
    assert (a0.trials, a0.failed, a0.reached) == (4, 1, 2)
    assert a0.rate == 0.5 and (a0.rate_low, a0.rate_high) == wilson(2, 4)
    assert a0.t_median == 3.0 and a0.path_median == 2.0
    assert table[("a", 0.2)].t_median == 3.0 and table[("b", 0.0)].reached == 0
    assert math.isnan(table[("b", 0.0)].t_median)
    head, body = flat_trials(rows)
    assert head[:3] == ["key", "seed", "status"] and "summary.path_ratio" in head
    assert len(body) == len(rows)


def _db(tmp_path):
    data = {
        "name": "rep",
        "seeds": 2,
        "scenario": {
            "protocol": "ch2-conflict",
            "formation": {"points": [[0.0, 0.0], [10.0, 0.0], [5.0, 8.0]]},
            "robots": {"count": 3, "init": "random-connected", "region": 15.0},
            "stop": {"t_max": 3.0},
        },
        "grid": {"sensing.noise_std": [0.0, 0.1]},
    }
    db = ResultsDB(tmp_path / "r.sqlite")
    sweep(study_from_dict(data, tmp_path), db, workers=1)
    db.close()
    return tmp_path / "r.sqlite"


def test_report_writes_tables_figures_and_exports(tmp_path):
    path = _db(tmp_path)
    out = tmp_path / "rep"
    r = cli_in_process("report", str(path), "--out", str(out), "--csv", "--parquet")
    assert r.returncode == 0, r.stderr
    md = (out / "report.md").read_text()
    assert "## Against `sensing.noise_std`" in md and "| `ch2-conflict` | 0.1 | 2 |" in md
    html = (out / "report.html").read_text()
    assert "data:image/png;base64," in html and 'src="http' not in html
    assert (out / "axis_sensing_noise_std.png").read_bytes()[:4] == b"\x89PNG"
    with open(out / "trials.csv", newline="") as f:
        table = list(csv.DictReader(f))
    assert len(table) == 4 and {t["params.sensing.noise_std"] for t in table} == {"0.0", "0.1"}
    pq = pytest.importorskip("pyarrow.parquet")
    got = pq.read_table(out / "trials.parquet").to_pylist()
    assert sorted(g["key"] for g in got) == sorted(t["key"] for t in table)


def test_report_bad_input_exits_2_and_writes_nothing(tmp_path):
    out = tmp_path / "rep"
    r = cli_in_process("report", str(tmp_path / "none.sqlite"), "--out", str(out))
    assert r.returncode == 2 and "no such results database" in r.stderr
    assert not (tmp_path / "none.sqlite").exists()
    ResultsDB(tmp_path / "empty.sqlite").close()
    r = cli_in_process("report", str(tmp_path / "empty.sqlite"), "--out", str(out))
    assert r.returncode == 2 and "holds no trials" in r.stderr and r.stderr.count("\n") == 1
    assert not out.exists()
