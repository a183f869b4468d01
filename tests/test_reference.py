"""Tests for swarmshaper.protocols.reference against brute force."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.optimize import minimize

from swarmshaper.errors import InputError
from swarmshaper.formations import (
    hexagonal_lattice,
    random_connected_points,
    random_formation,
    square_lattice,
)
from swarmshaper.protocols import assignment_solver
from swarmshaper.protocols.reference import (
    EXACT_MAX_PAIRS,
    Fit,
    Reference,
    best_fit_assignment,
    centralised_reference,
    geometric_median,
)


def sum_of_distances(r: np.ndarray, c: np.ndarray) -> float:
    return float(np.sqrt(((r - c) ** 2).sum(axis=1)).sum())


def brute_median_cost(r: np.ndarray) -> float:
    """Minimum over c of sum |r_i - c|, by Nelder-Mead plus every data point as candidate."""
    best = min(sum_of_distances(r, x) for x in r)
    res = minimize(
        lambda c: sum_of_distances(r, c),
        r.mean(axis=0),
        method="Nelder-Mead",
        options={"xatol": 1e-11, "fatol": 1e-13, "maxiter": 4000},
    )
    return min(best, float(res.fun))


def brute_travel(starts: np.ndarray, formation: np.ndarray) -> float:
    n, m = len(starts), len(formation)
    return min(
        brute_median_cost(starts - formation[list(p)]) for p in itertools.permutations(range(m), n)
    )


def brute_rms(points: np.ndarray, formation: np.ndarray) -> float:
    n, m = len(points), len(formation)
    best = np.inf
    for p in itertools.permutations(range(m), n):
        r = points - formation[list(p)]
        best = min(best, float(((r - r.mean(axis=0)) ** 2).sum()))
    return float(np.sqrt(best / n))


def small_case(seed: int, n_max: int = 5, m_max: int = 5) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, n_max + 1))
    m = int(rng.integers(n, m_max + 1))
    return rng.normal(size=(n, 2)) * 3.0, rng.normal(size=(m, 2)) * 3.0 + rng.normal(size=2) * 5


def check_reference(ref: Reference, starts: np.ndarray, formation: np.ndarray) -> None:
    n = len(starts)
    assert ref.assignment.shape == (n,) and ref.translation.shape == (2,)
    assert len(set(ref.assignment.tolist())) == n  # injective
    lengths = np.hypot(*(formation[ref.assignment] + ref.translation - starts).T)
    np.testing.assert_allclose(ref.lengths, lengths, rtol=1e-12, atol=1e-12)
    assert ref.total_length == pytest.approx(lengths.sum(), rel=1e-12, abs=1e-12)


# ------------------------------------------------------------------ brute force


@pytest.mark.parametrize("seed", range(10))
def test_centralised_reference_matches_brute_force(seed):
    starts, formation = small_case(seed, n_max=4, m_max=5)
    n, m = len(starts), len(formation)
    best = brute_travel(starts, formation)
    ref = centralised_reference(starts, formation, n_starts=2 + n * m)
    check_reference(ref, starts, formation)
    assert ref.total_length == pytest.approx(best, rel=1e-6)
    # the default restarts on the same case are never better than the optimum
    assert centralised_reference(starts, formation).total_length >= best * (1 - 1e-6)


@pytest.mark.parametrize("seed", [100, 101, 102])
def test_centralised_reference_matches_brute_force_five(seed):
    rng = np.random.default_rng(seed)
    starts, formation = rng.normal(size=(5, 2)) * 4, rng.normal(size=(5, 2)) * 4
    ref = centralised_reference(starts, formation, n_starts=27)
    assert ref.total_length == pytest.approx(brute_travel(starts, formation), rel=1e-6)


@pytest.mark.parametrize("seed", range(30))
def test_best_fit_matches_brute_force(seed):
    points, formation = small_case(seed + 1000, n_max=5, m_max=6)
    n, m = len(points), len(formation)
    fit = best_fit_assignment(points, formation, n_starts=2 + n * m)
    assert isinstance(fit, Fit)
    assert fit.rms == pytest.approx(brute_rms(points, formation), rel=1e-6, abs=1e-12)
    resid = points - formation[fit.assignment] - fit.translation
    assert fit.rms == pytest.approx(np.sqrt((resid**2).sum(axis=1).mean()), rel=1e-9)
    np.testing.assert_allclose(fit.translation, (points - formation[fit.assignment]).mean(axis=0))


@pytest.mark.parametrize("seed", range(10))
def test_best_fit_square_case_is_exact_with_defaults(seed):
    rng = np.random.default_rng(seed)
    points, formation = rng.normal(size=(5, 2)), rng.normal(size=(5, 2))
    fit = best_fit_assignment(points, formation)
    assert fit.rms == pytest.approx(brute_rms(points, formation), rel=1e-9)


# ------------------------------------------------------------------ invariances


@pytest.mark.parametrize("seed", range(5))
def test_translation_equivariance(seed):
    rng = np.random.default_rng(seed)
    starts = rng.uniform(-20, 20, size=(12, 2))
    formation = hexagonal_lattice(14, 3.0)
    shift = rng.normal(size=2) * 50
    a = centralised_reference(starts, formation, rng=np.random.default_rng(9))
    b = centralised_reference(starts + shift, formation, rng=np.random.default_rng(9))
    np.testing.assert_allclose(b.translation, a.translation + shift, atol=1e-6)
    np.testing.assert_allclose(b.lengths, a.lengths, atol=1e-6)
    np.testing.assert_array_equal(a.assignment, b.assignment)
    fa = best_fit_assignment(starts, formation)
    fb = best_fit_assignment(starts + shift, formation)
    assert fb.rms == pytest.approx(fa.rms, rel=1e-9)
    np.testing.assert_allclose(fb.translation, fa.translation + shift, atol=1e-9)


@pytest.mark.parametrize("seed", range(5))
def test_permutation_invariance(seed):
    rng = np.random.default_rng(seed)
    n, m = 4, 5
    starts, formation = rng.normal(size=(n, 2)) * 5, rng.normal(size=(m, 2)) * 5
    perm_s, perm_f = rng.permutation(n), rng.permutation(m)
    k = 2 + n * m  # all restarts: the set of starts does not depend on the order
    a = centralised_reference(starts, formation, n_starts=k)
    b = centralised_reference(starts[perm_s], formation[perm_f], n_starts=k)
    assert b.total_length == pytest.approx(a.total_length, rel=1e-9)
    np.testing.assert_allclose(np.sort(b.lengths), np.sort(a.lengths), atol=1e-9)
    # robot perm_s[i] of the original goes where robot i of the permuted problem goes
    np.testing.assert_allclose(b.lengths, a.lengths[perm_s], atol=1e-6)
    fa = best_fit_assignment(starts, formation, n_starts=k)
    fb = best_fit_assignment(starts[perm_s], formation[perm_f], n_starts=k)
    assert fb.rms == pytest.approx(fa.rms, rel=1e-9)


@pytest.mark.parametrize("seed", range(8))
def test_never_worse_than_identity_assignment(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 30))
    starts = rng.uniform(-10, 10, size=(n, 2))
    formation = square_lattice(n + int(rng.integers(0, 4)), 2.0)
    ident = starts - formation[:n]
    identity_cost = sum_of_distances(ident, geometric_median(ident))
    assert identity_cost == pytest.approx(brute_median_cost(ident), rel=1e-7)
    ref = centralised_reference(starts, formation)
    check_reference(ref, starts, formation)
    assert ref.total_length <= identity_cost * (1 + 1e-12)
    identity_sq = float(((ident - ident.mean(axis=0)) ** 2).sum())
    assert best_fit_assignment(starts, formation).rms <= np.sqrt(identity_sq / n) * (1 + 1e-12)


def test_already_in_formation_gives_zero():
    formation = hexagonal_lattice(10, 2.0)
    perm = np.random.default_rng(0).permutation(10)
    starts = formation[perm] + np.array([30.0, -12.5])
    ref = centralised_reference(starts, formation)
    assert ref.total_length == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_array_equal(ref.assignment, perm)
    np.testing.assert_allclose(ref.translation, [30.0, -12.5], atol=1e-9)
    fit = best_fit_assignment(starts, formation)
    assert fit.rms == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_array_equal(fit.assignment, perm)
    # fewer robots than points: a translated subset is matched exactly too
    sub = centralised_reference(starts[:6], formation, n_starts=2 + 60)
    assert sub.total_length == pytest.approx(0.0, abs=1e-9)
    assert best_fit_assignment(starts[:6], formation, n_starts=62).rms == pytest.approx(
        0.0, abs=1e-9
    )


# ------------------------------------------------------------------ details


def test_geometric_median_cases():
    # collinear odd set: the median is the middle point, exactly
    x = np.array([[0.0, 0.0], [1.0, 0.0], [5.0, 0.0]])
    np.testing.assert_allclose(geometric_median(x), [1.0, 0.0], atol=1e-12)
    # a point carrying most of the weight (repeated) is the median, even started elsewhere
    x = np.array([[0.0, 0.0]] * 3 + [[1.0, 0.0], [0.0, 1.0]])
    np.testing.assert_allclose(geometric_median(x, init=[0.3, 0.4]), [0.0, 0.0], atol=1e-12)
    # square: the centre
    x = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 2.0], [2.0, 2.0]])
    np.testing.assert_allclose(geometric_median(x, init=[0.0, 0.0]), [1.0, 1.0], atol=1e-9)
    # random sets against Nelder-Mead
    rng = np.random.default_rng(4)
    for _ in range(5):
        x = rng.normal(size=(7, 2))
        assert sum_of_distances(x, geometric_median(x)) == pytest.approx(
            brute_median_cost(x), rel=1e-9
        )


def test_results_are_frozen_and_deterministic():
    rng = np.random.default_rng(0)
    starts, formation = rng.normal(size=(6, 2)), rng.normal(size=(7, 2))
    ref = centralised_reference(starts, formation)
    with pytest.raises(AttributeError):
        ref.total_length = 0.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        ref.lengths[0] = 0.0
    again = centralised_reference(starts, formation)
    np.testing.assert_array_equal(ref.assignment, again.assignment)
    assert ref.total_length == again.total_length
    assert ref.assignment.dtype.kind == "i"


def test_single_robot_and_single_start():
    ref = centralised_reference([[3.0, 4.0]], [[0.0, 0.0], [10.0, 0.0]])
    assert ref.total_length == pytest.approx(0.0)
    ref1 = centralised_reference(np.eye(2), np.eye(2) * 2, n_starts=1)
    assert ref1.total_length >= 0.0


def test_bad_input():
    with pytest.raises(InputError, match="formation has 2 points but the team has 3 robots"):
        centralised_reference(np.zeros((3, 2)), np.eye(2))
    with pytest.raises(InputError, match="formation has 2 points"):
        best_fit_assignment(np.zeros((3, 2)), np.eye(2))
    with pytest.raises(InputError, match="shape"):
        centralised_reference(np.zeros((3, 3)), np.zeros((3, 2)))
    with pytest.raises(InputError, match="not finite"):
        best_fit_assignment([[0.0, np.nan]], [[0.0, 0.0]])
    with pytest.raises(InputError, match="n_starts"):
        centralised_reference(np.eye(2), np.eye(2), n_starts=0)


# ------------------------------------------------------------------ exact and sparse paths


def spread_case(n: int, seed: int = 1, extra: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A start spread over a square and a random formation of n + extra points (spacing 10)."""
    rng = np.random.default_rng(seed)
    formation = random_formation(n + extra, spacing=10.0, connect_range=20.0, rng=rng)
    region = np.sqrt(n * np.pi * 400.0 / 12.0)
    return random_connected_points(n, region=region, connect_range=20.0, rng=rng), formation


def near_case(n: int, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """The formation shuffled, shifted and perturbed by 3 m noise."""
    rng = np.random.default_rng(seed)
    formation = random_formation(n, spacing=10.0, connect_range=20.0, rng=rng)
    start = formation[rng.permutation(n)] + np.array([37.0, -12.0])
    return start + rng.normal(0.0, 3.0, start.shape), formation


def assert_same_result(a, b) -> None:
    np.testing.assert_array_equal(a.assignment, b.assignment)
    np.testing.assert_allclose(a.translation, b.translation, rtol=1e-12, atol=1e-12)


def test_method_attribute_and_threshold():
    starts = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    formation = starts * 2.0
    assert centralised_reference(starts, formation).method == "exact"
    assert best_fit_assignment(starts, formation).method == "exact"
    assert centralised_reference(starts, formation, method="sparse").method == "sparse-knn-16"
    assert best_fit_assignment(starts, formation, method="sparse").method == "sparse-knn-16"
    # auto switches just above the documented threshold
    n = int(np.sqrt(EXACT_MAX_PAIRS))
    starts, formation = near_case(n + 1)
    assert best_fit_assignment(starts[:n], formation[:n]).method == "exact"
    assert best_fit_assignment(starts, formation).method == "sparse-knn-16"
    assert best_fit_assignment(starts, formation, method="exact").method == "exact"


GOLDEN_NINE = [
    # seed, assignment, total_length, translation, rms (of the same start + 1 m)
    (3, [5, 7, 4, 6, 1, 0, 2, 8, 3], 49.6002087643214, [-3.434013823358353, -0.8813251708555546],
     7.180872418427248),
    (4, [7, 6, 4, 5, 2, 0, 3, 1, 8], 52.723641558281784, [14.857108309934977, -1.8682872818906808],
     6.722592645729443),
]  # fmt: skip


@pytest.mark.parametrize(("seed", "assignment", "total_length", "translation", "rms"), GOLDEN_NINE)
def test_exact_path_unchanged_for_nine_robots(seed, assignment, total_length, translation, rms):
    """Golden values from the first version of the module (the Chapter 2 regression uses it)."""
    starts = random_connected_points(
        9, region=40.0, connect_range=20.0, rng=np.random.default_rng(seed)
    )
    formation = hexagonal_lattice(9, 10.0)
    for method in ("auto", "exact"):
        ref = centralised_reference(starts, formation, method=method)
        assert ref.assignment.tolist() == assignment
        assert ref.total_length == pytest.approx(total_length, rel=1e-12)
        np.testing.assert_allclose(ref.translation, translation, rtol=1e-12)
        fit = best_fit_assignment(starts + 1.0, formation, method=method)
        assert fit.assignment.tolist() == assignment
        assert fit.rms == pytest.approx(rms, rel=1e-12)


def test_exact_path_unchanged_rectangular():
    rng = np.random.default_rng(7)
    starts, formation = rng.normal(size=(6, 2)) * 4, rng.normal(size=(8, 2)) * 4
    ref = centralised_reference(starts, formation)
    assert ref.assignment.tolist() == [5, 2, 3, 1, 4, 6]
    assert ref.total_length == pytest.approx(14.52434902253744, rel=1e-12)
    fit = best_fit_assignment(starts, formation)
    assert fit.assignment.tolist() == [5, 2, 3, 1, 4, 6]
    assert fit.rms == pytest.approx(2.6815123657427327, rel=1e-12)


@pytest.mark.parametrize("seed", range(12))
def test_forced_sparse_equals_exact_when_candidates_cover_everything(seed):
    # m <= 16 = k: every robot's candidates are all points, so each round is exact
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 12))
    m = int(rng.integers(n, 17))
    starts, formation = rng.normal(size=(n, 2)) * 5, rng.normal(size=(m, 2)) * 5 + 3.0
    exact = centralised_reference(starts, formation, method="exact")
    sparse = centralised_reference(starts, formation, method="sparse", n_starts=8)
    assert sparse.method == "sparse-knn-16"
    assert_same_result(sparse, exact)
    assert sparse.total_length == pytest.approx(exact.total_length, rel=1e-12)
    fe = best_fit_assignment(starts, formation, method="exact")
    fs = best_fit_assignment(starts, formation, method="sparse", n_starts=8)
    assert_same_result(fs, fe)
    assert fs.rms == pytest.approx(fe.rms, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("case", ["spread", "near"])
def test_sparse_close_to_exact_at_moderate_size(case):
    # measured gaps at n = 300: 8e-6 (spread) and 0 (near); allow 1e-3
    starts, formation = spread_case(300) if case == "spread" else near_case(300)
    exact = centralised_reference(starts, formation, method="exact")
    sparse = centralised_reference(starts, formation, method="sparse")
    check_reference(sparse, starts, formation)
    assert exact.total_length <= sparse.total_length <= exact.total_length * (1 + 1e-3)
    fe = best_fit_assignment(starts, formation, method="exact")
    fs = best_fit_assignment(starts, formation, method="sparse")
    assert len(set(fs.assignment.tolist())) == len(starts)
    assert fe.rms * (1 - 1e-12) <= fs.rms <= fe.rms * (1 + 1e-3)


def test_sparse_with_more_points_than_robots():
    starts, formation = spread_case(270, seed=2, extra=30)
    exact = centralised_reference(starts, formation, method="exact")
    sparse = centralised_reference(starts, formation, method="sparse")
    check_reference(sparse, starts, formation)
    assert sparse.total_length <= exact.total_length * (1 + 1e-3)
    fe = best_fit_assignment(starts, formation, method="exact")
    fs = best_fit_assignment(starts, formation, method="sparse")
    assert fs.rms <= fe.rms * (1 + 1e-3)


@pytest.mark.parametrize("extra", [0, 25])
def test_sparse_augmenting_path_finish(monkeypatch, extra):
    # above 2000 points the auction is finished by Dijkstra augmenting paths; exercise that
    # finish at a size where the exact method runs
    monkeypatch.setattr(assignment_solver, "_LAPJVSP_MAX", 0)
    starts, formation = spread_case(250, seed=3, extra=extra)
    exact = centralised_reference(starts, formation, method="exact")
    sparse = centralised_reference(starts, formation, method="sparse")
    check_reference(sparse, starts, formation)
    assert sparse.total_length <= exact.total_length * (1 + 1e-3)
    fe = best_fit_assignment(starts, formation, method="exact")
    fs = best_fit_assignment(starts, formation, method="sparse")
    assert len(set(fs.assignment.tolist())) == len(starts)
    assert fs.rms <= fe.rms * (1 + 1e-3)


def test_sparse_is_deterministic():
    starts, formation = spread_case(400, seed=4)
    a = centralised_reference(starts, formation, method="sparse")
    b = centralised_reference(starts, formation, method="sparse", rng=np.random.default_rng(5))
    np.testing.assert_array_equal(a.assignment, b.assignment)
    np.testing.assert_array_equal(a.translation, b.translation)
    assert a.total_length == b.total_length
    fa = best_fit_assignment(starts, formation, method="sparse")
    fb = best_fit_assignment(starts, formation, method="sparse")
    np.testing.assert_array_equal(fa.assignment, fb.assignment)
    assert fa.rms == fb.rms


def test_sparse_degenerate_inputs_give_finite_results():
    formation = hexagonal_lattice(60, 2.0)
    perm = np.random.default_rng(0).permutation(60)
    on = formation[perm] + np.array([5.0, 5.0])  # zero costs everywhere on the optimum
    ref = centralised_reference(on, formation, method="sparse")
    assert ref.total_length == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_array_equal(ref.assignment, perm)
    fit = best_fit_assignment(on, formation, method="sparse")
    assert fit.rms == pytest.approx(0.0, abs=1e-9)
    # coincident robots and a formation with repeated points
    same = np.zeros((30, 2))
    doubled = np.concatenate([hexagonal_lattice(20, 1.0)] * 2)
    for starts, pts in ((same, doubled), (doubled[:30] * 3.0, doubled)):
        ref = centralised_reference(starts, pts, method="sparse")
        check_reference(ref, starts, pts)
        assert np.isfinite(ref.total_length) and np.isfinite(ref.translation).all()
        fit = best_fit_assignment(starts, pts, method="sparse")
        assert np.isfinite(fit.rms) and len(set(fit.assignment.tolist())) == 30


def test_bad_method():
    with pytest.raises(InputError, match="method: expected 'auto', 'exact' or 'sparse'"):
        centralised_reference(np.eye(2), np.eye(2), method="dense")
    with pytest.raises(InputError, match="method"):
        best_fit_assignment(np.eye(2), np.eye(2), method=None)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="not finite"):
        centralised_reference([[0.0, np.inf]], [[0.0, 0.0]], method="sparse")
