"""The barrier-certificates safety stage (decentralised projection-point QP, two-wheeled)."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize

from swarmshaper.build import build_simulation
from swarmshaper.engine.brain import Brain, BrainContext
from swarmshaper.engine.dynamics.two_wheeled import TwoWheeled
from swarmshaper.engine.dynamics.two_wheeled import step as two_wheeled_step
from swarmshaper.engine.localview import ViewBatch
from swarmshaper.engine.safety import SAFETY, SafetyContext
from swarmshaper.engine.safety.barrier import nominal_u, solve_exact_2d
from swarmshaper.engine.sensors import SENSORS
from swarmshaper.engine.sensors.neighbours import SensingParams
from swarmshaper.engine.simulation import EngineParams, Simulation
from swarmshaper.engine.stop import StopParams
from swarmshaper.runner import result_of
from swarmshaper.scenario import scenario_from_dict
from swarmshaper.tomlfile import read_toml

ROOT = Path(__file__).resolve().parents[1]
R = 0.5  # body radius
BASE = 1.0  # wheel base
VMAX = 1.0
DT = 0.05
SOLVERS = ("exact-2d", "daqp-direct", "daqp", "quadprog", "osqp", "clarabel")
OPTIONAL = {"quadprog": "quadprog", "osqp": "osqp", "clarabel": "clarabel"}  # not dependencies
CLS = SAFETY.get("barrier-certificates")


def _stage(wheel_base=BASE, vmax=VMAX, **opts):
    ctx = SafetyContext(20.0, DT, np.zeros((0, 2)), R, wheel_base=wheel_base, max_wheel_speed=vmax)
    return CLS(ctx, CLS.Options(**opts))


def _batch(rows):
    """A ViewBatch from per-row (neighbour displacements, wall displacements, heading, wheels)."""
    disp, walls, off, woff = [], [], [0], [0]
    for d, w, _, _ in rows:
        disp.extend(d)
        walls.extend(w)
        off.append(len(disp))
        woff.append(len(walls))
    n, e = len(rows), len(disp)
    return ViewBatch(
        uid=np.arange(n),
        offsets=np.array(off),
        observer=np.repeat(np.arange(n), np.diff(off)),
        displacements=np.array(disp, float).reshape(-1, 2),
        neighbour_ids=np.arange(e),
        messages=np.full(e, -1),
        own_claims=np.full(n, -1),
        neighbour_roles=np.full(e, 2, np.int8),
        heading=np.array([r[2] for r in rows], float),
        wheels=np.array([r[3] for r in rows], float),
        extra={"border_offsets": np.array(woff), "borders": np.array(walls, float).reshape(-1, 2)},
    )


def _u_of(wheels, heading, l_):
    """The projection-point velocity of wheel speeds, written out from (1)."""
    v = 0.5 * (wheels[0] + wheels[1])
    omega = (wheels[1] - wheels[0]) / BASE
    c, s = np.cos(heading), np.sin(heading)
    return np.array([v * c - l_ * omega * s, v * s + l_ * omega * c])


def _constraints(neigh, walls, heading, l_, gamma, margin=0.0):
    """``(G, h)`` of the QP written out independently: ``G u <= h``."""
    e = np.array([np.cos(heading), np.sin(heading)])
    G, h = [], []
    for pts, dsafe, share in ((neigh, 2 * R + margin + l_, 0.5), (walls, R + margin + l_, 1.0)):
        for c in pts:
            d = np.asarray(c, float) - l_ * e
            G.append(2 * d)
            h.append(share * gamma * (d @ d - dsafe**2))
    k = 0.5 * BASE / l_
    ep = np.array([-e[1], e[0]])
    for row in (e + k * ep, e - k * ep):  # v_r, v_l
        G += [row, -row]
        h += [VMAX, VMAX]
    return np.array(G), np.array(h)


# a fixed case: heading 0.3, driving at 0.8 m/s, two robots and a wall within R' = 2 m
CASE_NEIGH = [[1.4, 0.3], [0.9, -1.1]]
CASE_WALLS = [[0.0, 1.3]]
CASE_HEAD = 0.3
CASE_CMD = np.array([[0.8, 0.8]])


def _case(neigh=CASE_NEIGH, walls=CASE_WALLS):
    return _batch([(neigh, walls, CASE_HEAD, [0.8, 0.8])])


# -- one robot's QP -----------------------------------------------------------------------


def test_nothing_within_range_passes_the_command_unchanged():
    st = _stage()
    cmd = np.array([[0.7, 0.9]])
    b = _batch([([[2.5, 0.0], [0.0, -3.0]], [[0.0, 2.2]], 0.0, [0.7, 0.9])])
    out, hit = st.apply(b, cmd, None)
    np.testing.assert_array_equal(out, cmd)
    assert hit.tolist() == [False] and st.stats["qp"] == 0


def test_a_nominal_that_breaks_no_row_passes_unchanged():
    st = _stage()
    cmd = np.array([[-0.5, -0.5]])  # backing away from a robot ahead
    out, hit = st.apply(_batch([([[1.2, 0.0]], [], 0.0, [0.0, 0.0])]), cmd, None)
    np.testing.assert_array_equal(out, cmd)
    assert hit.tolist() == [False]


def test_the_qp_solution_satisfies_every_row_and_is_the_optimum():
    st = _stage(range=2.0, gamma=2.0)
    l_ = st.projection
    assert l_ == pytest.approx(0.25)  # half the body radius
    out, hit = st.apply(_case(), CASE_CMD, None)
    assert hit.tolist() == [True]
    u = _u_of(out[0], CASE_HEAD, l_)
    G, h = _constraints(CASE_NEIGH, CASE_WALLS, CASE_HEAD, l_, 2.0)
    u_nom = _u_of(CASE_CMD[0], CASE_HEAD, l_)
    assert np.any(G @ u_nom > h + 1e-6)  # the nominal breaks a row, so the test can fail
    assert np.all(G @ u <= h + 1e-7)
    # the optimum by an independent solver (SLSQP) on the written-out QP
    ref = minimize(
        lambda x: float((x - u_nom) @ (x - u_nom)),
        np.zeros(2),
        jac=lambda x: 2 * (x - u_nom),
        constraints=[{"type": "ineq", "fun": lambda x: h - G @ x, "jac": lambda x: -G}],
        method="SLSQP",
        options={"ftol": 1e-14, "maxiter": 500},
    )
    assert ref.success
    np.testing.assert_allclose(u, ref.x, atol=1e-6)
    assert np.all(np.abs(out) <= VMAX + 1e-12)


@pytest.mark.parametrize(
    ("neigh", "walls", "dsafe", "share"),
    [([[1.6, 0.0]], [], 2 * R + 0.25, 0.5), ([], [[1.1, 0.0]], R + 0.25, 1.0)],
)
def test_one_obstacle_ahead_caps_the_speed_at_the_barrier_bound(neigh, walls, dsafe, share):
    """Straight at one obstacle: (3) is the one active row, 2 |d| v <= s gamma h."""
    st = _stage(range=2.0, gamma=2.0)
    out, hit = st.apply(_batch([(neigh, walls, 0.0, [0.5, 0.5])]), np.array([[0.5, 0.5]]), None)
    d = (neigh + walls)[0][0] - 0.25  # from the projection point, l = 0.25 m ahead
    v = share * 2.0 * (d * d - dsafe**2) / (2 * d)
    assert 0 < v < 0.5
    np.testing.assert_allclose(out, [[v, v]], atol=1e-12)
    assert hit.tolist() == [True]


@pytest.mark.parametrize("solver", SOLVERS)
def test_every_solver_gives_the_same_answer(solver):
    if solver in OPTIONAL:
        pytest.importorskip(OPTIONAL[solver])
    ref, _ = _stage(range=2.0).apply(_case(), CASE_CMD, None)
    st = _stage(range=2.0, solver=solver)
    out, hit = st.apply(_case(), CASE_CMD, None)
    assert hit.tolist() == [True] and st.stats == {
        "qp": 1,
        "relaxed": 0,
        "infeasible": 0,
        "guarded": 0,
    }
    np.testing.assert_allclose(out, ref, atol=1e-5)


@pytest.mark.parametrize("solver", SOLVERS)
def test_an_infeasible_qp_brakes_and_is_counted(solver):
    if solver in OPTIONAL:
        pytest.importorskip(OPTIONAL[solver])
    # three robots pressing from the sides and ahead, each inside the safety distance of
    # the projection point: the side rows add up to u_x >= 0.8, the front row to u_x < 0
    st = _stage(range=2.0, solver=solver, relax=False)
    b = _batch([([[0.0, 1.05], [0.0, -1.05], [1.05, 0.0]], [], 0.0, [0.3, 0.3])])
    out, hit = st.apply(b, np.array([[0.5, 0.5]]), None)
    np.testing.assert_array_equal(out, [[0.0, 0.0]])
    assert hit.tolist() == [True] and st.stats == {
        "qp": 1,
        "relaxed": 0,
        "infeasible": 1,
        "guarded": 0,
    }


@pytest.mark.parametrize("solver", ["exact-2d", "daqp"])
def test_an_infeasible_qp_is_relaxed_to_come_no_nearer(solver):
    # a robot facing into an arena corner, both walls 0.6 m from its centre: its
    # projection point is inside D of both, and recovering at the rate gamma asks
    # about 2 m/s, beyond the wheel limit.  Relaxed, (3) becomes 2 d . u <= max(b, 0)
    # and backing out of the corner, which the brain commands, comes nearer neither wall.
    head = np.pi / 4
    b = _batch([([], [[0.6, 0.0], [0.0, 0.6]], head, [0.0, 0.0])])
    cmd = np.array([[-0.5, -0.5]])
    strict = _stage(range=2.0, solver=solver, relax=False)
    out0, _ = strict.apply(b, cmd, None)
    assert strict.stats["infeasible"] == 1 and np.all(out0 == 0.0)
    st = _stage(range=2.0, solver=solver)
    out, _ = st.apply(b, cmd, None)
    assert st.stats == {"qp": 1, "relaxed": 1, "infeasible": 0, "guarded": 0}
    e = np.array([[np.cos(head), np.sin(head)]])
    _, A, bb = st.rows(b, e)
    u = nominal_u(out, e, BASE, st.projection)
    assert np.all(A @ u[0] <= np.maximum(bb, 0.0) + 1e-7)
    np.testing.assert_allclose(out, cmd, atol=1e-6)
    # driving further into the corner is refused even relaxed: it would come nearer
    fwd, _ = st.apply(b, -cmd, None)
    uf = nominal_u(fwd, e, BASE, st.projection)
    assert np.all(A @ uf[0] <= np.maximum(bb, 0.0) + 1e-7)
    assert fwd.sum() < 0.1


def test_exact_2d_matches_a_general_solver_on_random_qps():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(300, 6, 2))
    A /= np.linalg.norm(A, axis=2, keepdims=True)
    b = rng.uniform(-0.3, 1.0, size=(300, 6))
    u_nom = rng.normal(scale=1.5, size=(300, 2))
    u, ok = solve_exact_2d(A, b, u_nom)
    from qpsolvers import solve_qp

    n_ok = 0
    for k in range(300):
        x = solve_qp(np.eye(2), -u_nom[k], G=A[k], h=b[k], solver="daqp")
        assert ok[k] == (x is not None), k
        if x is not None:
            n_ok += 1
            np.testing.assert_allclose(u[k], x, atol=1e-7)
    assert 50 < n_ok < 300  # both kinds of case occur


@pytest.mark.parametrize("neighbour", [[0.0, 0.0], [0.25, 0.0]])
def test_zero_length_displacements_give_finite_output(neighbour):
    # on the body centre (a zero sensed displacement), and on the projection point
    for solver in ("exact-2d", "daqp-direct"):
        st = _stage(solver=solver)
        out, _ = st.apply(
            _batch([([neighbour], [], 0.0, [0.5, 0.5])]), np.array([[0.5, 0.5]]), None
        )
        assert np.all(np.isfinite(out))
    # at the projection point no velocity of that point changes h: brake
    if neighbour == [0.25, 0.0]:
        np.testing.assert_array_equal(out, [[0.0, 0.0]])


def test_exact_2d_and_daqp_agree_on_a_large_batch():
    """More robots than one chunk, with different row counts (the chunking and padding)."""
    rng = np.random.default_rng(7)
    rows = []
    for _ in range(300):
        k = int(rng.integers(0, 6))
        ang = rng.uniform(-np.pi, np.pi, k)
        dist = rng.uniform(1.1, 2.5, k)
        neigh = np.stack([dist * np.cos(ang), dist * np.sin(ang)], axis=1).tolist()
        walls = [[0.0, float(rng.uniform(0.6, 2.5))]] if rng.random() < 0.3 else []
        rows.append((neigh, walls, float(rng.uniform(-np.pi, np.pi)), [0.0, 0.0]))
    b = _batch(rows)
    cmd = rng.uniform(-1.0, 1.0, size=(300, 2))
    a_st, d_st = _stage(range=2.0), _stage(range=2.0, solver="daqp-direct")
    a, a_hit = a_st.apply(b, cmd, None)
    d, d_hit = d_st.apply(b, cmd, None)
    assert a_st.stats == d_st.stats and a_st.stats["qp"] > 100
    np.testing.assert_allclose(a, d, atol=1e-6)
    np.testing.assert_array_equal(a_hit, d_hit)
    # every row left alone keeps its command exactly, every row changed was changed
    np.testing.assert_array_equal(a[~a_hit], cmd[~a_hit])
    assert np.all(np.abs(a[a_hit] - cmd[a_hit]).max(axis=1) > 1e-9)


def test_a_row_does_not_change_when_robots_outside_its_range_are_added():
    st = _stage(range=2.0)
    alone, _ = st.apply(_case(), CASE_CMD, None)
    crowd = _batch(
        [
            (
                CASE_NEIGH + [[2.1, 0.0], [-1.5, -1.5], [0.0, -2.05]],
                CASE_WALLS,
                CASE_HEAD,
                [0.8, 0.8],
            ),
            ([[-1.4, -0.3]], [], 1.0, [0.2, 0.4]),
            ([], [], -2.0, [0.5, 0.5]),
        ]
    )
    cmd = np.vstack([CASE_CMD, [[0.3, 0.3]], [[0.5, 0.5]]])
    out, _ = st.apply(crowd, cmd, None)
    np.testing.assert_array_equal(out[0], alone[0])
    np.testing.assert_array_equal(out[2], cmd[2])


def test_rotating_the_view_and_heading_leaves_the_wheels_unchanged():
    st = _stage(range=2.0)
    ref, _ = st.apply(_case(), CASE_CMD, None)
    a = 1.1
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    b = _batch(
        [
            (
                (np.array(CASE_NEIGH) @ rot.T).tolist(),
                (np.array(CASE_WALLS) @ rot.T).tolist(),
                CASE_HEAD + a,
                [0.8, 0.8],
            )
        ]
    )
    out, _ = st.apply(b, CASE_CMD, None)
    np.testing.assert_allclose(out, ref, atol=1e-12)


def test_it_needs_the_wheel_base_when_it_runs():
    st = _stage(wheel_base=None)  # a wheels stage is built for any team; it runs on wheels only
    with pytest.raises(ValueError, match="wheel_base"):
        st.apply(_case(), CASE_CMD, None)


# -- runs ---------------------------------------------------------------------------------


class _Forward(Brain):
    """Speeds up straight ahead to 0.5 m/s (no goal of its own)."""

    name = "forward"
    command = "wheels"

    def control(self, batch, memories, workspace):
        return np.minimum(batch.wheels + 0.1, 0.5)


def _sim(start, headings, stages, *, arena=None, t_max=20.0):
    return Simulation(
        np.asarray(start, float),
        _Forward(BrainContext(sensing_range=20.0, dt=DT)),
        sensing=SensingParams(20.0),
        rng=np.random.default_rng(0),
        engine=EngineParams(dt=DT, record_every=1),
        stop=StopParams(rule="t-max", t_max=t_max),
        dynamics=TwoWheeled(TwoWheeled.Options(wheel_base=BASE, max_wheel_speed=VMAX)),
        safety=stages,
        radius=R,
        headings=np.asarray(headings, float),
        arena=arena,
        sensors=[SENSORS.get("borders")(None, 20.0)] if arena is not None else [],
    )


def _min_gap(sim):
    gap = np.inf
    while not sim.done:
        sim.step()
        x = sim.world.positions
        gap = min(gap, float(np.hypot(*(x[1] - x[0]))) - 2 * R)
    return gap


@pytest.mark.parametrize("offset", [0.0, 0.05])
def test_head_on_robots_never_overlap_and_collide_without_the_stage(offset):
    start, heads = [[-4.0, 0.0], [4.0, offset]], [0.0, np.pi]
    assert _min_gap(_sim(start, heads, [])) < 0  # so that the test can fail
    st = _stage()
    assert _min_gap(_sim(start, heads, [st])) > 0
    assert st.stats["qp"] > 0 and st.stats["infeasible"] == 0


def test_translating_the_start_changes_no_relative_trajectory():
    c = np.array([31.5, -7.25])
    start, heads = np.array([[-4.0, 0.0], [4.0, 0.05]]), [0.0, np.pi]
    a = _sim(start, heads, [_stage()], t_max=10.0)
    b = _sim(start + c, heads, [_stage()], t_max=10.0)
    while not a.done:
        a.step()
        b.step()
        np.testing.assert_allclose(b.world.positions - c, a.world.positions, atol=1e-9)


def test_a_robot_driving_at_a_wall_stops_short_of_it():
    arena = (-10.0, -10.0, 5.0, 10.0)
    free = _sim([[0.0, 0.0], [-8.0, 8.0]], [0.0, np.pi], [], arena=arena, t_max=15.0)
    free.run()
    assert free.world.positions[0, 0] > 5.0  # without the stage it drives through the wall
    st = _stage()
    sim = _sim([[0.0, 0.0], [-8.0, 8.0]], [0.0, np.pi], [st], arena=arena, t_max=15.0)
    xs = []
    while not sim.done:
        sim.step()
        xs.append(float(sim.world.positions[0, 0]))
    # h >= 0 for the wall point: |p - w| >= r + l with p = x + l e, so x <= 5 - r - 2 l
    stop = 5.0 - R - 2 * st.projection
    assert max(xs) <= stop + 1e-9
    assert xs[-1] > stop - 0.05  # and it got there
    assert abs(sim.world.state[0, 3:5]).max() < 0.05


def test_a_chapter5_team_with_barriers_has_no_collision():
    """The 6-follower, 2-leader team whose seed 5 collides without avoidance
    (tests/test_ch5_leader_follower.py)."""
    raw = copy.deepcopy(read_toml(ROOT / "examples" / "ch5-leaders.toml"))
    raw["robots"]["count"] = 6
    raw["leaders"]["positions"] = [[-1.0, 0.0], [1.0, 0.0]]
    raw["seed"] = 5
    raw.pop("safety")
    sc = scenario_from_dict(raw)
    sim = build_simulation(sc)
    st = _stage(range=2.0)
    sim.safety = [st]
    sim.reset()
    m = result_of(sc, sim, sim.run()).metrics
    assert m["collisions"] == 0 and m["border_violations"] == 0 and m["min_separation"] > 0
    assert m["converged"]
    assert st.stats["qp"] > 0


# -- the guard: no pair closes inside the safety distance, no body crosses a wall ---------
#
# Every run below asserts, at every step and for every pair, that the centre distance is
# at least min(S, its start), S = 2 r + margin the stage's safety distance, and that every
# centre stays at least min(r + margin, its start) from every wall: what the guard (5)-(6)
# guarantees over one step of the plant (6.1), so over the run by induction.  Contact
# (2 r) is below S, so no bodies touch either.

#: (radius, wheel base, wheel limit, dt, range R' (None: 4 r), margin, arena half sizes)
ROBOTARIUM = (0.055, 0.11, 0.5, 0.033, None, 0.01, (1.6, 1.0))
CH5 = (0.5, 1.0, 1.0, 0.05, 2.0, 0.2, (14.5, 9.1))


class _GoTo(Brain):
    """Every robot to its own goal: a single-integrator velocity toward it, mapped to
    ``v = e . dx`` and ``omega = 2 atan2(e_perp . dx, e . dx)`` (the rps mapping)."""

    name = "go-to"
    command = "wheels"
    sensors = ("localisation",)

    def __init__(self, context, goals, wheel_base, vmax):
        super().__init__(context)
        self.goals, self.base, self.vmax = np.asarray(goals, float), wheel_base, vmax

    def control(self, batch, memories, workspace):
        pose = batch.extra["pose"]
        dx = self.goals[batch.uid] - pose[:, :2]
        dx *= np.minimum(1.0, self.vmax / np.maximum(np.hypot(*dx.T), 1e-12))[:, None]
        c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
        v = c * dx[:, 0] + s * dx[:, 1]
        omega = 2.0 * np.arctan2(-s * dx[:, 0] + c * dx[:, 1], v)
        w = np.stack([v - 0.5 * omega * self.base, v + 0.5 * omega * self.base], axis=1)
        peak = np.abs(w).max(axis=1)
        w[peak > self.vmax] *= (self.vmax / peak[peak > self.vmax])[:, None]
        return w


def _starts(rng, n, box, gap):
    pts = []
    while len(pts) < n:
        p = rng.uniform(box[:2], box[2:])
        if all(np.hypot(*(p - q)) >= gap for q in pts):
            pts.append(p)
    return np.array(pts)


def _guarded_run(scale, start, heads, goals, steps, **opts):
    """Run the crowd with the stage (``opts``); the worst margins against the bounds.

    Returns
    -------
    pair, wall, stage
        The least ``d - min(S, d_0)`` over pairs and steps, the least
        ``w - min(r + margin, w_0)`` over robots, walls and steps (m), and the stage.
    """
    r, base, vmax, dt, rng_, margin, (hx, hy) = scale
    arena = (-hx, -hy, hx, hy)
    ctx = SafetyContext(1e3, dt, None, r, wheel_base=base, max_wheel_speed=vmax)
    o = {"margin": margin, **({} if rng_ is None else {"range": rng_}), **opts}
    st = CLS(ctx, CLS.Options(**o))
    sim = Simulation(
        np.asarray(start, float),
        _GoTo(BrainContext(sensing_range=1e3, dt=dt), goals, base, vmax),
        sensing=SensingParams(1e3),
        rng=np.random.default_rng(0),
        engine=EngineParams(dt=dt, record_every=10**6),
        stop=StopParams(rule="t-max", t_max=(steps - 0.5) * dt),
        dynamics=TwoWheeled(TwoWheeled.Options(wheel_base=base, max_wheel_speed=vmax)),
        safety=[st],
        radius=r,
        headings=np.asarray(heads, float),
        arena=arena,
        sensors=[SENSORS.get("borders")(None, 1e3), SENSORS.get("localisation")(None, 1e3)],
    )

    def walls(x):
        return np.stack([x[:, 0] + hx, x[:, 1] + hy, hx - x[:, 0], hy - x[:, 1]], axis=1)

    x = sim.world.positions
    iu, ju = np.triu_indices(x.shape[0], 1)
    pair_bound = np.minimum(np.hypot(*(x[iu] - x[ju]).T), 2 * r + margin)
    wall_bound = np.minimum(walls(x), r + margin)
    pair = wall = np.inf
    while not sim.done:
        sim.step()
        x = sim.world.positions
        pair = min(pair, float((np.hypot(*(x[iu] - x[ju]).T) - pair_bound).min()))
        wall = min(wall, float((walls(x) - wall_bound).min()))
    assert sim.step_index >= steps - 1
    return pair, wall, st


def _crowd(scale, n, seed, goal):
    r, _, _, _, _, margin, (hx, hy) = scale
    rng = np.random.default_rng(seed)
    box = np.array([-hx + 2 * r, -hy + 2 * r, hx - 2 * r, hy - 2 * r])
    start = _starts(rng, n, box, 2 * r + margin + 0.5 * r)
    return start, rng.uniform(-np.pi, np.pi, n), np.tile(goal, (n, 1))


@pytest.mark.parametrize(
    ("scale", "steps"), [(ROBOTARIUM, 300), (CH5, 200)], ids=["r=0.055", "chapter5"]
)
def test_a_crowd_converging_on_a_point_never_closes_inside_the_safety_distance(scale, steps):
    start, heads, goals = _crowd(scale, 20, 1, np.zeros(2))
    pair, wall, st = _guarded_run(scale, start, heads, goals, steps)
    assert pair >= -1e-9 and wall >= -1e-9
    assert st.stats["qp"] > 0  # the crowd did press together
    # the robotarium-scale crowd, seed 1, is one the stage without the guard lets touch
    if scale is ROBOTARIUM:
        before, _, _ = _guarded_run(scale, start, heads, goals, steps, guard=False)
        assert before < -(2 * scale[0] + scale[5] - 2 * scale[0]) and st.stats["guarded"] > 0


@pytest.mark.parametrize(("n", "steps"), [(50, 100), (200, 25)])
def test_random_crowds_never_close_inside_the_safety_distance(n, steps):
    r, margin = CH5[0], CH5[5]
    rng = np.random.default_rng(0)
    half = 0.5 * np.sqrt(n * 9.0)
    scale = CH5[:6] + ((half + 1.0, half + 1.0),)
    start = _starts(rng, n, np.array([-half, -half, half, half]), 2 * r + margin + 0.05)
    goals = start[rng.permutation(n)]
    pair, wall, st = _guarded_run(scale, start, rng.uniform(-np.pi, np.pi, n), goals, steps)
    assert pair >= -1e-9 and wall >= -1e-9
    assert st.stats["qp"] > 0


@pytest.mark.parametrize("relax", [True, False])
def test_a_crowd_driven_into_a_corner_stays_inside_the_walls(relax):
    scale = ROBOTARIUM[:2] + (0.2,) + ROBOTARIUM[3:]
    start, heads, goals = _crowd(scale, 20, 0, np.array([2.1, 1.5]))  # beyond the corner
    pair, wall, st = _guarded_run(scale, start, heads, goals, 300, relax=relax)
    assert pair >= -1e-9 and wall >= -1e-9
    assert st.stats["guarded"] > 0
    # without the guard the same crowd comes nearer a wall than r + margin
    _, before, _ = _guarded_run(scale, start, heads, goals, 300, relax=relax, guard=False)
    assert before < -1e-3


def test_robots_started_inside_the_safety_distance_come_no_nearer():
    r, margin = ROBOTARIUM[0], ROBOTARIUM[5]
    d = 2 * r + 0.5 * margin  # inside S = 2 r + margin, outside contact
    start = np.array([[-0.5 * d, 0.0], [0.5 * d, 0.0], [-0.5 * d, 0.5], [0.5 * d, 0.5 + 0.2 * d]])
    heads = [0.0, np.pi, 0.3, np.pi - 0.3]
    goals = start[[1, 0, 3, 2]] * np.array([[1.5, 1.0]])  # each through the other
    for relax in (True, False):
        pair, wall, st = _guarded_run(ROBOTARIUM, start, heads, goals, 200, relax=relax)
        assert pair >= -1e-9 and wall >= -1e-9
        assert st.stats["qp"] > 0


@pytest.mark.parametrize("heading", [0.8, 1.0, 1.2])
def test_one_plant_step_inside_the_safety_distance_never_closes(heading):
    """A robot 1.1 m from another (S = 1.2 m), heading obliquely toward it.  Relaxed, the
    QP's row is on the projection point, so without the guard the centre closes by about
    1 cm in one step of (6.1); with it (relaxed or strict) the centre distance after the
    exact step is no smaller."""
    c = np.array([1.1, 0.0])
    b = _batch([([c.tolist()], [], heading, [0.0, 0.0])])
    gaps = {}
    for guard, relax in ((False, True), (True, True), (True, False)):
        st = _stage(margin=0.2, range=2.0, guard=guard, relax=relax)
        out, _ = st.apply(b, np.array([[0.8, 0.6]]), None)
        pose = two_wheeled_step(np.array([0.0, 0.0, heading]), out[0], BASE / 2, DT)
        gaps[guard, relax] = float(np.hypot(*(c - pose[:2]))) - 1.1
    assert gaps[False, True] < -5e-3  # the case the guard is for
    assert gaps[True, True] >= -1e-12 and gaps[True, False] >= -1e-12


@pytest.mark.parametrize("seed", [127, 779])
def test_chapter5_followers_started_inside_the_safety_distance_do_not_overlap(seed):
    """Section 5.7's Scenario 2 (``ch5-leader-follower``, 5 followers and a leader) with
    barrier avoidance (R' = 2 m, margin 0.2 m): seeds 127 and 779 start two followers
    0.9 and 2.5 cm apart, which the stage without the guard let overlap by 1.2 and 11.7
    cm (the cones hold).  Each pair stays at least min(1.2 m, its start) apart."""
    from swarmshaper.experiments.ch5 import team_scenario

    res = {}
    for guard in (True, False):
        raw = team_scenario("Scenario 2 (5 / 1)", "barrier", seed)
        raw["avoidance"]["guard"] = guard
        raw["stop"]["t_max"] = 2.0
        sim = build_simulation(scenario_from_dict(raw))
        x = sim.world.positions
        iu, ju = np.triu_indices(x.shape[0], 1)
        bound = np.minimum(np.hypot(*(x[iu] - x[ju]).T), 2 * R + 0.2)
        worst = np.inf
        while not sim.done:
            sim.step()
            x = sim.world.positions
            worst = min(worst, float((np.hypot(*(x[iu] - x[ju]).T) - bound).min()))
        res[guard] = worst
    assert res[True] >= -1e-9
    assert res[False] < -0.01  # the case the guard is for
