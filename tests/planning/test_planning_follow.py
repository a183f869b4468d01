"""Two-wheeled robot (6.1) and the path-following law (6.2)."""

from __future__ import annotations

import numpy as np
import pytest

from swarmshaper.engine.dynamics.two_wheeled import (
    arc_radius,
    deviation_angle,
    rotation_matrix,
    step,
)
from swarmshaper.errors import InputError
from swarmshaper.planning import FollowParams, follow, plan
from swarmshaper.planning.follow import polyline_distance
from swarmshaper.planning.wheel_law import wheel_law


def test_rotation_matrix_is_a_rotation():
    m = rotation_matrix(0.3)
    np.testing.assert_allclose(m @ m.T, np.eye(2), atol=1e-15)
    assert np.linalg.det(m) == pytest.approx(1.0)
    np.testing.assert_allclose(m @ [1, 0], [np.cos(0.3), np.sin(0.3)])
    # the thesis's row-vector form e_r M turns clockwise
    np.testing.assert_allclose(np.array([1, 0]) @ m, [np.cos(0.3), -np.sin(0.3)])


def test_straight_and_spin():
    p = step(np.array([0.0, 0.0, 0.5]), np.array([2.0, 2.0]), 3.0, 0.1)
    np.testing.assert_allclose(p, [0.2 * np.cos(0.5), 0.2 * np.sin(0.5), 0.5])
    p = step(np.array([1.0, 2.0, 0.0]), np.array([-1.0, 1.0]), 3.0, 0.1)
    np.testing.assert_allclose(p[:2], [1.0, 2.0])
    assert p[2] == pytest.approx(0.1 * 2.0 / 6.0)  # right faster: counter-clockwise


def test_constant_wheels_drive_a_circle():
    wheels = np.array([4.0, 2.0])  # left faster: clockwise
    radius, tau = 3.0, 0.01
    rc = float(arc_radius(wheels, radius))
    assert rc == pytest.approx(3.0 * 6.0 / 2.0)
    assert deviation_angle(wheels, radius, tau) > 0
    pose = np.array([0.0, 0.0, 0.0])
    pts = [pose[:2]]
    for _ in range(500):
        pose = step(pose, wheels, radius, tau)
        pts.append(pose[:2])
    pts = np.array(pts)
    centre = np.array([0.0, -rc])  # to the right of the initial heading
    np.testing.assert_allclose(np.hypot(*(pts - centre).T), rc, rtol=1e-12)


def test_step_is_vectorised():
    poses = np.array([[0.0, 0, 0], [1, 1, 1.0]])
    wheels = np.array([[1.0, 2.0], [3.0, 3.0]])
    both = step(poses, wheels, 3.0, 0.01)
    for k in range(2):
        np.testing.assert_allclose(both[k], step(poses[k], wheels[k], 3.0, 0.01))


def test_wheel_law_signs():
    par = FollowParams()
    e_r = np.array([1.0, 0.0])
    # target to the left: right wheel speeds up relative to the left
    w = wheel_law(np.zeros(2), e_r, e_r, np.array([0.0, 1.0]) * 0 + [0.6, 0.8], par)
    assert w[1] > w[0] and w.sum() > 0
    # at the speed bound and target ahead: no more acceleration
    w = wheel_law(np.array([10.0, 10.0]), e_r, e_r, e_r, par)
    assert w.sum() == pytest.approx(20.0)
    # target behind at the bound: braking
    w = wheel_law(np.array([10.0, 10.0]), e_r, e_r, -e_r, par)
    assert w.sum() < 20.0
    w = wheel_law(np.array([10.0, 10.0]), e_r, e_r, -e_r, FollowParams(brake=False))
    assert w.sum() == pytest.approx(20.0)


def test_polyline_distance():
    poly = np.array([[0.0, 0], [1, 0], [1, 1]])
    d = polyline_distance(np.array([[0.5, 0.5], [2, 1], [-1, 0]]), poly)
    np.testing.assert_allclose(d, [0.5, 1.0, 1.0])


def scenes():
    rng = np.random.default_rng(2024)
    out = []
    while len(out) < 12:
        n = int(rng.integers(2, 20))
        d = np.column_stack([rng.uniform(0, 40, (n, 2)), rng.uniform(0.5, 4, n)])
        s, g = rng.uniform(0, 40, (2, 2))
        if np.any(np.hypot(*(d[:, :2] - s).T) <= d[:, 2] + 0.1) or np.any(
            np.hypot(*(d[:, :2] - g).T) <= d[:, 2] + 0.1
        ):
            continue
        res = plan(s, g, d)
        if res.reachable:
            out.append(res)
    out.append(plan([-5, 0], [5, 0], [[0, 0, 2]]))
    out.append(plan([-6, 0], [6, 0], [[-1, 0, 1.5], [1, 0, 1.5]]))
    return out


@pytest.mark.parametrize("reading", ["prose", "printed"])
def test_follower_reaches_the_goal(reading):
    # the default (prose) reading must reach every goal; the printed one is only
    # checked on the two hand-made paths, with a longer look-ahead (it circles some
    # goals, see follow.py)
    params = (
        FollowParams()
        if reading == "prose"
        else FollowParams(sigma_reading="printed", lookahead=3.0)
    )
    for res in scenes() if reading == "prose" else scenes()[-2:]:
        out = follow(res.path, params)
        assert out.reached
        assert np.hypot(*(out.poses[-1, :2] - res.path.goal)) <= 0.5
        assert out.time_to_goal == pytest.approx(out.t[-1])
        k = len(out.t)
        assert out.poses.shape == (k, 3) and out.wheel_speeds.shape == (k, 2)
        assert out.tracking_error.shape == (k,)
        if reading == "prose":
            assert out.tracking_error.max() < 1.0
        # |v_l + v_r| stays near the bound
        assert np.abs(out.wheel_speeds.sum(1)).max() <= 20.0 + 2.0


def test_follower_time_limit():
    res = plan([0, 0], [100, 0], np.zeros((0, 3)))
    out = follow(res.path, FollowParams(max_time=1.0))
    assert not out.reached and np.isnan(out.time_to_goal)
    assert out.t[-1] == pytest.approx(1.0)


def test_follow_params_validation():
    with pytest.raises(InputError):
        FollowParams(tau=0.0)
    with pytest.raises(InputError):
        FollowParams(sigma_reading="other")


def test_defaults_are_the_thesis_values():
    # Section 6.5: R = 3 m, tau = 0.01 s, omega_0 = 0.1, v_up = 20 m/s,
    # sigma_l^1 = sigma_r^1 = 0.5, sigma_l^2 = sigma_r^2 = 1
    p = FollowParams()
    assert (p.radius, p.tau, p.omega_0, p.v_up) == (3.0, 0.01, 0.1, 20.0)
    assert (p.sigma_l_1, p.sigma_r_1, p.sigma_l_2, p.sigma_r_2) == (0.5, 0.5, 1.0, 1.0)
