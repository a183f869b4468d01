"""Hostile input on the scenario, engine and Python API side (issue 22, part 3).

Each class of the issue has its tests here: internal errors on valid or plainly
bad input (the barrier stage on point robots or with a solver not installed,
lattice generators too long for R, a leaders' path too long to sample), bad
input accepted in silence (a seed robot not in the team), sizes that ran for
minutes (robots joining near the team, Chapter 5's random followers: the fast
paths give the old loops' results exactly), the Python API (NaN, unknown uids,
wrong types and shapes in ``Simulation`` and ``FormationEnv``), and the first
corpus's leftovers (coordinates near 1e308, ``--seed 2**70``).
"""

from __future__ import annotations

import copy
import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import cli_in_process

import swarmshaper.engine.events as events
from swarmshaper.build import build_simulation
from swarmshaper.engine.events import Join
from swarmshaper.errors import InputError
from swarmshaper.limits import MAX_PATH_SAMPLES
from swarmshaper.objectives.corners import random_followers
from swarmshaper.planning.follower import sample_polyline
from swarmshaper.scenario import scenario_from_dict
from swarmshaper.tomlfile import read_toml

EX = Path(__file__).resolve().parents[1] / "examples"


def _raw(name: str, **over) -> dict:
    raw = copy.deepcopy(read_toml(EX / name))
    raw.update(over)
    return raw


def _refused(raw: dict, field: str) -> InputError:
    with pytest.raises(InputError) as e:
        scenario_from_dict(raw)
    assert e.value.field == field, e.value.line()
    return e.value


def _cli_refuses(tmp_path: Path, text: str, field: str) -> str:
    f = tmp_path / "s.toml"
    f.write_text(text)
    out = tmp_path / "out"
    p = cli_in_process("simulate", f, "--out", out)
    assert p.returncode == 2, (p.stdout, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {f}: {field}: "), p.stderr
    assert not out.exists()
    return lines[0]


# -- 1. internal errors: the barrier stage -----------------------------------------------


def _barrier_raw(**stage) -> dict:
    raw = _raw("thesis-ch2-unicycles.toml")  # two-wheeled point robots (radius 0)
    raw["safety"] = [{"stage": "barrier-certificates", **stage}]
    raw["stop"] = {"rule": "t-max", "t_max": 0.05}
    return raw


def test_barrier_on_point_robots_needs_its_range_and_projection():
    e = _refused(_barrier_raw(), "safety[0].range")
    assert "point robots" in e.problem
    _refused(_barrier_raw(range=2.0), "safety[0].projection")
    # both given: it means something on points (centres kept margin + l apart), and runs
    sim = build_simulation(scenario_from_dict(_barrier_raw(range=2.0, projection=0.25)))
    sim.run()
    assert sim.step_index == 5


def test_barrier_on_robots_without_wheels_is_refused():
    raw = _raw("thesis-ch2-conflict.toml")
    raw["safety"] = [{"stage": "barrier-certificates", "range": 2.0, "projection": 0.25}]
    e = _refused(raw, "safety[0].stage")
    assert "two-wheeled" in e.problem


def test_barrier_on_point_robots_from_the_cli(tmp_path):
    text = (EX / "thesis-ch2-unicycles.toml").read_text()
    line = _cli_refuses(
        tmp_path, text + '\n[[safety]]\nstage = "barrier-certificates"\n', "safety[0].range"
    )
    assert "robots.radius = 0" in line


def _without(monkeypatch, solver: str) -> None:
    """Make ``solver`` absent from this interpreter, as on a machine without it."""
    import qpsolvers

    monkeypatch.setattr(
        qpsolvers, "available_solvers", [s for s in qpsolvers.available_solvers if s != solver]
    )


@pytest.mark.parametrize("solver", ["quadprog", "osqp", "clarabel", "daqp"])
def test_a_qp_solver_not_installed_is_refused_at_load_with_its_install_command(monkeypatch, solver):
    _without(monkeypatch, solver)
    e = _refused(_barrier_raw(range=2.0, projection=0.25, solver=solver), "safety[0].solver")
    package = "daqp" if solver == "daqp" else solver
    assert f"pip install {package}" in e.problem


def test_daqp_direct_not_installed_is_refused(monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "daqp" else real(name, *a)
    )
    e = _refused(_barrier_raw(range=2.0, projection=0.25, solver="daqp-direct"), "safety[0].solver")
    assert "pip install daqp" in e.problem


def test_an_installed_solver_loads_and_the_avoidance_table_is_named(monkeypatch):
    import qpsolvers

    if "daqp" in qpsolvers.available_solvers:
        scenario_from_dict(_barrier_raw(range=2.0, projection=0.25, solver="daqp"))
    _without(monkeypatch, "osqp")
    raw = _raw("ch5-leaders.toml")
    raw.pop("safety")
    raw["avoidance"] = {"method": "barrier", "range": 2.0, "solver": "osqp"}
    e = _refused(raw, "avoidance.solver")
    assert "pip install osqp" in e.problem


# -- 1. internal errors: lattice generators too long for R ------------------------------


@pytest.mark.parametrize(
    ("a", "b", "field"),
    [
        ([100.0, 0.0], [0.0, 100.0], "formation.a"),  # no displacement within R at all
        ([30.0, 0.0], [0.0, 30.0], "formation.a"),
        ([15.0, 0.0], [0.0, 30.0], "formation.b"),
        ([15.0, 0.0], [0.0, 19.0], "sensing.range"),  # both within R, no triangle: R
    ],
)
def test_generators_too_long_for_r_name_the_generator(a, b, field):
    raw = {"protocol": "ch3-scalable", "formation": {"a": a, "b": b}, "robots": {"count": 5}}
    e = _refused(raw, field)
    assert "no triangle" in e.problem


def test_generators_too_long_from_the_cli(tmp_path):
    text = (EX / "thesis-ch3.toml").read_text()
    start = text.index("[formation]")
    end = text.index("[", start + 1)
    text = text[:start] + "[formation]\na = [100.0, 0.0]\nb = [0.0, 100.0]\n\n" + text[end:]
    _cli_refuses(tmp_path, text, "formation.a")


# -- 1. internal errors: the leaders' path ------------------------------------------------


def _old_sample_polyline(waypoints, spacing):
    waypoints = np.asarray(waypoints, dtype=float)
    out = [waypoints[:1]]
    for a, b in zip(waypoints[:-1], waypoints[1:], strict=True):
        k = max(1, int(np.ceil(np.hypot(*(b - a)) / spacing)))
        t = np.arange(1, k + 1)[:, None] / k
        out.append(a + t * (b - a))
    return np.vstack(out)


def test_sample_polyline_is_the_loop_it_replaces():
    rng = np.random.default_rng(3)
    for _ in range(20):
        w = rng.uniform(-50.0, 50.0, (int(rng.integers(1, 30)), 2))
        spacing = float(rng.uniform(0.01, 3.0))
        np.testing.assert_array_equal(sample_polyline(w, spacing), _old_sample_polyline(w, spacing))


def test_a_long_alternating_leader_path_is_sampled_within_the_bound():
    """100,000 waypoints 1.8e6 m apart (inside the documented limits) once asked for
    3.6e12 samples; the path is now sampled evenly coarser, every waypoint kept."""
    raw = _raw("ch5-leaders.toml")
    raw["arena"] = {"bounds": [-9.5e5, -10.0, 9.5e5, 10.0]}
    wp = [[9e5, 0.0], [-9e5, 0.0]] * 50_000
    raw["leaders"] = {"positions": [[0.0, 0.0]], "waypoints": wp, "speed": 0.3}
    path = scenario_from_dict(raw).objective.motion.path
    assert path.shape[0] <= MAX_PATH_SAMPLES + len(wp) + 1
    # every waypoint is a vertex of the path
    hits = np.flatnonzero(np.abs(np.abs(path[:, 0]) - 9e5) < 1e-6)
    assert hits.size == len(wp)


def test_a_leader_waypoint_outside_the_arena_is_still_named():
    raw = _raw("ch5-leaders.toml")
    raw["leaders"] = {
        "positions": [[0.0, 0.0]],
        "waypoints": [[1.0, 0.0], [2.0, 0.0], [9.8, 0.0]],
        "speed": 0.3,
    }
    e = _refused(raw, "leaders.waypoints[2]")
    assert "outside arena.bounds" in e.problem


# -- 2. bad input accepted in silence: the seed robot -----------------------------------


def _seeded(seed_robot: int, **over) -> dict:
    raw = _raw("ch3-seeded.toml", **over)
    raw["robots"] = {"count": 9, "init": "random-connected", "region": 40.0}
    raw["protocol_options"] = {"seed_robot": seed_robot}
    return raw


def test_a_seed_robot_not_in_the_team_is_refused():
    e = _refused(_seeded(9), "protocol_options.seed_robot")
    assert "0..8" in e.problem
    scenario_from_dict(_seeded(8))
    # a joiner is in the team (settled from its arrival)
    join = [{"t": 1.0, "join": {"positions": [[50.0, 50.0]]}}]
    scenario_from_dict(_seeded(9, events=join))
    _refused(_seeded(10, events=join), "protocol_options.seed_robot")


# -- 3. sizes: robots joining near the team ---------------------------------------------


def _old_place(count, near, gap, team, rng, tries=1000):
    """``Join.place`` before issue 22 (one try at a time), the reference."""
    placed = np.asarray(team, dtype=float).reshape(-1, 2)
    out = []
    for _ in range(count):
        best, best_d = None, -1.0
        for _try in range(tries):
            anchor = placed[rng.integers(placed.shape[0])]
            ang = rng.uniform(0.0, 2.0 * np.pi)
            rad = near * np.sqrt(rng.uniform((gap / near) ** 2, 1.0))
            p = anchor + rad * np.array([np.cos(ang), np.sin(ang)])
            d = float(np.sqrt(((placed - p) ** 2).sum(axis=1)).min())
            if d > best_d:
                best, best_d = p, d
            if d >= gap:
                break
        out.append(best)
        placed = np.vstack([placed, best])
    return np.array(out)


def _same_as_old(monkeypatch, n0, count, near, gap, seed, tries=1000):
    monkeypatch.setattr(events, "JOIN_TRIES", tries)
    loops = []
    real = events._place_one
    monkeypatch.setattr(events, "_place_one", lambda *a: loops.append(1) or real(*a))
    team = np.random.default_rng(1000 + seed).uniform(-10.0, 10.0, (n0, 2))
    r_old, r_new = np.random.default_rng(seed), np.random.default_rng(seed)
    if seed % 2:  # leave a cached 32-bit half in both generators
        r_old.integers(7)
        r_new.integers(7)
    want = _old_place(count, near, gap, team, r_old, tries)
    got = Join(0.0, None, count=count, near=near, gap=gap).place(team, r_new)
    np.testing.assert_array_equal(got, want)
    assert r_new.bit_generator.state == r_old.bit_generator.state  # the run goes on alike
    assert len(loops) == (1 if n0 == 1 else 0)  # the draws ahead served every robot
    return got, team


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize(
    ("n0", "count", "near", "gap"),
    [(1, 30, 18.0, 9.0), (9, 80, 18.0, 9.0), (30, 40, 5.0, 4.9), (200, 60, 3.0, 2.0)],
)
def test_join_near_gives_the_old_points_and_generator_state(
    monkeypatch, n0, count, near, gap, seed
):
    _same_as_old(monkeypatch, n0, count, near, gap, seed)


@pytest.mark.parametrize("seed", range(3))
def test_join_near_with_no_free_spot_takes_the_old_farthest_try(monkeypatch, seed):
    """20 tries in a packed team: most robots find no free spot."""
    got, team = _same_as_old(monkeypatch, 200, 80, 3.0, 2.0, seed, tries=20)
    placed = np.vstack([team, got])
    gaps = [np.hypot(*(placed[: 200 + k] - got[k]).T).min() for k in range(len(got))]
    assert sum(g < 2.0 for g in gaps) > 20  # the no-free-spot path was taken


def test_join_near_redraws_of_lemires_method_are_drawn_for_real(monkeypatch):
    """A redraw (chance m / 2**32 per try) ends a block at that try, which is then
    drawn by the generator itself; forced here every few tries."""
    real = events._pcg64_tries
    monkeypatch.setattr(
        events,
        "_pcg64_tries",
        lambda *a: dataclasses.replace(r := real(*a), valid=min(r.valid, 3)),
    )
    _same_as_old(monkeypatch, 9, 60, 18.0, 9.0, 1)
    _same_as_old(monkeypatch, 200, 40, 3.0, 2.0, 2, tries=20)


@pytest.mark.parametrize("m", [5, 3000, 2**31 + 1])
@pytest.mark.parametrize("cached", [False, True])
def test_the_draws_ahead_are_numpys_own(m, cached):
    """Anchors, angles and radii of the tries, and the generator's state between them,
    as ``integers`` and ``uniform`` make them (m = 2**31 + 1: Lemire's method redraws
    about every other try)."""
    rng = np.random.default_rng(11)
    if cached:
        rng.integers(3)
    bg = rng.bit_generator
    st = bg.state
    tr = events._pcg64_tries(bg, st, 64, m, 0.25)
    bg.state = st
    for t in range(tr.valid):
        here = bg.state
        events._seek(bg, st, tr.words[t], tr.has[t], tr.cached[t])
        assert bg.state == here
        assert rng.integers(m) == tr.idx[t]
        assert rng.uniform(0.0, 2.0 * np.pi) == tr.ang[t]
        assert rng.uniform(0.25, 1.0) == tr.u[t]
    if m > 2**31:
        assert tr.valid < 64


def test_join_near_thousands_of_robots_into_a_packed_team_is_fast_and_valid():
    """1,500 robots joining a team of 500 in a 60 m square (it took the old loop
    about 10 s); every robot within ``near`` of one placed before it."""
    team = np.random.default_rng(0).uniform(-30.0, 30.0, (500, 2))
    got = Join(0.0, None, count=1500, near=18.0, gap=9.0).place(team, np.random.default_rng(5))
    placed = np.vstack([team, got])
    for k in range(0, 1500, 97):
        assert np.hypot(*(placed[: 500 + k] - got[k]).T).min() <= 18.0 + 1e-9


# -- 3. sizes: Chapter 5's random followers ---------------------------------------------


def _old_random_followers(objective, scenario, rng):
    """``random_followers`` before issue 22 (a Python loop over every placed body)."""
    r = objective.radius
    lead = np.asarray(objective.leaders, dtype=float)
    c = lead.mean(axis=0)
    xmin, ymin, xmax, ymax = objective.arena
    lo, hi = np.array([xmin + r, ymin + r]), np.array([xmax - r, ymax - r])
    gap = 2 * r + scenario.min_spacing
    placed = [p for p in lead]
    out = []
    for k in range(scenario.n_robots):
        for _ in range(scenario.max_tries):
            p = lo + (hi - lo) * rng.random(2)
            if all(np.hypot(*(p - q)) >= gap for q in placed):
                break
        else:
            raise InputError("robots.count", f"robot {k} found no free place")
        placed.append(p)
        out.append(p)
    assert c is not None
    return np.array(out).reshape(-1, 2)


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize(
    ("count", "side", "tries"),
    [(4, 10.0, 1000), (150, 10.0, 1000), (300, 20.0, 1000), (400, 10.0, 30)],
)
def test_random_followers_are_the_old_draw(count, side, tries, seed):
    raw = _raw("ch5-leaders.toml")
    raw["robots"] = dict(raw["robots"], count=count, max_tries=tries)
    raw["arena"] = {"bounds": [-side, -side, side, side]}
    sc = scenario_from_dict(raw)
    r_old, r_new = np.random.default_rng(seed), np.random.default_rng(seed)
    r_old.integers(3)
    r_new.integers(3)
    try:
        want = _old_random_followers(sc.objective, sc, r_old)
    except InputError as e:
        with pytest.raises(InputError) as got:
            random_followers(sc.objective, sc, r_new)
        assert got.value.field == e.field and got.value.problem.startswith(e.problem)
        return
    np.testing.assert_array_equal(random_followers(sc.objective, sc, r_new), want)
    assert r_new.bit_generator.state == r_old.bit_generator.state


def _old_corner_reference(starts, corners, centre):
    """``corner_reference`` before issue 22: the turn searched on the whole team."""
    from scipy.optimize import linear_sum_assignment, minimize_scalar

    k = corners - centre
    rel = starts - centre

    def cost(theta):
        c, sn = np.cos(theta), np.sin(theta)
        turned = k @ np.array([[c, sn], [-sn, c]])
        d = np.hypot(*(rel[:, None, :] - turned[None, :, :]).transpose(2, 0, 1))
        r, col = linear_sum_assignment(d)
        return float(d[r, col].sum())

    f = starts.shape[0]
    grid = 720 if f <= 50 else max(60, 36000 // f)
    thetas = np.linspace(0.0, 2.0 * np.pi, grid, endpoint=False)
    values = np.array([cost(t) for t in thetas])
    best = int(np.argmin(values))
    step = 2.0 * np.pi / grid
    fine = minimize_scalar(
        cost,
        bounds=(thetas[best] - step, thetas[best] + step),
        method="bounded",
        options={"xatol": 1e-9},
    )
    return float(min(values[best], fine.fun))


def _corner_case(f, seed):
    rng = np.random.default_rng(seed)
    starts = rng.uniform(-30.0, 30.0, (f, 2))
    a = np.sort(rng.uniform(0.0, 2.0 * np.pi, f))
    centre = np.array([1.5, -2.0])
    return starts, centre + 4.0 * np.column_stack([np.cos(a), np.sin(a)]), centre


@pytest.mark.parametrize("f", [7, 60])
def test_the_corner_reference_of_a_team_is_unchanged(f):
    from swarmshaper.objectives.corners import corner_reference

    starts, corners, centre = _corner_case(f, f)
    assert corner_reference(starts, corners, centre) == _old_corner_reference(
        starts, corners, centre
    )


def test_the_corner_reference_of_a_large_team_is_one_turns_exact_cost(monkeypatch):
    """Beyond CORNER_SEARCH_MAX followers the turn is searched on a subsample and the
    whole team assigned once at it: the cost of a turn, so at least the exact one."""
    import swarmshaper.objectives.corners as corners_mod

    monkeypatch.setattr(corners_mod, "CORNER_SEARCH_MAX", 50)
    monkeypatch.setattr(corners_mod, "CORNER_SEARCH_SAMPLE", 20)
    starts, corners, centre = _corner_case(80, 3)
    calls = []
    real = corners_mod._turn_cost
    monkeypatch.setattr(
        corners_mod, "_turn_cost", lambda rel, k, t: calls.append(rel.shape[0]) or real(rel, k, t)
    )
    got = corners_mod.corner_reference(starts, corners, centre)
    assert calls.count(80) == 1 and set(calls) == {20, 80}  # one assignment of the team
    exact = _old_corner_reference(starts, corners, centre)
    assert exact <= got <= 1.05 * exact


def test_corner_errors_are_the_loop_they_replace():
    from swarmshaper.engine.world import role_code
    from swarmshaper.measures.leader_follower import corner_errors
    from swarmshaper.protocols.ch5_desired import CornerFormation, desired_point, view_angle_error

    rng = np.random.default_rng(4)
    x = rng.uniform(-12.0, 12.0, (60, 2))
    roles = np.full(60, role_code("follower"), dtype=np.int8)
    roles[:2] = role_code("leader")
    corners = CornerFormation(corner_range=4.0)
    kappa, err, ang = corner_errors(x, roles, corners, 10.0)
    lead, fol = x[:2], x[2:]
    zbar = lead.mean(axis=0)
    for k in range(fol.shape[0]):
        near = np.hypot(*(fol - fol[k]).T) <= 10.0
        near[k] = False
        others = fol[near]
        want = fol[k] + desired_point(lead - fol[k], others - fol[k], 4.0, "centroid")
        np.testing.assert_allclose(kappa[k], want, atol=1e-12)
        assert err[k] == pytest.approx(np.hypot(*(fol[k] - want)), abs=1e-12)
        assert ang[k] == pytest.approx(view_angle_error(fol[k] - zbar, others - zbar), abs=1e-12)


# -- 4. the Python API ---------------------------------------------------------------------


def _sim():
    raw = _raw("thesis-ch2-conflict.toml", stop={"rule": "t-max", "t_max": 1.0})
    return build_simulation(scenario_from_dict(raw))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, 1e308])
def test_add_robots_refuses_non_finite_or_far_positions(bad):
    sim = _sim()
    with pytest.raises(ValueError, match=r"^positions\[1\]: "):
        sim.add_robots([[50.0, 50.0], [bad, 0.0]])
    assert sim.world.n == 9


def test_add_robots_refuses_a_non_finite_radius_or_heading():
    sim = _sim()
    with pytest.raises(ValueError, match="^radius: must be finite"):
        sim.add_robots([[50.0, 50.0]], radius=np.nan)
    with pytest.raises(ValueError, match="^heading: must be finite"):
        sim.add_robots([[50.0, 50.0]], heading=np.inf)


def test_unknown_and_departed_uids_name_the_argument():
    sim = _sim()
    sim.remove_robots([3])
    with pytest.raises(ValueError, match=r"^uids: robot 3 has left the team"):
        sim.remove_robots([3])
    with pytest.raises(ValueError, match=r"^uids: robot 99 was never in the team"):
        sim.remove_robots([99])
    with pytest.raises(ValueError, match=r"^commands: robot 3 has left the team"):
        sim.step(commands={3: np.zeros(2)})
    with pytest.raises(ValueError, match=r"^commands: robot 42 was never"):
        sim.step(commands={42: np.zeros(2)})
    with pytest.raises(ValueError, match=r"^uids: robot 42 was never"):
        sim.world.rows_of([42])
    with pytest.raises(ValueError, match=r"^uids: robot ids must be integers"):
        sim.world.rows_of([1.5])
    assert sim.step_index == 0 and sim.world.n == 8


@pytest.mark.parametrize(
    ("commands", "error", "match"),
    [
        ([np.zeros(2)], TypeError, r"^commands: must be a mapping"),
        (np.zeros((9, 2)), TypeError, r"^commands: must be a mapping"),
        ({0: 1.0}, ValueError, r"^commands\[0\]: must have shape \(2,\)"),
        ({0: [1.0, 2.0, 3.0]}, ValueError, r"^commands\[0\]: must have shape"),
        ({0: "fast"}, ValueError, r"^commands\[0\]: must be 2 numbers"),
        ({0: [np.nan, 0.0]}, ValueError, r"^commands\[0\]: every command must be finite"),
        ({"robot_0": [0.0, 0.0]}, ValueError, r"^commands: keys are robot uids"),
        ({True: [0.0, 0.0]}, ValueError, r"^commands: keys are robot uids"),
    ],
)
def test_step_commands_of_the_wrong_kind_are_refused_before_anything_moves(commands, error, match):
    sim = _sim()
    sim.step()
    x = sim.world.positions.copy()
    claims = sim._claims.copy()
    with pytest.raises(error, match=match):
        sim.step(commands=commands)
    assert sim.step_index == 1
    np.testing.assert_array_equal(sim.world.positions, x)
    np.testing.assert_array_equal(sim._claims, claims)
    sim.step(commands={0: np.array([1.0, 0.0])})  # a good call still works
    assert sim.step_index == 2


def _env(**kw):
    from swarmshaper.env import FormationEnv

    raw = _raw("thesis-ch2-conflict.toml", stop={"rule": "t-max", "t_max": 1.0})
    return FormationEnv(scenario_from_dict(raw), max_speed=5.0, **kw)


@pytest.mark.parametrize(
    ("action", "match"),
    [
        (np.array([np.nan, 0.0]), r"^actions\['robot_2'\]: must be finite"),
        (np.array([np.inf, 0.0]), r"^actions\['robot_2'\]: must be finite"),
        (0.5, r"^actions\['robot_2'\]: must have shape \(2,\), got \(\)"),
        ([1.0, 2.0, 3.0], r"^actions\['robot_2'\]: must have shape"),
        ("left", r"^actions\['robot_2'\]: must be 2 numbers"),
    ],
)
def test_env_actions_of_the_wrong_kind_name_the_agent(action, match):
    env = _env()
    env.reset()
    actions = {a: np.zeros(2) for a in env.agents}
    actions["robot_2"] = action
    x = env.state()
    with pytest.raises(ValueError, match=match):
        env.step(actions)
    np.testing.assert_array_equal(env.state(), x)


def test_env_refuses_a_name_that_is_not_an_agent_and_a_list():
    env = _env()
    env.reset()
    with pytest.raises(ValueError, match=r"^actions\['robot_99'\]: not an agent"):
        env.step({"robot_99": np.zeros(2)})
    with pytest.raises(TypeError, match=r"^actions: must be a dict"):
        env.step([np.zeros(2)] * 9)


def test_env_an_agent_without_an_action_runs_its_protocol():
    env = _env()
    env.reset()
    x0 = env.state()
    actions = {a: np.zeros(2) for a in env.agents if a != "robot_4"}
    _, _, _, _, infos = env.step(actions)
    moved = env.state() - x0
    dt = env._sim.dt
    np.testing.assert_allclose(moved[4], infos["robot_4"]["protocol_action"] * dt, atol=1e-12)
    assert np.abs(moved[4]).max() > 0
    assert np.all(np.delete(moved, 4, axis=0) == 0)
    # no action at all: the scripted run, position for position
    a, b = _env(), _env(scripted="all")
    a.reset()
    b.reset()
    for _ in range(3):
        a.step({})
        b.step({k: np.zeros(2) for k in b.agents})
    np.testing.assert_array_equal(a.state(), b.state())


# -- 5. the first corpus's leftovers -------------------------------------------------------


@pytest.mark.parametrize(
    ("formation", "field"),
    [
        ({"points": [[1e308, 0.0], [0.0, 0.0]]}, "formation.points[0]"),
        ({"points": [[0.0, 0.0], [-1e308, 1e308]]}, "formation.points[1]"),
        ({"points": [[0.0, 0.0], [2e6, 0.0]]}, "formation.points[1]"),
    ],
)
def test_formation_points_near_the_float_limit_are_refused(formation, field):
    raw = _raw("thesis-ch2-conflict.toml", formation=formation)
    raw["robots"] = {"count": 2}
    e = _refused(raw, field)
    assert "bound" in e.problem


@pytest.mark.parametrize(
    ("formation", "field"),
    [
        ({"a": [1e308, 0.0], "b": [0.0, 1e308]}, "formation.a"),
        ({"a": [18.0, 0.0], "b": [1.0, 1e300]}, "formation.b"),
        (
            {
                "delta_upsilon": [
                    [[18.0, 0.0], [-18.0, 0.0], [0.0, 0.0]],
                    [[1e308, 0.0], [-1e308, 0.0], [0.0, 0.0]],
                ]
            },
            "formation.delta_upsilon[1]",
        ),
    ],
)
def test_lattice_coordinates_near_the_float_limit_are_refused(formation, field):
    raw = {"protocol": "ch3-scalable", "formation": formation, "robots": {"count": 5}}
    e = _refused(raw, field)
    assert "bound" in e.problem


def test_formation_points_near_the_float_limit_from_the_cli(tmp_path):
    text = (EX / "thesis-ch2-conflict.toml").read_text()
    text = text.replace("[-13.5, 29.4]", "[1e308, 29.4]", 1)
    _cli_refuses(tmp_path, text, "formation.points[0]")


def test_a_seed_beyond_the_range_is_blamed_on_the_option_not_the_file():
    """Through the console entry point, as a user meets it."""
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "swarmshaper.cli",
            "simulate",
            str(EX / "thesis-ch2-conflict.toml"),
            "--seed",
            str(2**70),
        ],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "'--seed'" in lines[0], p.stderr
    assert "thesis-ch2-conflict.toml" not in lines[0]
    p = cli_in_process("bench", "step", "--n", "9", "--seed", str(2**63))
    assert p.returncode == 2 and "'--seed'" in p.stderr
