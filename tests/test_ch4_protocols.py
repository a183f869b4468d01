"""Chapter 4 protocols: tracking, locality, the Section 4.5 five-robot team, bad input."""

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import cli_in_process

from swarmshaper.build import make_brain
from swarmshaper.engine.localview import LocalView
from swarmshaper.engine.sensors.neighbours import SensingParams, sense
from swarmshaper.engine.tracking import Tracker
from swarmshaper.experiments.ch4 import THESIS, mapping_evidence, team, thesis_scenario
from swarmshaper.protocols.ch4_arbitrary import Ch4Memory, centred_fit, unit_edge_control
from swarmshaper.runner import run


def test_tracker_labels_persist_and_are_per_observer():
    tr = Tracker()
    x = np.array([[0.0, 0.0], [1.0, 0.0], [5.0, 0.0]])
    a = tr.labels(sense(x, SensingParams(2.0)))
    b = tr.labels(sense(x, SensingParams(2.0)))
    np.testing.assert_array_equal(a, b)
    assert len(set(a.tolist())) == a.size  # robot 0 sees 1 and robot 1 sees 0 under other labels
    far = x.copy()
    far[1] = [100.0, 0.0]
    assert tr.labels(sense(far, SensingParams(2.0))).size == 0
    c = tr.labels(sense(x, SensingParams(2.0)))
    assert not set(c.tolist()) & set(a.tolist())  # forgotten, then new labels on return


def test_unit_edge_control_guards_zero_edges():
    phi = np.array([[3.0, 4.0], [0.0, 0.0], [1e-15, 0.0]])
    u, norm = unit_edge_control(np.array([0, 0, 1]), phi, 2)
    np.testing.assert_allclose(u, [[0.6, 0.8], [0.0, 0.0]])
    assert np.isfinite(u).all() and norm == pytest.approx(5.0)


def test_centred_fit_recovers_translated_formation():
    D = np.asarray(THESIS["formation_1"], float)
    x = D[[4, 3, 5, 0]] + np.array([7.0, -3.0])
    x = x - x[0]  # robot (formation point 4) at its own origin
    from scipy.spatial import cKDTree

    pi, res = centred_fit(x, D, 35.0, cKDTree(D))
    assert pi.tolist() == [4, 3, 5, 0] and res == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("protocol", ["ch4-arbitrary", "ch4-arbitrary-plus"])
def test_decision_ignores_robots_out_of_range(protocol):
    sc = thesis_scenario(2, protocol)
    prot = make_brain(sc)
    start, _ = team(2)
    x = np.vstack([np.asarray(start, float), [[0.0, 0.0]]])
    decisions = []
    for far in ([500.0, 500.0], [-300.0, 80.0]):
        x[-1] = far
        links = sense(x, SensingParams(35.0))
        a, b = links.offsets[0], links.offsets[1]
        v = LocalView.make(links.displacement[a:b])
        mem = Ch4Memory()
        dec = prot.decide(v, mem)
        decisions.append((dec.point, mem.labels.tolist(), np.round(mem.desired, 9).tolist()))
    assert decisions[0] == decisions[1]


@pytest.mark.parametrize("k", [1, 2])
def test_section_4_5_teams_reach_formation_under_plus(k):
    """Both thesis teams (8 and 5 robots) from the exact starts (4.46)-(4.47)."""
    res = run(thesis_scenario(k, "ch4-arbitrary-plus", t_max=40.0))
    m = res.metrics
    n = 8 if k == 1 else 5
    assert m["converged"] and m["one_to_one"], m["outcome"]
    assert m["formation_error"] <= 0.1 and m["shape_error"] <= 0.1 + 1e-9
    assert sorted(m["final_mapping"]) == list(range(1, n + 1))


def test_faithful_protocol_runs_and_reports_evidence():
    res = run(thesis_scenario(2, "ch4-arbitrary", t_max=3.0))
    ev = mapping_evidence(res.recording)
    assert res.metrics["protocol_activations"] == 5 * res.metrics["steps"]
    assert set(ev) == {"remaps", "returns", "duplicate_time_fraction", "final_rest"}
    assert ev["remaps"] == res.metrics["remaps"]


def _cli(path):
    return subprocess.run(
        [sys.executable, "-m", "swarmshaper.cli", "simulate", str(path), "--json"],
        capture_output=True,
        text=True,
    )


def _write(tmp_path, **extra):
    start, D = team(2)
    lines = [f'protocol = "{extra.pop("protocol", "ch4-probabilistic")}"']
    for k, v in extra.pop("top", {}).items():
        lines.append(f"{k} = {json.dumps(v)}")
    lines += [
        "[sensing]",
        "range = 35.0",
        "[formation]",
        f"points = {json.dumps(extra.pop('D', D))}",
    ]
    lines += [f"{k} = {json.dumps(v)}" for k, v in extra.pop("formation", {}).items()]
    lines += [
        "[robots]",
        f"positions = {json.dumps(extra.pop('start', start))}",
        "[stop]",
        "t_max = 0.5",
    ]
    f = tmp_path / "s.toml"
    f.write_text("\n".join(lines) + "\n")
    return f


@pytest.mark.parametrize(
    ("kw", "expected"),
    [
        ({"top": {"activation_probability": 0.0}}, "activation_probability"),
        ({"top": {"activation_probability": 1.5}}, "activation_probability"),
        ({}, "activation_probability: required"),
        (
            {"protocol": "ch4-arbitrary", "start": team(2)[0][:4]},
            "needs one robot per formation point",
        ),
        (
            {"protocol": "ch4-arbitrary", "D": [[0, 0], [1, 0], [0, 1], [5, 5], [9, 2]]},
            "Assumption 4.3.1",
        ),
    ],
)
def test_ch4_bad_input(tmp_path, kw, expected):
    p = cli_in_process("simulate", _write(tmp_path, **kw), "--json")
    assert p.returncode == 2, (p.stdout, p.stderr)
    assert expected in p.stderr and len(p.stderr.strip().splitlines()) == 1


def test_perturb_makes_assumption_hold(tmp_path):
    f = _write(
        tmp_path,
        protocol="ch4-arbitrary",
        D=[[0, 0], [1, 0], [0, 1], [5, 5], [9, 2]],
        formation={"perturb": True},
        start=[[0, 0], [10, 0], [0, 10], [10, 10], [20, 5]],
    )
    p = _cli(f)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["n_robots"] == 5


def test_reproduce_ch4_writes_every_file(tmp_path):
    from swarmshaper.experiments.ch4 import random_study, reproduce

    paths = reproduce(
        tmp_path, t_max=0.5, sweep_probabilities=(0.5,), sweep_seeds=1, sweep_t_max=0.5, workers=1
    )
    paths += random_study(tmp_path, sizes=(8,), runs=1, t_max=0.5, workers=1)
    names = {p.name for p in paths}
    assert {
        "teams.md",
        "teams.csv",
        "sweep.csv",
        "sweep.md",
        "fig_4_6_edge_norm.png",
        "fig_4_7_sweep.png",
        "random.md",
        "random.csv",
    } <= names
    assert {f"fig_4_2_team1_{v}.png" for v in ("ch4-arbitrary", "ch4-arbitrary-plus")} <= names
    for p in paths:
        assert p.stat().st_size > 0
    rows = (tmp_path / "teams.csv").read_text().splitlines()
    assert len(rows) == 1 + 6  # header + 2 teams x 3 variants


def _random_decision(rng, m, D):
    """Robot 0's groups with random distinct points per group (not always compact)."""
    groups, decisions = [], []
    own = int(rng.integers(m))
    for _ in range(int(rng.integers(1, 4))):
        size = int(rng.integers(1, min(m, 5) + 1))
        members = np.concatenate([[0], rng.choice(np.arange(1, 9), size - 1, replace=False)])
        others = rng.choice(np.setdiff1d(np.arange(m), [own]), size - 1, replace=False)
        groups.append(members.astype(np.intp))
        decisions.append(np.concatenate([[own], others]).astype(np.intp))
    return groups, decisions


def test_faithful_search_tables_match_the_reference_functions():
    """The distance and unit-vector tables of ch4-arbitrary reproduce
    is_compact_decision and cross_correlation (4.12), case by case."""
    from swarmshaper.protocols.ch4_mapping import cross_correlation, is_compact_decision

    prot = make_brain(thesis_scenario(1, "ch4-arbitrary"))
    D = prot.D
    m = D.shape[0]
    rng = np.random.default_rng(3)
    verdicts = []
    for _ in range(300):
        groups, decisions = _random_decision(rng, m, D)
        got = prot._compact(list(zip(groups, decisions, strict=True)))
        assert got == is_compact_decision(D, groups, decisions)
        verdicts.append(got)
    assert 0 < sum(verdicts) < len(verdicts)  # both verdicts exercised
    for s in (2, 4, 5):
        x = rng.normal(scale=10.0, size=(s, 2))
        x[0] = 0.0
        for _ in range(2):  # the second call reads the cached candidates
            cand, j = prot._group_candidates(x)
            assert cand.shape[0] > 0
            picks = rng.choice(cand.shape[0], min(20, cand.shape[0]), replace=False)
            ref = [cross_correlation(x, D[cand[c]]) for c in picks]
            np.testing.assert_allclose(j[picks], ref, rtol=1e-12, atol=1e-12)
