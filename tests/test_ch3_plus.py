"""ch3-scalable-plus additions: label hashes, decide_batch, the grain repair."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import lattice_sites

from swarmshaper.engine.brain import BrainContext
from swarmshaper.engine.simulation import Simulation
from swarmshaper.experiments.ch3 import thesis_scenario
from swarmshaper.protocols.ch3_scalable import PlusOptions, ScalablePlusProtocol
from swarmshaper.protocols.ch3_signatures import displacement_signature, label_signature


def test_label_signature_is_order_free_and_per_row():
    a = np.array([5, 9, 2], dtype=np.int64)
    assert label_signature(a)[0] == label_signature(a[::-1])[0]
    assert label_signature(a)[0] != label_signature(np.array([5, 9, 3]))[0]
    assert label_signature(a)[0] != label_signature(a[:2])[0]
    rows = np.concatenate([a, a[::-1], np.array([], dtype=np.int64)])
    sig = label_signature(rows, np.array([0, 3, 6, 6]))
    assert sig[0] == sig[1] == label_signature(a)[0]
    assert sig[2] == label_signature(np.array([], dtype=np.int64))[0]
    d = np.array([[1.2, 3.0], [18.0, 0.1], [-6.0, 9.0]])
    assert displacement_signature(a, d)[0] == displacement_signature(a[::-1], d[::-1])[0]
    assert displacement_signature(a, d)[0] != displacement_signature(a, d + 2.0)[0]


def test_wrap_and_bad_links(lattice, rule):
    v = lattice_sites(lattice, [[1, 0], [2, -1], [0, 1]])
    assert np.allclose(rule.wrap(v), 0.0)
    assert np.allclose(rule.wrap(v + [0.3, -0.2]), [0.3, -0.2])
    bad = rule.bad_links(np.vstack([v, v[0] + [3.0, 0.0], [[0.1, 0.0]]]))
    assert bad.tolist() == [False, False, False, True, True]


def test_grain_rule_keeps_a_robot_inside_its_patch(lattice, rule):
    d = lattice_sites(lattice, [[1, 0], [-1, 0], [0, 1], [0, -1], [1, -1]]) + 0.2
    partners, desired, switched = rule.plan(d)
    assert not switched
    assert sorted(partners.tolist()) == [1, 2, 3, 4, 5]
    assert np.allclose(desired, lattice_sites(lattice, [[1, 0], [-1, 0], [0, 1], [0, -1], [1, -1]]))


def test_grain_rule_yields_to_the_phase_ahead(lattice, rule):
    own = lattice_sites(lattice, [[-1, 0], [0, -1]])
    offset = 4.0 * np.array([np.cos(0.3), np.sin(0.3)])  # ahead: offset . e > 0
    foreign = lattice_sites(lattice, [[1, 0], [1, 1], [0, 1]]) + offset
    partners, desired, switched = rule.plan(np.vstack([own, foreign]))
    assert switched
    assert sorted(partners.tolist()) == [3, 4, 5]  # only the phase it joins
    # the site it heads for is a lattice site of the new phase, free, near it
    site = foreign[0] - desired[partners.tolist().index(3)]
    assert np.allclose(rule.wrap(site - offset), 0.0, atol=1e-9)
    assert np.hypot(*site) < 11.0
    # seen from the other side the offset is behind: that robot stays
    back = rule.plan(np.vstack([lattice_sites(lattice, [[1, 0], [0, 1]]), own - offset]))
    assert back is not None and not back[2]


def test_grain_rule_needs_support(rule, lattice):
    assert rule.plan(np.zeros((0, 2))) is None
    assert rule.plan(lattice_sites(lattice, [[1, 0]])) is None
    scattered = np.array([[10.0, 3.0], [-4.0, 12.0], [7.0, -9.5]])
    assert rule.plan(scattered) is None


def test_shared_site_one_of_the_pair_leaves(lattice, rule):
    ring = lattice_sites(lattice, [[1, 0], [-1, 0], [0, 1], [0, -1], [1, 1], [-1, -1]])
    e = np.array([np.cos(0.3), np.sin(0.3)])
    ahead = rule.plan(np.vstack([ring, 0.1 * e]))
    behind = rule.plan(np.vstack([ring, -0.1 * e]))
    leaves = [r for r in (ahead, behind) if r is not None]
    assert ahead is not None  # its partner is ahead: it leaves
    assert len(leaves) >= 1


def test_options_defaults_and_off(lattice):
    opts = PlusOptions()
    assert opts.grain == "majority" and opts.trigger == "neighbours-changed"
    ctx = BrainContext(sensing_range=21.0, dt=0.01, objective=lattice)
    assert ScalablePlusProtocol(ctx, PlusOptions(grain="off")).grain is None
    assert ScalablePlusProtocol(ctx, opts).grain is not None


@pytest.mark.parametrize(
    ("grain", "interval"), [("off", 0.0), ("majority", 0.0), ("majority", 0.05)]
)
def test_decide_batch_matches_decide(grain, interval):
    """The vectorised decision phase and robot-by-robot decide give the same run."""
    ends = []
    for batch in (True, False):
        sc = thesis_scenario(
            "ch3-scalable-plus",
            seed=1,
            t_max=3.0,
            rule="t-max",
            options={"grain": grain, "min_interval": interval, "quiet_interval": interval},
        )
        sim = Simulation.from_scenario(sc)
        if not batch:
            sim._groups[0].brain.decide_batch = lambda *a, **k: None
        while not sim.done:
            sim.step()
        ends.append(sim.world.positions.copy())
    assert np.allclose(ends[0], ends[1], atol=1e-9)


def test_nine_robots_converge_with_grain_repair():
    sc = thesis_scenario("ch3-scalable-plus", seed=0, t_max=20.0, rule="converged")
    sim = Simulation.from_scenario(sc)
    while not sim.done:
        sim.step()
    m = sim.measures()
    assert m["lattice_converged"] and m["lattice_defects"] == 0


@pytest.mark.parametrize("batch", [True, False])
def test_min_interval_spaces_the_protocol_runs(batch):
    """With min_interval = 0.05 s (5 samples of tau = 0.01 s) no robot runs the
    protocol twice within 5 activations, and it runs less often than without."""
    runs = {}
    for interval in (0.0, 0.05):
        sc = thesis_scenario(
            "ch3-scalable-plus",
            seed=1,
            t_max=2.0,
            rule="t-max",
            options={"min_interval": interval, "grain": "off"},
        )
        sim = Simulation.from_scenario(sc)
        if not batch:
            sim._groups[0].brain.decide_batch = lambda *a, **k: None
        gaps = []
        last = {}
        while not sim.done:
            sim.step()
            for uid, mem in zip(sim.world.uid.tolist(), sim.world.objects("memory"), strict=True):
                if mem.last_tick == mem.ticks and mem.ticks > 1:
                    if uid in last:
                        gaps.append(mem.ticks - last[uid])
                    last[uid] = mem.ticks
        runs[interval] = sum(m.runs for m in sim.world.objects("memory"))
        if interval > 0:
            assert gaps and min(gaps) >= 5
    assert runs[0.05] < runs[0.0]
