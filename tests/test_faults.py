"""Fault plug-ins (``[[faults]]``, engine/faults/) and ``reproduce faults``."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from conftest import cli_in_process

from swarmshaper.build import build_simulation
from swarmshaper.engine.faults import FAULTS
from swarmshaper.engine.sensors.neighbours import SensingParams, sense
from swarmshaper.errors import InputError
from swarmshaper.experiments.ch2 import thesis_scenario
from swarmshaper.runner import run
from swarmshaper.scenario import scenario_from_dict


def _ch2(seed: int = 3, t_max: float = 60.0, **extra) -> dict:
    raw = dict(thesis_scenario("ch2-conflict", seed).raw)
    raw["stop"] = {**raw["stop"], "t_max": t_max}
    raw.update(extra)
    return raw


def _bytes(recording) -> bytes:
    buf = io.BytesIO()
    recording.save(buf)
    return buf.getvalue()


def test_registry_has_the_faults():
    assert {"missed-neighbours", "failed-motors"} <= set(FAULTS.names())


def test_no_faults_is_the_run_it_was():
    """Faults absent and an empty fault list: the same recording, byte for byte."""
    a = run(scenario_from_dict(_ch2(t_max=3.0)))
    b = run(scenario_from_dict(_ch2(t_max=3.0, faults=[])))
    assert _bytes(a.recording) == _bytes(b.recording)
    drop = ("wall_time_s",)
    assert {k: v for k, v in a.metrics.items() if k not in drop} == {
        k: v for k, v in b.metrics.items() if k not in drop
    }
    assert "faults" not in a.metrics and "faults" not in b.metrics


def test_missed_links_at_the_configured_rate():
    """The fault drops each directed link with probability p: on one set of
    links, many draws."""
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 60, (80, 2))
    links = sense(x, SensingParams(15.0))
    fault = FAULTS.get("missed-neighbours")(
        FAULTS.get("missed-neighbours").Options(probability=0.25)
    )
    fault.reset(None, np.random.default_rng(1))
    kept = 0
    for _ in range(50):
        seen = fault.sensed(links, None, 0.0)
        kept += seen.n_links
        # the kept links are a subset, in order, with a consistent CSR layout
        assert np.all(np.diff(seen.row_keys) > 0)
        assert np.array_equal(np.diff(seen.offsets), np.bincount(seen.observer, minlength=80))
        assert not seen.symmetric
    rate = 1 - kept / (50 * links.n_links)
    assert abs(rate - 0.25) < 0.01
    s = fault.summary()
    assert s["links_missed"] / s["links_sensed"] == pytest.approx(rate)


def test_missed_neighbours_in_a_run_reproducible():
    raw = _ch2(t_max=1.0, faults=[{"kind": "missed-neighbours", "probability": 0.1}])
    sims = [build_simulation(scenario_from_dict(raw)) for _ in range(2)]
    seen = true = 0
    for _ in range(40):
        views = [s.views() for s in sims]
        for u in views[0]:
            assert np.array_equal(views[0][u].displacements, views[1][u].displacements)
        seen += sum(len(v.displacements) for v in views[0].values())
        true += sims[0]._true_links.n_links
        for s in sims:
            s.step()
    assert 0.85 < seen / true < 0.95
    outs = [s.output() for s in sims]
    assert _bytes(outs[0].recording) == _bytes(outs[1].recording)
    f0 = sims[0].faults[0].summary()
    assert 0.07 < f0["links_missed"] / f0["links_sensed"] < 0.13


def test_failed_motor_robot_stops_but_is_sensed():
    raw = _ch2(
        seed=5, t_max=6.0, faults=[{"kind": "failed-motors", "fraction": 0.1, "before": 1.0}]
    )
    sim = build_simulation(scenario_from_dict(raw))
    fault = sim.faults[0]
    assert fault.uids.size == 1  # 10% of 9 robots: at least one
    u, tf = int(fault.uids[0]), float(fault.times[0])
    assert 0.0 <= tf <= 1.0
    track, seen_by, commanded = [], 0, 0
    while not sim.done:
        t = sim.t
        row = int(np.searchsorted(sim.world.uid, u))
        track.append((t, sim.world.positions[row].copy()))
        labels = sim.resolve_labels()
        seen_by += sum(u in m.values() for o, m in labels.items() if o != u)
        sim.step()
        if t >= tf + sim.dt and sim.last_brain_command is not None:
            commanded += bool(np.any(sim.last_brain_command[row] != 0))
    after = np.array([p for t, p in track if t >= tf + sim.dt])
    before = np.array([p for t, p in track if t < tf])
    assert len(after) > 100
    assert np.all(after == after[0])  # not a step of motion after the failure
    assert np.ptp(before, axis=0).max() > 0 or tf < 2 * sim.dt
    assert seen_by > 0  # still in the others' views
    assert commanded > 0  # its brain still commands; only the plant ignores it
    assert fault.summary()["robots"] == [u]


def test_failed_motors_on_wheels_at_rest():
    from swarmshaper.experiments.ch5 import team_scenario

    raw = team_scenario("Scenario 1 (4 / 1)", "cones", 0)
    raw["stop"] = {**raw["stop"], "t_max": 4.0}
    raw["faults"] = [{"kind": "failed-motors", "fraction": 0.4, "before": 1.0}]
    sim = build_simulation(scenario_from_dict(raw))
    fault = sim.faults[0]
    assert fault.uids.size == 2
    last = float(fault.times.max())
    poses = []
    while not sim.done:
        if sim.t > last + sim.dt:
            rows = sim.world.rows_of(fault.uids)
            poses.append(sim.world.state[rows, :3].copy())
            assert np.all(sim.world.state[rows, 3:5] == 0.0)  # wheels at rest
        sim.step()
    assert len(poses) > 10 and all(np.array_equal(p, poses[0]) for p in poses)


@pytest.mark.parametrize(
    "fault, field",
    [
        ({"kind": "missed-neighbours", "probability": 1.0}, "faults[0].probability"),
        ({"kind": "missed-neighbours", "probability": "0.1"}, "faults[0].probability"),
        ({"kind": "missed-neighbours"}, "faults[0].probability"),
        ({"kind": "missed-neighbours", "probability": 0.1, "p": 1}, "faults[0].p"),
        ({"kind": "failed-motors", "fraction": 0.0}, "faults[0].fraction"),
        ({"kind": "failed-motors", "fraction": 0.1, "before": 99.0}, "faults[0].before"),
        (
            {"kind": "failed-motors", "fraction": 0.1, "after": 3.0, "before": 2.0},
            "faults[0].after",
        ),
        ({"kind": "melting"}, "faults.kind"),
        ({"probability": 0.1}, "faults[0].kind"),
    ],
)
def test_bad_fault_tables_refused(fault, field):
    with pytest.raises(InputError) as e:
        scenario_from_dict(_ch2(faults=[fault]))
    assert e.value.field == field


def test_reproduce_faults_writes_its_files(tmp_path):
    out = tmp_path / "faults"
    r = cli_in_process(
        "reproduce", "faults", "--out", out, "--seeds", "1",
        "--protocols", "ch2-conflict", "--cases", "missed",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    md = (out / "faults.md").read_text()
    assert "| `ch2-conflict` | 1 |" in md and "missed p = 0.1" in md
    data = json.loads((out / "faults.json").read_text())
    assert [r["case"] for r in data["runs"]] == ["fault-free", "missed"]
    row = data["rows"][0]
    assert row["fault-free"]["runs"] == 1 and row["missed"]["runs"] == 1
    assert (out / "faults.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_reproduce_faults_keeps_its_runs_and_resumes_from_them(tmp_path):
    import sqlite3

    args = ("reproduce", "faults", "--seeds", "2", "--protocols", "ch2-conflict")
    args += ("--cases", "missed", "--db", str(tmp_path / "f.sqlite"))
    r = cli_in_process(*args, "--out", tmp_path / "a")
    assert r.returncode == 0, r.stderr
    con = sqlite3.connect(tmp_path / "f.sqlite")
    rows = con.execute("SELECT key, params FROM trials ORDER BY key").fetchall()
    assert len(rows) == 4  # 2 seeds x (fault-free, missed)
    con.execute("DELETE FROM trials WHERE key = ?", (rows[0][0],))  # as if killed before it
    con.commit()
    con.close()
    r = cli_in_process(*args, "--out", tmp_path / "b")
    assert r.returncode == 0, r.stderr
    con = sqlite3.connect(tmp_path / "f.sqlite")
    assert con.execute("SELECT key, params FROM trials ORDER BY key").fetchall() == rows
    con.close()
    a = json.loads((tmp_path / "a" / "faults.json").read_text())
    b = json.loads((tmp_path / "b" / "faults.json").read_text())
    assert a["rows"] == b["rows"]
    strip = [{k: v for k, v in run.items() if k != "wall_time_s"} for run in a["runs"]]
    assert strip == [{k: v for k, v in run.items() if k != "wall_time_s"} for run in b["runs"]]
    assert (tmp_path / "a" / "faults.md").read_text() == (tmp_path / "b" / "faults.md").read_text()


def test_reproduce_faults_not_applicable_rows(tmp_path):
    """A fixed team takes no removal, a protocol without comms no loss: stated."""
    from swarmshaper.experiments.faults import applicable

    assert applicable("ch4-arbitrary-plus", "removal") == "fixed team"
    assert applicable("ch3-scalable-plus", "loss") == "no comms"
    assert applicable("ch2-conflict", "loss") is None
    # an objective's own refusal would be reported, not run; Chapter 5 teams now
    # take leave events (tests/test_ch5_leader_follower.py), so none is refused
    from swarmshaper.experiments.faults import _refused

    assert _refused("ch5-leader-follower", 0, 1.0) is None
    assert _refused("ch2-conflict", 0, 1.0) is None


@pytest.mark.parametrize(
    "args, field",
    [
        (["--protocols", "ch9-nothing"], "--protocols"),
        (["--cases", "gravity"], "--cases"),
    ],
)
def test_reproduce_faults_bad_input(tmp_path, args, field):
    r = cli_in_process("reproduce", "faults", "--out", tmp_path / "o", "--seeds", "1", *args)
    assert r.returncode == 2
    assert field in r.stderr
    assert not (tmp_path / "o").exists()


def test_stopped_follower_off_its_ring_blocks_the_corners():
    """A follower stopped off the circle of radius R about a standing leader can
    never be at its kappa (5.2): counted apart; on the circle it still may."""
    from swarmshaper.engine.world import role_code
    from swarmshaper.experiments.ch5 import team_scenario

    sc = scenario_from_dict(team_scenario("Scenario 1 (4 / 1)", "cones", 0))
    sim = build_simulation(sc)
    w = sim.world
    lead = w.positions[w.role == role_code("leader")].mean(axis=0)
    fol = w.uid[w.role == role_code("follower")]
    row = int(w.rows_of(fol[:1])[0])
    r_c = float(sc.objective.corners.corner_range)
    tol, _ = sc.objective.corners.tolerances(sc.objective.radius)
    obj = sc.objective
    w.state[row, :2] = lead + [r_c + 3 * tol, 0.0]
    assert obj.blocked_by(sim, fol[:1]) is not None
    w.state[row, :2] = lead + [0.0, r_c + 0.5 * tol]
    assert obj.blocked_by(sim, fol[:1]) is None
    assert obj.blocked_by(sim, fol[:0]) is None


def test_stopped_robot_short_of_the_goal_blocks_it():
    from swarmshaper.experiments.faults import task_scenario

    raw = task_scenario("ch6-path-follower", 0)
    raw["stop"] = {**raw.get("stop", {}), "t_max": 60.0}
    sc = scenario_from_dict(raw)
    sim, obj = build_simulation(sc), sc.objective
    u = sim.world.uid[:1]
    assert obj.blocked_by(sim, u) == "a robot stopped before it reached the goal"
    assert obj.reached_by_others(sim, u) is False  # nobody has arrived at t = 0
    while not sim.done:
        sim.step()
    assert sim.measure("goal").reached
    assert obj.blocked_by(sim, u) is None and obj.reached_by_others(sim, u) is True
