"""Measures of scalable formations (Chapter 3): edges in Upsilon, defects, shared sites,
the fitted lattice, recovery after team events, the Section 3.6 stop rule."""

from __future__ import annotations

import numpy as np
import pytest

from swarmshaper.engine.brain import Brain, BrainContext
from swarmshaper.engine.dynamics.discrete import Discrete
from swarmshaper.engine.sensors.neighbours import SensingParams
from swarmshaper.engine.simulation import EngineParams, Simulation
from swarmshaper.engine.stop import StopParams
from swarmshaper.errors import InputError
from swarmshaper.formations.scalable import ScalableFormation
from swarmshaper.measures.lattice import link_lattice_errors
from swarmshaper.objectives.lattice import LatticeObjective
from swarmshaper.scenario import scenario_from_dict

TRI = ScalableFormation.triangular(10.0, 15.0)


class Still(Brain):
    """Commands nothing; reports a fixed control-edge metric when asked."""

    name = "still"

    def __init__(self, ctx, report=None):
        super().__init__(ctx)
        self.report = report

    def control(self, batch, memories, workspace):
        if self.report is not None:
            workspace.reports.update(self.report)
        return np.zeros((batch.n, 2))


def patch(rows: int = 3, cols: int = 4, offset=(123.4, -56.7)) -> np.ndarray:
    sites, _ = TRI.sites_in_box((0.0, 0.0), (10.0 * cols - 1, 9.0 * rows - 1))
    return sites + np.asarray(offset)


def sim_for(x, *, brain=None, stop=None, **kw) -> Simulation:
    ctx = BrainContext(sensing_range=15.0, dt=0.1, objective=TRI)
    return Simulation(
        x,
        brain or Still(ctx),
        sensing=SensingParams(15.0),
        rng=np.random.default_rng(0),
        engine=EngineParams(dt=0.1),
        stop=stop or StopParams(rule="t-max", t_max=0.5, tolerance=0.5),
        dynamics=Discrete(Discrete.Options(tau=0.1)),
        objective=LatticeObjective(lattice=TRI),
        measures=["control", "connectivity", "lattice", "recovery", "bodies", "control_edges"],
        **kw,
    )


def test_link_errors_against_hand_values():
    basis = TRI.generators
    disp = np.array([[10.0, 0.0], [10.3, 0.4], [0.2, 0.0], [20.0, 0.0], [5.0, 8.660254]])
    err, in_up = link_lattice_errors(disp, basis, 15.0)
    np.testing.assert_allclose(err, [0.0, 0.5, 0.2, 0.0, 0.0], atol=1e-6)
    # (0.2, 0): nearest is the origin, a shared site; (20, 0) is beyond R
    assert in_up.tolist() == [True, True, False, False, True]


def test_robots_on_sites_have_converged_anywhere():
    x = patch()
    sim = sim_for(x)
    sim.step()
    m = sim.measure("lattice")
    assert m.converged and m.lattice_defects == 0 and m.formation_error < 1e-9
    t, rms, coords = m.fit()
    assert rms < 1e-9 and np.unique(coords, axis=0).shape[0] == x.shape[0]


def test_an_off_site_robot_and_a_shared_site_are_defects():
    x = patch()
    x[5] += [2.0, 1.0]
    sim = sim_for(x)
    sim.step()
    m = sim.measure("lattice")
    assert not m.converged and m.lattice_defects >= 1
    ref = np.sqrt(
        np.mean(
            link_lattice_errors(
                (x[:, None] - x[None])[np.triu_indices(len(x), 1)][
                    np.hypot(*(x[:, None] - x[None])[np.triu_indices(len(x), 1)].T) <= 15.0
                ],
                TRI.generators,
                15.0,
            )[0]
            ** 2
        )
    )
    assert m.formation_error == pytest.approx(ref)
    y = patch()
    y[1] = y[0] + 0.01  # two robots on one site
    sim = sim_for(y)
    sim.step()
    assert sim.measure("lattice").lattice_defects >= 2


def test_recovery_after_a_leave():
    sim = sim_for(patch(), stop=StopParams(rule="t-max", t_max=1.0, tolerance=0.5))
    sim.step()
    sim.remove_robots([0])
    out = sim.run()
    rec = out.measures["recovery"].summary()["recoveries"]
    assert len(rec) == 1 and rec[0]["reconverged"] and rec[0]["after_s"] == 0.0


def test_thesis_ch3_stop_rule_reads_the_reported_edges():
    ctx = BrainContext(sensing_range=15.0, dt=0.1, objective=TRI)
    stop = StopParams(rule="thesis-ch3", t_max=5.0, edge_threshold=0.1)
    # sqrt(0.04) / 3 = 0.067 < 0.1: stops at once
    sim = sim_for(patch(), brain=Still(ctx, {"edge_sq_sum": 0.04, "neighbour_count": 3}), stop=stop)
    out = sim.run()
    assert out.steps == 0 and out.measures["control_edges"].t_below == 0.0
    sim = sim_for(patch(), brain=Still(ctx, {"edge_sq_sum": 1.0, "neighbour_count": 3}), stop=stop)
    assert sim.run().sim_time == pytest.approx(5.0)


@pytest.mark.parametrize(
    ("formation", "message"),
    [
        ({"lattice": "triangular", "spacing": 10.0}, "takes a finite formation, not a lattice"),
        ({"points": [[0, 0], [1, 0]], "lattice": "square"}, "not a lattice"),
    ],
)
def test_lattice_keys_refused_for_map_protocols(formation, message):
    with pytest.raises(InputError, match=message):
        scenario_from_dict({"protocol": "ch2-conflict", "formation": formation})


def test_control_tau_selects_the_discrete_model():
    sc = scenario_from_dict(
        {
            "protocol": "ch2-conflict",
            "formation": {"points": [[0, 0], [10, 0]]},
            "control": {"tau": 0.2},
        }
    )
    assert sc.dynamics.name == "discrete" and sc.dynamics.options.tau == 0.2
    with pytest.raises(InputError, match="control.tau"):
        scenario_from_dict(
            {
                "protocol": "ch2-conflict",
                "formation": {"points": [[0, 0], [10, 0]]},
                "control": {"tau": 0.2},
                "dynamics": {"model": "discrete", "tau": 0.1},
            }
        )


def test_reference_targets_are_distinct_sites_nearest_the_robots():
    """Robots sharing a site: the nearest keeps it, the other takes the nearest free site."""
    from swarmshaper.objectives.lattice import _distinct_sites

    basis = np.asarray(TRI.generators, dtype=float)
    coords = np.array([[0, 0], [1, 0], [1, 0], [0, 1]])
    t = np.array([0.3, -0.2])
    sites = coords @ basis + t
    pos = sites + np.array([[0.0, 0.0], [0.4, 0.0], [0.1, 0.0], [0.0, 0.0]])
    out = _distinct_sites(pos, coords, basis, t, TRI)
    assert np.unique(np.round(out, 9), axis=0).shape[0] == 4
    assert np.allclose(out[[0, 2, 3]], sites[[0, 2, 3]])  # robot 2 is nearer [1, 0]: keeps it
    # robot 1 got the free site nearest it, checked against every site around
    box, box_c = TRI.sites_in_box(pos.min(0) - 40.0, pos.max(0) + 40.0, t)
    held = {tuple(c) for c in coords[[0, 2, 3]].tolist()}
    free = np.array([tuple(c) not in held for c in box_c.tolist()])
    best = box[free][np.argmin(np.hypot(*(box[free] - pos[1]).T))]
    assert np.allclose(out[1], best)
    # one robot per site: the fitted sites themselves
    one = coords[[0, 1, 3]]
    assert np.allclose(_distinct_sites(one @ basis + t, one, basis, t, TRI), one @ basis + t)
