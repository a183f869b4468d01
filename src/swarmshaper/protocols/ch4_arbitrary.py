"""Protocols 4.3.1 and 4.4.1: arbitrary formations with no communication (Chapter 4).

A robot senses displacements to its neighbours (with track labels, no IDs,
no messages), forms its exclusive mutual neighbour groups (4.2), maps each
group onto a compact group of the formation (4.6), takes its own point by the
vote (4.15), and steers by (4.8) along the control edges of the minimal local
topology (Definition 4.3.1).

Registered protocols
--------------------
``ch4-arbitrary``
    Protocol 4.3.1, active at every step.
``ch4-probabilistic``
    Protocol 4.4.1: each robot runs Protocol 4.3.1 at a step with probability
    ``activation_probability`` (the thesis's p is read as the probability of
    *not* running, so ``activation_probability = 1 - p``; docs/ch4.md).
``ch4-arbitrary-plus``
    Our improvement (see :class:`ArbitraryPlusProtocol`).

Reading of (4.13)-(4.15) (the faithful search)
----------------------------------------------
Groups are processed largest first.  For a group of size s the candidates are
every compact group P of U^s D with every assignment of the members to P
(all permutations for s <= ``EXACT_GROUP_SIZE``; beyond, the assignment that
minimises the centred residual, improved by pairwise swaps on J).  A
candidate is scored first by its agreement with the groups already decided
(the number of shared robots it maps to the same points: V of (4.11) in its
M-form), then by J (4.12); candidates that keep the decision compact
(Definition 4.3.2) are preferred.  The own point is the point most groups
give the robot (4.15), ties to the largest group.  Per activation the cost is
bounded by the neighbourhood: ``sum over groups of |U^s D| * min(s!, s^3)``
with s at most the neighbourhood size.
"""

from __future__ import annotations

import itertools
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from pydantic import Field
from scipy.optimize import linear_sum_assignment

from swarmshaper.engine.brain import Workspace
from swarmshaper.engine.localview import LocalView, ViewBatch
from swarmshaper.options import StrictModel
from swarmshaper.protocols.base import PROTOCOLS, Decision, MapPointBrain
from swarmshaper.protocols.ch2_initialisation import MapIndex, initial_mapping
from swarmshaper.protocols.ch4_groups import (
    formation_division,
    local_points,
    mutual_neighbour_groups,
    own_control_partners,
)
from swarmshaper.protocols.ch4_mapping import is_compact_decision
from swarmshaper.protocols.controllers import sum_rows, unit_edge_control
from swarmshaper.protocols.edges import EdgeStack

__all__ = [
    "ArbitraryProtocol",
    "ProbabilisticProtocol",
    "ArbitraryPlusProtocol",
    "Ch4Memory",
    "EXACT_GROUP_SIZE",
    "unit_edge_control",
]

#: groups up to this size are searched over every assignment
EXACT_GROUP_SIZE = 6
_EPS = 1e-9


@dataclass
class Ch4Memory:
    """What a Chapter 4 robot remembers between activations.

    Attributes
    ----------
    own
        Its own point (4.15).
    labels
        ``(q,)`` track labels of the neighbours at the ends of its control edges.
    desired
        ``(q, 2)`` desired displacement ``d(x_j) - d(x_i)`` of each edge.
    activations, valid
        Protocol runs, and runs that changed the decision.
    points, locked
        ``ch4-arbitrary-plus`` only: the points of the tracked neighbours
        (aligned with ``labels``), and whether the robot has fitted the team.
    """

    own: int = -1
    labels: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.int64))
    desired: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    activations: int = 0
    valid: int = 0
    points: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.int64))
    locked: bool = False
    lock_age: int = 0


def _perms(s: int) -> np.ndarray:
    return np.array(list(itertools.permutations(range(s))), dtype=np.intp).reshape(-1, s)


def _units(d: np.ndarray) -> np.ndarray:
    """Unit vectors ``u[..., a, b]`` along ``d[..., a, :] - d[..., b, :]`` (0 if they meet)."""
    dd = d[..., :, None, :] - d[..., None, :, :]
    nd = np.linalg.norm(dd, axis=-1)
    return np.where(nd[..., None] > 0, dd / np.maximum(nd, 1e-300)[..., None], 0.0)


def _j_scores(x: np.ndarray, dsets: np.ndarray) -> np.ndarray:
    """(4.12) J for many candidate point arrays ``dsets`` ``(c, s, 2)`` against ``x`` ``(s, 2)``."""
    return np.einsum("abk,cabk->c", _units(x), _units(dsets))


#: formations up to this size keep their pairwise unit vectors and distances
#: (at most 16 MB) so that (4.12) and Definition 4.3.2 become table look-ups
_TABLE_POINTS = 1024
#: at most this much per group size of pre-gathered candidate unit vectors
_CACHE_BYTES = 32 * 2**20


class Ch4Options(StrictModel):
    """``ch4-arbitrary`` has no options."""


class ProbabilisticOptions(StrictModel):
    """``ch4-probabilistic``: the activation probability (= 1 - the thesis's p)."""

    activation_probability: float = Field(gt=0, le=1)


class PlusOptions(StrictModel):
    """``ch4-arbitrary-plus`` options; see :class:`ArbitraryPlusProtocol`."""

    activation_probability: float = Field(1.0, gt=0, le=1)
    gather: bool = True
    hysteresis: float = Field(1.0, ge=0, le=1)
    lock_radius: float = Field(0.5, gt=0, le=1)
    dwell_steps: int = Field(200, ge=0, le=10**7)
    #: ``"mean"``: u_i is the mean of the edge errors over the neighbours and
    #: itself; ``"sum"``: once the robot keeps its fit (past the dwell), their
    #: sum, at most ``max_speed`` x R per second (the mean before)
    edge_law: Literal["mean", "sum"] = "mean"
    max_speed: float = Field(0.1, gt=0, le=1e6)
    #: past the dwell, a kept robot refits its neighbours' points (its own
    #: point kept) when that lowers its residual below this fraction of the
    #: current one; 0 never refits
    neighbour_refit: float = Field(0.0, ge=0, lt=1)


class _Ch4Base(MapPointBrain):
    """Shared machinery: division U D, memory, vectorised (4.8).

    Robots cannot communicate (no payload); each robot's claim is its own
    point (4.15), kept to itself and read only by the measures.
    """

    Options = Ch4Options
    fixed_team = True

    def __init__(self, context, options=None) -> None:
        super().__init__(context, options)
        self.R = float(context.sensing_range)
        self._division: dict[int, list[tuple[int, ...]]] = {}
        self._perm_cache: dict[int, np.ndarray] = {}
        self._exact: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        small = self.D.shape[0] <= _TABLE_POINTS
        # the same floats _j_scores and is_compact_decision compute, once
        self._unit = _units(self.D) if small else None
        self._dist = np.linalg.norm(self.D[:, None] - self.D[None], axis=2) if small else None

    def division(self, size: int) -> list[tuple[int, ...]]:
        """U^size D (4.6), computed on first use: only sizes that groups take are built."""
        if size not in self._division:
            self._division[size] = (
                formation_division(self.D, size) if 1 <= size <= self.D.shape[0] else []
            )
        return self._division[size]

    # -- decisions ---------------------------------------------------------------
    def map_neighbourhood(self, view: LocalView) -> tuple[int, list[tuple[np.ndarray, np.ndarray]]]:
        """``own point, [(group members, their points), ...]`` for one robot."""
        raise NotImplementedError

    def arrive(self, view: LocalView) -> int:
        own, _ = self.map_neighbourhood(view)
        return own

    def init_memory(self, view: LocalView) -> Ch4Memory:
        mem = Ch4Memory()
        self.decide(view, mem)
        mem.activations = mem.valid = 0
        return mem

    def decide(self, view: LocalView, memory: Ch4Memory) -> Decision:
        own, mapped = self.map_neighbourhood(view)
        groups = [g for g, _ in mapped]
        partners = own_control_partners(view.displacements, groups) if groups else []
        labels, desired = [], []
        for (g, pts), prt in zip(mapped, partners, strict=True):
            where = {int(m): int(p) for m, p in zip(g, pts, strict=True)}
            for j in prt:
                labels.append(int(view.neighbour_ids[j - 1]))
                desired.append(self.D[where[int(j)]] - self.D[where[0]])
        lab = np.asarray(labels, dtype=np.int64)
        des = np.asarray(desired, dtype=float).reshape(-1, 2)
        changed = (
            own != memory.own
            or lab.shape != memory.labels.shape
            or not np.array_equal(lab, memory.labels)
            or not np.allclose(des, memory.desired)
        )
        memory.activations += 1
        if changed:
            memory.valid += 1
            memory.labels, memory.desired = lab, des
        old = memory.own
        memory.own = own
        if own != old:
            return Decision(own, "remap")
        return Decision(None, "valid" if changed else "none")

    # -- control -----------------------------------------------------------------
    def edge_errors(
        self, batch: ViewBatch, memories: list[Any], workspace: Workspace
    ) -> tuple[np.ndarray, np.ndarray]:
        """Each remembered edge still sensed: ``(row, phi)`` with
        ``phi = (x_j - x_i) - (d_j - d_i)``; reports their norm sum (Figure 4.6)."""
        stack = workspace.get("ch4-edges", EdgeStack)
        stack.update(batch.uid, workspace.changed, memories)
        obs, rows, des = stack.match(batch)
        phi = batch.displacements[rows] - des
        workspace.reports["edge_norm_sum"] = float(np.sqrt(np.einsum("ij,ij->i", phi, phi)).sum())
        return obs, phi

    def control(self, batch: ViewBatch, memories: list[Any], workspace: Workspace) -> np.ndarray:
        obs, phi = self.edge_errors(batch, memories, workspace)
        return unit_edge_control(obs, phi, batch.n)[0]  # (4.8)

    def _perms_of(self, s: int) -> np.ndarray:
        if s not in self._perm_cache:
            self._perm_cache[s] = _perms(s)
        return self._perm_cache[s]


@PROTOCOLS.register("ch4-arbitrary")
class ArbitraryProtocol(_Ch4Base):
    """Protocol 4.3.1 as written (our reading in the module docstring), always active."""

    name = "ch4-arbitrary"

    def triggered(self, batch: ViewBatch, rng: np.random.Generator) -> np.ndarray:
        return np.ones(batch.n, dtype=bool)

    def _group_candidates(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every (point array, J) candidate for one group at local points ``x`` (s, 2)."""
        s = x.shape[0]
        sets = self.division(s)
        if not sets:
            return np.empty((0, s), dtype=np.intp), np.empty(0)
        sets_arr = np.asarray(sets, dtype=np.intp)
        if s <= EXACT_GROUP_SIZE:
            if s in self._exact:  # the candidates of a size never change: J is one product
                cand, units = self._exact[s]
                return cand, np.einsum("abk,cabk->c", _units(x), units)
            cand = sets_arr[:, self._perms_of(s)].reshape(-1, s)
            if self._unit is not None and cand.shape[0] * s * s * 16 <= _CACHE_BYTES:
                units = self._unit[cand[:, :, None], cand[:, None, :]]
                cand.flags.writeable = units.flags.writeable = False  # shared by every call
                self._exact[s] = (cand, units)
        else:
            cand = np.array([self._assign(x, np.asarray(p)) for p in sets], dtype=np.intp)
        return cand, self._j(x, cand)

    def _j(self, x: np.ndarray, cand: np.ndarray) -> np.ndarray:
        """(4.12) J of each candidate ``cand`` ``(c, s)`` (point indices) at ``x`` ``(s, 2)``."""
        if self._unit is None:
            return _j_scores(x, self.D[cand])
        return np.einsum("abk,cabk->c", _units(x), self._unit[cand[:, :, None], cand[:, None, :]])

    def _compact(self, decided: list[tuple[np.ndarray, np.ndarray]]) -> bool:
        """Definition 4.3.2 (the anchor reading) of a decision, as
        :func:`~swarmshaper.protocols.ch4_mapping.is_compact_decision` with
        ``own = 0``, without its input checks and with the distance table."""
        if self._dist is None:
            return is_compact_decision(self.D, [g for g, _ in decided], [p for _, p in decided])
        m = self.D.shape[0]
        near = np.zeros(m, dtype=bool)
        owns = []
        for g, p in decided:
            me = g == 0
            owns.append(int(p[me][0]))
            near[p[~me]] = True
        for o in owns:
            inside, outside = near.copy(), ~near
            inside[o] = outside[o] = False
            if inside.any() and outside.any():
                row = self._dist[o]
                if not row[outside].min() > row[inside].max():
                    return False
        return True

    def _assign(self, x: np.ndarray, pset: np.ndarray) -> np.ndarray:
        """Centred-residual assignment then pairwise swaps on J (large groups)."""
        xc = x - x.mean(axis=0)
        dc = self.D[pset] - self.D[pset].mean(axis=0)
        cost = ((xc[:, None, :] - dc[None, :, :]) ** 2).sum(-1)
        _, cols = linear_sum_assignment(cost)
        best = pset[cols]
        score = self._j(x, best[None])[0]
        improved = True
        while improved:
            improved = False
            for a in range(len(best)):
                for b in range(a + 1, len(best)):
                    trial = best.copy()
                    trial[a], trial[b] = trial[b], trial[a]
                    sc = self._j(x, trial[None])[0]
                    if sc > score + 1e-12:
                        best, score, improved = trial, sc, True
        return best

    def map_neighbourhood(self, view: LocalView):
        x_all = local_points(view.displacements)
        groups = mutual_neighbour_groups(view.displacements, self.R, check_range=False)
        decided: list[tuple[np.ndarray, np.ndarray]] = []
        for g in groups:
            cand, j = self._group_candidates(x_all[g])
            if cand.shape[0] == 0:
                continue
            # (4.11) agreement with the groups already decided: shared robots on the same point
            agree = np.zeros(cand.shape[0])
            for g2, p2 in decided:
                common, ia, ib = np.intersect1d(g, g2, return_indices=True)
                if common.size:
                    agree += (cand[:, ia] == p2[ib][None, :]).sum(axis=1)
            order = np.lexsort((-j, -agree))
            chosen = None
            for c in order[: min(len(order), 64)]:
                if self._compact([*decided, (g, cand[c])]):
                    chosen = cand[c]
                    break
            decided.append((g, cand[order[0]] if chosen is None else chosen))
        if not decided:
            return 0, []
        votes = Counter(int(p[np.flatnonzero(g == 0)[0]]) for g, p in decided)  # (4.15)
        top = max(votes.values())
        first = next(
            int(p[np.flatnonzero(g == 0)[0]])
            for g, p in decided
            if votes[int(p[np.flatnonzero(g == 0)[0]])] == top
        )
        return first, decided


@PROTOCOLS.register("ch4-probabilistic")
class ProbabilisticProtocol(ArbitraryProtocol):
    """Protocol 4.4.1: Protocol 4.3.1 run at each step with ``activation_probability``."""

    name = "ch4-probabilistic"
    Options = ProbabilisticOptions

    def __init__(self, context, options=None) -> None:
        super().__init__(context, options)
        self.p = float(self.options.activation_probability)

    def triggered(self, batch: ViewBatch, rng: np.random.Generator) -> np.ndarray:
        return rng.random(batch.n) < self.p


def _centred_residual(r: np.ndarray) -> float:
    """``sum_j |r_j - mean r|^2``: the residual ``(g, 2)`` left after the best translation."""
    return float(((r - r.mean(axis=0)) ** 2).sum())


def centred_fit(
    x: np.ndarray,
    D: np.ndarray,
    R: float,
    tree,
    *,
    iterations: int = 4,
    index: MapIndex | None = None,
) -> tuple[np.ndarray, float]:
    """Map local points ``x`` ``(g, 2)`` (robot first) to distinct points of D.

    Minimises the translation-only residual ``sum_j |x_j - d_pi(j) - t|^2`` over
    injective maps pi and translations t (the residue energy of (3.17) on a
    whole neighbourhood): start from the exact anchored optimum of (2.9) (the
    robot on its own point), then alternate the best translation (the mean
    residual) with an LSA over all points, while the residual falls.

    Returns
    -------
    points, residual
        ``(g,)`` point of each member and the residual.
    """
    own, neigh, _ = initial_mapping(x[1:], D, R, tree, index)
    pi = np.concatenate([[own], neigh]).astype(np.intp)
    best = _centred_residual(x - D[pi])
    for _ in range(iterations):
        t = (x - D[pi]).mean(axis=0)
        cost = ((x[:, None, :] - t - D[None, :, :]) ** 2).sum(-1)
        _, cols = linear_sum_assignment(cost)
        val = _centred_residual(x - D[cols])
        if val >= best - 1e-12:
            break
        pi, best = cols.astype(np.intp), val
    return pi, best


@PROTOCOLS.register("ch4-arbitrary-plus")
class ArbitraryPlusProtocol(_Ch4Base):
    """Improved Chapter 4 protocol (ours): gather, fit once, keep the fit.

    Still no communication and only local data.  A robot

    1. **gathers** while it does not see the whole team (it knows the team
       size: one robot per formation point): ``u_i = mean_j (x_j - x_i)``
       over its neighbours and itself, the rendezvous law, which contracts a
       connected team until everybody sees everybody;
    2. **locks** the first time it sees all N - 1 others: it maps the whole
       team to D by the translation-only residual (:func:`centred_fit`, the
       residue energy of (3.17) instead of J).  Every robot that locks at the
       same moment fits the same relative configuration, so the robots agree
       without talking;
    3. **keeps** that mapping for the neighbours it goes on tracking, and
       steers by ``u_i = mean_j ((x_j - x_i) - (d_j - d_i))`` over them and
       itself (a neighbour that leaves the range is dropped; one that comes
       back gets a free point by an LSA at the fitted translation).  With
       ``hysteresis < 1`` a locked robot also refits and switches when the
       new fit is better by that fraction.

    Protocol 4.4.1's random activation is kept (``activation_probability``,
    default 1).  Options (``[protocol_options]`` extra keys, Python only):
    ``gather`` (default True), ``hysteresis`` (default 1.0: never refit).
    """

    name = "ch4-arbitrary-plus"
    Options = PlusOptions

    def __init__(self, context, options=None) -> None:
        super().__init__(context, options)
        from scipy.spatial import cKDTree

        o = self.options
        self._tree = cKDTree(self.D)
        self._index = MapIndex(self.D, self.R, self._tree)
        self.p = float(o.activation_probability)
        self.gather = bool(o.gather)
        self.hysteresis = float(o.hysteresis)
        self.lock_radius = float(o.lock_radius) * self.R
        # the dwell is 200 steps' worth of activations (2 s at dt = 0.01 s)
        self.dwell = max(1, round(int(o.dwell_steps) * self.p))

    def triggered(self, batch: ViewBatch, rng: np.random.Generator) -> np.ndarray:
        if self.p >= 1.0:
            return np.ones(batch.n, dtype=bool)
        return rng.random(batch.n) < self.p

    def map_neighbourhood(self, view: LocalView):
        x = local_points(view.displacements)
        pi, _ = centred_fit(x, self.D, self.R, self._tree, index=self._index)
        return int(pi[0]), [(np.arange(x.shape[0], dtype=np.intp), pi)]

    def _complete(self, x: np.ndarray, own: int, pts: np.ndarray) -> np.ndarray:
        """Give unknown members (``pts == -1``) free points at the fitted translation."""
        unknown = np.flatnonzero(pts < 0)
        if unknown.size == 0:
            return pts
        known = np.flatnonzero(pts >= 0)
        members = np.concatenate([[own], pts[known]])
        xs = np.vstack([x[:1], x[1:][known]])
        t = (xs - self.D[members]).mean(axis=0)
        free = np.setdiff1d(np.arange(self.D.shape[0]), members)
        xu = x[1:][unknown]
        cost = ((xu[:, None, :] - t - self.D[free][None, :, :]) ** 2).sum(-1)
        rows, cols = linear_sum_assignment(cost)
        out = pts.copy()
        out[unknown[rows]] = free[cols]
        return out

    def _refit_neighbours(self, x: np.ndarray, own: int, pts: np.ndarray) -> np.ndarray:
        """The neighbours' points re-fitted around the robot's own (kept) point.

        The translation-only residual of :func:`centred_fit`, minimised over
        maps of the neighbours ``x[1:]`` into ``D - {own}`` by alternating the
        best translation with an LSA, from the current points ``pts``.  The
        refit replaces ``pts`` only if its residual is below
        ``neighbour_refit`` times the current one: a robot that fitted a noisy
        view differently from its neighbours keeps steering towards a
        configuration they never take, and sees it.
        """
        if pts.size == 0:
            return pts
        D = self.D
        free = np.setdiff1d(np.arange(D.shape[0]), [own])

        def residual(p: np.ndarray) -> float:
            return _centred_residual(x - D[np.concatenate([[own], p])])

        cur = residual(pts)
        best, val = pts, cur
        for _ in range(4):
            t = (x - D[np.concatenate([[own], best])]).mean(axis=0)
            cost = ((x[1:, None, :] - t - D[free][None, :, :]) ** 2).sum(-1)
            rows, cols = linear_sum_assignment(cost)
            trial = np.empty_like(best)
            trial[rows] = free[cols]
            v = residual(trial)
            if v >= val - 1e-12:
                break
            best, val = trial, v
        return best if val < self.options.neighbour_refit * cur else pts

    def decide(self, view: LocalView, memory: Ch4Memory) -> Decision:
        x = local_points(view.displacements)
        lab = view.neighbour_ids.astype(np.int64)
        memory.activations += 1
        gathered = x.shape[0] == self.D.shape[0] and (
            not self.gather or float(np.max(np.hypot(*x.T))) <= self.lock_radius
        )
        if not memory.locked and not gathered:
            own = memory.own
            if own < 0:
                own = int(centred_fit(x, self.D, self.R, self._tree, index=self._index)[0][0])
            pts = np.full(lab.size, -1, dtype=np.int64)
            des = np.zeros((lab.size, 2))  # rendezvous
        elif not memory.locked:
            pi, _ = centred_fit(x, self.D, self.R, self._tree, index=self._index)
            own, pts = int(pi[0]), pi[1:].astype(np.int64)
            memory.locked = True
            memory.lock_age = 0
            des = (
                np.zeros((lab.size, 2))
                if self.gather and self.dwell > 0
                else (self.D[pts] - self.D[own])
            )
        else:
            memory.lock_age += 1
            own = memory.own
            have = dict(zip(memory.labels.tolist(), memory.points.tolist(), strict=True))
            pts = np.array([have.get(int(lb), -1) for lb in lab], dtype=np.int64)
            pts = self._complete(x, own, pts)
            if self.hysteresis < 1.0:
                pi, res = centred_fit(x, self.D, self.R, self._tree, index=self._index)
                cur = _centred_residual(x - self.D[np.concatenate([[own], pts])])
                if res < (1.0 - self.hysteresis) * cur:
                    own, pts = int(pi[0]), pi[1:].astype(np.int64)
            if self.gather and memory.lock_age < self.dwell:
                des = np.zeros((lab.size, 2))  # keep contracting with the others
            else:
                # only on a view of the whole team: with robots out of sight, a
                # refit can give a neighbour the point of a robot it cannot see
                if self.options.neighbour_refit > 0.0 and x.shape[0] == self.D.shape[0]:
                    pts = self._refit_neighbours(x, own, pts)
                des = self.D[pts] - self.D[own]
        changed = (
            own != memory.own
            or not np.array_equal(lab, memory.labels)
            or not np.array_equal(pts, memory.points)
            or des.shape != memory.desired.shape
            or not np.array_equal(des, memory.desired)
        )
        if changed:
            memory.valid += 1
            memory.labels, memory.points, memory.desired = lab, pts, des
        old, memory.own = memory.own, own
        if own != old:
            return Decision(own, "remap")
        return Decision(None, "valid" if changed else "none")

    def control(self, batch: ViewBatch, memories: list[Any], workspace: Workspace) -> np.ndarray:
        obs, phi = self.edge_errors(batch, memories, workspace)
        n = batch.n
        u = sum_rows(obs, phi, n)
        mean = u / (np.bincount(obs, minlength=n) + 1.0)[:, None]  # the robot itself too
        if self.options.edge_law == "mean":
            return mean
        # "sum": robots that keep their fit (past the dwell) sum their edges, capped
        keep = np.fromiter(
            (m is not None and m.locked and m.lock_age >= self.dwell for m in memories),
            dtype=bool,
            count=n,
        )
        cap = float(self.options.max_speed) * self.R
        speed = np.hypot(u[:, 0], u[:, 1])
        summed = u * np.minimum(1.0, cap / np.maximum(speed, 1e-300))[:, None]
        return np.where(keep[:, None], summed, mean)


class RobustOptions(PlusOptions):
    """``ch4-arbitrary-robust`` options: the plus variant's, with the summed
    edge law and the neighbour refit."""

    edge_law: Literal["mean", "sum"] = "sum"
    neighbour_refit: float = Field(0.5, ge=0, lt=1)


@PROTOCOLS.register("ch4-arbitrary-robust")
class ArbitraryRobustProtocol(ArbitraryPlusProtocol):
    """``ch4-arbitrary-plus`` for noisy sensors and failed motors (ours).

    Three changes, each measured on its own in docs/RELIABILITY.md:

    1. **Filtered readings.**  The brain runs on what each robot's own
       alpha-beta tracker makes of its noisy displacement readings
       (:class:`~swarmshaper.engine.filters.AlphaBetaFilter` with
       ``acceleration = 11`` m/s^2: gains 0.0996 and 0.0052 at the fault
       study's 0.2 m of noise and dt = 0.01 s; ``[sensing] filter``
       overrides it).  The one-time fit at the lock is what noise breaks:
       robots that lock together fit the same configuration only if they see
       it alike, and independent noise at each end of a link makes them see
       it differently.  With exact sensing the readings pass through
       unchanged.
    2. **The summed edge law** (``edge_law = "sum"``): once a robot keeps its
       fit (past the dwell), ``u_i = sum_j phi_ij``, at most ``max_speed x R``
       per second, instead of the plus variant's mean over the neighbours and
       the robot itself (the gathering keeps the mean).  A robot whose motors
       have failed is a fixed anchor; the rest of the team must translate to
       the formation placed at it, and that mode decays through the anchor's
       few links.  Under the mean law it decays by about e every 36 s
       (measured on seed 18 of the fault study: 1.55 m of error left at 60 s,
       0.13 m at 150 s), about ``(N - 1)(k + 1)`` s for a team of N whose
       anchor's neighbour has k links, so no 60 s run finishes.  The sum gives
       each link its full weight.  Summing from the start instead (the
       gathering too, capped at 0.5 R/s) lost connectivity in 4 of 20
       fault-free runs.  The cap, 0.1 R per second, was chosen on seeds
       100-114 of the fault study's task (missed links and failed motors;
       0.1, 0.25 and 0.5 R/s reached 15, 14 and 9 of 15 under missed links,
       14 of 15 each under failed motors), not on the seeds it is reported on.

    3. **The neighbour refit** (``neighbour_refit = 0.5``): past the dwell,
       a robot that sees the whole team refits its neighbours' points around
       its own kept point (:meth:`_refit_neighbours`) and takes the refit
       when it halves the residual of the points it holds.  With robots out
       of sight it never refits: a refit of a partial view can hand a
       neighbour the point of a robot it cannot see (it did, in 2 of 100
       fault-free runs, before this condition).  Noise still splits a few locks: a
       robot that fitted its view differently from the others keeps steering
       towards a placement nobody else takes, its residual stays large (1,236
       m^2 against 16.5 for the refit, seed 21 at 40 s) while the others'
       vanish, and the team drifts apart.  Its own point is never changed, so
       the refit cannot make a conflict; a full refit (the plus variant's
       ``hysteresis = 0.5``) ended 8 of 27 noisy runs on seeds 100-126 in a
       conflict, against 1 without it.
       The fraction 0.5 was set before any run of the refit.

    What it assumes beyond ``ch4-arbitrary-plus``: a robot keeps, for each
    neighbour it tracks, an estimate of the displacement and its rate, from
    its own readings only; and it knows its own sensor's noise (``[sensing]
    noise_std``, a figure of the sensor's maker), from which the gains
    follow.  Its robots move faster (up to ``max_speed x R`` per second).
    """

    name = "ch4-arbitrary-robust"
    Options = RobustOptions
    sensing_filter = {"kind": "alpha-beta", "acceleration": 11.0}
