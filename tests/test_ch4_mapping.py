"""Chapter 4 decision criteria: overlap (4.10)-(4.11), Definition 4.3.2, (4.12)."""

import numpy as np
import pytest

from swarmshaper.errors import InputError
from swarmshaper.protocols.ch4_groups import local_points, mutual_neighbour_groups
from swarmshaper.protocols.ch4_mapping import (
    cross_correlation,
    is_compact_decision,
    mapping_overlap,
    overlap,
    total_cross_correlation,
)

# points on a line at x = 0, 1, 3, 7, 15 (index = position in this list)
LINE = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0], [7.0, 0.0], [15.0, 0.0]])


def test_overlap_hand_checked():
    assert overlap([[0, 1, 2], [0, 2, 3]]) == 4  # {0, 2}, counted for both orders
    assert overlap([[0, 1, 2]]) == 0
    assert overlap([[0, 1], [0, 2], [0, 1, 2]]) == 2 * (1 + 2 + 2)
    assert overlap([]) == 0
    with pytest.raises(InputError):
        overlap([[0, 0, 1]])


def test_mapping_overlap_forms_agree_for_a_consistent_map():
    groups = [[0, 1, 2], [0, 2, 3]]
    f = {0: 5, 1: 3, 2: 4, 3: 7}  # one injective robot -> point map
    decisions = [[f[x] for x in g] for g in groups]
    assert mapping_overlap(groups, decisions) == overlap(groups) == 4
    assert mapping_overlap(groups, decisions, form="agreement") == 4


def test_mapping_overlap_forms_differ_for_an_inconsistent_map():
    groups = [[0, 1, 2], [0, 2, 3]]
    # group 2 gives robot 2 the point group 1 gave robot 1
    decisions = [[5, 3, 4], [5, 3, 7]]
    assert mapping_overlap(groups, decisions, form="points") == 4  # points {5, 3}
    assert mapping_overlap(groups, decisions, form="agreement") == 2  # only robot 0 agrees


def test_mapping_overlap_errors():
    with pytest.raises(InputError):
        mapping_overlap([[0, 1]], [[1, 2], [3, 4]])
    with pytest.raises(InputError):
        mapping_overlap([[0, 1]], [[1, 2, 3]])
    with pytest.raises(InputError):
        mapping_overlap([[0, 1]], [[2, 2]])
    with pytest.raises(InputError):
        mapping_overlap([[0, 1]], [[1, 2]], form="sets")


def test_compact_decision_middle_and_edge_robots():
    groups = [[0, 1, 2]]
    # own point x = 1, neighbours on x = 0 and x = 3: the nearest points of x = 1
    middle = [[1, 0, 2]]
    assert is_compact_decision(LINE, groups, middle)
    # the printed condition also wants |o - d| > |d - d'|: |1 - 7| = 6 < |7 - 0| = 7
    assert not is_compact_decision(LINE, groups, middle, rule="literal")
    # own point at the end of the line: compact under both readings
    edge = [[0, 1, 2]]
    assert is_compact_decision(LINE, groups, edge)
    assert is_compact_decision(LINE, groups, edge, rule="literal")
    # skipping x = 3 for x = 7 leaves a nearer unused point
    gap = [[0, 1, 3]]
    assert not is_compact_decision(LINE, groups, gap)
    assert not is_compact_decision(LINE, groups, gap, rule="literal")


def test_compact_decision_uses_every_group():
    groups = [[0, 1], [0, 2]]
    assert is_compact_decision(LINE, groups, [[1, 0], [1, 2]])
    assert not is_compact_decision(LINE, groups, [[1, 0], [1, 3]])  # x = 3 skipped
    # a lone robot (no neighbours) is trivially compact
    assert is_compact_decision(LINE, [[0]], [[4]])


def test_compact_decision_errors():
    with pytest.raises(InputError):
        is_compact_decision(LINE, [[1, 2]], [[0, 1]])  # robot 0 missing
    with pytest.raises(InputError):
        is_compact_decision(LINE, [[0, 1]], [[0, 9]])  # no such point
    with pytest.raises(InputError):
        is_compact_decision(LINE, [[0, 1]], [[0, 1]], rule="strict")


def test_cross_correlation_hand_checked():
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 2.0]])
    g = len(pts)
    assert cross_correlation(pts, pts) == pytest.approx(g * (g - 1))
    assert cross_correlation(pts, 3.0 * pts + 5.0) == pytest.approx(g * (g - 1))
    assert cross_correlation(pts, -pts) == pytest.approx(-g * (g - 1))
    turned = np.c_[-pts[:, 1], pts[:, 0]]
    assert cross_correlation(pts, turned) == pytest.approx(0.0, abs=1e-12)
    # two points: swapping the mapping flips the sign
    two = pts[:2]
    assert cross_correlation(two, two[::-1]) == pytest.approx(-2.0)


def test_cross_correlation_guards_coincident_members():
    pts = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0]])
    mapped = np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
    value = cross_correlation(pts, mapped)
    assert np.isfinite(value)
    # live pairs: (0, 2) twice -> cos 0 = 1 each; (1, 2) twice -> cos 45 deg each
    assert value == pytest.approx(2.0 + 2.0 * np.cos(np.pi / 4))
    with pytest.raises(InputError):
        cross_correlation(pts, mapped[:2])


@pytest.mark.parametrize("seed", range(5))
def test_cross_correlation_from_robot_view_is_translation_invariant(seed):
    rng = np.random.default_rng(700 + seed)
    R = 12.0
    X = rng.uniform(0, 15, size=(8, 2))
    D = rng.uniform(-20, 20, size=(8, 2))

    def scores(pos, offset_d):
        d = pos - pos[0]
        ids = np.flatnonzero((np.hypot(d[:, 0], d[:, 1]) <= R) & (np.arange(8) > 0))
        pts = local_points(d[ids])
        world = np.concatenate([[0], ids])
        groups = mutual_neighbour_groups(d[ids], R)
        return total_cross_correlation(
            [pts[g] for g in groups], [D[world[g]] + offset_d for g in groups]
        )

    ref = scores(X, 0.0)
    assert scores(X + np.array([400.0, -900.0]), np.array([-55.0, 12.0])) == pytest.approx(ref)


def test_total_cross_correlation_sums_groups():
    a = np.array([[0.0, 0.0], [1.0, 0.0]])
    b = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    assert total_cross_correlation([a, b], [a, b]) == pytest.approx(2.0 + 6.0)
    with pytest.raises(InputError):
        total_cross_correlation([a], [a, b])
