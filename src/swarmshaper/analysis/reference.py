"""Centralised (omniscient) references for judging decentralised runs.

The protocols of the thesis decide online and locally which robot takes which
point of the objective formation, and the formation is reached only up to a
translation.  To judge them we compare with what a central planner that sees
everything would do.

:func:`centralised_reference` -- shortest total straight-line travel
    Given start positions ``s_i`` (``n`` robots) and a formation ``f_j``
    (``m >= n`` points), minimise

    .. math:: L(a, c) = \\sum_i \\lVert f_{a(i)} + c - s_i \\rVert

    over injective assignments ``a`` (robot ``i`` -> point ``a(i)``) and
    translations ``c``.  The method alternates two exact steps, each of which
    cannot increase ``L``:

    (i) for fixed ``c``, the best ``a`` is a linear assignment problem on the
        Euclidean cost matrix ``|f_j + c - s_i|``, solved by
        :func:`scipy.optimize.linear_sum_assignment` (Hungarian-type, exact);
    (ii) for fixed ``a``, the best ``c`` is the geometric median of the
        offsets ``s_i - f_{a(i)}``, computed by Weiszfeld's iteration in the
        Vardi-Zhang form, which is well defined when the iterate lands on a
        data point (zero distance) and stops there exactly when that point is
        the median;

    until the cost stops decreasing (relative decrease <= ``tol``), an
    assignment repeats, or ``max_iter`` rounds have run.

    **This is a local method.**  ``L`` is not jointly convex in ``(a, c)``, and
    the alternation stops at a point where neither step helps, which need not
    be the global optimum.  It is therefore restarted from several
    translations and the best result kept:

    * the centroid alignment ``c = mean(s) - mean(f)`` (this is also the mean
      of all offsets ``s_i - f_j``, so the "mean offset" and "centroid" starts
      coincide and are used once);
    * the median alignment ``c = gm(s) - gm(f)`` (geometric medians), the
      analogue of the centroid for a sum-of-distances cost;
    * ``n_starts - 2`` offsets ``s_k - f_l`` for pairs ``(k, l)`` drawn from
      ``rng`` without replacement (default ``np.random.default_rng(0)``, so the
      result is reproducible).  When ``n_starts - 2 >= n m`` every pair is
      used.  For a fixed assignment the geometric median is often one of the
      offsets, so these starts put ``c`` where optima tend to be; with all
      pairs used, small problems are in practice solved to global optimality
      (the tests check this against brute force for ``n <= 5``).

    Every start is translation-equivariant, so shifting all starts shifts the
    translation and leaves the lengths unchanged.  An assignment reached from
    an earlier start is not followed again.

    Cost: each round solves one ``n x m`` assignment problem (cubic time);
    about ten rounds per start are typical.  For ``n = m = 9`` a call takes
    milliseconds, for ``n = m = 1000`` some 15 s with the default 8 starts.

:func:`best_fit_assignment` -- the "shape error" of a configuration
    Minimise ``sum_i |p_i - f_{a(i)} - c|^2`` over assignments and
    translations.  For a fixed assignment the best ``c`` is the mean residual;
    for a fixed ``c`` the best assignment is again a linear assignment
    problem (squared distances).  The same alternation and starts are used.
    When ``n == m`` the mean residual is ``mean(p) - mean(f)`` whatever the
    assignment, so a single assignment at the centroid alignment is the exact
    global optimum; when ``n < m`` the method is local as above.  The RMS
    residual is ``sqrt(cost / n)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import cdist

from swarmshaper.errors import InputError

__all__ = [
    "Fit",
    "Reference",
    "best_fit_assignment",
    "centralised_reference",
    "geometric_median",
]


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Reference:
    """Result of :func:`centralised_reference` (arrays are read-only).

    Attributes
    ----------
    assignment
        Shape (n,), int: robot ``i`` goes to formation point ``assignment[i]``.
    translation
        Shape (2,): the formation is placed at ``formation + translation``.
    lengths
        Shape (n,): straight-line travel of each robot.
    total_length
        ``lengths.sum()``.
    """

    assignment: np.ndarray
    translation: np.ndarray
    lengths: np.ndarray
    total_length: float


@dataclass(frozen=True, eq=False)
class Fit:
    """Result of :func:`best_fit_assignment` (arrays are read-only).

    Attributes
    ----------
    assignment
        Shape (n,), int: point ``i`` is matched to formation point ``assignment[i]``.
    translation
        Shape (2,): ``points[i] ~ formation[assignment[i]] + translation``.
    rms
        Root mean square residual distance.
    """

    assignment: np.ndarray
    translation: np.ndarray
    rms: float


def _points(x: ArrayLike, field: str) -> np.ndarray:
    try:
        arr = np.array(x, dtype=np.float64, copy=True)
    except (TypeError, ValueError):
        raise InputError(field, "expected a list of [x, y] number pairs") from None
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise InputError(field, f"expected shape (n, 2), got {arr.shape}")
    if len(arr) == 0:
        raise InputError(field, "no points")
    if not np.isfinite(arr).all():
        i = int(np.flatnonzero(~np.isfinite(arr).all(axis=1))[0])
        raise InputError(field, f"point {i} is not finite")
    return arr


def _check_pair(
    starts: ArrayLike, formation: ArrayLike, field: str, n_starts: int
) -> tuple[np.ndarray, np.ndarray]:
    s = _points(starts, field)
    f = _points(formation, "formation.points")
    if len(f) < len(s):
        raise InputError(
            "formation.points",
            f"formation has {len(f)} points but the team has {len(s)} robots",
        )
    if isinstance(n_starts, bool) or not isinstance(n_starts, int | np.integer) or n_starts < 1:
        raise InputError("n_starts", f"must be an integer >= 1, got {n_starts!r}")
    return s, f


def _is_median_at(x: np.ndarray, y: np.ndarray, eps: float) -> bool:
    """Whether the data point ``y`` is a geometric median of ``x`` (shape (n, 2))."""
    diff = x - y
    d = np.sqrt(np.einsum("ij,ij->i", diff, diff))
    far = d > eps
    k = len(d) - int(far.sum())
    pull = (diff[far] / d[far, None]).sum(axis=0)
    return bool(np.hypot(*pull) <= k)


def geometric_median(
    x: ArrayLike, init: ArrayLike | None = None, *, max_iter: int = 10_000, xtol: float = 1e-13
) -> np.ndarray:
    """Geometric median of points (minimiser of the sum of distances).

    Weiszfeld's iteration in the Vardi-Zhang modification: when the iterate
    coincides with ``k`` of the points, the plain Weiszfeld step is damped by
    ``k / |R|`` (``R`` the sum of unit vectors to the other points), and the
    iteration stops there when ``|R| <= k``, the optimality condition at a
    data point.  Since Weiszfeld approaches a median that is a data point only
    slowly, the data point nearest the iterate is tested for that condition at
    every step and returned at once when it holds.

    Parameters
    ----------
    x
        Points, shape (n, 2), n >= 1.
    init
        Starting iterate, shape (2,); default the mean.
    max_iter
        Iteration cap.
    xtol
        Stop when a step is shorter than ``xtol`` times the spread of ``x``.

    Returns
    -------
    numpy.ndarray
        Shape (2,).
    """
    x = np.asarray(x, dtype=np.float64)
    mean = x.mean(axis=0)
    y = mean.copy() if init is None else np.array(init, dtype=np.float64)
    spread = float(np.sqrt(((x - mean) ** 2).sum(axis=1)).max())
    if spread == 0.0:
        return mean
    eps = 1e-12 * spread
    for _ in range(max_iter):
        diff = x - y
        d = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        near = int(np.argmin(d))
        if d[near] > eps and _is_median_at(x, x[near], eps):
            # Weiszfeld creeps towards a median that is a data point; jump there.
            return x[near].copy()
        far = d > eps
        k = len(d) - int(far.sum())
        if k == len(d):
            return y
        w = 1.0 / d[far]
        t = (w[:, None] * x[far]).sum(axis=0) / w.sum()
        if k == 0:
            y_new = t
        else:
            r = float(np.hypot(*(w[:, None] * diff[far]).sum(axis=0)))
            if r <= k:
                return y
            y_new = (1.0 - k / r) * t + (k / r) * y
        step = float(np.hypot(*(y_new - y)))
        y = y_new
        if step <= xtol * spread:
            break
    return y


def _initial_offsets(
    s: np.ndarray, f: np.ndarray, n_starts: int, rng: np.random.Generator
) -> list[np.ndarray]:
    """Starting translations (see the module docstring), each shape (2,)."""
    offsets = [s.mean(axis=0) - f.mean(axis=0)]
    if n_starts >= 2:
        offsets.append(geometric_median(s) - geometric_median(f))
    extra = n_starts - 2
    if extra > 0:
        n, m = len(s), len(f)
        picks = rng.choice(n * m, size=min(extra, n * m), replace=False)
        offsets.extend(s[p // m] - f[p % m] for p in picks)
    return offsets


def _alternate(
    s: np.ndarray,
    f: np.ndarray,
    offsets: list[np.ndarray],
    *,
    squared: bool,
    max_iter: int,
    tol: float,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Run the assignment / translation alternation from every offset; return the best.

    Returns ``(assignment, translation, cost)``.
    """
    metric = "sqeuclidean" if squared else "euclidean"
    seen: set[bytes] = set()
    best_a: np.ndarray | None = None
    best_c = offsets[0]
    best_cost = math.inf
    for c0 in offsets:
        c = np.asarray(c0, dtype=np.float64)
        prev = math.inf
        for _ in range(max_iter):
            _, a = linear_sum_assignment(cdist(s - c, f, metric=metric))
            key = a.tobytes()
            if key in seen:
                break  # this assignment was already followed to its end
            seen.add(key)
            resid = s - f[a]
            if squared:
                c = resid.mean(axis=0)
                cost = float(((resid - c) ** 2).sum())
            else:
                c = geometric_median(resid, init=c)
                cost = float(np.sqrt(((resid - c) ** 2).sum(axis=1)).sum())
            if cost < best_cost:
                best_a, best_c, best_cost = a, c, cost
            if cost == 0.0 or (math.isfinite(prev) and prev - cost <= tol * prev):
                break
            prev = cost
    assert best_a is not None
    return best_a, best_c, best_cost


def centralised_reference(
    starts: ArrayLike,
    formation: ArrayLike,
    *,
    rng: np.random.Generator | None = None,
    n_starts: int = 8,
    max_iter: int = 200,
    tol: float = 1e-10,
) -> Reference:
    """Assignment and translation of least total straight-line travel.

    Minimises ``sum_i |formation[a(i)] + c - starts[i]|`` over injective ``a``
    and translations ``c`` by a local alternating method with restarts; see
    the module docstring.

    Parameters
    ----------
    starts
        Robot start positions, shape (n, 2).
    formation
        Formation points, shape (m, 2), ``m >= n``.
    rng
        Draws the random restarts; default ``np.random.default_rng(0)``.
    n_starts
        Number of starting translations, >= 1.
    max_iter
        Maximum alternation rounds per start.
    tol
        Stop a start when the cost decreases by at most ``tol`` relative.

    Returns
    -------
    Reference
    """
    s, f = _check_pair(starts, formation, "starts", n_starts)
    rng = np.random.default_rng(0) if rng is None else rng
    offsets = _initial_offsets(s, f, n_starts, rng)
    a, c, _ = _alternate(s, f, offsets, squared=False, max_iter=max_iter, tol=tol)
    lengths = np.sqrt(((f[a] + c - s) ** 2).sum(axis=1))
    return Reference(
        assignment=_frozen(a.astype(np.intp)),
        translation=_frozen(c),
        lengths=_frozen(lengths),
        total_length=float(lengths.sum()),
    )


def best_fit_assignment(
    points: ArrayLike,
    formation: ArrayLike,
    *,
    n_starts: int = 8,
    rng: np.random.Generator | None = None,
    max_iter: int = 200,
    tol: float = 1e-12,
) -> Fit:
    """Least-squares match of a configuration to a formation, up to translation.

    Minimises ``sum_i |points[i] - formation[a(i)] - c|^2`` over injective
    ``a`` and translations ``c``; exact when ``n == m``, a local method with
    restarts when ``n < m`` (see the module docstring).

    Parameters
    ----------
    points
        Current robot positions, shape (n, 2).
    formation
        Formation points, shape (m, 2), ``m >= n``.
    n_starts
        Number of starting translations, >= 1.
    rng
        Draws the random restarts; default ``np.random.default_rng(0)``.
    max_iter
        Maximum alternation rounds per start.
    tol
        Stop a start when the cost decreases by at most ``tol`` relative.

    Returns
    -------
    Fit
    """
    p, f = _check_pair(points, formation, "points", n_starts)
    rng = np.random.default_rng(0) if rng is None else rng
    if len(p) == len(f):
        n_starts = 1  # the centroid alignment is optimal for every assignment
    offsets = _initial_offsets(p, f, n_starts, rng)
    a, c, cost = _alternate(p, f, offsets, squared=True, max_iter=max_iter, tol=tol)
    return Fit(
        assignment=_frozen(a.astype(np.intp)),
        translation=_frozen(c),
        rms=math.sqrt(max(cost, 0.0) / len(p)),
    )
