"""Per-run metrics, computed by an omniscient observer after the run."""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment, minimize_scalar
from scipy.spatial import cKDTree

from swarmshaper.analysis.connectivity import link_connectivity, theorem_2_3_3
from swarmshaper.analysis.reference import best_fit_assignment, centralised_reference
from swarmshaper.measures.assignment import formation_error

__all__ = ["run_metrics", "diagnose", "lattice_metrics"]


def diagnose(
    positions: np.ndarray, points: np.ndarray, D: np.ndarray, R: float, r: float, tol: float
) -> str:
    """Classify a run's end state.

    Returns one of ``"converged"``; ``"hidden-conflict"`` (two robots hold
    one point and every such pair is out of sensing range of each other);
    ``"conflict"`` (a shared point whose holders sense each other: not yet
    resolved); ``"split-control-graph"`` (one-to-one, but the type-c graph is
    disconnected so parts settle with an offset); ``"lost-connectivity"``
    (the sensing graph is disconnected); ``"not-settled"``.
    """
    n = positions.shape[0]
    links = link_connectivity(positions, points, D, R, r)
    vals, counts = np.unique(points, return_counts=True)
    dup = vals[counts > 1]
    if dup.size == 0 and np.unique(points).size == n:
        if formation_error(positions, points, D) <= tol:
            return "converged"
        if not links["a_sensing"]:
            return "lost-connectivity"
        if not links["c_both"]:
            return "split-control-graph"
        return "not-settled"
    if not links["a_sensing"]:
        return "lost-connectivity"
    for p in dup:
        idx = np.flatnonzero(points == p)
        d = positions[idx][:, None, :] - positions[idx][None, :, :]
        dist = np.sqrt((d**2).sum(-1))
        if (dist[np.triu_indices(idx.size, 1)] <= R).any():
            return "conflict"
    return "hidden-conflict"


def run_metrics(
    *,
    start: np.ndarray,
    final_positions: np.ndarray,
    final_points: np.ndarray,
    D: np.ndarray,
    path_lengths: np.ndarray,
    R: float,
    r: float,
    tolerance: float,
) -> dict[str, Any]:
    """Metrics of one run that need the whole world.

    The robots are those alive at the end; ``start`` holds where each of them
    started (its join position for a robot that joined), ``path_lengths``
    what each travelled, so the centralised reference is the optimum for the
    final team from those starts.

    Returns
    -------
    dict
        ``one_to_one, formation_error, shape_error, total_path_length,
        reference_path_length, path_ratio, reference_method,
        final_connectivity, theorem_2_3_3, outcome``.
    """
    n = start.shape[0]
    total = float(path_lengths.sum())
    if n == 0:
        return {
            "one_to_one": False,
            "formation_error": None,
            "shape_error": None,
            "total_path_length": total,
            "reference_path_length": None,
            "path_ratio": None,
            "reference_method": None,
            "final_connectivity": None,
            "theorem_2_3_3": None,
            "outcome": "no-robots",
        }
    one_to_one = bool(np.unique(final_points).size == n and (final_points >= 0).all())
    ferr = formation_error(final_positions, final_points, D)
    fit = best_fit_assignment(final_positions, D)
    ref = centralised_reference(start, D)
    ratio = total / ref.total_length if ref.total_length > 0 else None
    return {
        "one_to_one": one_to_one,
        "formation_error": ferr,
        "shape_error": float(fit.rms),
        "total_path_length": total,
        "reference_path_length": float(ref.total_length),
        "path_ratio": ratio,
        "reference_method": getattr(ref, "method", "exact"),
        "final_connectivity": link_connectivity(final_positions, final_points, D, R, r),
        "theorem_2_3_3": theorem_2_3_3(start, D, R, r),
        "outcome": diagnose(final_positions, final_points, D, R, r, tolerance),
    }


def lattice_metrics(
    *,
    start: np.ndarray,
    final_positions: np.ndarray,
    path_lengths: np.ndarray,
    lattice_measure: Any,
    R: float,
    connected: bool,
) -> dict[str, Any]:
    """Metrics of a run toward a scalable formation (Chapter 3), by an omniscient observer.

    ``shape_error`` is the RMS distance to the nearest sites of the best-fitting
    lattice translate; ``one_to_one`` says no two robots share a site of it.
    The centralised reference is the least total straight-line travel from the
    starts to the sites nearest the final formation (free translation, as for
    a finite formation); when robots share a site, the extra robots of each
    shared site take the nearest free sites instead (see
    :func:`_distinct_sites`), so the targets are always ``n`` distinct sites.
    ``final_mapping`` lists each robot's site in lattice coordinates of the
    formation's generators.

    Returns
    -------
    dict
        The keys of :func:`run_metrics`, plus ``lattice_defects``.
    """
    n = final_positions.shape[0]
    total = float(path_lengths.sum())
    fit = lattice_measure.fit()
    if fit is None:
        return {
            "one_to_one": False,
            "formation_error": None,
            "shape_error": None,
            "total_path_length": total,
            "reference_path_length": None,
            "path_ratio": None,
            "reference_method": None,
            "final_connectivity": None,
            "theorem_2_3_3": None,
            "outcome": "no-robots",
            "lattice_defects": 0,
            "final_mapping": [],
        }
    t, rms, coords = fit
    basis = lattice_measure.basis
    sites = coords @ basis + t
    one_to_one = bool(np.unique(coords, axis=0).shape[0] == n)
    targets = sites
    if not one_to_one:
        targets = _distinct_sites(final_positions, coords, basis, t, lattice_measure.formation)
    ref = centralised_reference(start, targets)
    ratio = total / ref.total_length if ref.total_length > 0 else None
    defects = int(lattice_measure.lattice_defects)
    if lattice_measure.converged:
        outcome = "converged"
    elif not connected:
        outcome = "lost-connectivity"
    elif defects:
        outcome = "lattice-defects"
    else:
        outcome = "not-settled"
    return {
        "one_to_one": one_to_one,
        "formation_error": lattice_measure.formation_error,
        "shape_error": float(rms),
        "total_path_length": total,
        "reference_path_length": float(ref.total_length),
        "path_ratio": ratio,
        "reference_method": getattr(ref, "method", "exact"),
        "final_connectivity": {"a_sensing": bool(connected)},
        "theorem_2_3_3": None,
        "outcome": outcome,
        "lattice_defects": defects,
        "final_mapping": coords.astype(int).tolist(),
    }


def _distinct_sites(
    positions: np.ndarray, coords: np.ndarray, basis: np.ndarray, t: np.ndarray, formation: Any
) -> np.ndarray:
    """``(n, 2)`` distinct sites nearest the robots: each robot's fitted site, except
    that of the robots sharing a site, the one nearest it keeps it and the others
    (in order of distance to their site) take the nearest site nobody holds.

    A square target set keeps the centralised reference on its fast sparse path
    (a rectangular set of every site near the formation made it stall for
    minutes at 10,000 robots).
    """
    sites = coords @ basis + t
    gap = np.hypot(*(positions - sites).T)
    order = np.lexsort((gap, coords[:, 1], coords[:, 0]))
    c = coords[order]
    first = np.ones(len(c), dtype=bool)
    first[1:] = np.any(c[1:] != c[:-1], axis=1)
    extra = order[~first]
    extra = extra[np.argsort(gap[extra], kind="stable")]
    cell = float(np.hypot(*basis).max())
    out = sites.copy()
    held = {tuple(v) for v in coords[order[first]].tolist()}
    reach = 2.0 * cell
    while extra.size:
        lo = positions[extra].min(axis=0) - reach
        hi = positions[extra].max(axis=0) + reach
        box, box_c = formation.sites_in_box(lo, hi, t)
        free = np.array([tuple(v) not in held for v in box_c.tolist()], dtype=bool)
        box, box_c = box[free], box_c[free]
        left = []
        if len(box):
            tree = cKDTree(box)
            k = min(32, len(box))
            _, near = tree.query(positions[extra], k=k)
            near = np.asarray(near).reshape(len(extra), k)
            for row, i in enumerate(extra.tolist()):
                for j in near[row].tolist():
                    key = tuple(box_c[j].tolist())
                    if key not in held:
                        held.add(key)
                        out[i] = box[j]
                        break
                else:
                    left.append(i)
        else:
            left = extra.tolist()
        extra = np.asarray(left, dtype=np.intp)
        reach *= 2.0
    return out


def corner_reference(
    starts: np.ndarray, corners: np.ndarray, centre: np.ndarray, grid: int | None = None
) -> float | None:
    """Least total straight-line travel from the followers' starts to the final
    corner set turned about the leader centroid (Chapter 5's centralised reference).

    The leaders stand still, so the polygon cannot move, but it may turn: every
    turn of the corners about ``centre`` is also a polygon of the chosen
    corner range.  The turn is searched on a grid of ``grid`` angles and then
    refined around the best one; each angle is an exact assignment.  The
    default grid is 720 angles (0.5 degree) up to 50 followers and
    ``max(60, 36000 // f)`` beyond: each angle costs an ``f x f`` assignment,
    and 720 of them took 140 s at 1000 followers; a coarser grid can only
    miss a better turn, so the reference is then an upper bound on the exact
    one (a path ratio a little low).

    Parameters
    ----------
    starts
        ``(f, 2)`` follower start positions.
    corners
        ``(f, 2)`` the followers' final desired points.
    centre
        ``(2,)`` the leader centroid.

    Returns
    -------
    float or None
        None when there is nothing to assign (no follower, or a corner undefined).
    """
    s = np.asarray(starts, dtype=float).reshape(-1, 2)
    k = np.asarray(corners, dtype=float).reshape(-1, 2) - np.asarray(centre, dtype=float)
    if s.shape[0] == 0 or s.shape != k.shape or not np.all(np.isfinite(k)):
        return None
    rel = s - np.asarray(centre, dtype=float)

    def cost(theta: float) -> float:
        c, sn = np.cos(theta), np.sin(theta)
        turned = k @ np.array([[c, sn], [-sn, c]])
        d = np.hypot(*(rel[:, None, :] - turned[None, :, :]).transpose(2, 0, 1))
        r, col = linear_sum_assignment(d)
        return float(d[r, col].sum())

    if grid is None:
        f = s.shape[0]
        grid = 720 if f <= 50 else max(60, 36000 // f)
    thetas = np.linspace(0.0, 2.0 * np.pi, grid, endpoint=False)
    values = np.array([cost(t) for t in thetas])
    best = int(np.argmin(values))
    step = 2.0 * np.pi / grid
    fine = minimize_scalar(
        cost,
        bounds=(thetas[best] - step, thetas[best] + step),
        method="bounded",
        options={"xatol": 1e-9},
    )
    return float(min(values[best], fine.fun))
