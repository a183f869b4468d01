"""``mse``: mean-shift exploration (Sun et al., Nature Communications 14, 3476, 2023).

The field's reference method for filling a shape (issue 19), ported from the
authors' MATLAB code (github.com/WindyLab/Shape-assembly-code, MIT licence
per its README; read at commit 5da27db) as that code does it, not as a
reading of the paper: docs/peers.md writes the algorithm out command by
command ([C0]-[C12], with the files and lines of the code) and lists every
place where the paper and the code differ.  No code is copied.  The target
is a ``region`` objective (:mod:`swarmshaper.objectives.region`).

What a robot knows
------------------
* **Its own position in the arena frame** (the ``localisation`` sensor).
  This is MSE's assumption beyond the thesis's robots, which only sense
  displacements: the authors' code negotiates the target pose and places the
  shape in one global frame (docs/peers.md, "What each robot knows").
* The displacements of its neighbours within the sensing range (2.5 m): the
  neighbour set ``Fcn_GetNeighborSet.m`` takes.
* What those neighbours broadcast over the engine's channel after their
  previous control phase (:attr:`MseProtocol.broadcast_values`, 8 floats):
  their beliefs of the target pose (position, its rate, heading, its rate)
  and their own velocity.  A message posted at step k is heard at step k + 1,
  which is exactly the authors' order: every command of step k uses the
  state at the start of step k (docs/peers.md, "One control step").  The
  neighbours' velocities travel as messages, not through the ``motion``
  sensor: that sensor gives ``dt (v_j(k-1) - v_i(k-1))``, the velocity of
  the step before, where the alignment term needs ``v_j(k)``.  The integer
  payload is empty (-1), so the views' ``neighbour_ids`` stay -1: nothing
  here needs to tell neighbours apart beyond their links.
* Its own memory: its beliefs, its velocity (the code's first-order lag
  keeps the velocity as state) and, for informed robots only, the target
  pose (``RegionFacts.informed_pose``, copied into their memories alone).
* The grey field, the cell size and ``r_avoid`` (the ``region`` objective's
  ``RegionFacts``, which every robot stores; the cell rule needs n).

One control step ([C1]-[C8], ``MainLoop.m:57-97``)
--------------------------------------------------
1. Negotiate the position and the heading ([C1], [C2];
   ``Fcn_NegotPositState.m``, ``Fcn_NegotOrientState.m``): finite-time
   consensus with exponent 0.8, tracking for the informed robots, the
   neighbours' mean belief rate for the others, one-step-lagged Euler, the
   heading rate clamped to pi/2.
2. Place the shape at the *new* beliefs and find the robot's cell
   ([C0], ``TransGoalToLocal``: MATLAB ``round``, halves away from zero).
3. Shape entering [C3] (``Fcn_CalEnteringCmd.m``): towards the nearest darker
   cell in a window of ``ceil(v_max dt / cell) + 3`` cells, or, on white or
   off the image, the nearest non-white cell of the image (a KD-tree over
   those cells, built once: the same cell as the code's whole-image scan).
4. Shape exploring [C4], [C5] (``Fcn_CalExplorationCmd.m``): the
   cosine-kernel means of the black cells, and of the black cells no
   neighbour occupies, within the ``ceil(r_sense / cell)``-cell window.
5. Interaction [C6] (``Fcn_CalInteractionCmd.m``): avoidance within
   ``r_avoid`` and velocity alignment.
6. Saturate at ``v_max`` and lag [C7], [C8] (``Lib_UpdateFunctions.m``): the
   robot moves with its *previous* velocity, ``x <- x + dt v``, and keeps
   ``v <- 0.9 v + 0.1 sat(u)``.

Per robot the work is bounded by its neighbourhood and its windows (the
``(2 rho_s + 1)^2`` exploring cells and ``(2 w + 1)^2`` entering cells), plus
a logarithmic KD-tree query off the shape; the authors' code builds an
image-sized array per robot per step.  Every row reads its own links, its own
row of ``pose`` and ``memories[i]``; the arrays are vectorised across robots
(batch axis first), in chunks that bound the memory.

The start
---------
Which robots are informed (``ceil(informed n)``, a uniform subset, as
``Lib_InitialFunctions.m:25, 31``) and the initial heading beliefs (uniform
on [0, 2 pi) minus their mean, ``Lib_ShapeFunctions.m:50-53``) are drawn
from the run's seed (:meth:`MseProtocol.deploy`, a stream of its own);
velocities start at 0.  The options ``informed_robots``,
``initial_headings`` and ``initial_velocities`` give them instead, so that a
start recorded from the authors' code replays exactly (with ``[robots]
init = "positions"``).  The position belief starts at the robot's own
position and its rate at 0 (the code's start).  A robot that joins later is
uninformed, with heading belief 0 and velocity 0, unless the options name it.
With ``negotiate = false`` every robot knows the pose: its beliefs start
there and the consensus leaves them there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np
from pydantic import AfterValidator, Field, model_validator
from scipy.spatial import cKDTree

from swarmshaper.engine.brain import Brain, BrainContext, Workspace
from swarmshaper.engine.localview import LocalView, ViewBatch
from swarmshaper.errors import InputError
from swarmshaper.options import Finite, NonNegative, Positive, StrictModel
from swarmshaper.protocols.base import PROTOCOLS

__all__ = ["MseMemory", "MseOptions", "MseProtocol", "N_VALUES"]

#: what a robot broadcasts: belief position (2), its rate (2), belief heading,
#: its rate, own velocity (2)
N_VALUES = 8
#: at most this many window cells are held at once (robots x cells), to bound memory
_CHUNK_CELLS = 262_144
_CORNER_SIGNS = np.array([1.0, -1.0, -1.0, 1.0])
#: Taylor coefficients of cos in powers of v^2, to v^22: on [0, pi / 2] the remainder
#: is below 1e-19, so the kernel below is libm's to a few units in the last place
_COS_TAYLOR = tuple((-1) ** k / math.factorial(2 * k) for k in range(12))


def _fraction(v: float) -> float:
    if not 0.0 < v <= 1.0:
        raise ValueError(f"must be in (0, 1], got {v:g}")
    return v


class MseOptions(StrictModel):
    """``mse`` options (``[protocol_options]``); the defaults are the authors'.

    Attributes
    ----------
    informed
        Fraction of the starting team told the target pose, in (0, 1]:
        ``ceil(informed n)`` robots (the code: ``ceil(n / 5)``).
    informed_robots
        The informed robots' uids instead of a random draw (replays); not
        with an explicit ``informed``.
    initial_headings
        Every robot's initial heading belief (rad), one per uid of the run
        (joiners included), instead of the code's random draw.
    initial_velocities
        Every robot's initial velocity ``[vx, vy]`` (m/s), one per uid,
        instead of 0.
    max_speed
        ``v_max`` (m/s), the saturation of the command (``vel_max``).
    safe_range
        ``r_safe`` (m): defined by the code and used nowhere; accepted and
        recorded, it changes nothing (docs/peers.md, row 4).
    consensus_gain, consensus_exponent, tracking_gain, max_turn_rate
        kappa_c, alpha, kappa_t, omega_max of the negotiation [C1], [C2].
    entering_gain
        kappa_e of [C3].
    fill_gain, explore_gain
        kappa_f, kappa_m of [C4], [C5].
    avoid_gain, align_gain
        kappa_a, kappa_v of [C6].
    lag
        beta of [C8]: ``v <- beta sat(u) + (1 - beta) v``.
    """

    informed: Annotated[float, AfterValidator(_fraction)] = 0.2
    informed_robots: list[Annotated[int, Field(ge=0)]] | None = None
    initial_headings: list[Finite] | None = None
    initial_velocities: list[Annotated[list[Finite], Field(min_length=2, max_length=2)]] | None = (
        None
    )
    max_speed: Positive = 5.0
    safe_range: NonNegative = 0.35
    consensus_gain: NonNegative = 1.6
    consensus_exponent: Positive = 0.8
    tracking_gain: NonNegative = 3.0
    max_turn_rate: Positive = math.pi / 2
    entering_gain: NonNegative = 10.0
    fill_gain: NonNegative = 5.0
    explore_gain: NonNegative = 15.0
    avoid_gain: NonNegative = 25.0
    align_gain: NonNegative = 1.0
    lag: Annotated[float, Field(gt=0.0, le=1.0)] = 0.1

    @model_validator(mode="after")
    def _check(self) -> MseOptions:
        if self.informed_robots is not None:
            if "informed" in self.model_fields_set:
                raise ValueError("give either informed (a fraction) or informed_robots, not both")
            if not self.informed_robots:
                raise ValueError("informed_robots: name at least one robot")
            if len(set(self.informed_robots)) != len(self.informed_robots):
                raise ValueError("informed_robots: a robot is named twice")
        return self


@dataclass(eq=False)
class MseMemory:
    """One robot's memory.

    Attributes
    ----------
    state
        ``(8,)``: belief position (2), its rate (2), belief heading, its
        rate, own velocity (2) -- what it broadcasts.
    target
        ``(x, y, heading)`` of the shape for an informed robot, else None.
    """

    state: np.ndarray
    target: tuple[float, float, float] | None


def _raised_cosine(dd: np.ndarray, rho: float) -> np.ndarray:
    """``(1 + cos(pi dd / rho)) / 2`` where ``dd <= rho``, else 0 (``CalWeightFunction``).

    Computed as ``cos(pi dd / (2 rho))^2`` by a Horner polynomial in place: the same
    values to 5e-16 (absolute), twice as fast as ``np.cos`` on float64 arrays.
    """
    v = dd * (math.pi / (2.0 * rho))
    v *= v
    c = v * _COS_TAYLOR[-1]
    c += _COS_TAYLOR[-2]
    for a in _COS_TAYLOR[-3::-1]:
        c *= v
        c += a
    c *= c
    c *= dd <= rho
    return c


def _mround(x: np.ndarray) -> np.ndarray:
    """MATLAB's ``round``: halves away from zero."""
    return np.copysign(np.floor(np.abs(x) + 0.5), x)


@PROTOCOLS.register("mse")
class MseProtocol(Brain):
    """Mean-shift exploration, vectorised across robots (module docstring)."""

    name = "mse"
    Options = MseOptions
    objective = "region"
    payload = "none (the beliefs travel as values)"
    broadcast_values = N_VALUES
    sensors = ("localisation",)

    def __init__(self, context: BrainContext, options: StrictModel | None = None) -> None:
        super().__init__(context, options)
        facts = context.objective
        if facts is None or not hasattr(facts, "grey"):
            raise InputError("protocol", "mse fills a region: it needs a region objective")
        o = self.options
        self.grey = facts.grey
        self.rows, self.cols = self.grey.shape
        self.cell = float(facts.cell)
        self.r_avoid = float(facts.avoid_range)
        self.r_sense = float(context.sensing_range)
        self.dt = float(context.dt)
        # the code's centre indices from 1 (Lib_ShapeFunctions.m:65-66)
        self.c0 = math.ceil(self.cols / 2)
        self.r0 = math.ceil(self.rows / 2)
        # window half-widths in cells (Fcn_CalEnteringCmd.m:36-37, Fcn_CalExplorationCmd.m:28-29)
        self.w_enter = math.ceil(o.max_speed * self.dt / self.cell) + 3
        self.rho_o = max(1, math.floor(max(self.r_avoid / 2, 2 * context.radius) / self.cell))
        self.rho_s = math.ceil(self.r_sense / self.cell)
        self.rho = self.rho_s * self.cell
        # the non-white cells, for the entering target off the shape: centres in the
        # shape's frame (the code's X, Y of InitFormShape)
        r, c = np.nonzero(self.grey < 1.0)
        self._nw_rc = np.column_stack([r, c])
        self._nw_tree = cKDTree(np.column_stack(self._local_xy(r, c)))
        self._informed_pose = facts.pose if facts.pose is not None else facts.informed_pose
        self._everyone_knows = facts.pose is not None
        self._deployed: dict[int, tuple[bool, float, float, float]] = {}
        self._black_pad: np.ndarray | None = None

    @classmethod
    def check_team(cls, options: MseOptions, n_uids: int) -> None:
        """The robots and values the options name fit the run's uids."""
        for u in options.informed_robots or ():
            if u >= n_uids:
                raise InputError(
                    "protocol_options.informed_robots",
                    f"robot {u} is not in the team (its uids are 0..{n_uids - 1})",
                )
        for key in ("initial_headings", "initial_velocities"):
            v = getattr(options, key)
            if v is not None and len(v) != n_uids:
                raise InputError(
                    f"protocol_options.{key}",
                    f"{len(v)} values for {n_uids} robots (one per uid, joiners included)",
                )

    # -- geometry ([C0]) ------------------------------------------------------------
    def _local_xy(self, r: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Shape-frame centres (m) of the cells ``(r, c)`` (from 0): the code's
        ``x = (c - c0) cell``, ``y = (R + 1 - r - r0) cell`` with indices from 1."""
        return (c + 1 - self.c0) * self.cell, (self.rows - r - self.r0) * self.cell

    def _cells(
        self, p: np.ndarray, bp: np.ndarray, bh: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(m,)`` row and column (from 0, possibly off the grid) of points ``p`` in
        placements ``(bp, bh)``, as ``TransGoalToLocal`` computes them."""
        dx = p[:, 0] - bp[:, 0]
        dy = p[:, 1] - bp[:, 1]
        dist = np.sqrt(dx * dx + dy * dy)
        phi = np.arctan2(dy, dx) - bh
        # wrapped once into [-pi, pi], as the code does
        phi = np.where(phi > np.pi, phi - 2 * np.pi, phi)
        phi = np.where(phi < -np.pi, phi + 2 * np.pi, phi)
        a = _mround(dist * np.cos(phi) / self.cell).astype(np.int64)
        b = _mround(dist * np.sin(phi) / self.cell).astype(np.int64)
        col = a + self.c0 - 1
        row = self.rows - (b + self.r0)
        return row, col

    def _world(
        self, r: np.ndarray, c: np.ndarray, bp: np.ndarray, cb: np.ndarray, sb: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """World centres of cells ``(r, c)`` in placements with centre ``bp`` (``(m, 2)``
        broadcast against ``r``) and heading cosines/sines ``cb, sb`` (GetDynFormation)."""
        x, y = self._local_xy(r, c)
        return x * cb - y * sb + bp[..., 0], x * sb + y * cb + bp[..., 1]

    def _grey_of(self, row: np.ndarray, col: np.ndarray) -> np.ndarray:
        ok = (row >= 0) & (row < self.rows) & (col >= 0) & (col < self.cols)
        g = np.ones(row.shape)
        g[ok] = self.grey[row[ok], col[ok]]
        return g

    # -- the start ------------------------------------------------------------------
    def deploy(self, uids: np.ndarray, rng: np.random.Generator) -> None:
        """Draw who is informed, and the initial heading beliefs, as the code does
        (``Lib_InitialFunctions.m:25, 31``; ``Lib_ShapeFunctions.m:50-53``), in its
        order; the options' explicit values replace the draws."""
        o = self.options
        uids = np.asarray(uids, dtype=np.int64)
        n = uids.size
        # ceil of a product that is an integer in exact arithmetic (0.2 * 50)
        k = min(n, math.ceil(o.informed * n - 1e-9)) if n else 0
        chosen = np.sort(rng.choice(n, size=k, replace=False)) if n else np.empty(0, np.int64)
        heads = rng.uniform(0.0, 2 * np.pi, n)
        heads = heads - heads.mean() if n else heads
        informed = np.zeros(n, dtype=bool)
        informed[chosen] = True
        dep: dict[int, tuple[bool, float, float, float]] = {}
        for i, u in enumerate(uids.tolist()):
            dep[u] = (bool(informed[i]), float(heads[i]), 0.0, 0.0)
        self._deployed = dep

    def init_memory(self, view: LocalView) -> MseMemory:
        """Robot ``view.own_id``'s beliefs at its start, from its own pose and what it
        was told before deployment."""
        o = self.options
        u = int(view.own_id)
        informed, head, vx, vy = self._deployed.get(u, (False, 0.0, 0.0, 0.0))
        if o.informed_robots is not None:
            informed = u in o.informed_robots
        if o.initial_headings is not None and u < len(o.initial_headings):
            head = float(o.initial_headings[u])
        if o.initial_velocities is not None and u < len(o.initial_velocities):
            vx, vy = (float(v) for v in o.initial_velocities[u])
        pose = getattr(view, "pose", None)
        if pose is None:
            raise ValueError("mse reads the localisation sensor")
        state = np.array([pose[0], pose[1], 0.0, 0.0, head, 0.0, vx, vy])
        if self._everyone_knows:
            # negotiate = false: every robot is told the pose and believes it already
            p = self._informed_pose
            state[[0, 1, 4]] = p
            return MseMemory(state, tuple(p))
        return MseMemory(state, tuple(self._informed_pose) if informed else None)

    def values(self, memories: list[Any]) -> np.ndarray:
        if not memories:
            return np.full((0, N_VALUES), np.nan)
        gone = np.full(N_VALUES, np.nan)
        rows = [gone if m is None else m.state for m in memories]
        return np.concatenate(rows).reshape(len(memories), N_VALUES)

    # -- one step -------------------------------------------------------------------
    def control(self, batch: ViewBatch, memories: list[Any], workspace: Workspace) -> np.ndarray:
        """``(n, 2)`` velocities; row i reads its own links, its row of ``pose`` and
        ``memories[i]`` only, and updates ``memories[i]``."""
        n = batch.n
        if n == 0:
            return np.zeros((0, 2))
        o = self.options
        dt = self.dt
        pose = batch.extra.get("pose")
        heard = batch.extra.get("heard")
        if pose is None or heard is None:
            raise ValueError("mse reads the localisation sensor and its neighbours' values")
        live = np.array([m is not None for m in memories])
        zero = np.zeros(N_VALUES)
        state = np.concatenate([zero if m is None else m.state for m in memories])
        state = state.reshape(n, N_VALUES)
        target = np.zeros((n, 3))
        informed = np.array([m is not None and m.target is not None for m in memories])
        for i in np.flatnonzero(informed).tolist():
            target[i] = memories[i].target
        p = pose[:, :2]
        bp, bv = state[:, 0:2], state[:, 2:4]
        bh, bw = state[:, 4], state[:, 5]
        vel = state[:, 6:8]
        obs = batch.observer
        d = batch.displacements  # p_j - p_i
        deg = np.bincount(obs, minlength=n)
        # a neighbour not heard yet (just joined) takes no part in the consensus or the
        # alignment; it is still avoided and still occupies cells
        known = ~np.isnan(heard[:, 0])
        ko, kh = obs[known], heard[known]
        kdeg = np.bincount(ko, minlength=n)
        mk = np.maximum(1, kdeg).astype(float)

        def link_sum(vals: np.ndarray, o_: np.ndarray = ko) -> np.ndarray:
            if vals.ndim == 1:
                return np.bincount(o_, weights=vals, minlength=n)
            return np.column_stack(
                [np.bincount(o_, weights=vals[:, j], minlength=n) for j in range(vals.shape[1])]
            )

        def sig(x: np.ndarray) -> np.ndarray:
            return np.sign(x) * np.abs(x) ** o.consensus_exponent

        # [C1] position negotiation (Fcn_NegotPositState.m)
        e = link_sum(bp[ko] - kh[:, 0:2]) / mk[:, None]
        up = -o.consensus_gain * sig(e)
        up += np.where(
            informed[:, None],
            o.tracking_gain * (target[:, 0:2] - bp),  # + the reference rate, 0 here
            link_sum(kh[:, 2:4]) / mk[:, None],
        )
        bp_new = bp + dt * bv
        bv_new = up
        # [C2] heading negotiation (Fcn_NegotOrientState.m): no angle wrapping
        eh = link_sum(bh[ko] - kh[:, 4]) / mk
        uh = -o.consensus_gain * sig(eh)
        uh += np.where(informed, o.tracking_gain * (target[:, 2] - bh), link_sum(kh[:, 5]) / mk)
        uh = np.clip(uh, -o.max_turn_rate, o.max_turn_rate)
        bh_new = bh + dt * bw
        bw_new = uh

        # [C0] the robot's own cell in its own (new) placement
        row, col = self._cells(p, bp_new, bh_new)
        g = self._grey_of(row, col)
        cb, sb = np.cos(bh_new), np.sin(bh_new)
        u = self._entering(p, row, col, g, bp_new, cb, sb) + bv_new
        u += self._exploring(p, row, col, bp_new, bh_new, cb, sb, obs, d)

        # [C6] interaction (Fcn_CalInteractionCmd.m): the push has size (r_avoid - d) / d
        dist = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            f = np.where(dist > 0, np.maximum(self.r_avoid - dist, 0.0) / (dist * dist), 0.0)
        m_all = np.maximum(1, deg).astype(float)
        u += o.avoid_gain * link_sum(-d * f[:, None], obs)
        u -= o.align_gain * link_sum(vel[ko] - kh[:, 6:8]) / m_all[:, None]

        # [C7] saturation, [C8] the lag: move with the old velocity, keep the new one
        speed = np.sqrt(u[:, 0] * u[:, 0] + u[:, 1] * u[:, 1])
        over = speed > o.max_speed
        u[over] *= (o.max_speed / speed[over])[:, None]
        command = vel.copy()
        vel_new = o.lag * u + (1.0 - o.lag) * vel
        new = np.column_stack([bp_new, bv_new, bh_new, bw_new, vel_new])
        for m, row in zip(memories, new, strict=True):
            if m is not None:
                m.state[:] = row
        command[~live] = 0.0
        return command

    def _entering(
        self,
        p: np.ndarray,
        row: np.ndarray,
        col: np.ndarray,
        g: np.ndarray,
        bp: np.ndarray,
        cb: np.ndarray,
        sb: np.ndarray,
    ) -> np.ndarray:
        """[C3] ``(n, 2)`` ``kappa_e g (q - p) / |q - p|``, without the belief rate.

        ``p`` ``(n, 2)`` own positions; ``row``, ``col`` ``(n,)`` own cells and
        ``g`` ``(n,)`` their grey levels, in the robot's own placement ``bp``
        ``(n, 2)`` with heading cosines and sines ``cb``, ``sb`` ``(n,)``.
        """
        n = p.shape[0]
        q = np.empty((n, 2))
        out = g >= 1.0
        if out.any():
            # on white or off the image: the nearest non-white cell of the image
            # (GetLocalTargetOut); in the shape's frame, where distances are the same
            dx = p[out, 0] - bp[out, 0]
            dy = p[out, 1] - bp[out, 1]
            lx = cb[out] * dx + sb[out] * dy
            ly = -sb[out] * dx + cb[out] * dy
            _, j = self._nw_tree.query(np.column_stack([lx, ly]))
            rc = self._nw_rc[j]
            qx, qy = self._world(rc[:, 0], rc[:, 1], bp[out], cb[out], sb[out])
            q[out, 0], q[out, 1] = qx, qy
        # a robot on a black cell (g = 0) has no darker cell, and its term is
        # multiplied by g = 0 anyway: only the ramp needs the window search
        q[g <= 0.0] = p[g <= 0.0]
        ins = np.flatnonzero(~out & (g > 0.0))
        if ins.size:
            # the nearest darker cell of the window (GetLocalTargetIn); column-major
            # order of the window, so that argmin's first minimum is the code's
            w = self.w_enter
            dc, dr = np.meshgrid(np.arange(-w, w + 1), np.arange(-w, w + 1), indexing="ij")
            dr, dc = dr.ravel(), dc.ravel()
            rr = row[ins, None] + dr[None, :]
            cc = col[ins, None] + dc[None, :]
            ok = (rr >= 0) & (rr < self.rows) & (cc >= 0) & (cc < self.cols)
            inner = self.grey[np.clip(rr, 0, self.rows - 1), np.clip(cc, 0, self.cols - 1)]
            gv = np.where(ok, inner, 2.0)
            valid = ok & (gv < g[ins, None])
            wx, wy = self._world(rr, cc, bp[ins, None, :], cb[ins, None], sb[ins, None])
            ddx = wx - p[ins, 0:1]
            ddy = wy - p[ins, 1:2]
            dd = np.sqrt(ddx * ddx + ddy * ddy)
            # a distance of exactly 0 is the code's "invalid" mark
            dd = np.where(valid & (dd != 0), dd, np.inf)
            k = np.argmin(dd, axis=1)
            none = ~np.isfinite(dd[np.arange(ins.size), k])
            # no darker cell: the code's index falls on the window's first cell
            first = np.argmax(ok, axis=1)
            k = np.where(none, first, k)
            q[ins, 0] = wx[np.arange(ins.size), k]
            q[ins, 1] = wy[np.arange(ins.size), k]
        v = q - p
        nv = np.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1])
        nv = np.where(nv == 0, 1.0, nv)
        out_v = self.options.entering_gain * v * (g / nv)[:, None]
        out_v[g <= 0.0] = 0.0
        return out_v

    def _exploring(
        self,
        p: np.ndarray,
        row: np.ndarray,
        col: np.ndarray,
        bp: np.ndarray,
        bh: np.ndarray,
        cb: np.ndarray,
        sb: np.ndarray,
        obs: np.ndarray,
        d: np.ndarray,
    ) -> np.ndarray:
        """[C4] + [C5] ``(n, 2)``: ``kappa_f (f - p) + kappa_m (m - p)``, in chunks of robots.

        As :meth:`_entering`, plus ``bh`` ``(n,)`` the belief headings, ``obs``
        ``(E,)`` the observer of each link and ``d`` ``(E, 2)`` its sensed
        displacement: each robot marks its own neighbours' blocks, located in its
        own placement.

        The window is a square of cells in the robot's own placement, so distances
        and means are taken in the shape's frame, where the cell centres separate
        into a column coordinate and a row coordinate (a turn and a shift keep
        distances and map weighted means to weighted means); the means are then
        placed in the world.
        """
        n = p.shape[0]
        o = self.options
        s = self.rho_s
        size = 2 * s + 1
        off = np.arange(-s, s + 1)
        # neighbours' cells in each observer's own placement (j located in i's frame)
        pj = p[obs] + d
        rj, cj = self._cells(pj, bp[obs], bh[obs])
        # the robot in its own placement's frame
        ex = p[:, 0] - bp[:, 0]
        ey = p[:, 1] - bp[:, 1]
        lx = cb * ex + sb * ey
        ly = -sb * ex + cb * ey
        black_pad, pad = self._black_padded()
        rp, cp = black_pad.shape
        black_flat = black_pad.ravel()
        out = np.zeros((n, 2))
        starts = np.searchsorted(obs, np.arange(n + 1))
        chunk = max(1, _CHUNK_CELLS // (size * size))
        for a in range(0, n, chunk):
            b = min(n, a + chunk)
            m = b - a
            rr = row[a:b, None] + off[None, :]  # (m, size) window rows
            cc = col[a:b, None] + off[None, :]  # (m, size) window columns
            # black cells of the window; off the image, the padding's (none)
            rpi = np.clip(rr + pad, 0, rp - 1)
            cpi = np.clip(cc + pad, 0, cp - 1)
            black = black_flat.take(rpi[:, :, None] * cp + cpi[:, None, :])
            # occupied cells: each neighbour's block of half-width rho_o, marked on a
            # difference array of the window and summed
            la, lb = starts[a], starts[b]
            side = size + 1
            if lb > la:
                li = obs[la:lb] - a
                base_r = row[obs[la:lb]] - s
                base_c = col[obs[la:lb]] - s
                r1 = np.maximum(rj[la:lb] - self.rho_o - base_r, 0)
                r2 = np.minimum(rj[la:lb] + self.rho_o - base_r, size - 1)
                c1 = np.maximum(cj[la:lb] - self.rho_o - base_c, 0)
                c2 = np.minimum(cj[la:lb] + self.rho_o - base_c, size - 1)
                hit = (r1 <= r2) & (c1 <= c2)
                li, r1, r2, c1, c2 = li[hit], r1[hit], r2[hit], c1[hit], c2[hit]
                # the four corners of each block, counted by one bincount (np.add.at
                # is several times slower)
                base = li * (side * side)
                corners = np.concatenate(
                    [
                        base + r1 * side + c1,
                        base + r1 * side + c2 + 1,
                        base + (r2 + 1) * side + c1,
                        base + (r2 + 1) * side + c2 + 1,
                    ]
                )
                signs = np.repeat(_CORNER_SIGNS, li.size)
                occ = np.bincount(corners, weights=signs, minlength=m * side * side)
                # the 2-D prefix sum of the difference array, as two products with a
                # triangle of ones (exact on these small whole numbers; a cumsum along
                # the short axes is several times slower)
                tri = self._prefix_triangle(size)
                occupied = (tri @ occ.reshape(m, side, side)) @ tri.T > 0.5
                free = black & ~occupied
            else:
                free = black
            # window centres in the shape's frame: x by column, y by row
            x = (cc + 1 - self.c0) * self.cell
            y = (self.rows - rr - self.r0) * self.cell
            dx = x - lx[a:b, None]
            dy = y - ly[a:b, None]
            dd = np.sqrt(dy[:, :, None] ** 2 + dx[:, None, :] ** 2)
            # CalWeightFunction: (1 + cos(pi d / rho)) / 2 within rho
            k = _raised_cosine(dd, self.rho)
            pa = p[a:b]
            for mask, gain in ((black, o.fill_gain), (free, o.explore_gain)):
                wk = k * mask
                tw = wk.sum(axis=(1, 2))
                mx = np.einsum("mrc,mc->m", wk, x)
                my = np.einsum("mrc,mr->m", wk, y)
                has = tw > 0
                safe = np.where(has, tw, 1.0)
                mx /= safe
                my /= safe
                tx = mx * cb[a:b] - my * sb[a:b] + bp[a:b, 0]
                ty = mx * sb[a:b] + my * cb[a:b] + bp[a:b, 1]
                tx = np.where(has, tx, pa[:, 0])
                ty = np.where(has, ty, pa[:, 1])
                out[a:b, 0] += gain * (tx - pa[:, 0])
                out[a:b, 1] += gain * (ty - pa[:, 1])
        return out

    @staticmethod
    def _prefix_triangle(size: int) -> np.ndarray:
        """``(size, size + 1)``: row i sums entries 0..i (a prefix sum as a product)."""
        return np.tril(np.ones((size, size + 1)))

    def _black_padded(self) -> tuple[np.ndarray, int]:
        """The black cells with a border of outside cells wider than the window, built
        once: a window index clipped into the border reads outside, as off the image."""
        if self._black_pad is None:
            pad = self.rho_s + 1
            self._black_pad = np.pad(self.grey == 0.0, pad, constant_values=False)
        return self._black_pad, self.rho_s + 1
