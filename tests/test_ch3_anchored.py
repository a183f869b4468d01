"""ch3-scalable-anchored: a robot alone in its phase and still is built upon."""

from __future__ import annotations

import numpy as np
from conftest import lattice_sites

from swarmshaper.build import build_simulation
from swarmshaper.experiments.faults import task_scenario, with_case
from swarmshaper.runner import result_of
from swarmshaper.scenario import scenario_from_dict


def test_a_lone_phase_is_found_and_a_shared_one_is_not(lattice, rule):
    on = lattice_sites(lattice, [[1, 0], [0, 1], [-1, 1]])
    lone = lattice_sites(lattice, [[0, -1]]) + [4.0, 3.0]  # 5 m off the robot's lattice
    d = np.vstack([on, lone])
    assert rule.lone_still(d).tolist() == [False, False, False, True]
    pair = np.vstack(
        [on, lone, lattice_sites(lattice, [[1, -1]]) + [4.0, 3.0]]
    )  # two of that phase
    assert rule.lone_still(pair).tolist() == [False] * 5
    assert rule.lone_still(np.empty((0, 2))).size == 0


def test_an_anchor_wins_the_grain_repair(lattice, rule):
    on = lattice_sites(lattice, [[1, 0], [0, 1], [-1, 1]])
    lone = lattice_sites(lattice, [[0, -1]]) + [4.0, 3.0]
    d = np.vstack([on, lone])
    assert rule.plan(d) is not None and not rule.plan(d)[2]  # no anchor: keeps its phase
    partners, desired, switched = rule.plan(d, anchors=np.array([False, False, False, True]))
    assert switched
    assert partners.tolist() == [4]  # its edge is to the anchor alone, an exact lattice vector
    np.testing.assert_allclose(rule.wrap(desired), 0.0, atol=1e-9)
    # the anchor in the robot's own phase: it stays, whatever the majority
    d2 = np.vstack([on + [4.0, 3.0], lattice_sites(lattice, [[0, -1]])])
    partners, desired, switched = rule.plan(d2, anchors=np.array([False, False, False, True]))
    assert not switched and 4 in partners.tolist()


def test_the_team_builds_its_lattice_on_a_stopped_robot():
    # seed 5 of the fault study's Chapter 3 task: robot 6 stops at 0.24 s, off the
    # lattice the others settle on; ch3-scalable-plus keeps 4 defective links
    raw = with_case(task_scenario("ch3-scalable-anchored", 5), "motors", 7.4)
    sc = scenario_from_dict(raw)
    sim = build_simulation(sc)
    while not sim.done:
        sim.step()
    assert next(f for f in sim.faults if f.name == "failed-motors").failed(sim.t).tolist() == [6]
    m = result_of(sc, sim, sim.output()).metrics
    assert m["converged"], m["outcome"]
    assert m["lattice_defects"] == 0
