"""Protocol 3.5.1: scalable formations with no communication (Chapter 3).

A robot senses displacements to its neighbours (track labels, no IDs, no
messages), forms its groups of communal neighbours (3.4), maps each of its
own groups onto the scalable objective formation F by Protocol 3.5.1, and
steers by the normalised controller (3.8).

Registered protocols
--------------------
``ch3-scalable``
    Protocol 3.5.1 as written (our readings below), run at every step.
``ch3-scalable-plus``
    Our improvement (:class:`ScalablePlusProtocol`; what it assumes beyond
    the chapter is listed there), with the grain repair
    (:class:`~swarmshaper.protocols.ch3_grain.GrainRule`) that lets large teams
    reach one lattice phase.

The controller (3.8) and the dynamics
-------------------------------------
``u_i = tau * sum over own groups s_l^i, over x' in s_l^i other than x_i, of
unit((x' - x_i) - (d(x') - d(x_i)))``: each term pulls the edge error to zero
(the printed ``-tau (x_i - x' - d(x_i) + d(x')) / |.|``).  The brains command
the *sum of unit vectors* without the factor tau: the ``discrete`` dynamics
plug-in applies ``x(k + 1) = x(k) + tau * command`` (3.7).  A zero-length
edge contributes nothing (:func:`~swarmshaper.protocols.controllers.unit_edge_control`).
A neighbour that lies in several own groups pulls once per group, as the sum
over groups of (3.8) says.

Readings of Protocol 3.5.1
--------------------------
The mapping itself (groups (3.4), Step 0, the growth, two-robot groups and
the tie rules that make every member of a reference agree) is
:class:`~swarmshaper.protocols.ch3_mapper.ScalableMapper`; its module
docstring lists our readings.  Its helpers: convex hulls in
:mod:`~swarmshaper.protocols.ch3_hull`, the grain repair of the plus variant
in :mod:`~swarmshaper.protocols.ch3_grain`, the neighbourhood hashes in
:mod:`~swarmshaper.protocols.ch3_signatures`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from swarmshaper.engine.brain import Brain, BrainContext, Decision, Workspace
from swarmshaper.engine.localview import LocalView, ViewBatch
from swarmshaper.errors import InputError
from swarmshaper.formations.scalable import ScalableFormation
from swarmshaper.options import NonNegative, StrictModel
from swarmshaper.protocols.base import PROTOCOLS
from swarmshaper.protocols.ch3_grain import GrainRule
from swarmshaper.protocols.ch3_mapper import ScalableMapper
from swarmshaper.protocols.ch3_signatures import displacement_signature, label_signature
from swarmshaper.protocols.controllers import sum_rows, unit_edge_control
from swarmshaper.protocols.edges import EdgeStack

__all__ = [
    "Ch3Memory",
    "Ch3Options",
    "ScalablePlusProtocol",
    "ScalableProtocol",
    "require_lattice",
]

_NONE = Decision(None, "none")


@dataclass
class Ch3Memory:
    """What a Chapter 3 robot remembers between activations.

    Attributes
    ----------
    labels
        ``(q,)`` track labels of the neighbours at the other ends of its
        control edges (a neighbour in several groups appears once per group).
    desired
        ``(q, 2)`` desired displacement ``d(x') - d(x_i)`` of each edge.
    seen
        Sorted track labels of the neighbours at the last protocol run.
    runs, valid
        Protocol runs, and runs that changed the control edges.
    fallbacks
        Own triples the growth could not reach, summed over runs.
    """

    labels: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.int64))
    desired: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    seen: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.int64))
    runs: int = 0
    valid: int = 0
    fallbacks: int = 0
    #: order-free hash of ``seen``
    #: (:func:`~swarmshaper.protocols.ch3_signatures.label_signature`)
    signature: int = -1
    #: ``ch3-scalable-plus`` grain repair: in use since its first run, its runs,
    #: the runs that left the robot's phase, and the hash of the sensed
    #: displacements (1 m) at its last stalled run
    grain: bool = False
    grain_runs: int = 0
    switches: int = 0
    grain_key: int = -1
    #: the robot's own clock: activations so far, and the one of its last run
    ticks: int = 0
    last_tick: int = -(10**9)
    #: ``ch3-scalable-anchored``: the tick at which ``grain_key`` was set, the
    #: configuration its anchor test last ran on, and the track labels of the
    #: neighbours it holds for anchors
    grain_tick: int = 0
    anchor_key: int = -1
    anchors: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.int64))


class Ch3Options(StrictModel):
    """``ch3-scalable`` options (``[protocol_options]``).

    Attributes
    ----------
    compactness
        Reading of (3.4) ii) for the triples s_l^i (``"empty"``: no other
        member of g_i in the closed triangle; ``"spread"``: the printed
        distance test); see :mod:`swarmshaper.protocols.ch3_groups`.
    step0_triples
        The triples (3.18) ranks: ``"reference"`` (compact in m_j^i, the same
        for every member) or ``"own"`` (the robot's s_l^i inside m_j^i).
    trigger
        ``"every-step"`` (the thesis: the protocol runs at every sample) or
        ``"neighbours-changed"`` (only when the set of tracked neighbours
        changed since the last run).
    min_interval
        With ``"neighbours-changed"``: least time (s, counted on the robot's
        own clock of activations) between two protocol runs of a robot; a
        change seen sooner waits for the interval to pass.  0 (the default)
        runs at every change.
    """

    compactness: Literal["empty", "spread"] = "empty"
    step0_triples: Literal["reference", "own"] = "reference"
    trigger: Literal["every-step", "neighbours-changed"] = "every-step"
    min_interval: NonNegative = 0.0


def require_lattice(protocol: str, lattice: Any) -> ScalableFormation:
    """The brain context's lattice, or an input error naming ``protocol``."""
    if not isinstance(lattice, ScalableFormation):
        raise InputError(
            "formation",
            f"protocol '{protocol}' needs a scalable formation (a lattice, "
            "Chapter 3), not a list of points",
        )
    return lattice


def _samples(interval: float, dt: float) -> int:
    """Samples of ``dt`` in ``interval`` s (rounded up; 0 for no interval)."""
    return int(math.ceil(interval / float(dt) - 1e-9)) if interval > 0 else 0


class _Ch3Base(Brain):
    """Shared machinery: the mapper, the memory, the vectorised (3.8)."""

    Options = Ch3Options
    command = "velocity"
    objective = "lattice"
    payload = None
    claims = None

    def __init__(self, context: BrainContext, options: StrictModel | None = None) -> None:
        super().__init__(context, options)
        lattice = require_lattice(self.name, context.objective)
        self.R = float(context.sensing_range)
        self.mapper = ScalableMapper(
            lattice,
            self.R,
            compactness=self.options.compactness,
            step0_triples=self.options.step0_triples,
            adjacency=getattr(self.options, "adjacency", "range"),
        )
        self.every_step = self.options.trigger == "every-step"
        # both counted in samples of the robot's own clock of activations
        self.hold = _samples(float(self.options.min_interval), context.dt)
        self.quiet_hold = _samples(float(getattr(self.options, "quiet_interval", 0.0)), context.dt)

    def triggered(self, batch: ViewBatch, rng: np.random.Generator) -> np.ndarray:
        # "neighbours-changed" is judged in decide(): only the memory knows the last set
        return np.ones(batch.n, dtype=bool)

    def init_memory(self, view: LocalView) -> Ch3Memory:
        mem = Ch3Memory()
        self.decide(view, mem)
        mem.valid = 0
        return mem

    def plan_edges(self, view: LocalView, memory: Ch3Memory) -> tuple[np.ndarray, np.ndarray]:
        """``(labels, desired)`` of the robot's control edges from one protocol run."""
        if getattr(self.options, "edges", "group") == "nearest":
            d = view.displacements
            partners = np.arange(1, d.shape[0] + 1, dtype=np.intp)
            desired = np.array([self.mapper.nearest_lattice_vector(v) for v in d]).reshape(-1, 2)
            fallbacks = 0
        elif getattr(self.options, "edges", "group") == "edge":
            partners, desired, fallbacks = self.mapper.edge_plan(view.displacements)
        else:
            partners, desired, fallbacks = self.mapper.edges(view.displacements)
        memory.fallbacks += fallbacks
        return view.neighbour_ids[partners - 1].astype(np.int64), desired

    def decide(self, view: LocalView, memory: Ch3Memory) -> Decision:
        sig = int(label_signature(view.neighbour_ids)[0])
        memory.ticks += 1
        if not self.every_step and memory.runs:
            if sig == memory.signature or self._holding(memory):
                if self.quiet_hold and memory.ticks % self.quiet_hold:
                    return _NONE
                return self._quiet(view, memory)
        return self._run(view, memory, sig)

    def _holding(self, memory: Ch3Memory) -> bool:
        """Whether ``min_interval`` has not passed since the robot's last run."""
        return memory.runs > 0 and memory.ticks - memory.last_tick < self.hold

    def decide_batch(
        self, batch: ViewBatch, rows: np.ndarray, memories: list[Any], workspace: Workspace
    ) -> list[Decision] | None:
        """Vectorised :meth:`decide` for ``trigger = "neighbours-changed"``.

        The order-free hash of each row's track labels is compared with the one
        its memory holds; only rows whose neighbour set changed run the
        protocol (one robot at a time, each on its own view), the others
        return ``"none"`` at no Python cost per robot (plus :meth:`_quiet_rows`).
        Same outcome as :meth:`decide` row by row.
        """
        if self.every_step:
            return None
        sig = label_signature(batch.neighbour_ids, batch.offsets)
        old = np.empty(rows.size, dtype=np.int64)
        wait = np.zeros(rows.size, dtype=bool)
        ticks = np.empty(rows.size, dtype=np.int64)
        for idx, i in enumerate(rows.tolist()):
            m = memories[i]
            m.ticks += 1
            ticks[idx] = m.ticks
            old[idx] = m.signature if m.runs else -2
            wait[idx] = self._holding(m)
        out = [_NONE] * rows.size
        moved = (sig[rows] != old) & ~wait
        quiet = ~moved
        if self.quiet_hold:
            quiet &= ticks % self.quiet_hold == 0
        for idx in np.flatnonzero(moved).tolist():
            i = int(rows[idx])
            out[idx] = self._run(batch.view(i), memories[i], int(sig[i]))
        self._quiet_rows(batch, rows, quiet, memories, workspace, out)
        return out

    def _quiet(self, view: LocalView, memory: Ch3Memory) -> Decision:
        """An activation with an unchanged neighbour set (nothing for the thesis)."""
        return _NONE

    def _quiet_rows(
        self,
        batch: ViewBatch,
        rows: np.ndarray,
        quiet: np.ndarray,
        memories: list[Any],
        workspace: Workspace,
        out: list[Decision],
    ) -> None:
        """:meth:`_quiet` of the rows ``rows[quiet]``, vectorised (fills ``out``)."""

    def _run(self, view: LocalView, memory: Ch3Memory, sig: int) -> Decision:
        memory.runs += 1
        memory.last_tick = memory.ticks
        memory.seen = np.sort(view.neighbour_ids.astype(np.int64))
        memory.signature = sig
        labels, desired = self.plan_edges(view, memory)
        return self._store(memory, labels, desired)

    def _store(self, memory: Ch3Memory, labels: np.ndarray, desired: np.ndarray) -> Decision:
        changed = (
            labels.shape != memory.labels.shape
            or not np.array_equal(labels, memory.labels)
            or not np.array_equal(desired, memory.desired)
        )
        if not changed:
            return Decision(None, "none")
        memory.valid += 1
        memory.labels, memory.desired = labels, desired
        return Decision(None, "valid")

    def edge_errors(
        self, batch: ViewBatch, memories: list[Any], workspace: Workspace
    ) -> tuple[np.ndarray, np.ndarray]:
        """Each remembered edge still sensed: ``(row, phi)`` with
        ``phi = (x' - x_i) - (d(x') - d(x_i))``; reports the stop rule's sums."""
        stack = workspace.get("ch3-edges", EdgeStack)
        stack.update(batch.uid, workspace.changed, memories)
        obs, rows, des = stack.match(batch)
        phi = batch.displacements[rows] - des
        sq = np.einsum("ij,ij->i", phi, phi)
        workspace.reports["edge_norm_sum"] = float(np.sqrt(sq).sum())
        workspace.reports["edge_sq_sum"] = float(sq.sum())
        workspace.reports["neighbour_count"] = float(batch.observer.size)
        return obs, phi

    def control(self, batch: ViewBatch, memories: list[Any], workspace: Workspace) -> np.ndarray:
        obs, phi = self.edge_errors(batch, memories, workspace)
        return unit_edge_control(obs, phi, batch.n)[0]  # (3.8) without tau: see the docstring


@PROTOCOLS.register("ch3-scalable")
class ScalableProtocol(_Ch3Base):
    """Protocol 3.5.1 as written (our readings: :mod:`~swarmshaper.protocols.ch3_mapper`)."""

    name = "ch3-scalable"


class PlusOptions(Ch3Options):
    """``ch3-scalable-plus`` options; see :class:`ScalablePlusProtocol`."""

    trigger: Literal["every-step", "neighbours-changed"] = "neighbours-changed"
    linear_zone: NonNegative = 2.0
    edges: Literal["group", "edge", "nearest"] = "edge"
    adjacency: Literal["range", "lattice"] = "lattice"
    grain: Literal["off", "majority"] = "majority"
    grain_tolerance: NonNegative = 0.5
    phase_width: NonNegative = 2.5
    stall_speed: NonNegative = 0.5
    site_weight: NonNegative = 3.0
    #: time (s, on the robot's clock) between two stall tests of the grain repair
    #: on activations with nothing to re-plan; 0 tests at every activation
    quiet_interval: NonNegative = 0.0
    #: ``ch3-scalable-anchored``: time (s, on the robot's clock) a stalled
    #: configuration with a bad link must stand before a neighbour alone in its
    #: phase is held for an anchor; 0 never
    anchor_hold: NonNegative = 0.0


@PROTOCOLS.register("ch3-scalable-plus")
class ScalablePlusProtocol(_Ch3Base):
    """Improved Chapter 3 protocol (ours).

    Options (:class:`PlusOptions`): ``trigger = "neighbours-changed"`` (run
    the protocol only when the set of tracked neighbours changed; the check
    is vectorised over the team in :meth:`decide_batch` by an order-free hash
    of the track labels), ``linear_zone`` (the controller (3.8) becomes linear
    within ``c tau q`` of an edge's goal, so robots settle instead of
    chattering), ``edges`` (``"edge"``: one edge per neighbour, its map from
    the largest reference containing both ends), ``adjacency = "lattice"``
    (two robots are neighbours for the groups only when their displacement is
    nearer an element of Upsilon than any other displacement of F).

    Grain repair (``grain = "majority"``, the default; ``"off"`` restores the
    earlier behaviour).  Patches that nucleate apart settle on lattices of
    different *phase* (translation modulo F); where they meet, links are in no
    Upsilon pattern and the edges of both sides hold the boundary robots in
    place: a grain boundary that (3.8) never removes.  A robot that is
    *stalled* (its command below ``stall_speed``) while it senses a *bad*
    link (farther than ``grain_tolerance`` from every nonzero lattice
    vector, or a shared site) runs
    :class:`~swarmshaper.protocols.ch3_grain.GrainRule` once per configuration
    of its sensed displacements (rounded to 1 m); from then on its protocol
    runs use the rule's edges instead of Protocol 3.5.1.  The rule groups
    its neighbours by phase (``phase_width``), joins the phase *ahead* of its
    own (a fixed direction ``e`` orders the two phases of a boundary the same
    way at both ends, so exactly one side yields and boundaries sweep
    through the yielding patch), heads for a free site of that phase next to
    its robots, and keeps edges only to them (desired: exact lattice
    vectors).  A surplus robot on a shared site with no free site in range
    moves outwards.

    What it assumes beyond the thesis: a robot knows F's generators (to
    reduce a displacement modulo F), and all robots share the fixed
    direction ``e`` in the frame in which Upsilon is given (the thesis's
    robots already share that frame, since (3.8) compares sensed
    displacements with elements of Upsilon).  It uses only the robot's own
    sensed displacements, its track labels and its memory (no IDs, no
    messages, no positions); its work is ``O(k^2 + k |sites|)`` with k
    neighbours and ``|sites|`` the lattice sites within ``R + |a|``.  It is
    not proved to converge: three phases can chase each other around (each
    ahead of the next), and a boundary both of whose sides are blocked stays.
    """

    name = "ch3-scalable-plus"
    Options = PlusOptions

    def __init__(self, context: BrainContext, options: StrictModel | None = None) -> None:
        super().__init__(context, options)
        self.grain = (
            GrainRule(
                context.objective,
                float(self.options.grain_tolerance),
                float(self.options.site_weight),
                float(self.options.phase_width),
            )
            if self.options.grain == "majority"
            else None
        )
        self.anchor_hold = _samples(float(self.options.anchor_hold), context.dt)

    def command_of(self, obs: np.ndarray, phi: np.ndarray, n: int) -> np.ndarray:
        """``(n, 2)`` (3.8) with a linear zone: ``phi / max(|phi|, c tau q)`` summed."""
        c = float(self.options.linear_zone)
        if c == 0.0:
            return unit_edge_control(obs, phi, n)[0]
        q = np.bincount(obs, minlength=n).astype(float)
        zone = c * self.context.dt * q[obs]
        norm = np.sqrt(np.einsum("ij,ij->i", phi, phi))
        scale = 1.0 / np.maximum(norm, np.maximum(zone, 1e-12))
        return sum_rows(obs, phi * scale[:, None], n)

    def control(self, batch: ViewBatch, memories: list[Any], workspace: Workspace) -> np.ndarray:
        obs, phi = self.edge_errors(batch, memories, workspace)
        return self.command_of(obs, phi, batch.n)

    # -- grain repair ------------------------------------------------------------
    def plan_edges(self, view: LocalView, memory: Ch3Memory) -> tuple[np.ndarray, np.ndarray]:
        if self.grain is not None and memory.grain:
            got = self._grain_edges(view, memory)
            if got is not None:
                return got
        return super().plan_edges(view, memory)

    def _grain_edges(
        self, view: LocalView, memory: Ch3Memory
    ) -> tuple[np.ndarray, np.ndarray] | None:
        anchors = None
        if memory.anchors.size:
            anchors = np.isin(view.neighbour_ids.astype(np.int64), memory.anchors)
        res = self.grain.plan(view.displacements, anchors)
        if res is None:
            return None
        partners, desired, switched = res
        memory.grain = True
        memory.grain_runs += 1
        memory.switches += int(switched)
        return view.neighbour_ids[partners - 1].astype(np.int64), desired

    def _stalled(self, view: LocalView, memory: Ch3Memory, key: int) -> Decision:
        """A stalled robot with a bad link: the grain repair, once per configuration."""
        memory.grain_key = key
        memory.grain_tick = memory.ticks
        got = self._grain_edges(view, memory)
        if got is None:
            return _NONE
        return self._store(memory, *got)

    def _own_command(self, view: LocalView, memory: Ch3Memory) -> np.ndarray:
        """The robot's command from its remembered edges and its view."""
        ids = view.neighbour_ids.astype(np.int64)
        if ids.size == 0 or memory.labels.size == 0:
            return np.zeros(2)
        order = np.argsort(ids, kind="stable")
        pos = np.minimum(np.searchsorted(ids[order], memory.labels), ids.size - 1)
        hit = ids[order][pos] == memory.labels
        rows = order[pos[hit]]
        phi = view.displacements[rows] - memory.desired[hit]
        return self.command_of(np.zeros(rows.size, dtype=np.intp), phi, 1)[0]

    def _quiet(self, view: LocalView, memory: Ch3Memory) -> Decision:
        if self.grain is None:
            return _NONE
        d = view.displacements
        if d.shape[0] == 0 or not self.grain.bad_links(d).any():
            return _NONE
        key = int(displacement_signature(view.neighbour_ids, d)[0])
        if key == memory.grain_key:
            if self._anchor_due(memory, key):
                return self._anchor(view, memory, key)
            return _NONE
        if np.hypot(*self._own_command(view, memory)) > float(self.options.stall_speed):
            return _NONE
        return self._stalled(view, memory, key)

    def _anchor_due(self, memory: Ch3Memory, key: int) -> bool:
        """Whether the robot's configuration has stood ``anchor_hold`` on its clock
        since its last grain run, and its anchor test has not run on it."""
        return (
            self.anchor_hold > 0
            and memory.anchor_key != key
            and memory.ticks - memory.grain_tick >= self.anchor_hold
        )

    def _anchor(self, view: LocalView, memory: Ch3Memory, key: int) -> Decision:
        """A neighbour alone in its phase that has not moved all along: hold it
        for an anchor (``ch3-scalable-anchored``), then the grain repair."""
        memory.anchor_key = key
        lone = self.grain.lone_still(view.displacements)
        if not lone.any():
            return _NONE
        d = view.displacements
        j = np.flatnonzero(lone)[int(np.argmin(np.hypot(*d[lone].T)))]
        memory.anchors = np.union1d(memory.anchors, view.neighbour_ids[j : j + 1].astype(np.int64))
        memory.grain = True
        got = self._grain_edges(view, memory)
        if got is None:
            return _NONE
        return self._store(memory, *got)

    def _quiet_rows(self, batch, rows, quiet, memories, workspace, out) -> None:
        if self.grain is None or batch.observer.size == 0:
            return
        n = batch.n
        check = np.zeros(n, dtype=bool)
        check[rows[quiet]] = True
        links = np.flatnonzero(check[batch.observer])  # only the checked rows' links
        bad = self.grain.bad_links(batch.displacements[links])
        bad_row = np.bincount(batch.observer[links[bad]], minlength=n) > 0
        cand = np.flatnonzero(quiet & bad_row[rows])
        if cand.size == 0:
            return
        stack = workspace.get("ch3-stall-edges", EdgeStack)
        obs, lrows, des = stack.match(batch)
        u = self.command_of(obs, batch.displacements[lrows] - des, n)
        speed = np.hypot(u[:, 0], u[:, 1])
        cand = cand[speed[rows[cand]] <= float(self.options.stall_speed)]
        if cand.size == 0:
            return
        keys = displacement_signature(batch.neighbour_ids, batch.displacements, batch.offsets)
        for idx in cand.tolist():
            i = int(rows[idx])
            if keys[i] != memories[i].grain_key:
                out[idx] = self._stalled(batch.view(i), memories[i], int(keys[i]))
            elif self._anchor_due(memories[i], int(keys[i])):
                out[idx] = self._anchor(batch.view(i), memories[i], int(keys[i]))

    def decide_batch(
        self, batch: ViewBatch, rows: np.ndarray, memories: list[Any], workspace: Workspace
    ) -> list[Decision] | None:
        """As :meth:`_Ch3Base.decide_batch`; with the grain repair, a stacked copy
        of the remembered edges (kept current here) gives every row's command
        for the stall test."""
        if self.grain is None:
            return super().decide_batch(batch, rows, memories, workspace)
        stack = workspace.get("ch3-stall-edges", EdgeStack)
        stack.update(batch.uid, workspace.changed, memories)
        out = super().decide_batch(batch, rows, memories, workspace)
        if out is not None:
            done = [int(rows[k]) for k, dec in enumerate(out) if dec.event != "none"]
            if done:
                stack.update(batch.uid, np.asarray(done, dtype=np.intp), memories)
        return out


class AnchoredOptions(PlusOptions):
    """``ch3-scalable-anchored`` options: the plus variant's, with an anchor hold."""

    anchor_hold: NonNegative = 3.0


@PROTOCOLS.register("ch3-scalable-anchored")
class ScalableAnchoredProtocol(ScalablePlusProtocol):
    """``ch3-scalable-plus`` that builds its lattice on a robot that cannot move (ours).

    The grain repair moves a robot only towards a phase that at least two of
    its neighbours share.  A robot whose motors have failed off the others'
    lattice is a phase of one: nobody joins it, and it cannot join them, so
    the lattice keeps a defect for good (the plus variant's failures under
    failed motors, docs/RELIABILITY.md).  Here a robot that is stalled with
    a bad link, and whose whole configuration (every sensed displacement,
    to 1 m) has stood unchanged for ``anchor_hold`` seconds on its own clock
    since its last grain run, looks for a neighbour that is alone in its
    phase (:meth:`~swarmshaper.protocols.ch3_grain.GrainRule.lone_still`).
    A working robot alone in a phase would have moved to join its
    neighbours; one that stood still that long is taken for stuck.  The
    robot then holds that neighbour (by its track label) for an *anchor*:
    while it tracks it, a phase holding an anchor wins its grain repair (it
    joins it, or stays in it), and the rest of the team follows the
    switched robots by the plus variant's rule.

    What it assumes beyond ``ch3-scalable-plus``: nothing more of the robot
    (it compares its own readings over time).  It can be wrong: a working
    robot that the grain repair has left alone and still is taken for an
    anchor too (then the team joins it, which is also a lattice), and two
    stopped robots of different phases cannot both be satisfied.
    """

    name = "ch3-scalable-anchored"
    Options = AnchoredOptions
