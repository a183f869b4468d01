"""``region-growth``: a square lattice grown from a seed robot inside a region (ours).

The region variant of ``ch3-scalable-seeded`` (:mod:`swarmshaper.protocols.ch3_seeded`,
docs/ch3.md): one robot is the seed, the lattice's sites are those of a square
lattice through it, and a site is taken only when it is adjacent to a settled
robot; here, in addition, only sites inside the shape are taken, so the
front grows from the seed inside the shape and stops at its boundary.

What a robot knows
------------------
* The shape as the ``region`` objective hands it to robots that do not know
  where they are (:mod:`swarmshaper.objectives.region_team`): the grey field,
  the cell size, the avoidance range and the shape's heading, i.e. the shape
  in the team's shared frame, as a Chapter 2 robot knows its map D.  It never
  reads the region's origin: where the shape lies is fixed by the seed, which
  stands on the lattice's site ``k = 0`` (the *seed site*: the shape's anchor
  cell, the inside cell nearest the inside cells' centroid, i.e. the first
  point of the region's farthest-point sampling,
  :meth:`~swarmshaper.formations.region.Region.sample`, moved by a fraction
  of the spacing chosen with it, below).
* Its own sensed displacements to the neighbours within R, its own last
  step (odometry) and its own memory.
* What its neighbours broadcast over the channel (range, loss and delay as
  configured; heard one step later): a settled robot its lattice
  coordinates ``k`` relative to the seed (two integers); every robot its
  estimate of the displacement from itself to the seed's site, after its own
  step of that control phase (NaN while it has none).

The lattice
-----------
Sites are ``p0 + s k``, ``k`` in Z^2, in the shape's frame (axes along its
heading), ``p0`` the seed site.  The spacing ``s`` (``spacing = "auto"``)
comes from the region's cell: ``n_s = round((4 / pi) N c^2 / r_avoid^2)`` is
the team the region is sized for (MSE's cell rule ``c = sqrt((pi/4) n / N)
r_avoid`` solved for n: the team size itself under ``cell = "auto"``), and the
spacing is sought around ``s0 = c sqrt(N / n_s)``, one site per ``N / n_s``
cells: from ``1.05 s0`` down to ``0.9 s0`` in steps of ``0.005 s0``, each with
the seed site at the anchor cell's centre plus ``s (a, b)``, ``a, b`` in {0,
1/4, 1/2, 3/4} (an inside point).  A site is *inside* when its cell (the
nearest cell centre) has grey 0 and it is joined to the seed site through
inside sites across sides or corners (so that the front reaches it).  Of the
lattices with at least ``n_s`` inside sites, the one with the fewest surplus
sites (which the front never fills) is taken, then the one whose sites cover
most of the shape (MSE's coverage M1 of robots on every site), then the seed
site nearest the anchor, then the largest spacing (:func:`growth_lattice`).
So under ``cell = "auto"`` every robot has a site and few, often no, sites
stay empty.  ``spacing = 1.2`` sets the spacing in metres, the seed site on
the anchor cell's centre.  Every robot computes the same lattice from what
it stores, before the run.

What a robot does
-----------------
* **Settled robots hold still** and broadcast ``k``.  The seed (``seed_robot``)
  is settled at ``k = 0`` from the start.
* **Where the seed's site is.**  From a settled neighbour ``j`` at
  displacement ``d_j`` with coordinates ``k_j``: ``d_j - s R(h) k_j`` (exact;
  the mean over those it hears).  Otherwise the mean of its own estimate
  and ``d_j + e_j`` over the neighbours ``j`` that broadcast an estimate
  ``e_j`` (a relayed beacon: one hop a step), else its own estimate, kept up
  by its own steps.
* A free robot that hears settled robots reads the lattice from them.  Its
  candidate sites are the eight lattice neighbours (sides and corners) of
  the settled robots it hears that none of them holds, that are *inside*
  (above) and within ``R - margin``.  It gives a site up to any neighbour
  not heard settled that is nearer to it (equal distances: a fixed order of
  the two displacements, which both robots compute alike), takes the
  nearest site left and moves to it at ``speed``; on arrival it settles
  with that site's ``k``.
* Every free robot records the sites it hears held (its memory: one bit an
  inside site; settled robots never leave).  One with no site to take that
  knows where the seed's site is heads for the nearest inside site it has
  not recorded held (of the 24 nearest, the nearest no rival is nearer to)
  and waits there until the front comes by: within its range such a site
  is free, beyond it its state is unknown until the robot comes near.  The
  record only grows, so the robot does not go back and forth between sites
  it cannot see, and the team spreads over the shape ahead of the front.
* When every such site is recorded held, a robot that hears settled robots
  walks inside the shape (it knows where it is in the shape from the seed's
  site): on a straight line (first away from the settled robots it hears,
  towards the front), turned by the golden angle whenever the line would
  leave the shape; outside the shape it heads for the settled robots it
  hears.  One that hears none heads for the seed's site.  A robot that
  knows nothing of the seed's site yet stands still.
* With bodies, a free robot gives way: the part of its command that
  approaches a neighbour nearer than ``2 radius + clearance_margin`` is
  turned to the left of that neighbour (so two robots that meet both turn
  left and pass), and a robot squeezed between two moves away from both; the
  last step onto a site is not deflected.

Assumptions beyond its source (``ch3-scalable-seeded``)
-------------------------------------------------------
1. Robots talk: settled robots broadcast their lattice coordinates relative
   to the seed, and every robot its estimate of the seed's displacement
   (four floats a robot); the source uses no communication, only stillness.
   Without it no robot beyond the seed's range could tell where the shape's
   boundary lies among the sites it sees (a lattice looks the same from
   every site), and a bounded front would never reach robots beyond it.
   This is the gradient-and-coordinates scheme of the Kilobot shape
   self-assembly (Rubenstein, Cornejo and Nagpal, Science 2014) with exact
   sensed displacements in place of trilateration.
2. Every robot stores the shape, its cell size and its heading in the shared
   frame; the seed stands on the seed site, so the region is built where
   the seed stands, not at the scenario's origin (``region_offset`` says how
   far from it).
3. Robots know their own last step (odometry) to keep their estimate of the
   seed's site while they move.
Stillness is no longer a signal, so free robots need not circle and no
motion sensor is read; settled robots still hold still.  With more robots
than inside sites the surplus walks on for ever (the run never comes to
rest); under ``cell = "auto"`` there are sites enough.

Everything is vectorised across robots in :meth:`RegionGrowthProtocol.control`;
each row uses its own links, its own memory and what it heard only.
"""

from __future__ import annotations

import math
from typing import Annotated, Any

import numpy as np
from pydantic import Field, PlainValidator
from scipy import ndimage

from swarmshaper.engine.brain import Brain, BrainContext, Workspace
from swarmshaper.engine.localview import LocalView, ViewBatch
from swarmshaper.errors import InputError
from swarmshaper.formations.region import Region
from swarmshaper.options import Positive, StrictModel
from swarmshaper.protocols.base import PROTOCOLS
from swarmshaper.protocols.ch3_seeded import _expand
from swarmshaper.protocols.controllers import sum_rows

__all__ = ["GrowthMemory", "RegionGrowthOptions", "RegionGrowthProtocol", "growth_lattice"]

_GOLDEN = 0.6180339887498949
#: (m) a site this near is reached: the robot settles
_ARRIVED = 1e-9
_KBITS = 21  # bits per lattice coordinate in the site keys
#: how many of the nearest inside sites a robot with no site to take looks at
_AIM_SITES = 24
#: the eight lattice neighbours of a site (the front grows across diagonals too, so
#: that a shape's narrow parts, joined to the rest only corner to corner, fill)
_UPSILON = np.array(
    [[1, 0], [1, 1], [0, 1], [-1, 1], [-1, 0], [-1, -1], [0, -1], [1, -1]], dtype=np.int64
)
#: memory layout (one float64 row a robot)
_SETTLED, _K, _STEP, _SEED, _WANDER, _WIDTH = 0, 1, 3, 5, 7, 9


def _key(g: np.ndarray, k: np.ndarray) -> np.ndarray:
    """``(m,)`` int64 keys of (group ``g``, lattice site ``k``) pairs."""
    half = 1 << (_KBITS - 1)
    return (g << (2 * _KBITS)) | ((k[:, 0] + half) << _KBITS) | (k[:, 1] + half)


def _nearest_per_row(dist: np.ndarray, row: np.ndarray) -> np.ndarray:
    """Indices of the nearest candidate of each row (ties: the first listed)."""
    order = np.lexsort((dist, row))
    return order[np.r_[True, row[order][1:] != row[order][:-1]]]


def _lost_to_rivals(
    batch: ViewBatch, rival: np.ndarray, site: np.ndarray, dist: np.ndarray, row: np.ndarray
) -> np.ndarray:
    """``(m,)`` which candidate sites (``site``: displacements from their ``row``'s
    robot, ``dist`` their lengths) a rival of that row, a link in ``rival``, is
    nearer to (equal distances: a fixed order of the two displacements, which both
    robots compute alike)."""
    lost = np.zeros(site.shape[0], dtype=bool)
    if not (site.size and rival.any()):
        return lost
    obs, d = batch.observer, batch.displacements
    rv_idx = np.flatnonzero(rival)
    rv_cnt = np.bincount(obs[rival], minlength=batch.n)
    rv_start = np.searchsorted(rv_idx, batch.offsets[:-1])
    q, li = _expand(rv_start[row], rv_cnt[row])
    dj = d[rv_idx[li]]
    gap = np.hypot(*(site[q] - dj).T)
    eps = 1e-9 * (1.0 + dist[q])
    nearer = gap < dist[q] - eps
    tie = np.abs(gap - dist[q]) <= eps
    lex = (dj[:, 0] < -1e-12) | ((np.abs(dj[:, 0]) <= 1e-12) & (dj[:, 1] < 0))
    return np.bincount(q[nearer | (tie & lex)], minlength=site.shape[0]) > 0


def _spacing(v: Any) -> str | float:
    """``"auto"`` or a positive, finite spacing in metres (never coerced)."""
    if v == "auto":
        return v
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ValueError(f'must be "auto" or a spacing in metres, got {v!r}')
    if not (math.isfinite(float(v)) and float(v) > 0):
        raise ValueError(f"must be positive and finite, got {v!r}")
    return float(v)


class RegionGrowthOptions(StrictModel):
    """``region-growth`` options (``[protocol_options]``).

    Attributes
    ----------
    seed_robot
        The uid of the robot that is told it is the seed.
    spacing
        ``"auto"`` (module docstring) or the lattice spacing in metres.
    speed
        Speed (m/s) of a free robot (to its site, walking, to the seed).
    margin
        Candidate sites lie within ``R - margin`` m, so that a robot on one
        would be sensed.
    clearance_margin
        With bodies (``robots.radius`` > 0) a free robot gives way to any
        neighbour nearer than ``2 radius + clearance_margin`` m (module
        docstring); settled robots never move.
    arrive_tol
        A robot settles when its site is this near (m); 0: on the site itself
        (it lands on it exactly, its last step being the rest of the way).
        With noisy sensing the site it reads moves from step to step, so it
        never lands on it: give a few ``noise_std`` (measured: with 0.01 m of
        noise, 0 never fills the example's star, 0.05 fills it).
    """

    seed_robot: Annotated[int, Field(ge=0)] = 0
    spacing: Annotated[Any, PlainValidator(_spacing)] = "auto"
    speed: Positive = 4.0
    margin: Annotated[float, Field(ge=0.0)] = 0.5
    clearance_margin: Annotated[float, Field(ge=0.0, le=1e3)] = 0.1
    arrive_tol: Annotated[float, Field(ge=0.0, le=1e3)] = 0.0


def _inside_sites(shape: Region, anchor: np.ndarray, s: float) -> tuple[np.ndarray, np.ndarray]:
    """The lattice ``anchor + s k`` in the shape's own frame (``shape`` at pose 0):
    ``(table, low)``, ``table[k - low]`` True where site ``k`` is inside the shape
    and joined to the anchor's site through inside sites (8-neighbours)."""
    rows, cols = shape.shape
    i0, j0 = shape.centre
    c = shape.cell
    lo = np.array([(-0.5 - j0) * c, (i0 - rows + 0.5) * c]) - anchor
    hi = np.array([(cols - 0.5 - j0) * c, (i0 + 0.5) * c]) - anchor
    klo = np.floor(lo / s).astype(np.int64) - 1
    khi = np.ceil(hi / s).astype(np.int64) + 1
    kx, ky = np.meshgrid(
        np.arange(klo[0], khi[0] + 1), np.arange(klo[1], khi[1] + 1), indexing="ij"
    )
    pts = anchor + s * np.column_stack([kx.ravel(), ky.ravel()])
    inside = shape.inside_at(pts).reshape(kx.shape)
    # only the sites the front can reach: those joined to the anchor's (k = 0) through
    # inside sites, across sides and corners
    labels, _ = ndimage.label(inside, structure=np.ones((3, 3), dtype=bool))
    return labels == labels[-klo[0], -klo[1]], klo


def _covered(shape: Region, points: np.ndarray, avoid_range: float) -> float:
    """The fraction of the inside cells within ``floor(avoid_range / c)`` cells
    (Chebyshev) of a point's cell: MSE's coverage rate M1 of robots at ``points``
    (shape frame), which the sites aim at."""
    row, col, ok = shape.cells(points)
    k = math.floor(avoid_range / shape.cell)
    rows, cols = shape.shape
    marked = np.zeros((rows + 2 * k + 1, cols + 2 * k + 1), dtype=np.int64)
    np.add.at(marked, (row[ok], col[ok]), 1)
    # a window sum per cell by a summed-area table of the points' cells
    sat = np.pad(marked.cumsum(0).cumsum(1), ((1, 0), (1, 0)))
    i = np.arange(rows)[:, None]
    j = np.arange(cols)[None, :]
    lo_i, hi_i = np.clip(i - k, 0, None), np.clip(i + k + 1, None, rows)
    lo_j, hi_j = np.clip(j - k, 0, None), np.clip(j + k + 1, None, cols)
    window = sat[hi_i, hi_j] - sat[lo_i, hi_j] - sat[hi_i, lo_j] + sat[lo_i, lo_j]
    return float(np.count_nonzero((window > 0) & shape.inside)) / shape.n_inside


#: the seed's place in the anchor cell's neighbourhood, in fractions of the spacing
_PHASES = (0.0, 0.25, 0.5, 0.75)


def growth_lattice(
    shape: Region, anchor: np.ndarray, avoid_range: float
) -> tuple[float, np.ndarray]:
    """The ``"auto"`` lattice (module docstring) of a shape at pose 0 whose anchor
    cell centre is ``anchor``: ``(spacing, seed_site)``, the seed's site in the
    shape's frame.

    Of the spacings ``s0 (1.05 - 0.005 j)``, ``j = 0 .. 30``, ``s0 = c sqrt(N /
    n_s)``, and the seed's sites ``anchor + s (a, b)``, ``a, b`` in
    :data:`_PHASES`, inside the shape, those whose lattice has at least ``n_s``
    sites the front can reach; of those, the fewest sites beyond ``n_s``
    (sites the front never fills), then the best coverage of the shape by the
    sites (MSE's M1), then the seed nearest the anchor, then the largest
    spacing.  When none has ``n_s`` sites: the largest spacing below them, in
    steps of 1 %, that has, with the seed on the anchor.
    """
    N, c = shape.n_inside, shape.cell
    n_s = max(1, round((4.0 / math.pi) * N * c * c / (avoid_range * avoid_range)))
    s0 = c * math.sqrt(N / n_s)
    best: tuple | None = None
    for j in range(31):
        s = s0 * (1.05 - 0.005 * j)
        for fx in _PHASES:
            for fy in _PHASES:
                seed = anchor + s * np.array([fx, fy])
                if not shape.inside_at(seed[None])[0]:
                    continue
                table, klo = _inside_sites(shape, seed, s)
                count = int(table.sum())
                if count < n_s:
                    continue
                sites = seed + s * (np.argwhere(table) + klo)
                cover = _covered(shape, sites, avoid_range)
                key = (-(count - n_s), cover, -(fx * fx + fy * fy), s)
                if best is None or key > best[0]:
                    best = (key, s, seed)
    if best is not None:
        return best[1], best[2]
    s = s0 * 0.9
    for _ in range(1000):
        s *= 0.99
        if int(_inside_sites(shape, anchor, s)[0].sum()) >= n_s:
            return s, anchor
    return s, anchor  # not reached: below half a cell every inside cell has a site


class GrowthMemory:
    """One robot's memory: a ``(9,)`` float row.

    ``[0]`` settled (0/1); ``[1:3]`` its site's lattice coordinates (NaN while
    free); ``[3:5]`` its own last step (m); ``[5:7]`` its estimate of the
    displacement to the seed's site after its last step (NaN: none yet);
    ``[7:9]`` the direction it walks in while it has no site (NaN: none).
    ``[1:3]`` and ``[5:7]`` are what it broadcasts.  Besides the row, the
    sites it has heard held (:meth:`seen_held`).
    """

    __slots__ = ("row", "_seen")

    def __init__(self, settled: bool) -> None:
        self._seen: np.ndarray | None = None
        self.row = np.full(_WIDTH, np.nan)
        self.row[_SETTLED] = 1.0 if settled else 0.0
        self.row[_STEP : _STEP + 2] = 0.0
        if settled:
            self.row[_K : _K + 2] = 0.0
            self.row[_SEED : _SEED + 2] = 0.0

    @property
    def settled(self) -> bool:
        return bool(self.row[_SETTLED] > 0.5)

    @property
    def site(self) -> tuple[float, float]:
        """Its lattice coordinates (NaN while free)."""
        return float(self.row[_K]), float(self.row[_K + 1])

    def seen_held(self, m: int) -> np.ndarray:
        """``(m,)`` bool, its own record of the inside sites (in the brain's order) it
        has heard a settled robot hold (settled robots never leave them)."""
        if self._seen is None:
            self._seen = np.zeros(m, dtype=bool)
        return self._seen


@PROTOCOLS.register("region-growth")
class RegionGrowthProtocol(Brain):
    """A lattice grown from a seed robot inside a region (module docstring)."""

    name = "region-growth"
    Options = RegionGrowthOptions
    command = "velocity"
    objective = "region"
    payload = "none (lattice coordinates travel as values)"
    broadcast_values = 4
    claims = None

    def __init__(self, context: BrainContext, options: StrictModel | None = None) -> None:
        super().__init__(context, options)
        facts = context.objective
        if facts is None or not hasattr(facts, "grey"):
            raise InputError(
                "protocol", "region-growth fills a region: it needs a region objective"
            )
        if facts.pose is None:
            raise InputError(
                "formation.negotiate",
                "region-growth needs the shape's heading in the shared frame: "
                "set negotiate = false",
            )
        o = self.options
        self.tau = float(context.dt)
        self.R = float(context.sensing_range)
        heading = float(facts.pose[2])  # the heading only: never the origin
        shape = facts.region((0.0, 0.0, 0.0))
        self.shape = shape
        self.anchor = shape.sample(1)[0]
        if o.spacing == "auto":
            self.s, self.seed_site = growth_lattice(shape, self.anchor, float(facts.avoid_range))
        else:
            self.s, self.seed_site = float(o.spacing), self.anchor
        self.clearance = 2.0 * float(context.radius) + float(o.clearance_margin)
        if context.radius <= 0.0:
            self.clearance = 0.0  # points: nothing to keep apart
        self.cos_h, self.sin_h = math.cos(heading), math.sin(heading)
        rot = np.array([[self.cos_h, -self.sin_h], [self.sin_h, self.cos_h]])
        self.G = self.s * rot  # site vector (shared frame) = G @ k
        self.table, self.klo = _inside_sites(shape, self.seed_site, self.s)
        self.site_k = np.argwhere(self.table) + self.klo  # the inside sites, row-major
        self.site_index = np.full(self.table.shape, -1, dtype=np.int64)
        self.site_index[self.table] = np.arange(self.site_k.shape[0])
        if self.R - float(o.margin) <= self.s:
            raise InputError(
                "protocol_options.margin",
                f"leaves no lattice neighbour in range: R - margin = {self.R - o.margin:g} m, "
                f"spacing {self.s:.3g} m",
            )

    @classmethod
    def check_team(cls, options: RegionGrowthOptions, n_uids: int) -> None:
        """``seed_robot`` must be a robot of the run."""
        if options.seed_robot >= n_uids:
            raise InputError(
                "protocol_options.seed_robot",
                f"robot {options.seed_robot} is not in the team (its uids are 0..{n_uids - 1}, "
                "joiners included)",
            )

    # -- memory ---------------------------------------------------------------------
    def init_memory(self, view: LocalView) -> GrowthMemory:
        return GrowthMemory(settled=view.own_id == self.options.seed_robot)

    def values(self, memories: list[Any]) -> np.ndarray:
        """Row i: ``memories[i]``'s site coordinates and its estimate of the
        displacement to the seed's site, NaN where it has none."""
        out = np.full((len(memories), 4), np.nan)
        for i, m in enumerate(memories):
            if m is not None:
                out[i, 0:2] = m.row[_K : _K + 2]
                out[i, 2:4] = m.row[_SEED : _SEED + 2]
        return out

    # -- geometry -------------------------------------------------------------------
    def _inside_k(self, k: np.ndarray) -> np.ndarray:
        """``(m,)`` whether lattice sites ``k`` (``(m, 2)`` int) are inside the shape."""
        j = k - self.klo
        nx, ny = self.table.shape
        ok = (j[:, 0] >= 0) & (j[:, 0] < nx) & (j[:, 1] >= 0) & (j[:, 1] < ny)
        out = np.zeros(k.shape[0], dtype=bool)
        out[ok] = self.table[j[ok, 0], j[ok, 1]]
        return out

    def _to_shape(self, v: np.ndarray) -> np.ndarray:
        """Vectors ``v`` (``(m, 2)``) of the shared frame in the shape's axes."""
        return np.column_stack(
            [
                self.cos_h * v[:, 0] + self.sin_h * v[:, 1],
                -self.sin_h * v[:, 0] + self.cos_h * v[:, 1],
            ]
        )

    def _in_shape(self, local: np.ndarray) -> np.ndarray:
        """``(m,)`` whether shape-frame points lie on inside cells."""
        return self.shape.inside_at(local)

    # -- the vectorised rule --------------------------------------------------------
    def control(self, batch: ViewBatch, memories: list[Any], workspace: Workspace) -> np.ndarray:
        """``(n, 2)`` velocities; row i reads its own links, what it heard on them and
        ``memories[i]`` only, and updates ``memories[i]``."""
        n = batch.n
        if n == 0:
            return np.zeros((0, 2))
        o = self.options
        tau, v = self.tau, float(o.speed)
        heard = batch.extra.get("heard")
        if heard is None:
            raise ValueError("region-growth reads its neighbours' values")
        # a robot that joined this step gets its memory at the next one: a fresh free robot
        mems = [GrowthMemory(False) if m is None else m for m in memories]
        state = np.concatenate([m.row for m in mems]).reshape(n, _WIDTH)
        settled = state[:, _SETTLED] > 0.5
        own_e = state[:, _SEED : _SEED + 2]
        wander = state[:, _WANDER : _WANDER + 2].copy()
        obs, d = batch.observer, batch.displacements
        free = ~settled
        known = np.isfinite(heard[:, 0])  # a neighbour heard settled, with its k
        cmd = np.zeros((n, 2))
        seeking = np.zeros(n, dtype=bool)
        target = np.full((n, 2), np.nan)
        target_k = np.zeros((n, 2), dtype=np.int64)
        toward = np.zeros((n, 2))  # mean displacement to the settled robots heard
        aim = np.full((n, 2), np.nan)  # where a robot with no site to take heads

        # -- where the seed's site is: from settled robots heard, else relayed --------
        seed_at = own_e.copy()
        seed_at[settled] = -(state[settled, _K : _K + 2] @ self.G.T)
        relay = ~known & np.isfinite(heard[:, 2]) & free[obs]
        if relay.any():
            ro = obs[relay]
            via = d[relay] + heard[relay, 2:4]
            mine = free & np.isfinite(own_e[:, 0])
            total = sum_rows(ro, via, n) + np.where(mine[:, None], own_e, 0.0)
            count = np.bincount(ro, minlength=n) + mine
            got = free & (count > 0)
            seed_at[got] = total[got] / count[got, None]

        # -- free rows that hear settled robots: read the lattice -----------------
        se = np.flatnonzero(known & free[obs])
        if se.size:
            so, sd = obs[se], d[se]
            sk = np.rint(heard[se, 0:2]).astype(np.int64)
            first = np.r_[True, so[1:] != so[:-1]]
            starts = np.flatnonzero(first)
            grp = np.cumsum(first) - 1
            rows = so[first]
            seeking[rows] = True
            cnt = np.bincount(grp)[:, None]
            origin = np.add.reduceat(sd - sk @ self.G.T, starts, axis=0) / cnt
            seed_at[rows] = origin
            toward[rows] = np.add.reduceat(sd, starts, axis=0) / cnt
            held = _key(grp, sk)
            cand_k = (sk[:, None, :] + _UPSILON[None, :, :]).reshape(-1, 2)
            cand_g = np.repeat(grp, _UPSILON.shape[0])
            ck, first_k = np.unique(_key(cand_g, cand_k), return_index=True)
            keep = ~np.isin(ck, held)
            cand_k, cand_g = cand_k[first_k[keep]], cand_g[first_k[keep]]
            inside = self._inside_k(cand_k)
            cand_k, cand_g = cand_k[inside], cand_g[inside]
            site = origin[cand_g] + cand_k @ self.G.T
            dist = np.hypot(site[:, 0], site[:, 1])
            ok = dist <= self.R - o.margin
            site, dist, cand_g, cand_k = site[ok], dist[ok], cand_g[ok], cand_k[ok]
            cand_row = rows[cand_g]
            # give a site up to a neighbour not heard settled that is nearer to it
            lost = _lost_to_rivals(batch, ~known, site, dist, cand_row)
            site, dist, cand_row, cand_k = site[~lost], dist[~lost], cand_row[~lost], cand_k[~lost]
            if site.size:
                best = _nearest_per_row(dist, cand_row)
                target[cand_row[best]] = site[best]
                target_k[cand_row[best]] = cand_k[best]
            # every free robot records the sites it hears held (its own memory) ...
            site_of = self.site_index[sk[:, 0] - self.klo[0], sk[:, 1] - self.klo[1]]
            for q, r in enumerate(rows.tolist()):
                rec = mems[r].seen_held(self.site_k.shape[0])
                rec[site_of[starts[q] : starts[q] + cnt[q, 0]]] = True

        # -- a free robot with no site to take heads for the nearest inside site it
        # has not seen held (beyond its range its state is unknown until it comes
        # near), wherever it is, once it knows where the seed's site is ----------
        lacking = np.flatnonzero(free & ~np.isfinite(target[:, 0]) & np.isfinite(seed_at[:, 0]))
        if lacking.size:
            m_sites = self.site_k.shape[0]
            seen = [mems[r].seen_held(m_sites) for r in lacking.tolist()]
            self._aim(batch, known, lacking, seed_at, seen, aim)

        has_target = np.isfinite(target[:, 0])
        tdist = np.hypot(target[:, 0], target[:, 1])
        arrive = has_target & (tdist <= max(_ARRIVED, float(o.arrive_tol)))
        jump = has_target & ~arrive & (tdist <= v * tau)
        far = has_target & (tdist > v * tau)
        cmd[jump] = target[jump] / tau  # lands on the site this step
        cmd[far] = v * target[far] / tdist[far, None]

        # -- to the site aimed at (it waits there until the front comes by); with
        # every site in reach seen held: walk inside the shape, or to the seed ---
        aiming = free & ~has_target & np.isfinite(aim[:, 0])
        an = np.hypot(aim[aiming, 0], aim[aiming, 1])
        cmd[aiming] = v * aim[aiming] / np.maximum(an, v * tau)[:, None]
        walk = free & seeking & ~has_target & ~aiming
        if walk.any():
            self._walk(np.flatnonzero(walk), seed_at, toward, wander, cmd, batch.uid)
        wander[~walk] = np.nan
        head = free & ~seeking & ~has_target & ~aiming & np.isfinite(seed_at[:, 0])
        hn = np.hypot(seed_at[head, 0], seed_at[head, 1])
        cmd[head] = v * seed_at[head] / np.maximum(hn, 1e-12)[:, None]

        # -- free robots give way: no approach closer than the clearance ----------
        if self.clearance > 0.0:
            self._give_way(batch, free & ~(jump | arrive), cmd)

        # -- memory ---------------------------------------------------------------
        new = state.copy()
        new[arrive, _SETTLED] = 1.0
        new[arrive, _K : _K + 2] = target_k[arrive]
        new[:, _STEP : _STEP + 2] = tau * cmd
        new[:, _SEED : _SEED + 2] = seed_at - tau * cmd  # kept after this step's move
        new[:, _WANDER : _WANDER + 2] = wander
        for m, r in zip(memories, new, strict=True):
            if m is not None:
                m.row = r
        return cmd

    def _aim(
        self,
        batch: ViewBatch,
        known: np.ndarray,
        aim_rows: np.ndarray,
        seed_at: np.ndarray,
        seen: list[np.ndarray],
        aim: np.ndarray,
    ) -> None:
        """Into ``aim``: for each of ``aim_rows`` (free, hearing settled robots, no site
        to take) the displacement to the nearest inside site it has not seen held
        (``seen[j]``, its own record, for the j-th of ``aim_rows``) among its
        :data:`_AIM_SITES` nearest such that no robot not heard settled is nearer
        to; NaN when there is none."""
        m = self.site_k.shape[0]
        kq = min(_AIM_SITES, m)
        rel = self.site_k @ self.G.T  # each site from the seed's, in the shared frame
        cand_row, cand_site = [], []
        for j, r in enumerate(aim_rows.tolist()):
            open_ = np.flatnonzero(~seen[j])
            if open_.size == 0:
                continue
            dd = np.hypot(*(seed_at[r] + rel[open_]).T)
            pick = open_[np.argpartition(dd, kq - 1)[:kq]] if open_.size > kq else open_
            cand_row.append(np.full(pick.size, r))
            cand_site.append(pick)
        if not cand_row:
            return
        row = np.concatenate(cand_row)
        idx = np.concatenate(cand_site)
        site = seed_at[row] + rel[idx]
        dist = np.hypot(site[:, 0], site[:, 1])
        lost = _lost_to_rivals(batch, ~known, site, dist, row)
        site, dist, row = site[~lost], dist[~lost], row[~lost]
        if site.size:
            best = _nearest_per_row(dist, row)
            aim[row[best]] = site[best]

    def _give_way(self, batch: ViewBatch, rows: np.ndarray, cmd: np.ndarray) -> None:
        """Remove from the commands of ``rows`` (a mask) the part that approaches a
        neighbour nearer than the clearance, and turn it to the left of that
        neighbour instead (the same side for both of two robots that meet, so they
        pass); a robot whose command still approaches one of them (squeezed
        between two) moves away from all of them instead, each weighted by its
        overlap.  Settled robots never move for it."""
        obs, d = batch.observer, batch.displacements
        r = np.hypot(d[:, 0], d[:, 1])
        close = np.flatnonzero(rows[obs] & (r < self.clearance) & (r > 0.0))
        for e in close.tolist():  # few links, in order: each sees the last change
            i = obs[e]
            u = d[e] / r[e]
            a = float(cmd[i] @ u)
            if a > 0.0:
                cmd[i] += a * (np.array([-u[1], u[0]]) - u)
        if close.size == 0:
            return
        # turning from one neighbour towards another (a robot squeezed between two):
        # away from all of the close ones instead, each by its overlap
        u = d[close] / r[close, None]
        ahead = np.einsum("ij,ij->i", cmd[obs[close]], u) > 1e-12
        pinched = np.unique(obs[close[ahead]])
        if pinched.size:
            push = sum_rows(
                obs[close], -u * (1.0 - r[close] / self.clearance)[:, None], cmd.shape[0]
            )
            pn = np.hypot(push[pinched, 0], push[pinched, 1])
            v = float(self.options.speed)
            cmd[pinched] = v * push[pinched] / np.maximum(pn, 1e-12)[:, None]

    def _walk(
        self,
        rows: np.ndarray,
        seed_at: np.ndarray,
        toward: np.ndarray,
        wander: np.ndarray,
        cmd: np.ndarray,
        uid: np.ndarray,
    ) -> None:
        """Commands (into ``cmd``) and walking directions (into ``wander``) of the
        free ``rows`` that hear settled robots but have no site (module docstring)."""
        v = float(self.options.speed)
        here = self.seed_site - self._to_shape(seed_at[rows])  # own place in the shape
        in_shape = self._in_shape(here)
        # outside the shape: towards the settled robots heard
        out_rows = rows[~in_shape]
        tn = np.hypot(toward[out_rows, 0], toward[out_rows, 1])
        cmd[out_rows] = v * toward[out_rows] / np.maximum(tn, 1e-12)[:, None]
        wander[out_rows] = np.nan
        in_rows = rows[in_shape]
        w = wander[in_rows]
        fresh = ~np.isfinite(w[:, 0])
        if fresh.any():
            # first away from the settled robots heard (towards the front), else a
            # direction of its own
            out = -toward[in_rows[fresh]]
            on = np.hypot(out[:, 0], out[:, 1])
            a = 2.0 * math.pi * ((uid[in_rows[fresh]] * _GOLDEN) % 1.0)
            own = np.column_stack([np.cos(a), np.sin(a)])
            w[fresh] = np.where(
                on[:, None] > 1e-9 * self.s, out / np.maximum(on, 1e-300)[:, None], own
            )
        ahead = here[in_shape] + self._to_shape(w * max(v * self.tau, 0.5 * self.shape.cell))
        go = self._in_shape(ahead)
        # the line would leave the shape: turn by the golden angle, stay this step
        ct, st = math.cos(2.0 * math.pi * _GOLDEN), math.sin(2.0 * math.pi * _GOLDEN)
        w[~go] = np.column_stack([ct * w[~go, 0] - st * w[~go, 1], st * w[~go, 0] + ct * w[~go, 1]])
        cmd[in_rows[go]] = v * w[go]
        wander[in_rows] = w
