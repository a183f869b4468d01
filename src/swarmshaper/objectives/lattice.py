"""The ``lattice`` objective (Chapter 3): a scalable formation, no fixed team size.

Every robot stores the formation's Upsilon, Pi and Delta-Upsilon
(``BrainContext.objective`` is the
:class:`~swarmshaper.formations.scalable.ScalableFormation`).  ``[formation]``
names a lattice, gives generators ``a`` and ``b``, or a Delta-Upsilon table
(:class:`LatticeTable`).  The judge is the ``lattice`` measure (every link in
Upsilon, the team connected); the end-of-run metrics fit the best lattice
translate and compare the team with the centralised optimum to its sites.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any, ClassVar, Literal

import numpy as np
from pydantic import Field
from scipy.spatial import cKDTree

from swarmshaper.errors import InputError
from swarmshaper.limits import COORD_LIMIT, first_bad_coordinate
from swarmshaper.objectives.base import (
    OBJECTIVES,
    Objective,
    ResolveInput,
    fmt,
    judge_error,
    round_time,
    verdict,
)
from swarmshaper.objectives.tables import Length, Point, foreign_keys, validate_table
from swarmshaper.options import StrictModel

__all__ = ["LatticeObjective", "LatticeTable", "lattice_metrics"]


class LatticeTable(StrictModel):
    """``[formation]`` of a lattice objective: exactly one of ``lattice``,
    ``a`` and ``b``, or ``delta_upsilon``."""

    lattice: Literal["triangular", "square", "thesis-3-26"] | None = None
    spacing: Length = 10.0
    a: Point | None = None
    b: Point | None = None
    delta_upsilon: list[Annotated[list[Point], Field(min_length=3, max_length=3)]] | None = None
    compactness: Literal["empty", "spread"] = "empty"


@OBJECTIVES.register("lattice")
@dataclass(frozen=True)
class LatticeObjective(Objective):
    """A scalable formation (Chapter 3).

    Attributes
    ----------
    lattice
        The :class:`~swarmshaper.formations.scalable.ScalableFormation`.
    tolerance
        The largest edge error (m) of a converged link (``[stop] tolerance``,
        which the ``lattice`` judge reads too), for the figure's defects.
    """

    kind: ClassVar[str] = "lattice"
    describe: ClassVar[str] = "a lattice"
    tables: ClassVar[tuple[str, ...]] = ("formation",)
    Table: ClassVar[type[StrictModel]] = LatticeTable
    measures: ClassVar[tuple[str, ...]] = ("lattice", "recovery")
    keys: ClassVar[tuple[str, ...]] = (
        "one_to_one",
        "formation_error",
        "shape_error",
        "t_s",
        "t_converged",
        "reference_path_length",
        "path_ratio",
        "final_connectivity",
        "final_mapping",
        "reference_method",
        "lattice_defects",
        "recoveries",
    )

    lattice: Any
    tolerance: float = 0.1

    @classmethod
    def resolve(cls, inp: ResolveInput) -> LatticeObjective:
        from swarmshaper.formations.scalable import ScalableFormation

        table = inp.tables.get("formation")
        if not isinstance(table, dict) or not any(
            k in table for k in ("lattice", "a", "b", "delta_upsilon")
        ):
            raise InputError(
                "formation",
                f"protocol '{inp.protocol}' needs a scalable formation: give lattice, a and b, "
                "or delta_upsilon",
            )
        foreign_keys(cls, table, inp.protocol)
        f = validate_table(LatticeTable, table, "formation")
        R = inp.sensing_range
        kinds = [
            k
            for k, given in (
                ("lattice", f.lattice is not None),
                ("a and b", f.a is not None or f.b is not None),
                ("delta_upsilon", f.delta_upsilon is not None),
            )
            if given
        ]
        if len(kinds) != 1:
            raise InputError("formation", "give exactly one of lattice, a and b, or delta_upsilon")
        # beyond the coordinate bound the lattice arithmetic overflows (a 1e308 generator
        # read as collinear): refuse it as every other coordinate is refused
        for key in ("a", "b", "delta_upsilon"):
            value = getattr(f, key)
            bad = None if value is None else first_bad_coordinate(value)
            if bad is not None:
                where = f"formation.{key}" + (f"[{bad[0]}]" if key == "delta_upsilon" else "")
                raise InputError(
                    where,
                    f"coordinate beyond the supported bound of {COORD_LIMIT:g} m "
                    "(distances would lose the precision the geometry needs; use a local frame)",
                )
        opts = {"compactness": f.compactness}
        try:
            if f.lattice == "thesis-3-26":
                lat = ScalableFormation.thesis_3_26(**opts)
            elif f.lattice == "triangular":
                lat = ScalableFormation.triangular(f.spacing, R, **opts)
            elif f.lattice == "square":
                lat = ScalableFormation.square(f.spacing, R, **opts)
            elif f.delta_upsilon is not None:
                lat = ScalableFormation.from_delta_upsilon(
                    f.delta_upsilon, R, field="formation.delta_upsilon", **opts
                )
            else:
                if f.a is None or f.b is None:
                    raise InputError(
                        "formation.b" if f.a is not None else "formation.a", "required"
                    )
                lat = ScalableFormation.from_generators(f.a, f.b, R, **opts)
        except InputError as e:
            field = e.field if e.field.startswith("formation") else f"formation.{e.field}"
            field = field.replace("formation.R", "sensing.range")
            raise InputError(field, e.problem) from None
        return cls(lattice=lat, tolerance=float(inp.model.stop.tolerance))

    @property
    def brain_facts(self) -> Any:
        return self.lattice

    def meta(self) -> dict[str, Any]:
        basis = np.asarray(self.lattice.generators, dtype=float)
        return {"objective": {"kind": self.kind, "basis": np.round(basis, 12).tolist()}}

    # -- the result ---------------------------------------------------------------------
    def metrics(self, scenario: Any, sim: Any, out: Any, summary: dict[str, Any]) -> dict[str, Any]:
        x = out.extra
        lattice = out.measures["lattice"]
        extra = lattice_metrics(
            start=x["start_positions"],
            final_positions=x["final_positions"],
            path_lengths=x["path_lengths"],
            lattice_measure=lattice,
            R=scenario.sensing.range,
            connected=bool(out.measures["connectivity"].connected),
        )
        m: dict[str, Any] = {
            "converged": bool(lattice.converged),
            "one_to_one": extra["one_to_one"],
            "formation_error": extra["formation_error"],
            "shape_error": extra["shape_error"],
            "t_s": round_time(summary.get("t_s_edges")),
            "t_converged": round_time(lattice.t_converged),
            "reference_path_length": extra["reference_path_length"],
            "path_ratio": extra["path_ratio"],
            "outcome": extra["outcome"],
            "final_connectivity": extra["final_connectivity"],
            "final_mapping": extra["final_mapping"],
            "reference_method": extra["reference_method"],
            "lattice_defects": extra["lattice_defects"],
        }
        if "recoveries" in summary:
            m["recoveries"] = summary["recoveries"]
        return m

    def summary_line(self, m: dict[str, Any]) -> str:
        return (
            verdict(m)
            + f"t_converged={m['t_converged']} t_s={m['t_s']} sim_time={m['sim_time']} s; "
            f"lattice defects {m['lattice_defects']}, "
            f"formation error {fmt(m['formation_error'], '.3g')} m, "
            f"shape error {fmt(m['shape_error'], '.3g')} m; "
            f"path ratio {fmt(m['path_ratio'], '.3f')}; "
            f"connected throughout {m['connected_throughout']}"
        )

    def figure(self, recording: Any, metrics: dict[str, Any], path: Any) -> None:
        from swarmshaper.analysis.ch3_plots import plot_lattice_run

        plot_lattice_run(recording, metrics, path, self.lattice, tolerance=self.tolerance)

    def reward(self, sim: Any) -> float:
        return judge_error(sim, "lattice")


# -- end-of-run metrics (an omniscient observer's) --------------------------------------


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
        ``one_to_one, formation_error, shape_error, total_path_length,
        reference_path_length, path_ratio, reference_method,
        final_connectivity, outcome, lattice_defects, final_mapping``.
    """
    from swarmshaper.protocols.reference import centralised_reference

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
