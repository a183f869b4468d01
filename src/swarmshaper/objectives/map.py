"""The ``map`` objective (Chapters 2 and 4): a finite objective map D of points.

Every robot stores D (``BrainContext.objective`` is the ``(m, 2)`` array) and
claims one of its points.  ``[formation]`` gives D as points, a named shape or
an image; its keys are :class:`MapTable`'s.  The judge is the ``assignment``
measure (one-to-one within tolerance); the end-of-run metrics compare the
team with the centralised optimum of straight-line travel to D (free
translation), and diagnose a run that did not converge.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from pydantic import Field

from swarmshaper import formations as fm
from swarmshaper.analysis.connectivity import link_connectivity, theorem_2_3_3
from swarmshaper.errors import InputError
from swarmshaper.measures.assignment import formation_error
from swarmshaper.objectives.base import (
    OBJECTIVES,
    Objective,
    ResolveInput,
    fmt,
    judge_error,
    round_time,
    verdict,
)
from swarmshaper.objectives.tables import (
    Length,
    Point,
    check_coords,
    foreign_keys,
    validate_table,
)
from swarmshaper.options import StrictModel
from swarmshaper.registry import Registry

__all__ = ["FORMATIONS", "MapObjective", "MapTable", "diagnose", "run_metrics"]


class MapTable(StrictModel):
    """``[formation]`` of a map objective: exactly one of points, shape or image."""

    points: list[Point] | None = None
    shape: str | None = None
    n: int | None = Field(None, ge=1)
    spacing: Length = 10.0
    radius: Length | None = None
    image: str | None = None
    width: Length | None = None
    threshold: float = Field(0.5, gt=0, lt=1)
    invert: bool = False
    connect_range: Length | None = None
    perturb: bool = False


#: ``[formation] shape`` -> builder ``(table, n, R, rng) -> (n, 2)``
FORMATIONS: Registry = Registry("formation shape", "formation.shape")


@FORMATIONS.register("square")
def _square(f: MapTable, n: int, R: float, rng: np.random.Generator) -> np.ndarray:
    return fm.square_lattice(n, f.spacing)


@FORMATIONS.register("hexagonal")
def _hex(f: MapTable, n: int, R: float, rng: np.random.Generator) -> np.ndarray:
    return fm.hexagonal_lattice(n, f.spacing)


@FORMATIONS.register("ring")
def _ring(f: MapTable, n: int, R: float, rng: np.random.Generator) -> np.ndarray:
    if f.radius is not None:
        return fm.ring(n, radius=f.radius)
    return fm.ring(n, spacing=f.spacing)


@FORMATIONS.register("random")
def _random(f: MapTable, n: int, R: float, rng: np.random.Generator) -> np.ndarray:
    return fm.random_formation(n, spacing=f.spacing, connect_range=f.connect_range or R, rng=rng)


def build_map(
    f: MapTable,
    n_robots: int | None,
    R: float,
    rng: np.random.Generator,
    base: Path,
    max_points: int,
) -> np.ndarray:
    """The ``(m, 2)`` map a ``[formation]`` table describes."""
    given = [k for k in ("points", "shape", "image") if getattr(f, k) is not None]
    if len(given) != 1:
        raise InputError("formation", "give exactly one of 'points', 'shape' or 'image'")
    if f.points is not None:
        if len(f.points) > max_points:
            raise InputError(
                "formation.points",
                f"{len(f.points)} points exceed the limit of {max_points} "
                "(raise [limits] max_points)",
            )
        # the bound first: validating builds a KD-tree, which overflows near 1e308
        check_coords(np.asarray(f.points, dtype=float).reshape(-1, 2), "formation.points")
        return fm.validate_formation(f.points, n_robots=n_robots, field="formation.points")
    n = f.n if f.n is not None else n_robots
    if n is None:
        raise InputError("formation.n", "required with 'shape' or 'image' (or give robots.count)")
    if n > max_points:
        raise InputError(
            "formation.n",
            f"{n} points exceed the limit of {max_points} (raise [limits] max_points)",
        )
    if f.image is not None:
        path = Path(f.image)
        if not path.is_absolute():
            path = base / path
        pts = fm.from_image(
            path,
            n,
            spacing=None if f.width is not None else f.spacing,
            width=f.width,
            threshold=f.threshold,
            invert=f.invert,
            rng=rng,
        )
        D = fm.validate_formation(pts, n_robots=n_robots, field="formation.image")
    else:
        builder = FORMATIONS.get(f.shape)
        D = fm.validate_formation(builder(f, n, R, rng), n_robots=n_robots, field="formation.shape")
    check_coords(D, "formation")
    return D


@OBJECTIVES.register("map")
@dataclass(frozen=True)
class MapObjective(Objective):
    """A finite objective map D (Chapters 2 and 4).

    Attributes
    ----------
    D
        ``(m, 2)`` the map (perturbed per Assumption 4.3.1 when asked).
    """

    kind: ClassVar[str] = "map"
    describe: ClassVar[str] = "a finite formation"
    tables: ClassVar[tuple[str, ...]] = ("formation",)
    Table: ClassVar[type[StrictModel]] = MapTable
    measures: ClassVar[tuple[str, ...]] = ("assignment", "recovery")
    keys: ClassVar[tuple[str, ...]] = (
        "one_to_one",
        "formation_error",
        "shape_error",
        "t_m",
        "t_s",
        "t_converged",
        "reference_path_length",
        "path_ratio",
        "remaps",
        "memory_exhausted",
        "valid_activations",
        "final_connectivity",
        "theorem_2_3_3",
        "final_mapping",
        "reference_method",
        "recoveries",
    )

    D: np.ndarray

    @classmethod
    def resolve(cls, inp: ResolveInput) -> MapObjective:
        table = inp.tables.get("formation")
        if table is None:
            raise InputError("formation", "required key is missing")
        foreign_keys(cls, table, inp.protocol)
        f = validate_table(MapTable, table, "formation")
        D = build_map(f, inp.n_robots, inp.sensing_range, inp.rng, inp.base, inp.limits.max_points)
        p = inp.protocol_cls
        if p.fixed_team and p.claims == "map point" and not p.omniscient:
            from swarmshaper.protocols.ch4_groups import (
                check_assumption_4_3_1,
                perturb_formation,
            )

            n = inp.n_robots if inp.n_robots is not None else D.shape[0]
            if n != D.shape[0]:
                raise InputError(
                    "robots.count",
                    f"protocol '{inp.protocol}' needs one robot per formation point: "
                    f"{n} robots, {D.shape[0]} points",
                )
            if f.perturb:
                D = perturb_formation(D, inp.rng)
            else:
                try:
                    check_assumption_4_3_1(D)
                except InputError as e:
                    raise InputError(
                        "formation", f"{e.problem} (Assumption 4.3.1; set formation.perturb = true)"
                    ) from None
        return cls(D=D)

    @property
    def points(self) -> np.ndarray:
        return self.D

    @property
    def size(self) -> int | None:
        return int(self.D.shape[0])

    @property
    def brain_facts(self) -> np.ndarray:
        return self.D

    def initial_claims(self, points: list[int] | None, n: int) -> np.ndarray | None:
        """``robots.points``: each robot's first map point (a known deployment)."""
        if points is None:
            return None
        out = np.asarray(points, dtype=np.int64)
        if out.shape[0] != n:
            raise InputError("robots.points", f"has {out.shape[0]} entries for {n} robots")
        if out.size and out.max() >= self.D.shape[0]:
            k = int(np.argmax(out))
            raise InputError(f"robots.points[{k}]", f"no formation point {int(out[k])}")
        return out

    # -- the result ---------------------------------------------------------------------
    def metrics(self, scenario: Any, sim: Any, out: Any, summary: dict[str, Any]) -> dict[str, Any]:
        x = out.extra
        assign = out.measures["assignment"]
        extra = run_metrics(
            start=x["start_positions"],
            final_positions=x["final_positions"],
            final_points=x["final_points"],
            D=self.D,
            path_lengths=x["path_lengths"],
            R=scenario.sensing.range,
            r=scenario.control_range,
            tolerance=scenario.stop.tolerance,
        )
        ferr = extra["formation_error"]
        m: dict[str, Any] = {
            "converged": bool(
                extra["one_to_one"] and ferr is not None and ferr <= scenario.stop.tolerance
            ),
            "one_to_one": extra["one_to_one"],
            "formation_error": ferr,
            "shape_error": extra["shape_error"],
            "t_m": round_time(assign.t_m),
            "t_s": round_time(assign.t_s),
            "t_converged": round_time(assign.t_converged),
            "reference_path_length": extra["reference_path_length"],
            "path_ratio": extra["path_ratio"],
            "remaps": out.remaps,
            "memory_exhausted": out.memory_exhausted,
            "valid_activations": x["valid_activations"],
            "outcome": extra["outcome"],
            "final_connectivity": extra["final_connectivity"],
            "theorem_2_3_3": extra["theorem_2_3_3"],
            "final_mapping": [int(p) + 1 for p in x["final_points"]],
            "reference_method": extra["reference_method"],
        }
        if "recoveries" in summary:
            m["recoveries"] = summary["recoveries"]
        return m

    def summary_line(self, m: dict[str, Any]) -> str:
        return (
            verdict(m) + f"t_m={m['t_m']} t_s={m['t_s']} sim_time={m['sim_time']} s; "
            f"formation error {fmt(m['formation_error'], '.3g')} m, "
            f"shape error {fmt(m['shape_error'], '.3g')} m; "
            f"path ratio {fmt(m['path_ratio'], '.3f')}; remaps {m['remaps']}"
        )

    def figure(self, recording: Any, metrics: dict[str, Any], path: Any) -> None:
        from swarmshaper.analysis.plots import plot_map_run

        plot_map_run(recording, metrics, path)

    def reward(self, sim: Any) -> float:
        return judge_error(sim, "assignment")


# -- end-of-run metrics (an omniscient observer's) --------------------------------------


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
    """Metrics of one run toward a map that need the whole world.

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
    from swarmshaper.protocols.reference import best_fit_assignment, centralised_reference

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
