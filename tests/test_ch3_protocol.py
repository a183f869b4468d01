"""Protocol 3.5.1 (ch3-scalable) and the Section 3.6 study: unanimity, locality, runs."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from swarmshaper.engine.localview import LocalView
from swarmshaper.experiments import ch3
from swarmshaper.formations.scalable import ScalableFormation
from swarmshaper.protocols.ch3_mapper import ScalableMapper
from swarmshaper.runner import run

R = 21.0


def _views(x: np.ndarray, rng: np.random.Generator) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per robot: the global indices of its in-range neighbours (in a random order,
    as a robot's sensor would list them) and their displacements."""
    tree = cKDTree(x)
    out = []
    for i, nb in enumerate(tree.query_ball_point(x, R)):
        nb = np.array([j for j in nb if j != i], dtype=np.intp)
        nb = nb[rng.permutation(nb.size)]
        out.append((nb, x[nb] - x[i]))
    return out


def _patch(seed: int, noise: float) -> np.ndarray:
    lat = ScalableFormation.thesis_3_26()
    sites, _ = lat.sites_in_box([-30.0, -30.0], [30.0, 30.0])
    rng = np.random.default_rng(seed)
    keep = sites[rng.random(len(sites)) < 0.8]
    return keep + rng.normal(0.0, noise, keep.shape)


@pytest.mark.parametrize("seed", range(4))
def test_unanimity_inside_a_communal_group_reference(seed):
    """Robots that share a reference m_j^i map its members identically."""
    rng = np.random.default_rng(100 + seed)
    x = _patch(seed, noise=2.0)
    mapper = ScalableMapper(ScalableFormation.thesis_3_26(), R)
    maps_by_ref: dict[tuple[int, ...], list[dict[int, tuple[float, float]]]] = {}
    for i, (nb, disp) in enumerate(_views(x, rng)):
        glob = np.concatenate([[i], nb])  # local index -> robot
        groups, _ = mapper.plan(disp)
        for g in groups:
            if g.kind != "triple" or g.reference is None:
                continue
            ref = tuple(sorted(int(glob[k]) for k in g.reference))
            m = {int(glob[k]): tuple(np.round(g.maps[a], 9)) for a, k in enumerate(g.members)}
            maps_by_ref.setdefault(ref, []).append(m)
    shared = 0
    for found in maps_by_ref.values():
        for a in range(len(found)):
            for b in range(a + 1, len(found)):
                common = set(found[a]) & set(found[b])
                for k in common:
                    assert found[a][k] == found[b][k]
                shared += len(common)
    assert shared > 20  # the test compared something


def test_a_robot_out_of_range_changes_nothing():
    """Moving a robot anywhere outside robot 0's range leaves robot 0's edges unchanged."""
    x = np.array([[0.0, 0.0], [12.0, 9.0], [18.0, 0.0], [-6.0, 9.0], [80.0, 80.0]])
    mapper = ScalableMapper(ScalableFormation.thesis_3_26(), R)
    plans = []
    for far in ([80.0, 80.0], [-40.0, 5.0], [0.0, -25.0]):
        x[4] = far
        d = x[1:] - x[0]
        d = d[np.hypot(*d.T) <= R]
        partners, desired, _ = mapper.edges(d)
        plans.append((partners.tolist(), np.round(desired, 9).tolist()))
    assert plans[0] == plans[1] == plans[2]


def test_brain_views_hold_no_global_data():
    """A Chapter 3 brain decides from a LocalView: displacements and track labels."""
    from swarmshaper.build import make_brain

    brain = make_brain(ch3.thesis_scenario("ch3-scalable"))
    assert brain.objective == "lattice" and brain.payload is None
    v = LocalView.make(np.array([[12.0, 9.0], [18.0, 0.0]]), neighbour_ids=np.array([7, 3]))
    mem = brain.init_memory(v)
    assert sorted(mem.labels.tolist()) == [3, 7]  # the triple {x_i, +(12, 9), +(18, 0)}
    # the same neighbours listed in the other order: the same edges, by label
    other = brain.init_memory(
        LocalView.make(np.array([[18.0, 0.0], [12.0, 9.0]]), neighbour_ids=np.array([3, 7]))
    )
    by_label = {int(k): tuple(d) for k, d in zip(mem.labels, mem.desired, strict=True)}
    by_label2 = {int(k): tuple(d) for k, d in zip(other.labels, other.desired, strict=True)}
    assert by_label == by_label2
    # (3.8) pulls each edge error to zero: the desired edges are lattice vectors
    lat = ScalableFormation.thesis_3_26()
    c = lat.lattice_coords(mem.desired)
    np.testing.assert_allclose(c, np.rint(c), atol=1e-9)


def test_section_3_6_plus_converges_in_most_starts():
    """ch3-scalable-plus on the 9-robot case: 8 of seeds 0..8 (19/20 over 0..19, docs/ch3.md).

    The issue's 18-of-20 test of the best variant is in tests/test_ch3_seeded.py."""
    ok = 0
    for seed in range(9):
        m = run(ch3.thesis_scenario("ch3-scalable-plus", seed=seed, rule="converged")).metrics
        ok += bool(m["converged"])
        assert m["connected_throughout"]
    assert ok >= 8


def test_faithful_protocol_reaches_the_thesis_stop():
    m = run(ch3.thesis_scenario("ch3-scalable", seed=1)).metrics
    assert m["t_s"] is not None and m["t_s"] < 30.0
    assert m["formation_error"] < 1.0  # links near Upsilon at t_s


def test_join_then_reconverge():
    m = run(ch3.growth_scenario(seed=3)).metrics
    assert m["n_robots_start"] == 9 and m["n_robots_end"] == 18
    assert m["events_applied"] == 3
    assert m["recoveries"][-1]["reconverged"] and m["converged"]


def test_leave_then_reconverge():
    m = run(ch3.failure_scenario(seed=0)).metrics
    assert m["n_robots_start"] == 18 and m["n_robots_end"] == 12
    assert m["recoveries"][0]["reconverged"] and m["converged"]


def test_join_near_places_arrivals_next_to_the_team():
    from swarmshaper.build import build_simulation

    sim = build_simulation(ch3.growth_scenario(seed=5, first=0.5))
    while sim.t < 0.6:
        sim.step()
    x = sim.world.positions
    assert x.shape[0] == 12
    new, old = x[-3:], x[:-3]
    d_old = np.min(np.hypot(*(new[:, None] - old[None]).transpose(2, 0, 1)), axis=1)
    assert np.all(d_old <= 18.0 + 0.2)  # near: within 18 m of a member (plus one step of motion)
    d_all = cKDTree(x).query(new, k=2)[0][:, 1]
    assert np.all(d_all >= 9.0 - 0.2)  # gap: 9 m from everyone


def test_reproduce_small(tmp_path):
    paths = ch3.reproduce(
        tmp_path,
        runs=1,
        seeds=1,
        team_seeds=1,
        t_max=4.0,
        workers=1,
        team_t_max=12.0,  # the first growth wave (8 s) and the failure (10 s)
        video=False,  # the GIF is animate's, tested in test_animate.py
    )
    names = {p.name for p in paths}
    assert {"table_3_1.md", "fig_3_1_trajectories.png", "fig_3_2_formation.png"} <= names
    text = (tmp_path / "table_3_1.md").read_text()
    assert "8.47" in text  # the thesis's first row beside ours
    import json

    s = json.loads((tmp_path / "summary.json").read_text())
    assert len(s["table_3_1"]) == 2 and len(s["teams"]) == 4
    assert {r["protocol"] for r in s["success"]} == {*ch3.VARIANTS, ch3.SEEDED}
    assert "ch3-scalable-seeded" in (tmp_path / "teams.md").read_text()


def test_repaired_connected_start_is_connected_uniform_and_seeded():
    from swarmshaper.formations import repaired_connected_points
    from swarmshaper.formations.random import is_connected

    # 3000 points at the Chapter 3 density: a whole uniform draw is seldom connected
    kw = {"region": ch3.region_for(3000), "connect_range": R}
    a = repaired_connected_points(3000, rng=np.random.default_rng(4), **kw)
    b = repaired_connected_points(3000, rng=np.random.default_rng(4), **kw)
    np.testing.assert_array_equal(a, b)
    assert is_connected(a, R)
    assert np.all(np.abs(a) <= kw["region"] / 2)
    # nearly uniform: each quadrant holds about a quarter
    quads = np.bincount((a[:, 0] > 0) * 2 + (a[:, 1] > 0), minlength=4)
    assert np.all(np.abs(quads - 750) < 120)
    sc = ch3.random_scenario(1000)
    assert sc.init == "random-connected" and ch3.random_scenario(5000).init.endswith("repair")
