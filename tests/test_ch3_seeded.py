"""ch3-scalable-seeded: one lattice grown from a seed robot, and the motion sensor."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from swarmshaper.build import build_simulation
from swarmshaper.engine.sensors import SensorContext
from swarmshaper.engine.sensors.motion import MotionSensor
from swarmshaper.engine.sensors.neighbours import SensingParams, sense
from swarmshaper.errors import InputError
from swarmshaper.experiments.ch3 import central_robot, seeded_scenario, thesis_scenario
from swarmshaper.formations.scalable import ScalableFormation
from swarmshaper.runner import result_of, run
from swarmshaper.scenario import scenario_from_dict

F = ScalableFormation.thesis_3_26()


def _scenario(start, t_max=10.0, options=None, events=None, tau=0.01):
    data = {
        "name": "seeded-test",
        "protocol": "ch3-scalable-seeded",
        "sensing": {"range": 21.0},
        "control": {"tau": tau},
        "formation": {"lattice": "thesis-3-26"},
        "robots": {"count": len(start), "init": "positions", "positions": start},
        "stop": {"rule": "converged", "t_max": t_max, "tolerance": 0.5},
        "protocol_options": {"seed_robot": 0, **(options or {})},
    }
    if events:
        data["events"] = events
    return scenario_from_dict(data)


def _settled(sim) -> np.ndarray:
    return np.array([m.settled for m in sim.world.objects("memory")])


def test_motion_sensor_reports_the_change_of_each_tracked_displacement():
    s = MotionSensor()
    x0 = np.array([[0.0, 0.0], [5.0, 0.0], [40.0, 0.0]])
    x1 = np.array([[0.0, 0.0], [5.0, 1.0], [10.0, 0.0]])
    uid = np.arange(3)

    def read(x):
        links = sense(x, SensingParams(12.0), None, uid)
        return links, s.read(SensorContext(x, None, np.zeros(3), None, links), None)["motion"]

    _, m0 = read(x0)
    assert np.isnan(m0).all()  # first sample of every link
    links, m1 = read(x1)
    pairs = list(zip(links.observer.tolist(), links.target.tolist(), strict=True))
    got = {p: m1[k] for k, p in enumerate(pairs)}
    np.testing.assert_allclose(got[(0, 1)], [0.0, 1.0])
    np.testing.assert_allclose(got[(1, 0)], [0.0, -1.0])
    assert np.isnan(got[(1, 2)]).all() and np.isnan(got[(2, 1)]).all()  # just came in range
    s.reset()
    _, m2 = read(x1)
    assert np.isnan(m2).all()


def test_a_robot_beside_the_seed_takes_the_nearest_site_and_settles():
    start = [[0.0, 0.0], [10.0, 3.0]]
    sc = _scenario(start, t_max=5.0)
    sim = build_simulation(sc)
    res = result_of(sc, sim, sim.run()).metrics
    x = sim.world.positions
    want = min(F.upsilon.tolist(), key=lambda u: np.hypot(u[0] - 10.0, u[1] - 3.0))
    np.testing.assert_allclose(x[1] - x[0], want, atol=1e-9)
    np.testing.assert_array_equal(x[0], [0.0, 0.0])  # the seed never moves
    assert _settled(sim).all()
    assert res["converged"]


def test_without_a_seed_nobody_settles_and_waiting_robots_circle_in_place():
    start = [[0.0, 0.0], [10.0, 3.0], [-4.0, 12.0]]
    sc = _scenario(start, t_max=2.0, options={"dither_period": 2.0})
    sim = build_simulation(sc)
    # no robot is the seed: a scenario refuses a seed_robot not in the team, so the
    # brain is given one by hand (uid 99 never exists) and the run restarted
    brain = sim.brains["robot"]
    brain.options = brain.options.model_copy(update={"seed_robot": 99})
    sim.reset()
    sim.run()
    assert not _settled(sim).any()
    # one full period of the circle brings each robot back where it started
    np.testing.assert_allclose(sim.world.positions, np.array(start), atol=1e-9)


def test_two_robots_equidistant_from_a_site_never_both_take_it():
    # robots 1 and 2 are mirror images about the line through the seed's site (18, 0)
    start = [[0.0, 0.0], [18.0, 4.0], [18.0, -4.0]]
    sc = _scenario(start, t_max=6.0)
    sim = build_simulation(sc)
    sim.run()
    rel = sim.world.positions - sim.world.positions[0]
    c = rel @ np.linalg.inv(F.generators)
    np.testing.assert_allclose(c, np.rint(c), atol=1e-9)
    assert len({tuple(r) for r in np.rint(c).astype(int).tolist()}) == 3  # three sites
    assert _settled(sim).all()


def test_the_section_3_6_case_converges_in_at_least_18_of_20_starts():
    ok, ratios = 0, []
    for seed in range(20):
        m = run(thesis_scenario("ch3-scalable-seeded", seed=seed, rule="converged")).metrics
        ok += bool(m["converged"]) and m["lattice_defects"] == 0
        ratios.append(m["path_ratio"])
    assert ok >= 18
    assert np.median(ratios) < 1.5


def test_a_hundred_robots_form_one_lattice_without_defects():
    res = run(seeded_scenario(100, seed=3, t_max=60.0))
    m = res.metrics
    assert m["converged"] and m["lattice_defects"] == 0
    assert m["shape_error"] < 1e-9  # one exact lattice, no grains


def test_robots_out_of_range_change_nothing():
    near = [[0.0, 0.0], [10.0, 3.0], [-5.0, 11.0], [12.0, -8.0]]
    alone = build_simulation(_scenario(near, t_max=1.0))
    alone.run()
    far = near + [[500.0, 500.0], [510.0, 500.0]]
    both = build_simulation(_scenario(far, t_max=1.0))
    both.run()
    np.testing.assert_array_equal(alone.world.positions, both.world.positions[:4])


def test_joins_take_extension_sites_and_a_leave_keeps_the_lattice():
    sc = seeded_scenario(9, seed=1, t_max=40.0)
    data = {
        "name": "seeded-events",
        "protocol": "ch3-scalable-seeded",
        "seed": 1,
        "sensing": {"range": 21.0},
        "control": {"tau": 0.01},
        "formation": {"lattice": "thesis-3-26"},
        "robots": {"count": 9, "init": "random-connected", "region": sc.region},
        "stop": {"rule": "t-max", "t_max": 40.0, "tolerance": 0.5},
        "protocol_options": {"seed_robot": sc.protocol_options.seed_robot},
        "events": [
            {"t": 8.0, "join": {"count": 3, "near": 18.0}},
            {"t": 16.0, "join": {"count": 3, "near": 18.0}},
            {"t": 24.0, "leave": {"fraction": 0.2}},
        ],
    }
    sc = scenario_from_dict(data)
    sim = build_simulation(sc)
    res = result_of(sc, sim, sim.run()).metrics
    assert res["events_applied"] == 3
    assert sim.world.n == 15 - 3
    rel = sim.world.positions - sim.world.positions[0]
    c = rel @ np.linalg.inv(F.generators)
    np.testing.assert_allclose(c, np.rint(c), atol=1e-9)
    assert res["lattice_defects"] == 0
    assert _settled(sim).all()


def test_seeded_scenario_picks_the_robot_nearest_the_centroid():
    sc = seeded_scenario(50, seed=2)
    sim = build_simulation(sc)
    x = sim.world.positions
    assert sc.protocol_options.seed_robot == central_robot(sc)
    assert np.argmin(np.hypot(*(x - x.mean(axis=0)).T)) == central_robot(sc)


@pytest.mark.parametrize(
    ("options", "field"),
    [
        ({"dither_radius": 1e-6}, "protocol_options.dither_radius"),
        ({"margin": 15.0}, "protocol_options.margin"),
        ({"speed": -1.0}, "protocol_options.speed"),
        ({"speed": "fast"}, "protocol_options.speed"),
        ({"sped": 3.0}, "protocol_options.sped"),
    ],
)
def test_bad_options_are_refused(options, field):
    with pytest.raises(InputError) as e:
        build_simulation(_scenario([[0.0, 0.0], [10.0, 3.0]], options=options))
    assert e.value.field.startswith(field)


def test_same_seed_same_run():
    sc = dataclasses.replace(
        seeded_scenario(60, seed=5), stop=dataclasses.replace(seeded_scenario(60).stop, t_max=8.0)
    )
    a, b = run(sc), run(sc)
    np.testing.assert_array_equal(a.recording.positions, b.recording.positions)


def test_the_example_names_the_robot_nearest_its_centre_as_the_seed():
    from pathlib import Path

    from swarmshaper.scenario import load_scenario

    sc = load_scenario(Path(__file__).resolve().parents[1] / "examples" / "ch3-seeded.toml")
    assert sc.protocol_options.seed_robot == central_robot(sc)
