"""A region for robots that do not know where they are: the thesis's protocols on a shape.

The ``region`` objective (:mod:`swarmshaper.objectives.region`) places its
shape at a pose of the arena, which only robots with the ``localisation``
sensor can use (``mse``).  Every thesis robot knows displacements to its
neighbours and nothing of where it stands, so what it can know of a region
is what a Chapter 2 robot knows of its map D: the shape in the team's shared
frame (its cells, its cell size and its orientation), not where the team
will build it.  :class:`TeamRegionObjective` is the region as such robots
get it; the region objective resolves to it for every protocol that does not
declare ``localisation``:

* **What the robots store.**  A protocol that needs a map (``Brain.objective
  = "map"``: Chapters 2 and 4, ``centralised``; the scenario says
  ``objective = "region"``) stores the ``n`` points the region is sampled
  into (:meth:`~swarmshaper.formations.region.Region.sample`: deterministic
  farthest-point sampling over the inside cell centres, the sampling of the
  region's centralised reference), at the given pose, exactly as it stores
  a map D; Chapter 4 protocols get them moved by at most ``1e-6`` of their
  spacing (:func:`~swarmshaper.protocols.ch4_groups.perturb_formation`,
  drawn from the formation's generator) since a sample of a square grid
  never satisfies Assumption 4.3.1.  A protocol that serves a region itself
  (``region-growth``) stores the :class:`~swarmshaper.objectives.region.RegionFacts`.
* **The pose.**  ``negotiate = true`` is refused (``formation.negotiate``):
  only ``mse`` negotiates a pose, and its negotiation needs localisation.
  With ``negotiate = false`` the heading is the shared frame's (known, as
  the orientation of D is) and the position is the team's.
* **The judge.**  The ``region-team`` measure
  (:mod:`swarmshaper.measures.region_team`): MSE's metrics, unchanged, with
  the region translated every step onto the team: its samples' centroid on
  the team's (the least-squares placement for any one-to-one assignment to
  the samples), refined by closest-point rounds onto the inside cells and a
  last offset within a cell that enters the most robots.  ``region_offset``
  is that translation at the end, from the given origin: where the team
  built the shape.
* **The reference.**  Least total straight-line travel to the samples with
  a free translation (``centralised_reference``, as for a map), since the
  robots may build the shape anywhere.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from swarmshaper.errors import InputError
from swarmshaper.formations.region import Region
from swarmshaper.measures.assignment import formation_error
from swarmshaper.measures.region_team import team_frame
from swarmshaper.objectives.base import ResolveInput
from swarmshaper.objectives.region import RegionFacts, RegionObjective

__all__ = ["TeamRegionObjective"]


@dataclass(frozen=True, eq=False)
class TeamRegionObjective(RegionObjective):
    """A region built where the team stands (module docstring).

    Attributes
    ----------
    samples
        ``(n, 2)`` the points the region is sampled into, at its given pose
        (perturbed for Chapter 4).
    serves
        ``"map"``: the robots store ``samples`` as their map and claim its
        points; ``"region"``: they store the :class:`RegionFacts`.
    """

    measures: ClassVar[tuple[str, ...]] = ("region-team",)

    samples: np.ndarray = dataclasses.field(default_factory=lambda: np.empty((0, 2)))
    serves: str = "region"

    @classmethod
    def of(cls, placed: RegionObjective, inp: ResolveInput) -> TeamRegionObjective:
        """The region ``placed`` (resolved from ``[formation]``) for the robots of
        ``inp.protocol``, which do not know where they are."""
        if placed.negotiate:
            raise InputError(
                "formation.negotiate",
                f"protocol '{inp.protocol}' cannot negotiate the region's pose (only mse "
                "does, with localisation): set negotiate = false; its robots know the shape "
                "in their shared frame and build it where they stand (docs/regions.md)",
            )
        p = inp.protocol_cls
        n = int(inp.n_robots)  # required by the region objective
        samples = placed.region.sample(n)
        if p.objective == "map" and p.fixed_team and p.claims == "map point" and not p.omniscient:
            from swarmshaper.protocols.ch4_groups import perturb_formation

            samples = perturb_formation(samples, inp.rng)
        samples.setflags(write=False)
        return cls(
            region=placed.region,
            avoid_range=placed.avoid_range,
            negotiate=False,
            image=placed.image,
            samples=samples,
            serves="map" if p.objective == "map" else "region",
        )

    # -- what the robots store ----------------------------------------------------------
    @property
    def points(self) -> np.ndarray:
        return self.samples if self.serves == "map" else np.empty((0, 2))

    @property
    def size(self) -> int | None:
        return int(self.samples.shape[0])

    @property
    def brain_facts(self) -> np.ndarray | RegionFacts:
        return self.samples if self.serves == "map" else super().brain_facts

    def initial_claims(self, points: list[int] | None, n: int) -> np.ndarray | None:
        """``robots.points``: each robot's first sampled point (a known deployment)."""
        if points is None or self.serves != "map":
            return super().initial_claims(points, n)
        out = np.asarray(points, dtype=np.int64)
        if out.shape[0] != n:
            raise InputError("robots.points", f"has {out.shape[0]} entries for {n} robots")
        if out.size and (out.max() >= self.samples.shape[0] or out.min() < 0):
            k = int(np.argmax((out >= self.samples.shape[0]) | (out < 0)))
            raise InputError(f"robots.points[{k}]", f"no sampled point {int(out[k])}")
        return out

    def meta(self) -> dict[str, Any]:
        m = super().meta()
        m["objective"]["frame"] = "team"
        return m

    # -- the result ---------------------------------------------------------------------
    def judged_at(self, positions: np.ndarray) -> Region:
        """The region translated onto the team (:func:`team_frame`)."""
        return team_frame(self.region, self.samples, positions)

    def reference(self, start: np.ndarray) -> Any:
        """Least travel to the samples with a free translation, or None when the team
        outnumbers them (robots joined)."""
        from swarmshaper.protocols.reference import centralised_reference

        if start.shape[0] > self.samples.shape[0]:
            return None
        return centralised_reference(start, self.samples)

    def metrics(self, scenario: Any, sim: Any, out: Any, summary: dict[str, Any]) -> dict[str, Any]:
        m = super().metrics(scenario, sim, out, summary)
        final = out.extra["final_positions"]
        placed = self.judged_at(final)
        m["region_frame"] = "team"
        m["region_offset"] = [
            placed.origin[0] - self.region.origin[0],
            placed.origin[1] - self.region.origin[1],
        ]
        if self.serves == "map":
            claims = np.asarray(out.extra["final_points"], dtype=np.int64)
            n = final.shape[0]
            m["one_to_one"] = bool(n and np.unique(claims).size == n and (claims >= 0).all())
            ferr = formation_error(final, claims, self.samples) if n else float("nan")
            m["formation_error"] = ferr if np.isfinite(ferr) else None
            m["remaps"] = out.remaps
        return m

    def figure(self, recording: Any, metrics: dict[str, Any], path: Any) -> None:
        from swarmshaper.analysis.region_plots import plot_region_run

        dx, dy = metrics.get("region_offset") or (0.0, 0.0)
        r = self.region
        plot_region_run(
            recording, metrics, path, r.placed((r.origin[0] + dx, r.origin[1] + dy), r.heading)
        )
