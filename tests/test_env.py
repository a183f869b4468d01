"""The PettingZoo environment: PettingZoo's own API and seed tests, local observations,
and scripted rollouts that are the ``simulate`` runs of the same seed."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pettingzoo")

from pettingzoo.test import parallel_api_test, parallel_seed_test  # noqa: E402

from swarmshaper.env import FormationEnv  # noqa: E402
from swarmshaper.runner import run  # noqa: E402
from swarmshaper.scenario import load_scenario, scenario_from_dict  # noqa: E402
from swarmshaper.tomlfile import read_toml  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
EX = ROOT / "examples"


def _short(name: str, t_max: float, **changes) -> object:
    raw = copy.deepcopy(read_toml(EX / name))
    raw["stop"] = dict(raw.get("stop", {}), t_max=t_max)
    for k, v in changes.items():
        raw[k] = v
    return scenario_from_dict(raw, base_dir=EX)


# one scenario of each chapter (Chapter 6: the path follower)
CASES = {
    "ch2": ("thesis-ch2-conflict.toml", 1.0),
    "ch3": ("ch3-stealth.toml", 10.5),
    "ch4": None,
    "ch5": ("ch5-leaders.toml", 2.0),
    "ch6": ("follow-waypoints.toml", 2.0),
}


def _ch4() -> object:
    from swarmshaper.experiments.ch4 import thesis_scenario

    return thesis_scenario(1, "ch4-arbitrary", t_max=1.0)


def _scenario(chapter: str):
    if chapter == "ch4":
        return _ch4()
    name, t = CASES[chapter]
    if chapter == "ch3":  # six robots join at 10 s
        ev = read_toml(EX / name)["events"][:1]
        return _short(name, t, events=ev)
    return _short(name, t)


@pytest.mark.parametrize("chapter", sorted(CASES))
def test_pettingzoo_parallel_api(chapter):
    env = FormationEnv(_scenario(chapter), max_neighbours=6, max_speed=5.0)
    parallel_api_test(env, num_cycles=15)


@pytest.mark.parametrize("chapter", ["ch2", "ch5"])
def test_pettingzoo_seed_test(chapter):
    sc = _scenario(chapter)
    parallel_seed_test(lambda: FormationEnv(sc, max_neighbours=6, max_speed=5.0), num_cycles=10)


@pytest.mark.parametrize("chapter", ["ch2", "ch3", "ch5", "ch6"])
def test_scripted_rollout_is_the_simulate_run(chapter):
    sc = _scenario(chapter)
    env = FormationEnv(sc, scripted="all")
    obs, _ = env.reset()
    while env.agents:
        actions = {a: env.action_space(a).sample() for a in env.agents}  # ignored: scripted
        env.step(actions)
    got = env.recording().positions
    want = run(sc).recording.positions
    assert got.shape == want.shape
    np.testing.assert_array_equal(got, want)


def test_observations_are_the_local_view_padded_nearest_first():
    sc = _scenario("ch2")
    env = FormationEnv(sc, max_neighbours=3)
    obs, _ = env.reset()
    views = env._sim.views()
    for agent, o in obs.items():
        v = views[int(agent.split("_")[1])]
        d = v.displacements
        near = d[np.argsort(np.hypot(*d.T), kind="stable")[:3]]
        k = near.shape[0]
        np.testing.assert_array_equal(o["neighbours"][:k], near)
        assert o["mask"].tolist() == [1] * k + [0] * (3 - k)
        assert np.all(o["neighbours"][k:] == 0)
        assert o["claim"][0] == v.own_claim
    # translation invariance: the same team moved by a constant observes the same
    from swarmshaper.build import build_simulation

    c = np.array([1234.5, -987.25])
    start = build_simulation(sc).start
    raw = dict(sc.raw, robots={"positions": (start + c).tolist()})
    raw["formation"] = {"points": (np.asarray(sc.formation) + c).tolist()}
    moved = FormationEnv(scenario_from_dict(raw, base_dir=Path(sc.base_dir)), max_neighbours=3)
    obs2, _ = moved.reset()
    for a in obs:
        np.testing.assert_allclose(obs2[a]["neighbours"], obs[a]["neighbours"], atol=1e-9)


def test_actions_move_the_robots_and_the_reward_is_the_formation_error():
    sc = _scenario("ch2")
    env = FormationEnv(sc, max_speed=2.0)
    env.reset()
    x0 = env.state()
    v = np.array([1.0, -0.5])
    obs, rew, term, trunc, info = env.step({a: v for a in env.agents})
    dt = env._sim.dt
    np.testing.assert_allclose(env.state() - x0, np.tile(v * dt, (x0.shape[0], 1)), atol=1e-12)
    err = env._sim.measure("assignment").formation_error
    assert all(r == pytest.approx(-err) for r in rew.values())
    # actions beyond the space are clipped to it
    env.step({a: np.array([100.0, 0.0]) for a in env.agents})
    assert np.allclose(np.diff(env.recording().positions[-2:, :, 0], axis=0), 2.0 * dt)
    # the protocol's own action is reported for imitation
    assert all(i["protocol_action"].shape == (2,) for i in info.values())


def test_wheeled_actions_are_increments_and_leaders_are_not_agents():
    sc = _scenario("ch5")
    env = FormationEnv(sc)
    env.reset()
    assert len(env.agents) == sc.n_robots  # followers only
    space = env.action_space(env.agents[0])
    assert space.high[0] == pytest.approx(0.1)  # the example's max_wheel_change
    env.step({a: np.array([0.05, 0.05]) for a in env.agents})
    obs, *_ = env.step({a: np.array([0.05, -0.05]) for a in env.agents})
    for o in obs.values():
        np.testing.assert_allclose(o["wheels"], [0.1, 0.0], atol=1e-12)
        assert o["leaders"].shape == (1, 2)


def test_leaving_agents_are_removed():
    raw = copy.deepcopy(load_scenario(EX / "ch3-stealth.toml").raw)
    raw["stop"] = dict(raw.get("stop", {}), t_max=1.0)
    raw["events"] = [{"t": 0.3, "leave": {"robots": [2]}}]
    env = FormationEnv(scenario_from_dict(raw, base_dir=EX), scripted="all")
    env.reset()
    n = len(env.agents)
    seen_leave = False
    while env.agents:
        _, _, term, _, _ = env.step({a: np.zeros(2) for a in env.agents})
        if "robot_2" in term and term["robot_2"] and len(env.agents) == n - 1:
            seen_leave = True
            assert "robot_2" not in env.agents
    assert seen_leave
