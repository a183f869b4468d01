"""Benchmark the Chapter 6 planner against OMPL's sampling-based optimal planners.

Scenes: for each n, random overlapping discs with radius uniform in [1, 3] m and
centres uniform in a square of side ``4 sqrt(n)`` m (area fraction about 0.85,
below the percolation threshold, so a path normally exists).  Start and goal
sit at opposite corners, 1 m outside the square; a scene in which either lies
in (or on) a disc is redrawn from the same generator.  Scene ``k`` of size
``n`` uses ``np.random.default_rng(1000 * n + k)``, so every scene can be
rebuilt from the ``seed`` column of the CSV (see :func:`make_scene`).

Ours (``swarmshaper.planning``), per scene:

* ``filter_discs`` alone, ``connected_components`` on the kept discs, and
  ``identify_clusters`` on the kept discs (only for ``n <= 300``, it is slow);
* the full ``plan()`` with ``prune=True`` and with ``prune=False`` (the latter
  in a child process killed after ``--unpruned-timeout`` seconds when
  ``n > 1000``);
* the log-log slope of ``plan()`` time against n, fitted over all scenes.

Short calls are repeated (median of up to 15 calls, about 0.3 s in total).

OMPL (Informed RRT* and BIT*), per scene, with a ``--budget`` second budget,
the path-length objective and bounds equal to the bounding box of the discs,
start and goal (a shortest path never leaves it).  Two ways of checking motions:

* ``discrete`` -- OMPL's default motion validator, which checks states every
  ``--resolution`` times the smallest radius along a segment (the validity
  checker is a Python callable querying a ``cKDTree`` of the centres).  A
  segment can still clip a disc between two checked states (at most
  ``step^2 / (8 r_min)`` deep), so every OMPL path is verified exactly;
* ``exact`` -- a Python ``MotionValidator`` doing an exact segment-vs-disc test
  (one call per edge): OMPL paths are then valid by construction.

Each OMPL path (raw, and after ``PathSimplifier.simplify`` for ``--simplify``
seconds, which is not counted in the budget) is checked exactly against the
discs; a path that enters a disc deeper than 1e-9 m is a *violation* and is
left out of the length ratios.  The ratio OMPL / ours must be ``>= 1 - 1e-9``
because ours is the global optimum; a valid OMPL path shorter than ours is
reported as an anomaly with its seed.

Usage::

    python benchmarks/bench_ch6.py                        # all sizes, both motion modes
    python benchmarks/bench_ch6.py --sizes 10 100 --scenes 3
    python benchmarks/bench_ch6.py --no-ompl --csv out/bench_ch6.csv
    python benchmarks/bench_ch6.py --motion exact --budget 2

Prints machine information and Markdown tables (medians over scenes) to stdout,
progress to stderr, and with ``--csv PATH`` one row per scene and method.
"""

from __future__ import annotations

import argparse
import csv
import math
import multiprocessing as mp
import platform
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy
from scipy.spatial import cKDTree

from swarmshaper.planning.api import plan
from swarmshaper.planning.clusters import connected_components, identify_clusters
from swarmshaper.planning.discs import filter_discs

RATIO_TOL = 1e-9  # OMPL / ours below 1 - RATIO_TOL is an anomaly
DEPTH_TOL = 1e-9  # penetration (m) above which an OMPL path violates a disc
IDENTIFY_MAX_N = 300
PLANNERS = ("InformedRRTstar", "BITstar")


# ---------------------------------------------------------------------------
# scenes
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Scene:
    """One benchmark scene: discs ``[x, y, r]``, start, goal and how it was drawn."""

    n: int
    index: int
    seed: int
    redraws: int
    discs: np.ndarray
    start: np.ndarray
    goal: np.ndarray


def make_scene(n: int, index: int, *, outside: float = 1.0) -> Scene:
    """Random scene ``index`` of ``n`` discs (seed ``1000 * n + index``).

    Radii are uniform in [1, 3] m and centres uniform in ``[0, L]^2`` with
    ``L = 4 sqrt(n)``; start and goal are ``(-outside, -outside)`` and
    ``(L + outside, L + outside)``.  Discs are redrawn from the same generator
    until neither point lies in (or within 1e-6 m of) a disc.
    """
    seed = 1000 * n + index
    rng = np.random.default_rng(seed)
    side = 4.0 * math.sqrt(n)
    start = np.array([-outside, -outside])
    goal = np.array([side + outside, side + outside])
    for redraws in range(1000):
        discs = np.column_stack([rng.uniform(0.0, side, (n, 2)), rng.uniform(1.0, 3.0, n)])
        gaps = [np.hypot(*(discs[:, :2] - p).T) - discs[:, 2] for p in (start, goal)]
        if min(float(g.min()) for g in gaps) > 1e-6:
            return Scene(n, index, seed, redraws, discs, start, goal)
    raise RuntimeError(f"could not draw a free start and goal for n={n}, seed={seed}")


# ---------------------------------------------------------------------------
# exact disc geometry for OMPL
# ---------------------------------------------------------------------------


def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances from points ``p`` ``(m, 2)`` to the segment ``a b``."""
    ab = b - a
    den = float(ab @ ab)
    t = np.zeros(len(p)) if den == 0.0 else np.clip((p - a) @ ab / den, 0.0, 1.0)
    return np.hypot(*(p - a - t[:, None] * ab).T)


class DiscWorld:
    """Exact point and segment tests against discs, with a ``cKDTree`` of the centres.

    Candidates for a query are the discs whose centre lies within ``r_max`` of
    the point (or of the segment, via its midpoint and half-length).
    """

    def __init__(self, discs: np.ndarray) -> None:
        self.centres = np.ascontiguousarray(discs[:, :2])
        self.radii = np.ascontiguousarray(discs[:, 2])
        self.r2 = self.radii**2
        self.r_min = float(self.radii.min())
        self.r_max = float(self.radii.max())
        self.tree = cKDTree(self.centres)
        self.point_checks = 0
        self.segment_checks = 0

    def point_free(self, x: float, y: float) -> bool:
        """Whether ``(x, y)`` lies strictly outside every disc."""
        self.point_checks += 1
        idx = self.tree.query_ball_point((x, y), self.r_max)
        if not idx:
            return True
        c = self.centres[idx]
        dx = c[:, 0] - x
        dy = c[:, 1] - y
        return bool(np.all(dx * dx + dy * dy > self.r2[idx]))

    def penetration(self, a: np.ndarray, b: np.ndarray) -> float:
        """Largest depth (m) by which segment ``a b`` enters a disc (negative: clearance)."""
        mid = 0.5 * (a + b)
        half = 0.5 * float(np.hypot(*(b - a)))
        idx = self.tree.query_ball_point(mid, half + self.r_max)
        if not idx:
            return -math.inf
        return float(np.max(self.radii[idx] - _point_segment_distance(self.centres[idx], a, b)))

    def segment_free(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether segment ``a b`` stays strictly outside every disc."""
        self.segment_checks += 1
        return self.penetration(a, b) < 0.0

    def polyline_penetration(self, pts: np.ndarray) -> float:
        """Largest penetration depth (m) of the polyline ``pts`` ``(m, 2)`` into any disc."""
        return max(
            (self.penetration(pts[k], pts[k + 1]) for k in range(len(pts) - 1)),
            default=-math.inf,
        )


# ---------------------------------------------------------------------------
# timing helpers
# ---------------------------------------------------------------------------


def _timed(
    fn: Callable[[], Any], *, min_total: float = 0.3, max_reps: int = 15
) -> tuple[float, Any]:
    """Median wall time (s) of ``fn()`` over repeats totalling about ``min_total`` s."""
    times: list[float] = []
    out: Any = None
    while True:
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
        if sum(times) >= min_total or len(times) >= max_reps:
            return float(np.median(times)), out


def _unpruned_child(scene: Scene, queue: Any) -> None:
    t0 = time.perf_counter()
    res = plan(scene.start, scene.goal, scene.discs, prune=False)
    queue.put((time.perf_counter() - t0, res.length))


def _plan_unpruned(scene: Scene, timeout: float | None) -> tuple[float, float]:
    """``(time_s, length)`` of ``plan(prune=False)``; ``(nan, nan)`` if it exceeds ``timeout``."""
    if timeout is None:
        t, res = _timed(lambda: plan(scene.start, scene.goal, scene.discs, prune=False))
        return t, res.length
    ctx = mp.get_context("fork")
    queue = ctx.Queue()
    proc = ctx.Process(target=_unpruned_child, args=(scene, queue), daemon=True)
    proc.start()
    try:
        return queue.get(timeout=timeout)
    except Exception:  # queue.Empty: too slow
        return math.nan, math.nan
    finally:
        if proc.is_alive():
            proc.terminate()
        proc.join()


# ---------------------------------------------------------------------------
# ours
# ---------------------------------------------------------------------------


@dataclass
class OursResult:
    """Timings (s) and outcome of our pipeline on one scene."""

    filter_s: float
    components_s: float
    identify_s: float
    plan_s: float
    plan_unpruned_s: float
    length: float
    length_unpruned: float
    reachable: bool
    kept: int
    removed: int
    clusters: int
    pruned_clusters: int
    n_nodes: int
    n_expanded: int
    n_segment_tests: int


def run_ours(scene: Scene, *, unpruned_timeout: float) -> OursResult:
    """Time filtering, clustering and ``plan()`` (pruned and unpruned) on ``scene``."""
    d = scene.discs
    t_filter, fr = _timed(lambda: filter_discs(d))
    kept = d[fr.kept]
    t_cc, _ = _timed(lambda: connected_components(kept))
    t_id = math.nan
    if scene.n <= IDENTIFY_MAX_N:
        t_id, _ = _timed(lambda: identify_clusters(kept), max_reps=5)
    t_plan, res = _timed(lambda: plan(scene.start, scene.goal, d, prune=True))
    timeout = unpruned_timeout if scene.n > 1000 else None
    t_unp, len_unp = _plan_unpruned(scene, timeout)
    return OursResult(
        filter_s=t_filter,
        components_s=t_cc,
        identify_s=t_id,
        plan_s=t_plan,
        plan_unpruned_s=t_unp,
        length=res.length,
        length_unpruned=len_unp,
        reachable=res.reachable,
        kept=len(res.kept),
        removed=len(res.removed),
        clusters=len(res.clusters),
        pruned_clusters=len(res.pruned_clusters),
        n_nodes=res.stats.n_nodes,
        n_expanded=res.stats.n_expanded,
        n_segment_tests=res.stats.n_segment_tests,
    )


# ---------------------------------------------------------------------------
# OMPL
# ---------------------------------------------------------------------------


@dataclass
class OmplResult:
    """One OMPL run: exact success, raw and simplified lengths and their exact checks."""

    planner: str
    motion: str
    success: bool
    approximate: bool
    solve_s: float
    length_raw: float
    length_simplified: float
    depth_raw: float
    depth_simplified: float
    point_checks: int
    segment_checks: int

    @property
    def valid_raw(self) -> bool:
        return self.success and self.depth_raw <= DEPTH_TOL

    @property
    def valid_simplified(self) -> bool:
        return self.success and self.depth_simplified <= DEPTH_TOL


def ompl_version() -> str | None:
    """Installed version of the ``ompl`` distribution, or None."""
    try:
        from importlib.metadata import version

        return version("ompl")
    except Exception:
        return None


def _path_points(path: Any) -> np.ndarray:
    return np.array([[s[0], s[1]] for s in path.getStates()], dtype=float).reshape(-1, 2)


def run_ompl(
    scene: Scene,
    world: DiscWorld,
    planner: str,
    motion: str,
    *,
    budget: float,
    simplify_s: float,
    resolution: float,
) -> OmplResult:
    """Solve ``scene`` with OMPL's ``planner`` for ``budget`` s and check the paths exactly."""
    from ompl import base as ob
    from ompl import geometric as og

    class ExactMotionValidator(ob.MotionValidator):
        """Exact segment-vs-disc motion test (one Python call per edge)."""

        def __init__(self, si: Any, w: DiscWorld) -> None:
            super().__init__(si)
            self.w = w

        def checkMotion(self, s1: Any, s2: Any) -> bool:  # noqa: N802 (OMPL's name)
            return self.w.segment_free(np.array([s1[0], s1[1]]), np.array([s2[0], s2[1]]))

    d = scene.discs
    pts = np.vstack([scene.start, scene.goal])
    lo = np.minimum((d[:, :2] - d[:, 2:]).min(0), pts.min(0)) - 1.0
    hi = np.maximum((d[:, :2] + d[:, 2:]).max(0), pts.max(0)) + 1.0
    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    for k in range(2):
        bounds.setLow(k, float(lo[k]))
        bounds.setHigh(k, float(hi[k]))
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    si.setStateValidityChecker(lambda s: world.point_free(s[0], s[1]))
    mv = None
    if motion == "exact":
        mv = ExactMotionValidator(si, world)
        si.setMotionValidator(mv)
    else:
        step = resolution * world.r_min
        si.setStateValidityCheckingResolution(step / space.getMaximumExtent())
    si.setup()
    start, goal = si.allocState(), si.allocState()
    for k in range(2):
        start[k] = float(scene.start[k])
        goal[k] = float(scene.goal[k])
    pdef = ob.ProblemDefinition(si)
    pdef.setStartAndGoalStates(start, goal)
    obj = ob.PathLengthOptimizationObjective(si)
    pdef.setOptimizationObjective(obj)
    p = getattr(og, planner)(si)
    p.setProblemDefinition(pdef)
    p.setup()
    world.point_checks = world.segment_checks = 0
    t0 = time.perf_counter()
    p.solve(budget)
    solve_s = time.perf_counter() - t0
    success = bool(pdef.hasExactSolution())
    approximate = bool(pdef.hasApproximateSolution()) and not success
    l_raw = l_simp = math.inf
    depth_raw = depth_simp = math.nan
    if success:
        path = pdef.getSolutionPath()
        l_raw = float(path.length())
        depth_raw = world.polyline_penetration(_path_points(path))
        simp = og.PathGeometric(path)
        og.PathSimplifier(si, pdef.getGoal(), obj).simplify(simp, simplify_s)
        l_simp = float(simp.length())
        depth_simp = world.polyline_penetration(_path_points(simp))
    out = OmplResult(
        planner=planner,
        motion=motion,
        success=success,
        approximate=approximate,
        solve_s=solve_s,
        length_raw=l_raw,
        length_simplified=l_simp,
        depth_raw=depth_raw,
        depth_simplified=depth_simp,
        point_checks=world.point_checks,
        segment_checks=world.segment_checks,
    )
    del mv, p, pdef, si
    return out


# ---------------------------------------------------------------------------
# statistics and reporting
# ---------------------------------------------------------------------------


def fit_loglog_slope(ns: Sequence[float], ts: Sequence[float]) -> float:
    """Least-squares slope of ``log t`` against ``log n`` (nan with < 2 distinct n)."""
    x, y = np.log(np.asarray(ns, float)), np.log(np.asarray(ts, float))
    ok = np.isfinite(x) & np.isfinite(y)
    if len(np.unique(x[ok])) < 2:
        return math.nan
    return float(np.polyfit(x[ok], y[ok], 1)[0])


def n2logn_slope(n_lo: float, n_hi: float) -> float:
    """Log-log slope of ``n^2 log n`` between ``n_lo`` and ``n_hi``."""
    f = lambda n: 2.0 * math.log(n) + math.log(math.log(n))  # noqa: E731
    return (f(n_hi) - f(n_lo)) / (math.log(n_hi) - math.log(n_lo))


def _med(vals: Sequence[float]) -> float:
    v = [x for x in vals if x is not None and math.isfinite(x)]
    return float(np.median(v)) if v else math.nan


def _fmt(x: float, spec: str = ".3g") -> str:
    return "-" if x is None or not math.isfinite(x) else format(x, spec)


def _ms(x: float) -> str:
    return _fmt(1e3 * x, ".3g") if math.isfinite(x) else "-"


@dataclass
class SceneRecord:
    """Everything measured on one scene."""

    scene: Scene
    ours: OursResult
    ompl: list[OmplResult] = field(default_factory=list)


def _ratio(r: OmplResult, ours: OursResult, simplified: bool) -> float:
    ok = r.valid_simplified if simplified else r.valid_raw
    if not ok or not ours.reachable:
        return math.nan
    return (r.length_simplified if simplified else r.length_raw) / ours.length


def anomalies(records: Sequence[SceneRecord]) -> list[str]:
    """Human-readable list of everything that contradicts the expectations."""
    out: list[str] = []
    for rec in records:
        s, o = rec.scene, rec.ours
        tag = f"n={s.n} scene={s.index} seed={s.seed}"
        if not o.reachable:
            out.append(f"{tag}: our planner reports the goal unreachable")
        if math.isfinite(o.length_unpruned) and abs(o.length_unpruned - o.length) > 1e-9 * max(
            1.0, o.length
        ):
            out.append(
                f"{tag}: prune=True length {o.length:.12g} != prune=False {o.length_unpruned:.12g}"
            )
        for r in rec.ompl:
            for simp, depth in ((False, r.depth_raw), (True, r.depth_simplified)):
                kind = "simplified" if simp else "raw"
                if r.success and depth > DEPTH_TOL:
                    out.append(
                        f"{tag}: OMPL {r.planner}/{r.motion} {kind} path enters a disc by "
                        f"{depth:.3g} m (excluded from ratios)"
                    )
                ratio = _ratio(r, o, simp)
                if math.isfinite(ratio) and ratio < 1.0 - RATIO_TOL:
                    out.append(
                        f"{tag}: VALID OMPL {r.planner}/{r.motion} {kind} path is SHORTER than "
                        f"ours: ratio {ratio:.12f} (ours {o.length:.12g} m) -- possible bug in ours"
                    )
    return out


def main_table(records: Sequence[SceneRecord], budget: float, motion_main: str | None) -> str:
    """One row per n: our timings and outcome, plus the OMPL checks (medians over scenes)."""
    head = (
        "| n | scenes | kept | removed | conglom. | filter ms | components ms | identify ms "
        "| plan ms (prune) | plan ms (no prune) | our length m | nodes | seg. tests "
        f"| {budget:g} s / plan | OMPL ok | min OMPL/ours (valid) | violations |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for n in sorted({r.scene.n for r in records}):
        rs = [r for r in records if r.scene.n == n]
        os_ = [r.ours for r in rs]
        plan_med = _med([o.plan_s for o in os_])
        runs = [x for r in rs for x in r.ompl if motion_main is None or x.motion == motion_main]
        ratios = [_ratio(x, r.ours, simp) for r in rs for x in r.ompl for simp in (False, True)]
        ratios = [q for q in ratios if math.isfinite(q)]
        viol = sum(
            (x.success and x.depth_raw > DEPTH_TOL) + (x.success and x.depth_simplified > DEPTH_TOL)
            for r in rs
            for x in r.ompl
        )
        n_unp = sum(math.isfinite(o.plan_unpruned_s) for o in os_)
        unp = _ms(_med([o.plan_unpruned_s for o in os_]))
        if n_unp < len(os_):
            unp += f" ({len(os_) - n_unp} timed out)"
        ok = f"{sum(x.success for x in runs)}/{len(runs)}" if runs else "-"
        lines.append(
            f"| {n} | {len(rs)} | {_fmt(_med([o.kept for o in os_]), '.0f')} "
            f"| {_fmt(_med([o.removed for o in os_]), '.0f')} "
            f"| {_fmt(_med([o.clusters for o in os_]), '.0f')} "
            f"| {_ms(_med([o.filter_s for o in os_]))} "
            f"| {_ms(_med([o.components_s for o in os_]))} "
            f"| {_ms(_med([o.identify_s for o in os_]))} | {_ms(plan_med)} | {unp} "
            f"| {_fmt(_med([o.length for o in os_]), '.2f')} "
            f"| {_fmt(_med([o.n_nodes for o in os_]), '.0f')} "
            f"| {_fmt(_med([o.n_segment_tests for o in os_]), '.3g')} "
            f"| {_fmt(budget / plan_med, '.3g')} | {ok} "
            f"| {_fmt(min(ratios), '.6f') if ratios else '-'} "
            f"| {viol if any(r.ompl for r in rs) else '-'} |"
        )
    return "\n".join(lines)


def ompl_table(records: Sequence[SceneRecord]) -> str:
    """One row per (n, planner, motion check): success and length ratios (medians)."""
    head = (
        "| n | planner | motion check | exact solutions | median ratio raw | median ratio "
        "simplified | min ratio (valid) | violations raw/simpl. | max depth m (<0: clearance) "
        "| state checks / run | edge checks / run |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    keys = sorted({(r.scene.n, x.planner, x.motion) for r in records for x in r.ompl})
    for n, planner, motion in keys:
        pairs = [
            (r.ours, x)
            for r in records
            if r.scene.n == n
            for x in r.ompl
            if (x.planner, x.motion) == (planner, motion)
        ]
        raw = [_ratio(x, o, False) for o, x in pairs]
        simp = [_ratio(x, o, True) for o, x in pairs]
        valid = [q for q in raw + simp if math.isfinite(q)]
        v_raw = sum(x.success and x.depth_raw > DEPTH_TOL for _, x in pairs)
        v_simp = sum(x.success and x.depth_simplified > DEPTH_TOL for _, x in pairs)
        depths = [max(x.depth_raw, x.depth_simplified) for _, x in pairs if x.success]
        lines.append(
            f"| {n} | {planner} | {motion} | {sum(x.success for _, x in pairs)}/{len(pairs)} "
            f"| {_fmt(_med(raw), '.4f')} | {_fmt(_med(simp), '.4f')} "
            f"| {_fmt(min(valid), '.6f') if valid else '-'} | {v_raw}/{v_simp} "
            f"| {_fmt(max(depths), '.2g') if depths else '-'} "
            f"| {_fmt(_med([x.point_checks for _, x in pairs]), '.3g')} "
            f"| {_fmt(_med([x.segment_checks for _, x in pairs]), '.3g')} |"
        )
    return "\n".join(lines)


def machine_info() -> dict[str, str]:
    """Platform and library versions."""
    import os

    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpus": str(os.cpu_count()),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "ompl": ompl_version() or "not installed",
    }


CSV_FIELDS = (
    "n",
    "scene",
    "seed",
    "redraws",
    "method",
    "motion",
    "success",
    "length_m",
    "ratio_to_ours",
    "time_s",
    "depth_m",
    "kept",
    "removed",
    "clusters",
    "filter_s",
    "components_s",
    "identify_s",
    "n_segment_tests",
)


def write_csv(path: str, records: Sequence[SceneRecord], info: dict[str, str], args: str) -> None:
    """Per-scene CSV: one row per scene and method; ``#`` header lines hold machine info."""
    with open(path, "w", newline="") as fh:
        for k, v in info.items():
            fh.write(f"# {k}: {v}\n")
        fh.write(f"# args: {args}\n")
        w = csv.DictWriter(fh, fieldnames=CSV_FIELDS)
        w.writeheader()
        for rec in records:
            s, o = rec.scene, rec.ours
            base = {"n": s.n, "scene": s.index, "seed": s.seed, "redraws": s.redraws}
            w.writerow(
                base
                | {
                    "method": "ours-prune",
                    "success": o.reachable,
                    "length_m": f"{o.length:.12g}",
                    "ratio_to_ours": 1.0,
                    "time_s": f"{o.plan_s:.6g}",
                    "kept": o.kept,
                    "removed": o.removed,
                    "clusters": o.clusters,
                    "filter_s": f"{o.filter_s:.6g}",
                    "components_s": f"{o.components_s:.6g}",
                    "identify_s": f"{o.identify_s:.6g}",
                    "n_segment_tests": o.n_segment_tests,
                }
            )
            w.writerow(
                base
                | {
                    "method": "ours-noprune",
                    "success": math.isfinite(o.length_unpruned),
                    "length_m": f"{o.length_unpruned:.12g}",
                    "ratio_to_ours": f"{o.length_unpruned / o.length:.12g}",
                    "time_s": f"{o.plan_unpruned_s:.6g}",
                }
            )
            for r in rec.ompl:
                for simp in (False, True):
                    length = r.length_simplified if simp else r.length_raw
                    depth = r.depth_simplified if simp else r.depth_raw
                    w.writerow(
                        base
                        | {
                            "method": f"ompl-{r.planner}" + ("-simplified" if simp else ""),
                            "motion": r.motion,
                            "success": r.success,
                            "length_m": f"{length:.12g}",
                            "ratio_to_ours": f"{length / o.length:.12g}",
                            "time_s": f"{r.solve_s:.6g}",
                            "depth_m": f"{depth:.6g}",
                        }
                    )


# ---------------------------------------------------------------------------
# main
# ---------------------------------------------------------------------------


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """Command-line options."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10, 100, 1000, 5000])
    ap.add_argument(
        "--scenes", type=int, default=None, help="scenes per n (default 5 for n <= 1000, else 2)"
    )
    ap.add_argument("--budget", type=float, default=1.0, help="OMPL time budget (s)")
    ap.add_argument("--no-ompl", action="store_true", help="skip the OMPL comparison")
    ap.add_argument("--ompl-max-n", type=int, default=5000, help="largest n on which OMPL is run")
    ap.add_argument("--motion", choices=("discrete", "exact", "both"), default="both")
    ap.add_argument(
        "--resolution",
        type=float,
        default=0.1,
        help="discrete motion check step, as a fraction of the smallest radius",
    )
    ap.add_argument("--simplify", type=float, default=0.25, help="OMPL simplification time (s)")
    ap.add_argument("--unpruned-timeout", type=float, default=60.0, help="for n > 1000 (s)")
    ap.add_argument("--csv", default=None, help="write per-scene results to this path")
    return ap.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; return 1 if an anomaly was found."""
    a = parse_args(argv)
    use_ompl = not a.no_ompl
    planners: list[str] = []
    if use_ompl:
        try:
            from ompl import geometric as og
            from ompl import util as ou
        except ImportError:
            print("ompl is not installed: skipping OMPL (pip install ompl)", file=sys.stderr)
            use_ompl = False
        else:
            ou.setLogLevel(ou.LogLevel.LOG_ERROR)
            ou.RNG.setSeed(12345)
            planners = [p for p in PLANNERS if hasattr(og, p)]
    motions = ["discrete", "exact"] if a.motion == "both" else [a.motion]
    info = machine_info()
    plan(np.zeros(2) - 5.0, np.ones(2) * 5.0, np.array([[0.0, 0.0, 1.0], [1.5, 0.0, 1.0]]))

    records: list[SceneRecord] = []
    t_all = time.perf_counter()
    for n in a.sizes:
        n_scenes = a.scenes if a.scenes is not None else (5 if n <= 1000 else 2)
        for k in range(n_scenes):
            scene = make_scene(n, k)
            ours = run_ours(scene, unpruned_timeout=a.unpruned_timeout)
            rec = SceneRecord(scene, ours)
            print(
                f"[{time.perf_counter() - t_all:7.1f} s] n={n} scene={k} seed={scene.seed}: "
                f"length {ours.length:.4f} m, plan {ours.plan_s:.4g} s "
                f"(no prune {ours.plan_unpruned_s:.4g} s), kept {ours.kept}",
                file=sys.stderr,
                flush=True,
            )
            if use_ompl and n <= a.ompl_max_n and ours.reachable:
                world = DiscWorld(scene.discs)
                for motion in motions:
                    for p in planners:
                        r = run_ompl(
                            scene,
                            world,
                            p,
                            motion,
                            budget=a.budget,
                            simplify_s=a.simplify,
                            resolution=a.resolution,
                        )
                        rec.ompl.append(r)
                        print(
                            f"           {p:16s} {motion:8s} ok={r.success!s:5s} "
                            f"raw {r.length_raw / ours.length:.4f} "
                            f"simpl {r.length_simplified / ours.length:.4f} "
                            f"depth {_fmt(max(r.depth_raw, r.depth_simplified), '.2g')} m",
                            file=sys.stderr,
                            flush=True,
                        )
            records.append(rec)
    wall = time.perf_counter() - t_all

    print("Machine: " + ", ".join(f"{k} {v}" for k, v in info.items()))
    print(
        f"Scenes: radius U[1, 3] m, centres U[0, 4 sqrt(n)]^2, start/goal 1 m outside opposite "
        f"corners; OMPL budget {a.budget:g} s, simplification {a.simplify:g} s, discrete step "
        f"{a.resolution:g} r_min; total wall time {wall:.0f} s\n"
    )
    print(main_table(records, a.budget, None))
    ns = [r.scene.n for r in records]
    slope = fit_loglog_slope(ns, [r.ours.plan_s for r in records])
    big = [r for r in records if r.scene.n >= 100]
    slope_big = fit_loglog_slope([r.scene.n for r in big], [r.ours.plan_s for r in big])
    slope_unp = fit_loglog_slope(ns, [r.ours.plan_unpruned_s for r in records])
    slope_tests = fit_loglog_slope(ns, [r.ours.n_segment_tests for r in records])
    print()
    if len(set(ns)) >= 2:
        ref = n2logn_slope(min(ns), max(ns))
        sizes = sorted(set(ns))
        med = {m: _med([r.ours.plan_s for r in records if r.scene.n == m]) for m in sizes}
        local = [
            (lo, hi, math.log(med[hi] / med[lo]) / math.log(hi / lo), n2logn_slope(lo, hi))
            for lo, hi in zip(sizes[:-1], sizes[1:], strict=True)
        ]
        met = slope <= ref and not slope_big > ref and all(q <= q_ref for *_, q, q_ref in local)
        print(
            f"Log-log slope of plan() time vs n (all scenes, n = {min(ns)}..{max(ns)}): "
            f"{slope:.2f} with prune, {_fmt(slope_unp, '.2f')} without; "
            f"{_fmt(slope_big, '.2f')} with prune over n >= 100; segment tests: "
            f"{slope_tests:.2f}.  n^2 log n has slope {ref:.2f} over this range."
        )
        print(
            "Local slopes of median plan() time (prune) between successive sizes: "
            + ", ".join(
                f"{lo}->{hi}: {q:.2f} (n^2 log n: {q_ref:.2f})" for lo, hi, q, q_ref in local
            )
            + f".  Target 'no worse than O(n^2 log n)': {'met' if met else 'NOT met'}."
        )
    if any(r.ompl for r in records):
        print("\n" + ompl_table(records))
        all_ratios = [
            q
            for r in records
            for x in r.ompl
            for q in (_ratio(x, r.ours, False), _ratio(x, r.ours, True))
            if math.isfinite(q)
        ]
        at100 = [r.ours.plan_s for r in records if r.scene.n == 100]
        print()
        if all_ratios:
            worst = min(all_ratios)
            print(
                f"Target 'our length never longer than a sampling planner's': min ratio over "
                f"{len(all_ratios)} valid OMPL paths = {worst:.9f} "
                f"({'met' if worst >= 1 - RATIO_TOL else 'NOT met'})."
            )
        if at100:
            speed = a.budget / _med(at100)
            print(
                f"Target 'plan time beats OMPL's {a.budget:g} s budget by >= 10x at 100 discs': "
                f"median plan {1e3 * _med(at100):.1f} ms, {speed:.0f}x "
                f"({'met' if speed >= 10 else 'NOT met'})."
            )
    found = anomalies(records)
    print("\nAnomalies:" if found else "\nAnomalies: none.")
    for line in found:
        print(f"- {line}")
    if a.csv:
        write_csv(a.csv, records, info, " ".join(sys.argv[1:]))
        print(f"\nPer-scene CSV written to {a.csv}")
    sys.stdout.flush()
    return 1 if any("SHORTER" in f for f in found) else 0


if __name__ == "__main__":
    sys.exit(main())
