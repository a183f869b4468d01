"""Initialisation (2.9): the branch and bound against a brute force and the code it replaced.

Every case compares the full output (own point, the neighbours' points and
the cost) of :func:`initial_mapping` with

* a brute force written here: every candidate's LSA solved, then the tie
  rule of the implementation before issue 20 (visit the candidates by its
  row/column bound, then index; stop once the bound exceeds the best by
  1e-12; keep the first within 1e-12, or the lower index); and
* that implementation itself (a frozen copy, commit 96dc88f), which must be
  matched bit for bit.

Lattice formations with displacements on the lattice give exact ties.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

from swarmshaper import formations as fm
from swarmshaper.protocols import ch2_initialisation as ci
from swarmshaper.protocols.ch2_initialisation import MapIndex, initial_mapping

TIE = 1e-12


def _reference_sets(D: np.ndarray, R: float, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``MapIndex.sets`` before issue 20 (frozen)."""
    m = D.shape[0]
    tree = cKDTree(D)
    near = list(tree.query_ball_point(D, R, return_sorted=False))
    counts_R = np.array([len(p) - 1 for p in near])
    short = np.flatnonzero(counts_R < k)
    if short.size:
        dist, _ = tree.query(D[short], k=k + 1)
        radius = np.max(dist.reshape(short.size, -1), axis=1) + 1e-12
        wide = tree.query_ball_point(D[short], radius, return_sorted=False)
        for c, pts in zip(short.tolist(), wide, strict=True):
            near[c] = pts
    sets = [np.asarray(p, dtype=np.intp) for p in near]
    sets = [p[p != c] for c, p in enumerate(sets)]
    count = np.array([p.size for p in sets], dtype=np.intp)
    nbr = np.full((m, int(count.max())), -1, dtype=np.intp)
    for c, p in enumerate(sets):
        nbr[c, : p.size] = p
    return nbr, count, D[np.maximum(nbr, 0)] - D[:, None, :]


def _reference(disp: np.ndarray, D: np.ndarray, R: float) -> tuple[int, np.ndarray, float]:
    """``initial_mapping`` before issue 20 (frozen)."""
    m, k = D.shape[0], disp.shape[0]
    if k == 0:
        return 0, np.empty(0, dtype=np.intp), 0.0
    nbr, count, rel = _reference_sets(D, R, k)
    diff = disp[None, :, None, :] - rel[:, None, :, :]
    costs = np.einsum("cjpk,cjpk->cjp", diff, diff)
    costs[~np.broadcast_to((nbr >= 0)[:, None, :], costs.shape)] = np.inf
    lb_rows = costs.min(axis=2).sum(axis=1)
    lb_cols = np.partition(costs.min(axis=1), k - 1, axis=1)[:, :k].sum(axis=1)
    lb = np.maximum(lb_rows, lb_cols)
    best = (np.inf, -1, np.empty(0, dtype=np.intp))
    for c in np.lexsort((np.arange(m), lb)):
        if lb[c] > best[0] + TIE:
            break
        cost = costs[c, :, : count[c]]
        rows, cols = linear_sum_assignment(cost)
        total = float(cost[rows, cols].sum())
        if total < best[0] - TIE or (abs(total - best[0]) <= TIE and c < best[1]):
            neigh = np.empty(k, dtype=np.intp)
            neigh[rows] = nbr[c, cols]
            best = (total, int(c), neigh)
    return best[1], best[2], best[0]


def _brute_force(disp: np.ndarray, D: np.ndarray, R: float) -> tuple[int, np.ndarray, float]:
    """Every candidate's LSA, then the tie rule above."""
    m, k = D.shape[0], disp.shape[0]
    nbr, count, _ = _reference_sets(D, R, k)
    found = []
    for c in range(m):
        pts = nbr[c, : count[c]]
        cost = ((disp[:, None, :] - (D[pts] - D[c])[None, :, :]) ** 2).sum(axis=2)
        rows, cols = linear_sum_assignment(cost)
        bound = max(cost.min(axis=1).sum(), np.sort(cost.min(axis=0))[:k].sum())
        found.append((bound, c, float(cost[rows, cols].sum()), pts[cols[np.argsort(rows)]]))
    best = (np.inf, -1, np.empty(0, dtype=np.intp))
    for bound, c, total, neigh in sorted(found, key=lambda f: (f[0], f[1])):
        if bound > best[0] + TIE:
            break
        if total < best[0] - TIE or (abs(total - best[0]) <= TIE and c < best[1]):
            best = (total, c, neigh)
    return best[1], best[2], best[0]


def _lattice(rng: np.random.Generator) -> tuple[np.ndarray, float, np.ndarray]:
    """A square or rectangular lattice on integers and displacements on it (exact ties)."""
    nx, ny = rng.integers(2, 9, size=2)
    sx, sy = (10.0, 10.0) if rng.random() < 0.5 else (float(rng.integers(1, 6)), 10.0)
    gx, gy = np.meshgrid(np.arange(nx) * sx, np.arange(ny) * sy)
    D = np.column_stack([gx.ravel(), gy.ravel()])
    D = D[rng.permutation(D.shape[0])]
    R = float(rng.choice([1.0, 1.5, 2.0, 3.0])) * max(sx, sy)
    c = int(rng.integers(D.shape[0]))
    offsets = D - D[c]
    offsets = offsets[np.hypot(*offsets.T) <= R + 1e-9]
    offsets = offsets[np.any(offsets != 0.0, axis=1)]
    k = int(rng.integers(1, min(D.shape[0] - 1, offsets.shape[0] + 3) + 1))
    disp = offsets[rng.choice(offsets.shape[0], min(k, offsets.shape[0]), replace=False)]
    if disp.shape[0] < k or rng.random() < 0.3:  # halfway between points, or a duplicate
        extra = rng.integers(-4, 5, size=(max(1, k - disp.shape[0]), 2)) * np.array([sx, sy]) / 2
        disp = np.concatenate([disp, extra])[: min(k + 1, D.shape[0] - 1)]
    return D, R, disp


def _random(rng: np.random.Generator) -> tuple[np.ndarray, float, np.ndarray]:
    """A random map and a robot near one of its points, or anywhere within R."""
    m = int(rng.integers(3, 90))
    D = rng.uniform(-1.0, 1.0, (m, 2)) * rng.uniform(5.0, 60.0)
    R = float(rng.uniform(3.0, 40.0))
    if rng.random() < 0.5:
        c = int(rng.integers(m))
        rel = D - D[c]
        rel = rel[(np.hypot(*rel.T) <= R) & (np.hypot(*rel.T) > 0)]
        disp = rel + rng.normal(0.0, rng.choice([0.0, 0.3, 3.0]), rel.shape)
        if disp.shape[0] == 0:
            disp = rng.uniform(-R, R, (1, 2))
    else:
        k = int(rng.integers(1, min(m - 1, 25) + 1))
        disp = rng.uniform(-R, R, (k, 2)) / np.sqrt(2)
    return D, R, disp[: m - 1]


def _team(rng: np.random.Generator) -> tuple[np.ndarray, float, np.ndarray]:
    """The benchmark's kind of case: a random formation, a random start about twice as dense."""
    n = int(rng.integers(30, 300))
    D = fm.random_formation(n, spacing=10.0, connect_range=20.0, rng=rng)
    k = int(np.clip(rng.poisson(12), 1, n - 1))
    r = 20.0 * np.sqrt(rng.uniform(0.0, 1.0, k))
    a = rng.uniform(0.0, 2.0 * np.pi, k)
    return D, 20.0, np.column_stack([r * np.cos(a), r * np.sin(a)])


def _cases() -> list[tuple[str, np.ndarray, float, np.ndarray]]:
    rng = np.random.default_rng(20)
    out = []
    for i in range(200):
        kind = ("lattice", "random", "team", "random")[i % 4]
        D, R, disp = {"lattice": _lattice, "random": _random, "team": _team}[kind](rng)
        out.append((f"{i}-{kind}", D, R, disp))
    return out


CASES = _cases()


def _same(a: tuple[int, np.ndarray, float], b: tuple[int, np.ndarray, float]) -> bool:
    return a[0] == b[0] and np.array_equal(a[1], b[1]) and a[2] == b[2]


def test_cases_cover_ties_and_sizes():
    ks = [c[3].shape[0] for c in CASES]
    assert len(CASES) == 200 and min(ks) == 1 and max(ks) >= 20
    assert max(c[1].shape[0] for c in CASES) >= 200


@pytest.mark.parametrize("chunk", range(4))
def test_matches_brute_force_and_reference(chunk):
    ties = 0
    for name, D, R, disp in CASES[chunk::4]:
        got = initial_mapping(disp, D, R)
        brute = _brute_force(disp, D, R)
        assert got[0] == brute[0] and np.array_equal(got[1], brute[1]), name
        assert got[2] == pytest.approx(brute[2], rel=1e-12, abs=1e-12), name
        assert _same(got, _reference(disp, D, R)), name
        index = MapIndex(D, R)
        assert _same(initial_mapping(disp, D, R, index=index), got), name
        ties += chunk == 0 and name.endswith("lattice") and got[2] == 0.0
    assert chunk != 0 or ties >= 5  # exact fits on lattices: many candidates tie at 0


def test_shared_index_across_robots_and_sizes():
    rng = np.random.default_rng(3)
    D = fm.random_formation(150, spacing=10.0, connect_range=20.0, rng=rng)
    index = MapIndex(D, 20.0)
    for _ in range(30):
        k = int(rng.integers(1, 20))
        disp = rng.uniform(-14.0, 14.0, (k, 2))
        assert _same(initial_mapping(disp, D, 20.0, index=index), _reference(disp, D, 20.0))


def test_sets_unchanged():
    rng = np.random.default_rng(4)
    for trial in range(20):
        m = int(rng.integers(2, 60))
        D = rng.uniform(-30.0, 30.0, (m, 2))
        if trial % 2:
            D = np.unique(np.round(D / 10.0) * 10.0, axis=0)  # ties in distance
        R = float(rng.uniform(1.0, 40.0))
        index = MapIndex(D, R)
        for k in range(1, D.shape[0]):
            for new, old in zip(index.sets(k), _reference_sets(D, R, k), strict=True):
                assert np.array_equal(new, old)


def test_no_gap_solves_every_candidate(monkeypatch):
    # with no pruning slack the near-tie replay cannot trust the pruned candidates
    # and solves all of them: the same result
    monkeypatch.setattr(ci, "_SLACK", 1e-300)
    for name, D, R, disp in CASES[:24]:
        assert _same(initial_mapping(disp, D, R), _reference(disp, D, R)), name
