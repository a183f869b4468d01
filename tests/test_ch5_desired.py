"""Chapter 5 desired positions (5.1)-(5.3) against hand-computed geometry."""

from __future__ import annotations

import numpy as np
import pytest

from swarmshaper.protocols.ch5_desired import (
    CornerFormation,
    desired_about,
    desired_point,
    desired_point_printed,
    right_of,
    view_angle_error,
)


def _at(deg: float, r: float = 1.0) -> np.ndarray:
    a = np.deg2rad(deg)
    return r * np.array([np.cos(a), np.sin(a)])


def test_right_of_is_the_clockwise_quarter_turn():
    np.testing.assert_allclose(right_of(np.array([1.0, 0.0])), [0.0, -1.0])
    np.testing.assert_allclose(right_of(np.array([0.0, 1.0])), [1.0, 0.0])


def test_symmetric_neighbours_put_kappa_on_the_own_ray():
    # leader at the origin, follower at (3, 0), neighbours at 90 and -90 degrees
    kappa = desired_about(np.array([3.0, 0.0]), np.array([[0.0, 4.0], [0.0, -4.0]]), 5.0)
    np.testing.assert_allclose(kappa, [5.0, 0.0], atol=1e-12)


def test_asymmetric_gap_bisected_and_equal_to_the_printed_5_2():
    # left neighbour at 60 deg, right at -90 deg: the gap of 150 deg is bisected at -15 deg
    own, left, right = _at(0.0, 2.0), _at(60.0, 3.0), _at(-90.0, 7.0)
    kappa = desired_about(own, np.array([left, right]), 5.0)
    np.testing.assert_allclose(kappa, _at(-15.0, 5.0), atol=1e-12)
    printed = desired_point_printed(own, left, right, np.zeros(2), 5.0)
    np.testing.assert_allclose(kappa, printed, atol=1e-12)


def test_nearest_neighbour_on_each_side_not_the_furthest():
    # (5.1) read as the nearest follower in view angle on each side
    others = np.array([_at(40.0), _at(120.0), _at(-30.0), _at(-150.0)])
    kappa = desired_about(_at(0.0, 2.0), others, 1.0)
    np.testing.assert_allclose(kappa, _at(5.0), atol=1e-12)  # (40 - 30) / 2


def test_one_neighbour_sends_kappa_opposite_it():
    kappa = desired_about(_at(10.0, 2.0), np.array([_at(90.0, 3.0)]), 4.0)
    np.testing.assert_allclose(kappa, _at(-90.0, 4.0), atol=1e-12)


def test_no_neighbour_keeps_the_own_view_direction():
    kappa = desired_about(np.array([0.0, 2.0]), np.empty((0, 2)), 4.0)
    np.testing.assert_allclose(kappa, [0.0, 4.0], atol=1e-12)


def test_gap_wider_than_a_half_turn_is_bisected_through_the_follower():
    # neighbours at +100 and -100 deg: the gap containing x_i is 200 deg, bisected at 0;
    # the printed sum of unit vectors would point to 180 deg, away from x_i
    kappa = desired_about(_at(0.0, 3.0), np.array([_at(100.0), _at(-100.0)]), 2.0)
    np.testing.assert_allclose(kappa, _at(0.0, 2.0), atol=1e-12)
    printed = desired_point_printed(_at(0.0, 3.0), _at(100.0), _at(-100.0), np.zeros(2), 2.0)
    np.testing.assert_allclose(printed, _at(180.0, 2.0), atol=1e-12)


def test_desired_point_is_a_displacement_from_the_follower_about_the_centroid():
    # (5.2): leaders at (-1, 0) and (1, 0), centroid (0, 0); follower at (0, 3), alone
    x = np.array([0.0, 3.0])
    leaders = np.array([[-1.0, 0.0], [1.0, 0.0]]) - x
    d = desired_point(leaders, np.empty((0, 2)), 5.0, "centroid")
    np.testing.assert_allclose(x + d, [0.0, 5.0], atol=1e-12)


def test_per_leader_average_5_3():
    # (5.3): kappa_1 = (-1, 0) + 5 (1, 3)/sqrt(10), kappa_2 = (1, 0) + 5 (-1, 3)/sqrt(10)
    x = np.array([0.0, 3.0])
    leaders = np.array([[-1.0, 0.0], [1.0, 0.0]]) - x
    d = desired_point(leaders, np.empty((0, 2)), 5.0, "per-leader")
    np.testing.assert_allclose(x + d, [0.0, 15.0 / np.sqrt(10.0)], atol=1e-12)


def test_kappa_moves_with_the_team():
    """kappa in the arena frame, x_i + desired_point(...), follows a translation."""
    rng = np.random.default_rng(0)
    z = rng.normal(size=(2, 2)) * 3
    x = rng.normal(size=(5, 2)) * 5
    shift = np.array([123.0, -45.5])
    for form in ("centroid", "per-leader"):
        for k in range(5):
            others = np.delete(x, k, axis=0)
            a = x[k] + desired_point(z - x[k], others - x[k], 4.0, form)
            xs, zs, os_ = x[k] + shift, z + shift, others + shift
            b = xs + desired_point(zs - xs, os_ - xs, 4.0, form)
            np.testing.assert_allclose(b, a + shift, atol=1e-9)
            assert np.hypot(*(a - z.mean(axis=0))) > 0  # not a degenerate case


def test_regular_polygon_is_a_fixed_point():
    z = np.array([[0.5, -0.2]])
    x = z + np.array([_at(30.0 + 72.0 * k, 4.0) for k in range(5)])
    for k in range(5):
        others = np.delete(x, k, axis=0)
        d = desired_point(z - x[k], others - x[k], 4.0)
        np.testing.assert_allclose(d, [0.0, 0.0], atol=1e-12)
        assert view_angle_error(x[k] - z[0], others - z[0]) < 1e-12


def test_view_angle_error_is_the_difference_of_the_two_gaps():
    # left neighbour 60 deg away, right 90 deg away: |90 - 60| = 30 deg
    err = view_angle_error(_at(0.0, 2.0), np.array([_at(60.0), _at(-90.0)]))
    assert err == pytest.approx(np.pi / 6)


def test_tolerances_default_to_the_body_radius():
    c = CornerFormation(4.0)
    tol, atol = c.tolerances(0.5)
    assert tol == 0.5
    assert atol == pytest.approx(4 * np.arcsin(0.5 / 4.0))
    assert CornerFormation(4.0, tolerance=0.1, angle_tolerance=0.05).tolerances(0.5) == (0.1, 0.05)


def test_no_leader_is_an_error():
    with pytest.raises(ValueError, match="leader"):
        desired_point(np.empty((0, 2)), np.empty((0, 2)), 1.0)


def test_corner_reference_against_brute_force():
    """The turned-corner reference: 0 for starts on a turned copy, and equal to a
    brute force over every turn (fine grid) and every assignment (permutations)."""
    import itertools

    from swarmshaper.objectives.corners import corner_reference

    centre = np.array([2.0, -1.0])
    ang = np.array([0.1, 1.7, 3.2, 4.9])
    corners = centre + 3.0 * np.column_stack([np.cos(ang), np.sin(ang)])
    turned = centre + 3.0 * np.column_stack([np.cos(ang + 0.8), np.sin(ang + 0.8)])
    assert corner_reference(turned[[2, 0, 3, 1]], corners, centre) == pytest.approx(0.0, abs=1e-6)

    rng = np.random.default_rng(3)
    starts = centre + rng.uniform(-6.0, 6.0, (4, 2))
    best = np.inf
    for t in np.linspace(0.0, 2.0 * np.pi, 20000, endpoint=False):
        c, s = np.cos(t), np.sin(t)
        k = (corners - centre) @ np.array([[c, s], [-s, c]]) + centre
        for perm in itertools.permutations(range(4)):
            best = min(best, float(np.hypot(*(starts - k[list(perm)]).T).sum()))
    got = corner_reference(starts, corners, centre)
    assert got <= best + 1e-9 and got == pytest.approx(best, abs=1e-3)
    assert corner_reference(np.empty((0, 2)), np.empty((0, 2)), centre) is None
