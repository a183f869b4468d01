"""Protocol steps of Chapter 2 on hand-built local views."""

import itertools

import numpy as np
import pytest

from swarmshaper.engine.localview import LocalView
from swarmshaper.protocols import PROTOCOLS
from swarmshaper.protocols.ch2_common import Ch2Memory
from swarmshaper.protocols.ch2_conflict import locate_conflict, resolve_conflict
from swarmshaper.protocols.ch2_initialisation import initial_mapping
from swarmshaper.protocols.ch2_most_neighbour import misalignment, most_neighbour_candidates

# a small map: a row of points 10 m apart, plus one above
D = np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0], [30.0, 0.0], [10.0, 10.0]])


def brain(name, R=20.0, r=12.0, **options):
    return PROTOCOLS.get(name).build(D, sensing_range=R, control_range=r, **options)


def view(own_id, own_point, disp, ids, pts):
    return LocalView.make(disp, own_id=own_id, own_claim=own_point, neighbour_ids=ids, messages=pts)


def test_locate_conflict_neighbour_fits_better():
    # robot 0 and robot 1 both hold d1 (index 1); robot 2 holds d0 at (-10, 0) from robot 1
    # robot 1 sits exactly where d1 should be relative to robot 2; robot 0 is 5 m off
    v = view(0, 1, [[3.0, 4.0], [-7.0, 4.0]], [1, 2], [1, 0])
    assert locate_conflict(v, D, 1e6) == 0  # row 0 = robot 1 keeps the point


def test_locate_conflict_self_fits_better():
    v = view(0, 1, [[3.0, 4.0], [-10.0, 0.0]], [1, 2], [1, 0])
    assert locate_conflict(v, D, 1e6) == -1


def test_locate_conflict_tie_goes_to_lowest_id():
    # both conflicting robots are equally (mis)placed relative to the reference robot
    v = view(5, 1, [[0.0, 0.0], [-10.0, 0.0]], [3, 7], [1, 0])
    assert locate_conflict(v, D, 1e6) == 0  # robot 3 < 5 keeps it
    v = view(2, 1, [[0.0, 0.0], [-10.0, 0.0]], [3, 7], [1, 0])
    assert locate_conflict(v, D, 1e6) == -1


def test_locate_conflict_no_conflict_or_no_reference():
    assert locate_conflict(view(0, 1, [[10.0, 0.0]], [1], [2]), D, 1e6) is None
    assert locate_conflict(view(0, 1, [[1.0, 0.0]], [1], [1]), D, 1e6) is None


def test_resolved_conflict_moves_to_free_point_near_neighbours():
    prot = brain("ch2-conflict")
    # robot 0 loses d1 to robot 1; robot 2 holds d0; free points near d0 within r=12: d1 (held)
    # and d4 (10,10) at distance 14.1 > 12 -> only points within r of d0 are d1; so also hear d2
    v = view(0, 1, [[3.0, 4.0], [-7.0, 4.0], [13.0, 4.0]], [1, 2, 3], [1, 0, 2])
    mem = Ch2Memory(points={1})
    dec = prot.decide(v, mem)
    # E = unremembered points within r of d0 or d2: d3 (30,0) is 10 from d2; d4 is 10 from d2? no
    # |d4 - d2| = sqrt(100 + 100) = 14.1 > 12, so E = {d3}
    assert dec.event == "remap"
    assert dec.point == 3
    assert {0, 1, 2} <= mem.points  # (2.15) memory holds the points of X'''


def test_memory_prevents_return():
    prot = brain("ch2-conflict", r=25.0)
    v = view(0, 1, [[3.0, 4.0], [-7.0, 4.0]], [1, 2], [1, 0])
    # without memory the best point for a robot 10 m right of... compute the unconstrained best
    free = resolve_conflict(v, D, {0, 1}, 25.0)
    assert 4 in free and 2 in free
    mem = Ch2Memory(points={1, 2})  # robot was at d2 before: it must not go back
    dec = prot.decide(v, mem)
    assert dec.point not in (1, 2)
    assert dec.point in (3, 4)


def test_memory_exhausted_reset_and_counted():
    prot = brain("ch2-conflict")
    v = view(0, 1, [[3.0, 4.0], [-7.0, 4.0], [13.0, 4.0]], [1, 2, 3], [1, 0, 2])
    mem = Ch2Memory(points={0, 1, 2, 3, 4})
    dec = prot.decide(v, mem)
    assert dec.memory_exhausted and mem.exhausted == 1
    assert dec.point == 3  # after the reset only the currently held points are remembered
    stay = brain("ch2-conflict", on_memory_exhausted="stay")
    mem = Ch2Memory(points={0, 1, 2, 3, 4})
    dec = stay.decide(v, mem)
    assert dec.point is None and dec.memory_exhausted


def test_most_neighbour_choice():
    # neighbours hold d0 and d1 (own is d1, conflict); free: d2, d3, d4
    held = np.array([0, 1])
    K = most_neighbour_candidates(held, 1, D, {1}, 20.0)
    # H: d2 has d0? |d2-d0| = 20 <= 20 yes, d1 yes -> 2; d3: only d1 (20) -> 1; d4: both -> 2
    # d0 is held by a neighbour, d1 is own but remembered
    assert sorted(K) == [2, 4]
    v = view(0, 1, [[0.5, 0.0], [-10.0, 0.0]], [1, 2], [1, 0])
    T = misalignment(v, np.array([2, 4]), D, 12.0)
    # at d2 control neighbours (within 12): d1 holder at +0.5 -> |(-0.5) - (10)| = 10.5
    # at d4 (10,10): d1 holder (dist 10): |(-0.5, 0) - (0, 10)| = sqrt(0.25 + 100)
    assert T[0] == pytest.approx(10.5)
    assert T[1] == pytest.approx(np.hypot(0.5, 10.0))
    prot = brain("ch2-most-neighbour")
    mem = Ch2Memory(points={1})
    dec = prot.decide(v, mem)
    assert dec.point == 4  # smaller misalignment among the most-neighbour points
    assert {0, 1} <= mem.points


def _brute_initialisation(disp, D, R):
    """(2.9) by enumerating every injective assignment for every own point."""
    m, k = D.shape[0], disp.shape[0]
    best = (np.inf, None)
    for c in range(m):
        others = [i for i in range(m) if i != c]
        dist = np.linalg.norm(D[others] - D[c], axis=1)
        radius = max(R, np.sort(dist)[k - 1])
        pts = [o for o, d in zip(others, dist, strict=True) if d <= radius + 1e-12]
        for perm in itertools.permutations(pts, k):
            cost = sum(np.sum((disp[j] - (D[p] - D[c])) ** 2) for j, p in enumerate(perm))
            if cost < best[0] - 1e-12:
                best = (cost, c)
    return best


@pytest.mark.parametrize("seed", range(8))
def test_initialisation_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    Dm = rng.uniform(-15, 15, (6, 2))
    disp = rng.uniform(-15, 15, (3, 2))
    own, neigh, cost = initial_mapping(disp, Dm, 10.0)
    bcost, bown = _brute_initialisation(disp, Dm, 10.0)
    assert cost == pytest.approx(bcost, rel=1e-9, abs=1e-9)
    assert own == bown
    assert len(set(neigh.tolist())) == 3 and own not in neigh


def test_initialisation_exact_fit(thesis_map):
    # a robot sitting at d5 with neighbours exactly where d3, d4, d7 are
    disp = thesis_map[[2, 3, 6]] - thesis_map[4]
    own, neigh, cost = initial_mapping(disp, thesis_map, 20.0)
    assert cost == pytest.approx(0.0, abs=1e-12)
    assert own == 4 and list(neigh) == [2, 3, 6]
