"""Chapter 5 with moving leaders: the path leader, per-role sensors, tracking, bad input."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

from swarmshaper.build import build_simulation
from swarmshaper.engine.localview import LocalisedView
from swarmshaper.engine.measure import Frame
from swarmshaper.engine.world import World, role_code
from swarmshaper.errors import InputError
from swarmshaper.measures.leader_follower import LeaderFollowerMeasure, corner_errors
from swarmshaper.protocols.ch5_desired import CornerFormation
from swarmshaper.protocols.ch5_leaders import leader_polyline
from swarmshaper.runner import run
from swarmshaper.scenario import scenario_from_dict
from swarmshaper.tomlfile import read_toml

ROOT = Path(__file__).resolve().parents[1]
BASE = read_toml(ROOT / "examples" / "ch5-leaders.toml")


def _moving(**leaders) -> dict:
    raw = copy.deepcopy(BASE)
    raw["arena"] = {"bounds": [-20.0, -15.0, 20.0, 15.0]}
    raw["leaders"] = {
        "positions": [[-8.0, 0.0]],
        "waypoints": [[4.0, 0.0]],
        "speed": 0.2,
        "depart": 25.0,
        **leaders,
    }
    raw["robots"]["region"] = 14.0
    raw["stop"]["t_max"] = 150.0
    return raw


def test_leader_polyline_spacing_and_ends():
    p = leader_polyline(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 2.0]]), 0.3)
    np.testing.assert_allclose(p[0], [0, 0])
    np.testing.assert_allclose(p[-1], [1, 2])
    steps = np.hypot(*np.diff(p, axis=0).T)
    assert steps.max() <= 0.3 + 1e-12 and steps.min() > 0
    # the length is the polyline's: 1 + 2 m
    assert steps.sum() == pytest.approx(3.0)


def test_followers_never_receive_the_leaders_localisation():
    sim = build_simulation(scenario_from_dict(_moving()))
    views = sim.views()
    roles = dict(zip(sim.world.uid.tolist(), sim.world.role.tolist(), strict=True))
    for uid, view in views.items():
        if roles[uid] == role_code("leader"):
            assert isinstance(view, LocalisedView)
        else:  # a follower: displacements, leaders, walls, own heading and wheels only
            assert not isinstance(view, LocalisedView)
            assert view.leaders.shape == (1, 2)


def test_three_leaders_drive_the_path_as_a_rigid_group_and_stop_at_its_end():
    raw = _moving(
        positions=[[-8.0, 1.0], [-8.866, -0.5], [-7.134, -0.5]],
        waypoints=[[0.0, 0.0], [6.0, 6.0]],
        depart=0.0,
    )
    raw["robots"]["count"] = 6
    raw["formation"]["corner_range"] = 3.5
    res = run(scenario_from_dict(raw))
    rec = res.recording
    lead = rec.uid_role == role_code("leader")
    lead_uids = np.flatnonzero(lead)
    x = rec.positions[:, lead_uids]  # (samples, 3, 2)
    # pairwise leader distances stay close to the start's (a translated path each)
    for a in range(3):
        for b in range(a + 1, 3):
            d = np.hypot(*(x[:, a] - x[:, b]).T)
            assert np.all(np.abs(d - d[0]) < 0.25), (a, b, np.abs(d - d[0]).max())
    centre_end = x[-1].mean(axis=0)
    assert np.hypot(*(centre_end - [6.0, 6.0])) <= 0.05 + 1e-6
    m = res.metrics
    assert m["converged"] and m["collisions"] == 0 and m["border_violations"] == 0
    # the run ends only once the centroid is at its goal and the followers corner it
    assert m["tracking_time"] > 0 and m["tracking_lag"] is not None


def test_moving_leader_is_escorted_and_the_lag_is_measured():
    m = run(scenario_from_dict(_moving())).metrics
    assert m["converged"]
    assert m["collisions"] == 0 and m["border_violations"] == 0
    assert m["t_formation"] < 25.0  # gathered before the leader set off
    # the followers trail the moving leader: positive lag, under a body radius
    assert 0.0 < m["tracking_lag"] < 0.5
    assert m["tracking_error_max"] >= m["tracking_error_mean"] > 0
    # over the mean speed, which is below the cruise speed (it speeds up and slows down)
    assert m["tracking_lag"] / 0.2 <= m["tracking_lag_s"] < 2 * m["tracking_lag"] / 0.2


def test_error_series_matches_an_independent_recomputation():
    raw = copy.deepcopy(BASE)
    raw["stop"]["t_max"] = 6.0
    sc = scenario_from_dict(raw)
    res = run(sc)
    es = res.metrics["error_series"]
    assert len(es["t"]) == len(es["displacement"]) == len(es["angle"])
    assert es["t"][1] - es["t"][0] == pytest.approx(0.25, abs=1e-9)
    rec = res.recording
    k = int(np.argmin(np.abs(rec.times - es["t"][8])))
    assert rec.times[k] == pytest.approx(es["t"][8])
    a, b = rec.sample_offsets[k], rec.sample_offsets[k + 1]
    uid = rec.sample_uid[a:b]
    x = rec.sample_pos[a:b]
    _, err, ang = corner_errors(x, rec.uid_role[uid], sc.objective.corners, sc.sensing.range)
    fol = uid[rec.uid_role[uid] == role_code("follower")]
    cols = [es["follower_uids"].index(int(u)) for u in fol]
    np.testing.assert_allclose(np.array(es["displacement"][8])[cols], err, atol=1e-5)
    np.testing.assert_allclose(np.array(es["angle"][8])[cols], ang, atol=1e-5)


def _frame(t: float, positions: np.ndarray, roles: list[str]) -> Frame:
    w = World(np.asarray(positions, float), np.array([role_code(r) for r in roles]))
    w.radius[:] = 0.5  # the tolerance on kappa: 0.5 m
    return Frame(t, 0, w, None, np.zeros((len(roles), 2)), None, np.full(len(roles), -1))


def test_tracking_lag_of_a_follower_trailing_by_a_known_distance():
    corners = CornerFormation(corner_range=2.0)
    m = LeaderFollowerMeasure(corners, sensing_range=50.0)
    # one leader moving along +x at 0.5 m/s; a lone follower's kappa is on the ray
    # from the leader through it, at the corner range: 2.3 m straight behind the
    # leader puts it 0.3 m behind kappa
    for k in range(11):
        t = 0.1 * k
        lx = 0.05 * k
        m.observe(_frame(t, [[lx, 0.0], [lx - 2.3, 0.0]], ["leader", "follower"]))
    s = m.summary()
    # the follower lags its kappa by 0.3 m along the motion, every step
    assert s["tracking_lag"] == pytest.approx(0.3, abs=1e-9)
    assert s["tracking_lag_s"] == pytest.approx(0.6, abs=1e-9)
    assert s["tracking_error_mean"] == pytest.approx(0.3, abs=1e-9)


def test_tracking_waits_for_the_formation():
    m = LeaderFollowerMeasure(CornerFormation(corner_range=2.0), sensing_range=50.0)
    for k in range(5):  # 3 m behind kappa: outside the body-radius tolerance
        m.observe(_frame(0.1 * k, [[0.05 * k, 0.0], [0.05 * k - 5.0, 0.0]], ["leader", "follower"]))
    assert m.summary()["tracking_lag"] is None


@pytest.mark.parametrize(
    ("leaders", "field"),
    [
        ({"waypoints": [[0.0, 0.0], [30.0, 0.0]]}, "leaders.waypoints[1]"),
        ({"speed": None}, "leaders.speed"),
        ({"waypoints": None, "plan": None}, "leaders.speed"),
        ({"plan": "scene.toml"}, "leaders.plan"),
        ({"speed": "fast"}, "leaders.speed"),
        ({"speed": 0.0}, "leaders.speed"),
        ({"depart": -1.0}, "leaders.depart"),
        ({"waypoints": []}, "leaders.waypoints"),
    ],
)
def test_bad_leader_motion(leaders, field):
    raw = _moving()
    for k, v in leaders.items():
        if v is None:
            raw["leaders"].pop(k, None)
        else:
            raw["leaders"][k] = v
    with pytest.raises(InputError) as e:
        scenario_from_dict(raw)
    assert e.value.field.startswith(field), e.value


SCENE = """name = "s"
start = [{sx}, 0.0]
goal = [{gx}, 0.0]
robot_radius = 1.0
[[obstacles]]
x = {ox}
y = 0.0
r = {r}
"""


def _plan_run(tmp_path: Path, scene: str, file: str = "scene.toml"):
    """The scenario of :func:`_moving` with ``plan = file`` (``scene`` written there)."""
    (tmp_path / "scene.toml").write_text(scene)
    raw = _moving()
    raw["leaders"].pop("waypoints")
    raw["leaders"]["plan"] = file
    return scenario_from_dict(raw, base_dir=tmp_path)


def test_a_planned_path_goes_round_the_disc(tmp_path):
    sc = _plan_run(tmp_path, SCENE.format(sx=-8.0, gx=8.0, ox=0.0, r=2.0))
    path = sc.objective.motion.path
    np.testing.assert_allclose(path[0], [-8, 0], atol=1e-9)
    np.testing.assert_allclose(path[-1], [8, 0], atol=1e-9)
    # clear of the disc inflated by the scene's robot radius (3 m)
    assert np.hypot(*path.T).min() >= 3.0 - 1e-6
    assert sc.objective.motion.obstacles.shape == (1, 3)


@pytest.mark.parametrize(
    ("scene", "problem"),
    [
        (SCENE.format(sx=-7.0, gx=8.0, ox=0.0, r=2.0), "is not the leaders' centroid"),
        (SCENE.format(sx=-8.0, gx=0.5, ox=0.0, r=2.0), "inside obstacle"),
        (SCENE.format(sx=-8.0, gx=19.8, ox=0.0, r=2.0), "outside arena"),
        ("name = 3\n", "leaders.plan"),
    ],
)
def test_bad_plan_files(tmp_path, scene, problem):
    with pytest.raises(InputError) as e:
        _plan_run(tmp_path, scene)
    assert e.value.field.startswith("leaders.plan")
    assert problem in str(e.value)


def test_a_missing_plan_file(tmp_path):
    with pytest.raises(InputError) as e:
        _plan_run(tmp_path, SCENE.format(sx=-8.0, gx=8.0, ox=0.0, r=2.0), "nowhere.toml")
    assert e.value.field.startswith("leaders.plan")


def test_avoidance_table_counts_the_runs_it_made():
    from swarmshaper.experiments.ch5 import _metrics, avoidance_table

    rows = avoidance_table(1, ("cones", "none"), workers=1)
    assert [(r["team"][:10], r["method"]) for r in rows[:2]] == [
        ("Scenario 1", "cones"),
        ("Scenario 1", "none"),
    ]
    for r in rows[:2]:  # the table's numbers are those of the runs it made
        runs = [_metrics((r["team"], r["method"], s)) for s in range(1)]
        assert r["runs"] == 1
        assert r["converged"] == sum(m["converged"] for m in runs)
        assert r["min_separation"] == min(m["min_separation"] for m in runs)
        assert r["collisions"] == sum(m["collisions"] for m in runs)
    # the cones keep every body apart over these runs
    assert all(r["runs_with_collision"] == 0 for r in rows if r["method"] == "cones")


def test_reproduce_ch5_writes_the_figures_and_tables(tmp_path):
    from swarmshaper.experiments.ch5 import reproduce

    paths = reproduce(tmp_path, seeds=1, methods=("cones",), workers=1, escort_run=False)
    names = {p.name for p in paths}
    assert {"fig_5_9_scenario1.png", "fig_5_16_5_17_errors_scenario3.png"} <= names
    assert "table_avoidance.md" in names and "summary.md" in names
    assert (tmp_path / "fig_5_9_scenario1.gif").stat().st_size > 10_000
    import json

    s = json.loads((tmp_path / "summary.json").read_text())
    assert all(m["collisions"] == 0 for m in s["scenarios"].values())
    assert (tmp_path / "fig_5_12_scenario2.png").stat().st_size > 10_000


def test_the_escort_scene_reaches_animate_and_replay(tmp_path):
    from swarmshaper.analysis.animate import animate, scene_of
    from swarmshaper.analysis.replay import decode_data, encode_data

    sc = _plan_run(tmp_path, SCENE.format(sx=-8.0, gx=8.0, ox=0.0, r=2.0))
    raw = dict(sc.raw, stop=dict(sc.raw["stop"], t_max=3.0))
    sc = scenario_from_dict(raw, base_dir=tmp_path)
    rec = run(sc).recording
    discs, paths = scene_of(rec)
    np.testing.assert_allclose(discs, [[0.0, 0.0, 2.0]])
    np.testing.assert_allclose(paths[0], sc.objective.motion.path, atol=1e-9)
    d = decode_data(encode_data(rec))
    np.testing.assert_allclose(d["obstacles"], discs, atol=1e-6)
    np.testing.assert_allclose(d["paths"][0], paths[0], atol=1e-5)
    info = animate(rec, tmp_path / "escort.gif", fps=5.0, speed=3.0)
    assert info.n_frames == 5
