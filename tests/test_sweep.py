"""swarmshaper sweep: a study into a resumable SQLite database (docs/sweeps.md)."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import cli_in_process

from swarmshaper.errors import InputError
from swarmshaper.sweeps import ResultsDB, load_study, study_from_dict, sweep
from swarmshaper.sweeps.study import trial_key

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

BASE = """
name = "thesis-ch2"
protocol = "ch2-conflict"
[sensing]
range = 20.0
[formation]
points = [[-13.5, 29.4], [2.9, 24.9], [-8.7, 13.1], [3.1, 11.4], [0.0, 0.0],
          [-10.3, -11.2], [15.0, 0.0], [21.8, -10.7], [29.1, 2.2]]
[robots]
count = 9
init = "random-connected"
region = 40.0
[stop]
t_max = 1.0
"""


def _study(tmp: Path, grid: str = "", seeds: str = "seeds = 3") -> Path:
    (tmp / "base.toml").write_text(BASE)
    (tmp / "study.toml").write_text(f'name = "t"\nscenario = "base.toml"\n{seeds}\n[grid]\n{grid}')
    return tmp / "study.toml"


def test_a_grid_expands_to_one_trial_per_value_and_seed(tmp_path):
    path = _study(
        tmp_path, 'protocol = ["ch2-conflict", "ch2-conflict-plus"]\n"stop.t_max" = [1.0, 2.0]\n'
    )
    st = load_study(path)
    assert len(st.trials) == 2 * 2 * 3
    assert len({t.key for t in st.trials}) == 12
    assert {(t.params["protocol"], t.params["stop.t_max"], t.seed) for t in st.trials} == {
        (p, m, s)
        for p in ("ch2-conflict", "ch2-conflict-plus")
        for m in (1.0, 2.0)
        for s in range(3)
    }
    t = st.trials[0]
    assert t.raw["stop"]["t_max"] == t.params["stop.t_max"] and t.raw["seed"] == t.seed
    assert t.key == trial_key(t.raw, t.seed)  # a hash of the resolved scenario and seed
    assert load_study(path).trials == st.trials  # the same file, the same trials
    other = dict(t.raw, stop={"t_max": 1.5})
    assert trial_key(other, t.seed) != t.key and trial_key(t.raw, t.seed + 1) != t.key


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ('scenario = "base.toml"\nsee = 3', "see"),
        ('scenario = "nope.toml"', "scenario"),
        ("seeds = 3", "scenario"),
        ('scenario = "base.toml"\nseeds = 0', "seeds"),
        ('scenario = "base.toml"\nseeds = "3"', "seeds"),
        ('scenario = "base.toml"\nseeds = [1, 1]', "seeds"),
        ('scenario = "base.toml"\nseeds = [1, -2]', "seeds[1]"),
        ('scenario = "base.toml"\n[grid]\n"robots.count" = 5', 'grid."robots.count"'),
        ('scenario = "base.toml"\n[grid]\n"robots.count" = []', 'grid."robots.count"'),
        ('scenario = "base.toml"\n[grid]\nseed = [1, 2]', 'grid."seed"'),
        ('scenario = "base.toml"\n[grid]\n"robots..count" = [1]', 'grid."robots..count"'),
        ('scenario = "base.toml"\n[grid]\n"name.x" = [1]', 'grid."name.x"'),
        ('scenario = "base.toml"\n[grid]\n"robots.count" = [9, -1]', "robots.count"),
        ('scenario = "base.toml"\n[grid]\n"sensing.rnage" = [1.0]', "sensing.rnage"),
    ],
)
def test_a_bad_study_names_its_file_and_field(tmp_path, text, field):
    (tmp_path / "base.toml").write_text(BASE)
    (tmp_path / "s.toml").write_text(text)
    with pytest.raises(InputError) as e:
        load_study(tmp_path / "s.toml")
    assert e.value.field == field
    assert e.value.file == str(tmp_path / "s.toml")


def test_a_bad_trial_value_says_which_trial(tmp_path):
    path = _study(tmp_path, '"robots.count" = [9, -1]\n')
    with pytest.raises(InputError, match=r"robots.count = -1"):
        load_study(path)


def _db_rows(path: Path) -> list[tuple]:
    con = sqlite3.connect(path)
    try:
        return con.execute("SELECT key, seed, params, status, summary FROM trials").fetchall()
    finally:
        con.close()


def test_rows_are_written_and_a_rerun_skips_them(tmp_path):
    st = load_study(_study(tmp_path, 'protocol = ["ch2-conflict", "ch2-most-neighbour"]\n'))
    db = ResultsDB(tmp_path / "r.sqlite")
    seen = []
    counts = sweep(st, db, workers=1, progress=lambda *a: seen.append(a))
    assert counts == {"trials": 6, "skipped": 0, "done": 6, "failed": 0}
    assert seen[0] == ("trials", 0, 6) and seen[-1] == ("trials", 6, 6)
    rows = db.rows()
    assert sorted(r["key"] for r in rows) == sorted(t.key for t in st.trials)
    by_key = {t.key: t for t in st.trials}
    for r in rows:
        t = by_key[r["key"]]
        assert r["params"] == t.params and r["seed"] == t.seed and r["study"] == "t"
        assert r["summary"]["protocol"] == t.params["protocol"]
        assert r["summary"]["seed"] == t.seed and "wall_time_s" not in r["summary"]
        assert r["wall_s"] > 0 and r["host"]
    assert sweep(st, db, workers=1) == {"trials": 6, "skipped": 6, "done": 0, "failed": 0}
    db.close()
    con = sqlite3.connect(tmp_path / "r.sqlite")  # a tool outside the project reads it
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert con.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone() == ("1",)


def test_a_trial_that_fails_is_recorded_and_the_sweep_goes_on(tmp_path):
    # a join onto a robot's body is only found when the event fires (valid on load)
    data = {
        "name": "f",
        "seeds": [0],
        "scenario": {
            "protocol": "ch2-conflict",
            "formation": {"points": [[0.0, 0.0], [10.0, 0.0], [20.0, 0.0]]},
            "robots": {"init": "positions", "positions": [[0.0, 1.0], [9.0, 0.0]], "radius": 0.5},
            "stop": {"t_max": 1.0},
        },
        "grid": {"events": [[], [{"t": 0.5, "join": {"positions": [[0.0, 1.0]]}}]]},
    }
    st = study_from_dict(data, tmp_path)
    db = ResultsDB(tmp_path / "r.sqlite")
    assert sweep(st, db, workers=1) == {"trials": 2, "skipped": 0, "done": 1, "failed": 1}
    failed = [r for r in db.rows() if r["status"] == "failed"]
    assert len(failed) == 1 and "\n" not in failed[0]["summary"]["error"]
    assert "events.join.positions[0]" in failed[0]["summary"]["error"]


def test_not_a_results_database_is_refused(tmp_path):
    con = sqlite3.connect(tmp_path / "other.sqlite")
    con.execute("CREATE TABLE x (a)")
    con.commit()
    con.close()
    with pytest.raises(InputError, match="not a sweep's results"):
        ResultsDB(tmp_path / "other.sqlite")
    (tmp_path / "junk.sqlite").write_bytes(b"\x00\xff" * 600)
    with pytest.raises(InputError) as e:
        ResultsDB(tmp_path / "junk.sqlite")
    assert e.value.field == "--db"


def test_cli_bad_study_exits_2_with_one_line_and_writes_nothing(tmp_path):
    (tmp_path / "s.toml").write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00")
    r = cli_in_process("sweep", str(tmp_path / "s.toml"), "--db", str(tmp_path / "r.sqlite"))
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "s.toml" in r.stderr
    assert not (tmp_path / "r.sqlite").exists()


def test_a_sweep_killed_mid_way_resumes_to_exactly_the_expected_trials(tmp_path):
    path = _study(tmp_path, 'protocol = ["ch2-conflict", "ch2-conflict-plus"]\n', "seeds = 4")
    expected = {t.key for t in load_study(path).trials}
    db = tmp_path / "killed.sqlite"
    cmd = [sys.executable, "-m", "swarmshaper.cli", "sweep", str(path), "--db", str(db)]
    proc = subprocess.Popen(
        [*cmd, "--workers", "1"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if db.exists() and proc.poll() is None:
            try:
                if len(_db_rows(db)) >= 2:
                    break
            except sqlite3.OperationalError:
                pass  # the schema is being created
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    partial = _db_rows(db)
    assert 2 <= len(partial) < len(expected), "the kill came too late to test a resume"
    r = subprocess.run([*cmd, "--workers", "2"], capture_output=True, text=True, check=True)
    assert f"{len(partial)} already in" in r.stdout
    rows = _db_rows(db)
    assert sorted(k for k, *_ in rows) == sorted(expected)  # each trial exactly once
    whole = tmp_path / "whole.sqlite"
    ResultsDB(whole).close()
    st = load_study(path)
    d = ResultsDB(whole)
    sweep(st, d, workers=1)
    d.close()
    assert sorted(rows) == sorted(_db_rows(whole))  # the same rows as a run never killed


def test_the_dask_backend_gives_the_local_rows(tmp_path):
    pytest.importorskip("distributed")
    st = load_study(
        _study(tmp_path, 'protocol = ["ch2-conflict", "ch2-most-neighbour"]\n', "seeds = 2")
    )
    local, remote = ResultsDB(tmp_path / "local.sqlite"), ResultsDB(tmp_path / "dask.sqlite")
    sweep(st, local, workers=1)
    counts = sweep(st, remote, workers=1, backend="dask")  # one Dask worker process
    assert counts == {"trials": 4, "skipped": 0, "done": 4, "failed": 0}
    local.close(), remote.close()
    assert _db_rows(tmp_path / "dask.sqlite") and sorted(
        _db_rows(tmp_path / "dask.sqlite")
    ) == sorted(_db_rows(tmp_path / "local.sqlite"))


def test_scheduler_options_are_checked(tmp_path):
    path = _study(tmp_path)
    db = str(tmp_path / "r.sqlite")
    r = cli_in_process("sweep", str(path), "--db", db, "--scheduler", "tcp://127.0.0.1:1")
    assert r.returncode == 2 and "--scheduler: is for --backend dask" in r.stderr
    pytest.importorskip("distributed")
    from swarmshaper.sweeps.run import dask_client

    with pytest.raises(InputError) as e:
        dask_client("tcp://127.0.0.1:1", 1, timeout="1s")
    assert e.value.field == "--scheduler" and "cannot reach" in e.value.problem


def test_reproduce_ch2_kept_in_a_database_gives_the_same_statistics(tmp_path, monkeypatch):
    from swarmshaper.experiments import ch2
    from swarmshaper.sweeps.run import json_roundtrip

    seeds = ch2.run_seeds(0, 2)
    variants = ("ch2-conflict-plus",)
    fresh = ch2.study_runs(seeds, variants=variants, workers=1)
    db = tmp_path / "ch2.sqlite"
    kept = ch2.study_runs(seeds, variants=variants, workers=1, db=db)

    def timeless(rows):
        return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]

    assert timeless(kept) == timeless(json_roundtrip(fresh))

    def boom(job):
        raise AssertionError(f"{job} ran again")

    monkeypatch.setattr(ch2, "_one", boom)  # a rerun must read every run back
    again = ch2.study_runs(seeds, variants=variants, workers=1, db=db)
    assert again == kept
    assert ch2._stats(timeless(again)) == ch2._stats(timeless(fresh))
    con = sqlite3.connect(db)
    rows = con.execute("SELECT seed, params, status FROM trials ORDER BY seed").fetchall()
    con.close()
    assert [(s, json.loads(p), st) for s, p, st in rows] == [
        (s, {"protocol": "ch2-conflict-plus"}, "done") for s in sorted(seeds)
    ]


def test_reproduce_ch2_refuses_a_bad_db_before_any_run(tmp_path):
    (tmp_path / "junk.sqlite").write_bytes(b"\x00\xff" * 600)
    out = tmp_path / "out"
    r = cli_in_process(
        "reproduce", "ch2", "--runs", "1", "--out", str(out), "--db", str(tmp_path / "junk.sqlite")
    )
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "--db" in r.stderr
    assert not out.exists()
