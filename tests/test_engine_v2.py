"""Engine v2: the stepper, team events, dynamics, adapters, safety stages, plants, recordings."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from swarmshaper.build import build_simulation, make_brain
from swarmshaper.engine.adapters import ADAPTERS, NearIdentity
from swarmshaper.engine.brain import Brain, BrainContext
from swarmshaper.engine.dynamics import DYNAMICS
from swarmshaper.engine.dynamics.two_wheeled import TwoWheeled
from swarmshaper.engine.recorder import Recording
from swarmshaper.engine.safety import SAFETY, SafetyContext
from swarmshaper.engine.sensors.neighbours import SensingParams
from swarmshaper.engine.simulation import EngineParams, Simulation
from swarmshaper.engine.stop import StopParams
from swarmshaper.errors import InputError
from swarmshaper.experiments.ch2 import THESIS, thesis_scenario
from swarmshaper.runner import run
from swarmshaper.scenario import scenario_from_dict

DATA = Path(__file__).parent / "data"
D9 = np.asarray(THESIS["objective_map"], dtype=float)


def ch2_dict(**over) -> dict:
    d = {
        "name": "t",
        "protocol": "ch2-conflict-plus",
        "seed": 0,
        "sensing": {"range": 20.0},
        "control": {"range": 18.0, "dt": 0.01},
        "formation": {"points": THESIS["objective_map"]},
        "robots": {"count": 9, "region": 40.0},
        "stop": {"t_max": 60.0, "tolerance": 0.1},
    }
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(d.get(k), dict):
            d[k] = {**d[k], **v}
        else:
            d[k] = v
    return d


# -- dynamics against closed forms ------------------------------------------------------


def test_single_integrator_straight_line():
    dyn = DYNAMICS.get("single-integrator")()
    x = np.array([[1.0, 2.0], [-3.0, 0.5]])
    u = np.array([[0.5, -1.0], [2.0, 0.0]])
    s = dyn.initial_state(x, None)
    for _ in range(100):
        s = dyn.step(s, u, 0.01, None)
    np.testing.assert_allclose(s, x + 1.0 * u, atol=1e-12)


def test_discrete_model_3_7_and_cap():
    dyn = DYNAMICS.get("discrete")(DYNAMICS.get("discrete").Options(tau=0.2, max_step=0.5))
    assert dyn.step_period(0.01) == 0.2
    s = np.zeros((2, 2))
    u = np.array([[1.0, 0.0], [10.0, 0.0]])  # 0.2 m and 2 m per sample; the second is capped
    for _ in range(5):
        s = dyn.step(s, u, 0.2, None)
    np.testing.assert_allclose(s, [[1.0, 0.0], [2.5, 0.0]], atol=1e-12)


def _two_wheeled(**kw):
    return TwoWheeled(TwoWheeled.Options(**kw))


def test_two_wheeled_straight_line():
    dyn = _two_wheeled(wheel_base=2.0, initial_heading=0.7)
    s = dyn.initial_state(np.array([[1.0, -1.0]]), None)
    cmd = np.array([[1.5, 1.5]])
    for _ in range(200):
        s = dyn.step(s, cmd, 0.01, None)
    np.testing.assert_allclose(s[0, :2], [1.0 + 3.0 * np.cos(0.7), -1.0 + 3.0 * np.sin(0.7)])
    np.testing.assert_allclose(s[0, 2:5], [0.7, 1.5, 1.5])


def test_two_wheeled_circle_for_unequal_wheels():
    b = 1.0
    vl, vr = 1.0, 2.0  # right faster: counter-clockwise, radius (b / 2)(vr + vl)/(vr - vl)
    rc = 0.5 * b * (vr + vl) / (vr - vl)
    dyn = _two_wheeled(wheel_base=b)
    s = dyn.initial_state(np.zeros((1, 2)), None)
    centre = np.array([0.0, rc])  # to the left of heading 0
    pts = []
    for _ in range(700):
        s = dyn.step(s, np.array([[vl, vr]]), 0.01, None)
        pts.append(s[0, :2].copy())
    np.testing.assert_allclose(np.hypot(*(np.array(pts) - centre).T), rc, rtol=1e-10)
    # angular speed (vr - vl) / b: after 7 s the heading turned by 7 rad
    assert np.angle(np.exp(1j * (s[0, 2] - 7.0))) == pytest.approx(0.0, abs=1e-9)


def test_two_wheeled_limits_dead_zone_and_delay():
    dyn = _two_wheeled(wheel_base=1.0, max_wheel_speed=1.0, dead_zone=0.2, delay_steps=2)
    s = dyn.initial_state(np.zeros((1, 2)), None)
    assert s.shape == (1, 5 + 4)
    seen = []
    for cmd in ([4.0, 2.0], [0.1, 0.5], [1.0, 1.0], [1.0, 1.0]):
        s = dyn.step(s, np.array([cmd]), 0.01, None)
        seen.append(s[0, 3:5].copy())
    # two steps of delay: nothing, nothing, then [4, 2] scaled to the limit, then dead zone
    np.testing.assert_allclose(seen, [[0, 0], [0, 0], [1.0, 0.5], [0.0, 0.5]])
    inc = _two_wheeled(wheel_base=1.0, max_wheel_change=0.1)
    s = inc.initial_state(np.zeros((1, 2)), None)
    s = inc.step(s, np.array([[5.0, -5.0]]), 0.01, None)
    np.testing.assert_allclose(s[0, 3:5], [0.1, -0.1])


def test_near_identity_adapter_moves_the_point_ahead_by_u():
    dyn = _two_wheeled(wheel_base=0.5, initial_heading=0.3)
    ad = NearIdentity(NearIdentity.Options(lookahead=0.2), 0.5, None)
    s = dyn.initial_state(np.array([[2.0, 1.0]]), None)
    u = np.array([[0.3, -0.4]])

    def ahead(state):
        return state[0, :2] + 0.2 * np.array([np.cos(state[0, 2]), np.sin(state[0, 2])])

    p0 = ahead(s)
    dt = 1e-4
    s1 = dyn.step(s, ad(u, s[:, 2]), dt, None)
    np.testing.assert_allclose((ahead(s1) - p0) / dt, u[0], atol=1e-3)


# -- the stepper ------------------------------------------------------------------------


def test_stepper_api_matches_run():
    sc = thesis_scenario("ch2-conflict", 5)
    sc = dataclasses.replace(sc, stop=dataclasses.replace(sc.stop, t_max=2.0))
    sim = Simulation.from_scenario(sc)
    assert set(sim.views()) == set(range(9))
    infos = []
    while not sim.done:
        infos.append(sim.step())
    out = sim.output()
    ref = run(sc)
    np.testing.assert_array_equal(out.recording.positions, ref.recording.positions)
    assert infos[-1].done and sum(i.remaps for i in infos) == ref.metrics["remaps"]
    sim.reset()
    again = sim.run()
    np.testing.assert_array_equal(again.recording.positions, ref.recording.positions)
    assert "formation_error" in sim.measures()


class HalfPlant:
    """A fake plant: moves each robot by half its command and counts calls."""

    def __init__(self) -> None:
        self.calls = 0

    def apply(self, world, command, dt):
        self.calls += 1
        world.state = world.state + 0.5 * dt * command


def test_fake_plant_drives_the_stepper():
    sc = thesis_scenario("ch2-conflict", 2)
    sc = dataclasses.replace(sc, stop=dataclasses.replace(sc.stop, rule="t-max", t_max=0.3))
    plant = HalfPlant()
    sim = build_simulation(sc, plant=plant)
    before = sim.world.positions.copy()
    sim.step()
    u = sim.last_command.copy()
    np.testing.assert_allclose(sim.world.positions, before + 0.5 * 0.01 * u)
    sim.run()
    assert plant.calls == 30


def test_external_commands_override_brains():
    sim = build_simulation(thesis_scenario("ch2-conflict", 2))
    x0 = sim.world.positions.copy()
    sim.step(commands={4: np.array([100.0, 0.0])})
    row = int(sim.world.rows_of([4])[0])
    np.testing.assert_allclose(sim.world.positions[row], x0[row] + [1.0, 0.0])


# -- locality and decentralisation -------------------------------------------------------


def test_views_hold_no_positions():
    sim = build_simulation(thesis_scenario("ch2-conflict", 1), start=D9 + 5000.0)
    for v in sim.views().values():
        assert np.abs(v.displacements).max() <= 20.0 + 1e-9  # displacements only, within R
        assert not hasattr(v, "pose")


# -- joining and leaving -------------------------------------------------------------------


def test_join_and_leave_bookkeeping():
    sc = thesis_scenario("ch2-conflict", 3)
    sim = build_simulation(sc)
    for _ in range(10):
        sim.step()
    sim.remove_robots([2, 5])
    sim.step()
    assert 2 not in sim.views() and 5 not in sim.views()
    new = sim.add_robots(sim.world.positions[:2] + 1.0)
    assert new.tolist() == [9, 10]  # fresh uids, never reused
    for _ in range(3):
        sim.step()
    views = sim.views()
    assert {9, 10} <= set(views)
    for v in views.values():
        assert not ({2, 5} & set(v.neighbour_ids.tolist()))  # never heard again
    # what neighbours last heard from 2 and 5 is gone with the links
    keys = sim.channel._prev_keys
    assert not np.isin(keys >> 32, [2, 5]).any() and not np.isin(keys & 0xFFFFFFFF, [2, 5]).any()
    # a joiner runs the Initialisation (2.9) on arrival: it holds a point now
    assert (sim._claims[sim.world.rows_of(new)] >= 0).all()
    out = sim.run()
    kinds = out.recording.event_counts()
    assert kinds["join"] == 2 and kinds["leave"] == 2
    rec = out.recording
    assert rec.n_uids == 11 and not rec.fixed_team
    assert np.isnan(rec.positions[-1, 2]).all()  # a robot that left has no position later


def test_robot_leaving_at_3s_still_reaches_one_to_one():
    d = ch2_dict(events=[{"t": 3.0, "leave": {"robots": [4]}}])
    m = run(scenario_from_dict(d)).metrics
    assert m["events_applied"] == 1 and m["n_robots_start"] == 9 and m["n_robots_end"] == 8
    assert m["one_to_one"] and m["converged"], m["outcome"]
    assert len(set(m["final_mapping"])) == 8


def test_join_and_fraction_leave_from_the_scenario():
    d = ch2_dict(
        events=[
            {"t": 2.0, "join": {"positions": [[5.0, 5.0]]}},
            {"t": 4.0, "leave": {"fraction": 0.3}},
            {"t": 5.0, "leave": {"robots": [9]}},  # the joiner: protected from the draw
        ],
        stop={"t_max": 8.0},
    )
    a = run(scenario_from_dict(d)).metrics
    b = run(scenario_from_dict(d)).metrics
    assert a["events_applied"] == 3 and a["n_robots_end"] == 10 - 3 - 1
    assert a["final_mapping"] == b["final_mapping"]  # drawn with the run's seed


def test_join_on_a_robot_with_bodies_is_refused_at_run_time():
    d = ch2_dict(
        robots={"positions": D9.tolist(), "radius": 1.0},
        events=[{"t": 1.0, "join": {"positions": [(D9[3] + 0.5).tolist()]}}],
        stop={"t_max": 3.0, "rule": "t-max"},
    )
    with pytest.raises(InputError, match=r"events.join.positions\[0\]: lies on robot 3"):
        run(scenario_from_dict(d))


@pytest.mark.parametrize(
    ("events", "message"),
    [
        ([{"t": -1.0, "leave": {"robots": [1]}}], "events[0].t"),
        ([{"t": 99.0, "leave": {"robots": [1]}}], "after stop.t_max"),
        ([{"t": 1.0, "leave": {"robots": [12]}}], "robot 12 does not exist"),
        (
            [{"t": 1.0, "leave": {"robots": [1]}}, {"t": 2.0, "leave": {"robots": [1]}}],
            "robot 1 has already left",
        ),
        ([{"t": 1.0}], "exactly one of 'join' or 'leave'"),
        ([{"t": 1.0, "leave": {"fraction": 1.5}}], "events[0].leave.fraction"),
        ([{"t": 1.0, "join": {"positions": [[0, 0], [0.5, 0]], "radius": 1.0}}], "joining"),
    ],
)
def test_bad_events(events, message):
    with pytest.raises(InputError) as e:
        scenario_from_dict(ch2_dict(events=events))
    assert message in e.value.line()


def test_fixed_team_protocols_refuse_events():
    from swarmshaper.experiments.ch4 import thesis_scenario as ch4

    raw = dict(ch4(2, "ch4-arbitrary-plus").raw, events=[{"t": 1.0, "leave": {"robots": [0]}}])
    with pytest.raises(InputError, match="fixed team"):
        scenario_from_dict(raw)


# -- dynamics, adapters and stages from scenario files ---------------------------------------


@pytest.mark.parametrize(
    ("over", "message"),
    [
        ({"dynamics": {"model": "two-weeled"}}, "did you mean 'two-wheeled'"),
        (
            {"dynamics": {"model": "two-wheeled", "adapter": "near-identity", "wheel_base": 0}},
            "dynamics.wheel_base",
        ),
        (
            {
                "dynamics": {
                    "model": "two-wheeled",
                    "adapter": "near-identity",
                    "max_wheel_speed": -1.0,
                }
            },
            "dynamics.max_wheel_speed",
        ),
        ({"dynamics": {"model": "two-wheeled"}}, 'set adapter = "near-identity"'),
        ({"dynamics": {"adapter": "near-identity"}}, "no adapter needed"),
        ({"dynamics": {"model": "discrete", "tau": "0.1"}}, "dynamics.tau"),
        ({"safety": [{"stage": "separaton"}]}, "did you mean 'separation'"),
        ({"safety": [{"stage": "separation", "gain": True}]}, "safety[0].gain"),
        ({"safety": [{"gain": 1.0}]}, "safety[0].stage"),
    ],
)
def test_bad_plugin_tables(over, message):
    with pytest.raises(InputError) as e:
        scenario_from_dict(ch2_dict(**over))
    assert message in e.value.line()


def _ch2_on_wheels(seed: int) -> tuple[bool, str]:
    d = ch2_dict(
        seed=seed,
        dynamics={"model": "two-wheeled", "wheel_base": 1.0, "adapter": "near-identity"},
    )
    m = run(scenario_from_dict(d)).metrics
    return bool(m["converged"]), m["dynamics"]["model"]


def test_chapter_2_on_two_wheeled_robots():
    """ch2-conflict-plus through the near-identity adapter, seeds 0-9 (docs/design.md
    has 20: 19 of them within 0.1 m, seed 16 the one that is not)."""
    runs = [_ch2_on_wheels(s) for s in range(10)]
    assert all(model == "two-wheeled" for _, model in runs)
    assert sum(ok for ok, _ in runs) >= 9  # measured: 10 of 10


def test_separation_stage_keeps_coincident_robots_apart():
    x = np.repeat(D9[:1], 3, axis=0)  # three robots on one spot
    d = ch2_dict(
        protocol="ch2-conflict",
        formation={"points": D9[:3].tolist()},
        robots={"positions": x.tolist(), "count": 3},
        safety=[{"stage": "separation", "distance": 2.0}],
        stop={"rule": "t-max", "t_max": 3.0},
    )
    m = run(scenario_from_dict(d)).metrics
    assert m["safety_interventions"]["separation"] > 0
    sim = build_simulation(scenario_from_dict(d))
    sim.run()
    x = sim.world.positions
    dist = np.hypot(*(x[:, None] - x[None]).transpose(2, 0, 1))[np.triu_indices(3, 1)]
    assert dist.min() > 1.5


@pytest.mark.parametrize("model", sorted(DYNAMICS.names()))
def test_every_dynamics_is_deterministic(model):
    dyn = {"model": model}
    if DYNAMICS.get(model).command == "wheels":
        dyn.update(adapter="near-identity", wheel_base=1.0, dead_zone=0.01, delay_steps=1)
    d = ch2_dict(seed=4, dynamics=dyn, stop={"t_max": 2.0})
    a, b = run(scenario_from_dict(d)), run(scenario_from_dict(d))
    np.testing.assert_array_equal(a.recording.positions, b.recording.positions)


@pytest.mark.parametrize("stage", sorted(SAFETY.names()))
def test_every_safety_stage_is_deterministic_and_counted(stage):
    extra = {}
    if SAFETY.get(stage).acts_on == "wheels":  # a wheel stage needs wheeled robots
        extra["dynamics"] = {"model": "two-wheeled", "adapter": "near-identity", "wheel_base": 1.0}
    d = ch2_dict(
        protocol="ch2-conflict",
        seed=6,
        safety=[{"stage": stage}],
        robots={"radius": 1.0},
        stop={"t_max": 2.0},
        **extra,
    )
    a, b = run(scenario_from_dict(d)), run(scenario_from_dict(d))
    np.testing.assert_array_equal(a.recording.positions, b.recording.positions)
    assert stage in a.metrics["safety_interventions"]


def test_plus_variants_run_the_anchor_guard_as_a_stage():
    m = run(thesis_scenario("ch2-conflict-plus", 0)).metrics
    assert set(m["safety_interventions"]) == {"anchor-guard"}


def test_anchor_guard_stage_matches_an_independent_reference():
    """Recompute the guard by hand for one robot and compare."""
    sc = thesis_scenario("ch2-conflict-plus", 0)
    sim = build_simulation(sc)
    batch = sim._batch
    stage = SAFETY.get("anchor-guard")(SafetyContext(20.0, 0.01, D9))
    u = np.zeros((batch.n, 2))
    out, hit = stage.apply(batch, u, None)
    for i in range(batch.n):
        a, b = batch.offsets[i], batch.offsets[i + 1]
        pts = batch.messages[a:b]
        own = batch.own_claims[i]
        if b == a:
            continue
        mapd = np.linalg.norm(D9[pts] - D9[own], axis=1)
        j = int(np.argmin(mapd))
        disp = batch.displacements[a + j]
        dist = np.linalg.norm(disp)
        excess = (dist - 18.0) / 2.0
        want = np.zeros(2) if excess <= 0 else min(excess, 1.0) * 2.0 * disp / dist
        np.testing.assert_allclose(out[i], want, atol=1e-12)
        assert hit[i] == (excess > 0)


# -- recordings -----------------------------------------------------------------------------


def test_schema_1_recordings_load(tmp_path):
    rec = Recording.load(DATA / "recording_schema1.npz")
    assert rec.meta["converted_from_schema"] == 1 and rec.fixed_team
    assert rec.positions.shape == (51, 9, 2) and rec.n_uids == 9
    # the same run today gives the same trajectory
    sc = thesis_scenario("ch2-conflict", 1)
    sc = dataclasses.replace(sc, stop=dataclasses.replace(sc.stop, t_max=0.5))
    np.testing.assert_array_equal(run(sc).recording.positions, rec.positions)
    rec.save(tmp_path / "v2.npz")
    back = Recording.load(tmp_path / "v2.npz")
    np.testing.assert_array_equal(back.positions, rec.positions)


def test_newer_schema_is_refused(tmp_path):
    rec = Recording.load(DATA / "recording_schema1.npz")
    path = rec.save(tmp_path / "r.npz")
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays.pop("meta")))
    meta["schema"] = 99
    np.savez(path, meta=np.array(json.dumps(meta)), **arrays)
    with pytest.raises(InputError, match="schema version 99 is newer"):
        Recording.load(path)


def test_two_wheeled_recordings_keep_headings_and_wheels(tmp_path):
    d = ch2_dict(
        dynamics={"model": "two-wheeled", "wheel_base": 1.0, "adapter": "near-identity"},
        stop={"t_max": 1.0},
    )
    rec = run(scenario_from_dict(d)).recording
    assert rec.headings.shape == rec.positions.shape[:2]
    assert rec.wheel_speeds.shape == rec.positions.shape
    back = Recording.load(rec.save(tmp_path / "w.npz"))
    np.testing.assert_array_equal(back.headings, rec.headings)


def test_brain_context_matches_scenario():
    sc = thesis_scenario("ch2-conflict", 0)
    b = make_brain(sc)
    assert b.context.sensing_range == 20.0 and b.context.control_range == 18.0
    assert ADAPTERS.names() == ["near-identity"]
    sim = Simulation(
        D9 + 3.0,
        b,
        sensing=SensingParams(20.0),
        rng=np.random.default_rng(1),
        engine=EngineParams(dt=0.01),
        stop=StopParams(rule="t-max", t_max=0.05),
        formation=D9,
    )
    assert sim.run().steps == 5


# -- the Chapter 6 follower from a scenario file ---------------------------------------------

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_path_follower_protocol_reaches_the_goal():
    from swarmshaper.scenario import load_scenario

    sc = load_scenario(EXAMPLES / "follow-waypoints.toml")
    res = run(sc)
    m = res.metrics
    assert m["converged"] and m["reached"] and m["outcome"] == "goal-reached"
    goal = np.asarray(sc.protocol_options.waypoints[-1])
    final = res.recording.positions[-1]
    assert (np.hypot(*(final - goal).T) <= 0.5 + 20.0 * 0.01).all()  # stopped at the goal
    assert res.recording.headings is not None


def test_wheel_protocol_on_a_velocity_model_is_refused():
    from swarmshaper.tomlfile import read_toml

    raw = read_toml(EXAMPLES / "follow-waypoints.toml")
    raw["dynamics"] = {"model": "single-integrator"}
    with pytest.raises(InputError, match="commands wheel speeds"):
        scenario_from_dict(raw)


# -- roles: one brain per role, leaders sensed at any range --------------------------------


class _Still(Brain):
    name = "still"

    def control(self, batch, memories, workspace):
        return np.zeros((batch.n, 2))


class _ToLeaders(Brain):
    """Moves toward the centroid of the leaders it senses (any range)."""

    name = "to-leaders"
    sensors = ("leaders",)

    def control(self, batch, memories, workspace):
        off = batch.extra["leader_offsets"]
        lead = batch.extra["leaders"]
        u = np.zeros((batch.n, 2))
        for i in range(batch.n):
            d = lead[off[i] : off[i + 1]]
            if d.size:
                u[i] = d.mean(axis=0)
        return u


def test_one_brain_per_role_and_the_leaders_sensor():
    ctx = BrainContext(sensing_range=5.0)
    start = np.array([[0.0, 0.0], [100.0, 0.0], [0.0, 80.0], [-60.0, -60.0]])
    sim = Simulation(
        start,
        _ToLeaders(ctx),
        role=["leader", "follower", "follower", "follower"],
        role_brains={"leader": _Still(ctx)},
        sensing=SensingParams(5.0),
        rng=np.random.default_rng(0),
        stop=StopParams(rule="t-max", t_max=10.0),
    )
    views = sim.views()
    assert views[1].leaders.tolist() == [[-100.0, 0.0]]  # far beyond R, still sensed
    assert views[0].leaders.shape == (0, 2)  # a leader does not sense itself
    out = sim.run()
    x = sim.world.positions
    np.testing.assert_array_equal(x[0], [0.0, 0.0])  # the leader stood still
    assert np.hypot(*x[1:].T).max() < 0.01  # followers reached it: e^-10 of the way left
    assert out.recording.uid_role.tolist() == [1, 2, 2, 2]


@pytest.mark.parametrize(
    "values",
    [
        [0.5 * k for k in range(9000)],
        [bool(k % 3) for k in range(9000)],
        [k for k in range(5000)] + [0.25] * 4000,  # ints, then floats: float64
        [True] * 4096 + [7] * 10,  # flags, then ints: int64
        [np.float64(k) / 7 for k in range(4097)],
        [],
    ],
    ids=["floats", "flags", "ints-floats", "flags-ints", "numpy", "empty"],
)
def test_series_column_is_the_list_as_an_array(values):
    """The recorder's chunked series give what one list would, dtype and bytes."""
    from swarmshaper.engine.recorder import Column

    col = Column()
    for v in values:
        col.append(v)
    want = np.asarray(values)
    got = col.array()
    assert len(col) == len(values)
    assert got.dtype == want.dtype and got.tobytes() == want.tobytes()
    if len({type(v) for v in values}) == 1:  # closed chunks: item-size bytes a value
        assert col.nbytes == (len(values) // Column.CHUNK) * Column.CHUNK * want.itemsize
