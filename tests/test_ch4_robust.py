"""ch4-arbitrary-robust: filtered readings and the summed edge law once a robot keeps its fit."""

from __future__ import annotations

import numpy as np
import pytest

from swarmshaper.build import build_simulation
from swarmshaper.experiments.faults import task_scenario, with_case
from swarmshaper.runner import result_of
from swarmshaper.scenario import scenario_from_dict


def _sim(protocol: str, seed: int, case: str = "fault-free", t_fault: float | None = None):
    raw = with_case(task_scenario(protocol, seed), case, t_fault)
    sc = scenario_from_dict(raw)
    return sc, build_simulation(sc)


def _loop_command(view, memory, keep: bool, cap: float) -> np.ndarray:
    """One robot's command from its memory and view, edge by edge."""
    rows = {int(lb): k for k, lb in enumerate(view.neighbour_ids)}
    u, q = np.zeros(2), 0
    for lb, des in zip(memory.labels.tolist(), memory.desired, strict=True):
        if lb in rows:
            u += view.displacements[rows[lb]] - des
            q += 1
    if not keep:
        return u / (q + 1)
    speed = float(np.hypot(*u))
    return u * min(1.0, cap / speed) if speed > 0 else u


def test_robots_sum_their_edges_only_once_they_keep_their_fit():
    sc, sim = _sim("ch4-arbitrary-robust", 0)
    brain = next(iter(sim.brains.values()))
    seen = {True: 0, False: 0}
    while not sim.done and sim.t < 12.0:
        sim.step()
        if sim.step_index % 50:
            continue
        batch = sim._batch
        mems = sim.world.objects("memory")
        g = sim._groups[0]
        u = brain.control(batch, mems, g.workspace)
        for r in range(sim.world.n):
            m = mems[r]
            keep = m.locked and m.lock_age >= brain.dwell
            seen[keep] += 1
            want = _loop_command(batch.view(r), m, keep, 0.1 * sc.sensing.range)
            np.testing.assert_allclose(u[r], want, rtol=1e-12, atol=1e-12)
    assert seen[True] > 0 and seen[False] > 0  # both laws were compared


def test_a_failed_motor_no_longer_stalls_the_team():
    # seed 18 of the fault study: robot 2 stops at 0.04 s; the plus variant's mean
    # law leaves the others 1.5 m off at 60 s (docs/RELIABILITY.md)
    sc, sim = _sim("ch4-arbitrary-robust", 18, "motors", 17.335)
    while not sim.done:
        sim.step()
    fm = next(f for f in sim.faults if f.name == "failed-motors")
    assert fm.failed(sim.t).tolist() == [2]
    m = result_of(sc, sim, sim.output()).metrics
    assert m["converged"], m["outcome"]
    assert m["t_converged"] < 60.0


@pytest.mark.parametrize("law", ["mean", "sum"])
def test_edge_law_is_an_option_of_the_plus_variant(law):
    raw = task_scenario("ch4-arbitrary-plus", 0)
    raw["protocol_options"] = {"edge_law": law}
    assert scenario_from_dict(raw).protocol_options.edge_law == law


def _brain(**options):
    from swarmshaper.build import make_brain

    raw = task_scenario("ch4-arbitrary-robust", 0)
    raw["protocol_options"] = options
    return make_brain(scenario_from_dict(raw))


def test_neighbour_refit_mends_points_that_no_placement_explains():
    brain = _brain(neighbour_refit=0.5)
    D = brain.D
    rng = np.random.default_rng(5)
    for own in range(D.shape[0]):
        others = np.setdiff1d(np.arange(D.shape[0]), [own])
        x = D[np.concatenate([[own], others])] - D[own] + rng.normal(scale=0.05, size=(8, 2))
        x[0] = 0.0
        right = others.copy()
        # the neighbours seen as a translated copy of D: correct points are kept
        np.testing.assert_array_equal(brain._refit_neighbours(x, own, right), right)
        wrong = right.copy()
        wrong[[0, 1, 2]] = wrong[[1, 2, 0]]  # a three-cycle of the neighbours' points
        np.testing.assert_array_equal(brain._refit_neighbours(x, own, wrong), right)


def test_neighbour_refit_switches_exactly_below_its_fraction():
    D = _brain().D
    own, right = 0, np.arange(1, 8)
    x = D - D[own] + np.random.default_rng(1).normal(scale=3.0, size=D.shape)
    x[0] = 0.0
    wrong = right.copy()
    wrong[[0, 1]] = wrong[[1, 0]]

    def residual(p):
        r = x - D[np.concatenate([[own], p])]
        return float(((r - r.mean(axis=0)) ** 2).sum())

    best = _brain(neighbour_refit=0.999)._refit_neighbours(x, own, wrong)
    ratio = residual(best) / residual(wrong)
    assert 0.0 < ratio < 0.999 and not np.array_equal(best, wrong)
    below = _brain(neighbour_refit=ratio * 0.99)._refit_neighbours(x, own, wrong)
    above = _brain(neighbour_refit=min(ratio * 1.01, 0.999))._refit_neighbours(x, own, wrong)
    np.testing.assert_array_equal(below, wrong)
    np.testing.assert_array_equal(above, best)
    with pytest.raises(ValueError):
        _brain(neighbour_refit=1.0)


def test_a_kept_robot_refits_only_on_a_view_of_the_whole_team():
    from swarmshaper.engine.localview import LocalView
    from swarmshaper.protocols.ch4_arbitrary import Ch4Memory

    brain = _brain()  # ch4-arbitrary-robust: neighbour_refit 0.5 by default
    D = brain.D
    own, right = 2, np.setdiff1d(np.arange(8), [2])
    disp = D[right] - D[own]  # the team in formation, seen from point 2
    wrong = right.copy()
    wrong[[0, 1, 2]] = wrong[[1, 2, 0]]
    for seen, want in ((7, right), (6, wrong[:6])):
        mem = Ch4Memory(
            own=own,
            labels=np.arange(7, dtype=np.int64),
            points=wrong.astype(np.int64),
            desired=D[wrong] - D[own],
            locked=True,
            lock_age=brain.dwell + 1,
        )
        brain.decide(LocalView.make(disp[:seen], neighbour_ids=np.arange(seen)), mem)
        np.testing.assert_array_equal(mem.points, want)  # refit only with all 7 in sight
        assert mem.own == own
