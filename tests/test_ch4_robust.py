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
