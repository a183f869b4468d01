"""Engine: sensing, channel, views, recording; decentralisation and invariances."""

import dataclasses

import numpy as np
import pytest

from swarmshaper.build import make_brain
from swarmshaper.engine.comms import Channel, CommsParams
from swarmshaper.engine.localview import LocalView
from swarmshaper.engine.recorder import Recording
from swarmshaper.engine.sensors.neighbours import SensingParams, sense
from swarmshaper.experiments.ch2 import thesis_scenario
from swarmshaper.protocols import PROTOCOLS
from swarmshaper.runner import run


def test_sensing_matches_brute_force():
    rng = np.random.default_rng(3)
    x = rng.uniform(0, 50, (60, 2))
    links = sense(x, SensingParams(12.0))
    got = set(zip(links.observer.tolist(), links.target.tolist(), strict=True))
    d = np.linalg.norm(x[:, None] - x[None], axis=-1)
    want = {(i, j) for i in range(60) for j in range(60) if i != j and d[i, j] <= 12.0}
    assert got == want
    for i in range(60):
        a, b = links.offsets[i], links.offsets[i + 1]
        assert (links.observer[a:b] == i).all()
    np.testing.assert_allclose(links.displacement, x[links.target] - x[links.observer])


def test_sensing_noise_is_seeded():
    x = np.array([[0.0, 0.0], [1.0, 0.0]])
    a = sense(x, SensingParams(5.0, 0.1), np.random.default_rng(1)).displacement
    b = sense(x, SensingParams(5.0, 0.1), np.random.default_rng(1)).displacement
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, sense(x, SensingParams(5.0)).displacement)


def test_channel_delay_and_loss():
    x = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    links = sense(x, SensingParams(1.5))
    uid = np.arange(3)
    ch = Channel(CommsParams(delay=1), 1.5)
    rng = np.random.default_rng(0)
    ch.broadcast(uid, np.array([5, 6, 7]))
    ids, pts = ch.receive(links, uid, rng)
    assert (pts == -1).all()  # one step late: nothing yet
    ch.broadcast(uid, np.array([1, 2, 3]))
    ids, pts = ch.receive(links, uid, rng)
    np.testing.assert_array_equal(pts, np.array([5, 6, 7])[links.target])
    lossy = Channel(CommsParams(loss=0.5), 1.5)
    got = []
    for _ in range(200):
        lossy.broadcast(uid, np.array([0, 1, 2]))
        got.append(lossy.receive(links, uid, rng)[1])
    got = np.array(got)
    # once heard, a value is kept while the neighbour stays sensed
    first = np.argmax(got >= 0, axis=0)
    for e in range(got.shape[1]):
        assert (got[first[e] :, e] == links.target[e]).all()


def test_comms_range_shorter_than_sensing():
    x = np.array([[0.0, 0.0], [3.0, 0.0]])
    links = sense(x, SensingParams(5.0))
    ch = Channel(CommsParams(range=2.0), 5.0)
    ch.broadcast(np.arange(2), np.array([0, 1]))
    _, pts = ch.receive(links, np.arange(2), np.random.default_rng(0))
    assert (pts == -1).all()


def test_local_view_holds_no_global_data():
    names = {f.name for f in dataclasses.fields(LocalView)}
    assert names == {
        "own_id",
        "own_claim",
        "displacements",
        "neighbour_ids",
        "messages",
        "neighbour_roles",
        "heading",
        "wheels",
        "leaders",
        "borders",
        "motion",  # changes of the sensed displacements: relative, like them
    }
    v = LocalView.make(np.zeros((0, 2)), own_claim=0)
    assert not hasattr(v, "__dict__")  # slots: nothing else can be attached
    with pytest.raises(dataclasses.FrozenInstanceError):
        v.own_claim = 3


def _metrics_without_wall(m):
    return {k: v for k, v in m.items() if k != "wall_time_s"}


def _scenario_for(protocol: str, seed: int):
    example = {"region-growth": "ch3-region-growth.toml"}.get(protocol) or {
        "corners": "ch5-leaders.toml",
        "goal": "follow-waypoints.toml",
        "region": "mse-region.toml",
    }.get(PROTOCOLS.get(protocol).objective)
    if example is not None:  # the objective's own example (leaders, or a path to follow)
        from pathlib import Path

        from swarmshaper.scenario import load_scenario

        examples = Path(__file__).resolve().parents[1] / "examples"
        sc = load_scenario(examples / example).with_seed(seed)
        assert sc.protocol == protocol
        return sc
    if PROTOCOLS.get(protocol).fixed_team and protocol != "centralised":
        from swarmshaper.experiments.ch4 import thesis_scenario as ch4_scenario

        p = 0.3 if protocol != "ch4-arbitrary" else None
        return ch4_scenario(2, protocol, activation_probability=p, seed=seed)
    if PROTOCOLS.get(protocol).objective == "lattice":
        from swarmshaper.experiments.ch3 import thesis_scenario as ch3_scenario

        return ch3_scenario(protocol, seed=seed)
    return thesis_scenario(protocol, seed=seed)


#: shorter runs for Protocol 3.5.1 as written, which maps every group at every step
#: (10 s of wall time for 2 s of the Section 3.6 case): 20 steps still decide at each
_T_MAX = {"ch3-scalable": 0.2}


@pytest.mark.parametrize("protocol", PROTOCOLS.names())
def test_every_protocol_is_deterministic(protocol):
    sc = _scenario_for(protocol, 11)
    sc = dataclasses.replace(sc, stop=dataclasses.replace(sc.stop, t_max=_T_MAX.get(protocol, 2.0)))
    a, b = run(sc), run(sc)
    assert _metrics_without_wall(a.metrics) == _metrics_without_wall(b.metrics)
    np.testing.assert_array_equal(a.recording.positions, b.recording.positions)
    np.testing.assert_array_equal(a.recording.events, b.recording.events)


@pytest.mark.parametrize(
    "protocol",
    [
        "ch2-conflict",
        "ch2-most-neighbour",
        "ch2-conflict-plus",
        "centralised",
        "ch4-arbitrary",
        "ch4-probabilistic",
        "ch4-arbitrary-plus",
        "ch3-scalable",
        "ch3-scalable-plus",
        "ch3-scalable-seeded",
    ],
)
def test_translation_invariance(protocol):
    sc = _scenario_for(protocol, 4)
    sc = dataclasses.replace(sc, stop=dataclasses.replace(sc.stop, t_max=_T_MAX.get(protocol, 2.0)))
    base = run(sc)
    shift = np.array([1234.5, -987.25])
    moved = run(dataclasses.replace(sc, start=base.start + shift))
    np.testing.assert_array_equal(base.recording.points, moved.recording.points)
    np.testing.assert_array_equal(base.recording.events, moved.recording.events)
    rel_a = base.recording.positions - base.recording.positions[:, :1]
    rel_b = moved.recording.positions - moved.recording.positions[:, :1]
    np.testing.assert_allclose(rel_a, rel_b, atol=1e-6)


def test_decision_ignores_robots_out_of_range(thesis_map):
    """Moving a robot outside robot 0's range changes nothing robot 0 decides from."""
    prot = make_brain(thesis_scenario())
    x = np.array([[0.0, 0.0], [5.0, 1.0], [-6.0, 8.0], [60.0, 60.0]])
    pts = np.array([4, 4, 2, 6])
    decisions, sizes = [], []
    for far in ([60.0, 60.0], [-200.0, 35.0], [15.0, 0.0]):
        x[3] = far
        links = sense(x, SensingParams(20.0))
        a, b = links.offsets[0], links.offsets[1]
        v = LocalView.make(
            links.displacement[a:b],
            own_claim=4,
            neighbour_ids=links.target[a:b],
            messages=pts[links.target[a:b]],
        )
        decisions.append((prot.arrive(v), prot.decide(v, prot.init_memory(v))))
        sizes.append(v.k)
    assert sizes == [2, 2, 3]  # robot 3 is sensed only in the last placement
    assert decisions[0] == decisions[1]  # out of range, wherever it is, it changes nothing


def test_recording_round_trip(tmp_path):
    res = run(dataclasses.replace(thesis_scenario("ch2-conflict", 2)))
    path = res.recording.save(tmp_path / "rec.npz")
    back = Recording.load(path)
    np.testing.assert_array_equal(back.positions, res.recording.positions)
    np.testing.assert_array_equal(back.events, res.recording.events)
    assert back.meta["protocol"] == "ch2-conflict"
    assert back.dt == res.recording.dt
    assert back.event_counts()["remap"] == res.metrics["remaps"]
