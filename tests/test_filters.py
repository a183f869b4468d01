"""Sensing filters (engine/filters.py): each robot smooths its own readings."""

from __future__ import annotations

import numpy as np
import pytest

from swarmshaper.engine.filters import AlphaBetaFilter, AlphaBetaOptions, alpha_beta_gains
from swarmshaper.errors import InputError
from swarmshaper.experiments.faults import task_scenario
from swarmshaper.scenario import scenario_from_dict


def _loop_reference(readings, alpha, beta, dt):
    """One track at a time, in plain Python: {(observer, label): [estimates]}."""
    state: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
    out = []
    for obs, lab, z in readings:
        step = []
        new_state = {}
        for o, lb, zz in zip(obs, lab, z, strict=True):
            key = (int(o), int(lb))
            if key in state:
                d, v, k = state[key]
                k += 1
                ak = max(alpha, 2 * (2 * k - 1) / (k * (k + 1)))
                bk = max(beta, 6 / (k * (k + 1)))
                p = d + v * dt
                r = zz - p
                d, v = p + ak * r, v + bk / dt * r
            else:
                d, v, k = zz.copy(), np.zeros(2), 1
            new_state[key] = (d, v, k)
            step.append(d)
        state = new_state  # a link not read this step is forgotten
        out.append(np.array(step).reshape(-1, 2))
    return out


def test_alpha_beta_matches_a_plain_loop_with_links_coming_and_going():
    rng = np.random.default_rng(3)
    dt, a, b = 0.05, 0.3, 0.04
    f = AlphaBetaFilter(AlphaBetaOptions(alpha=a, beta=b), dt)
    readings = []
    for _ in range(60):
        m = int(rng.integers(5, 12))
        pairs = rng.choice(12, size=m, replace=False)  # 3 observers x 4 labels, a subset
        obs, lab = pairs // 4, pairs % 4 + 100
        readings.append((obs, lab, rng.normal(0, 3, (m, 2))))
    ref = _loop_reference(readings, a, b, dt)
    for k, (obs, lab, z) in enumerate(readings):
        got = f.apply(obs, lab, z, t=k * dt)
        np.testing.assert_allclose(got, ref[k], rtol=0, atol=1e-12)


def test_gains_from_the_tracking_index():
    # Kalata's closed form against the steady state of the Kalman recursion itself
    acc, sigma, dt = 11.0, 0.2, 0.01
    a, b = alpha_beta_gains(acc, sigma, dt)
    F = np.array([[1.0, dt], [0.0, 1.0]])
    G = np.array([[dt * dt / 2], [dt]])  # piecewise-constant white acceleration
    Q, H, P = acc**2 * G @ G.T, np.array([[1.0, 0.0]]), np.eye(2) * 100.0
    for _ in range(20000):
        P = F @ P @ F.T + Q
        K = P @ H.T / (H @ P @ H.T + sigma**2)
        P = (np.eye(2) - K @ H) @ P
    assert a == pytest.approx(float(K[0, 0]), rel=1e-6)
    assert b == pytest.approx(float(K[1, 0]) * dt, rel=1e-6)
    assert alpha_beta_gains(acc, 0.0, dt) == (1.0, 2.0)


def test_a_sensor_without_noise_reads_through_unchanged():
    f = AlphaBetaFilter(AlphaBetaOptions(acceleration=11.0), 0.01, noise_std=0.0)
    z = np.random.default_rng(1).normal(0, 5, (9, 2))
    for k in range(3):
        assert f.apply(np.zeros(9, int), np.arange(9), z + k, t=k * 0.01) is not None
    np.testing.assert_array_equal(f.apply(np.zeros(9, int), np.arange(9), z, t=0.5), z)


def test_steady_state_noise_is_cut_as_the_noise_gain_formula_says():
    a, b, sigma = 0.1, 0.005, 0.2
    f = AlphaBetaFilter(AlphaBetaOptions(alpha=a, beta=b), 0.01)
    rng = np.random.default_rng(0)
    true = np.array([[3.0, -4.0]] * 50)  # 50 still links of one robot
    obs, lab = np.zeros(50, int), np.arange(50)
    est = []
    for k in range(3000):
        e = f.apply(obs, lab, true + rng.normal(0, sigma, true.shape), t=k * 0.01)
        if k >= 1000:
            est.append(e - true)
    std = float(np.std(np.array(est)))
    # variance ratio of an alpha-beta filter on white noise (Kalata 1984)
    ratio = np.sqrt((2 * a**2 + 2 * b - 3 * a * b) / (a * (4 - 2 * a - b)))
    assert ratio == pytest.approx(0.2740, abs=1e-3)
    assert std == pytest.approx(sigma * ratio, rel=0.08)


def test_a_moving_link_is_followed_without_lag_at_constant_rate():
    f = AlphaBetaFilter(AlphaBetaOptions(alpha=0.1, beta=0.005), 0.01)
    for k in range(2000):
        z = np.array([[1.0 + 0.5 * k * 0.01, 2.0]])
        e = f.apply(np.zeros(1, int), np.zeros(1, int), z, t=k * 0.01)
    np.testing.assert_allclose(e, z, atol=1e-6)  # a constant rate is tracked exactly


def test_sensing_again_at_the_same_instant_replaces_the_reading():
    f = AlphaBetaFilter(AlphaBetaOptions(alpha=0.5, beta=0.1), 0.1)
    g = AlphaBetaFilter(AlphaBetaOptions(alpha=0.5, beta=0.1), 0.1)
    o, lb = np.zeros(1, int), np.zeros(1, int)
    for k in range(5):
        f.apply(o, lb, np.array([[k * 1.0, 0.0]]), t=k * 0.1)
        g.apply(o, lb, np.array([[k * 1.0, 0.0]]), t=k * 0.1)
    f.apply(o, lb, np.array([[9.0, 9.0]]), t=0.5)
    np.testing.assert_array_equal(
        f.apply(o, lb, np.array([[5.0, 0.0]]), t=0.5), g.apply(o, lb, np.array([[5.0, 0.0]]), t=0.5)
    )


def _raw(**sensing):
    raw = task_scenario("ch4-arbitrary-plus", 0)
    raw["sensing"] = {**raw.get("sensing", {}), **sensing}
    return raw


@pytest.mark.parametrize(
    ("table", "field"),
    [
        ({"kind": "kalman"}, "sensing.filter.kind"),
        ({"alpha": 0.1}, "sensing.filter.kind"),
        ({"kind": "alpha-beta", "gain": 1}, "sensing.filter.gain"),
        ({"kind": "alpha-beta", "alpha": "0.1"}, "sensing.filter.alpha"),
        ({"kind": "alpha-beta", "alpha": 1.5}, "sensing.filter.alpha"),
        ({"kind": "alpha-beta", "alpha": 0.1, "beta": 0.2}, "sensing.filter.beta"),
        ({"kind": "alpha-beta"}, "sensing.filter.alpha"),
        ({"kind": "alpha-beta", "alpha": 0.1}, "sensing.filter.beta"),
        ({"kind": "alpha-beta", "acceleration": 5, "beta": 0.01}, "sensing.filter.beta"),
        ({"kind": "alpha-beta", "acceleration": -1}, "sensing.filter.acceleration"),
        ({"kind": "alpha-beta", "acceleration": float("nan")}, "sensing.filter.acceleration"),
    ],
)
def test_a_bad_filter_table_names_its_field(table, field):
    with pytest.raises(InputError) as e:
        scenario_from_dict(_raw(filter=table))
    assert e.value.field == field


def test_the_filtered_variant_carries_its_filter_and_the_scenario_overrides_it():
    raw = task_scenario("ch4-arbitrary-plus", 0)
    assert scenario_from_dict(raw).sensing_filter is None
    raw["protocol"] = "ch4-arbitrary-robust"
    sc = scenario_from_dict(raw)
    assert sc.sensing_filter.name == "alpha-beta"
    assert sc.sensing_filter.options.acceleration == 11.0
    table = {"kind": "alpha-beta", "alpha": 0.4, "beta": 0.1}
    raw["sensing"] = {**raw["sensing"], "filter": table}
    assert scenario_from_dict(raw).sensing_filter.options.alpha == 0.4


def test_filtered_readings_reach_the_brain_and_the_measures_see_the_truth():
    from swarmshaper.build import build_simulation

    raw = _raw(noise_std=0.2, filter={"kind": "alpha-beta", "acceleration": 11.0})
    sim = build_simulation(scenario_from_dict(raw))
    raw_err, seen_err = [], []
    for k in range(1, 1001):
        sim.step()
        if k % 50 == 0:
            truth = sim._true_links.true_displacement
            raw_err.append(np.abs(sim._true_links.displacement - truth).mean())
            seen_err.append(np.abs(sim._batch.displacements - truth).mean())
    assert np.median(raw_err) == pytest.approx(0.2 * np.sqrt(2 / np.pi), rel=0.1)
    # the brain's view is the filtered one: several times closer to the truth
    # (the median: the estimate lags for a moment where the team turns, at the lock)
    assert np.median(seen_err) < 0.5 * np.median(raw_err)
