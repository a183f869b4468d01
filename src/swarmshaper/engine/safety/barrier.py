"""Decentralised barrier certificates for two-wheeled robots (a projection-point QP).

The formulation is that of the unicycle barrier certificates of the
Robotarium's ``rps`` library (``create_uni_barrier_certificate_with_boundary``),
made decentralised: each robot solves its own two-variable QP from its own
view.

Projection point.  A two-wheeled robot at ``x`` with heading ``th`` is not
a single integrator, but the point ``p = x + l e`` a distance ``l`` ahead of
the axle is (``e = [cos th, sin th]``, ``e_perp = [-sin th, cos th]``)::

    pdot = [[cos th, -l sin th], [sin th, l cos th]] [v, omega]      (1)

so ``v = e . u`` and ``omega = e_perp . u / l`` for ``u = pdot``.  The wheel
command ``[v_l, v_r]`` of (6.1) is ``v = (v_l + v_r) / 2``,
``omega = (v_r - v_l) / b`` (``b`` the wheel base; heading counter-clockwise,
a faster right wheel turns the robot left), and back
``v_l = v - omega b / 2``, ``v_r = v + omega b / 2``.

Obstacles.  Robot i senses the displacements ``c`` from its body centre to
the body centres of the robots within the avoidance range R' (followers and
leaders alike) and to the nearest point of each wall within R'.  It does not
know another robot's heading, hence not its projection point, so each
obstacle point ``c`` is taken as seen from i's *own* projection point,
``d = c - l e``, with the safety distance enlarged by ``l``:
``D = r_i + r_j + margin + l`` for a robot, ``D = r_i + margin + l`` for a
wall point, and::

    h = |d|^2 - D^2.                                                 (2)

``h >= 0`` keeps the bodies apart: ``|c| >= |d| - l >= D - l`` (triangle
inequality), the sum of radii plus the margin.  (The centralised ``rps``
form enlarges the distance by ``2 l`` and compares the two projection
points; with the other's heading unknown we compare i's projection point
with the other's centre, hence ``l`` once.)

Constraints.  With the obstacle still, ``hdot = -2 d . u``; the barrier
condition ``hdot >= -gamma h`` is::

    2 d . u <= s gamma h                                             (3)

with share ``s = 1/2`` for a robot (the pairwise constraint is shared: each
robot takes half of it, the decentralised split of the centralised
``-2 d_ij^T (u_i - u_j) <= gamma h_ij``, whose ``d_ij = x_i - x_j`` is our
``-d``) and ``s = 1`` for a wall point (walls do not move).  The split is
exact when both robots of a pair see the same pair of points; here each
sees the other's centre, so it is the usual decentralised reading, not a
proof.  The speed bound on ``u`` is the wheel limit itself, four linear
rows ``|e . u -+ (b / 2 l) e_perp . u| <= v_max`` (``|v_l|, |v_r| <= v_max``
by (1)).  The QP is::

    minimise |u - u_nom|^2  subject to (3) for every obstacle and the wheel rows,   (4)

``u_nom`` the brain's command by (1) (first scaled into the wheel limit
the way the plant scales it, same factor on both wheels).  A robot with no
obstacle within R', or whose nominal already satisfies every row, keeps its
command as it is (the QP's answer would be ``u_nom``); otherwise ``u`` is
mapped back to wheels and clipped to the wheel limit.  (4) can be
infeasible: a robot already inside ``D`` of two obstacles (a random start
in an arena's corner, where the projection allowance ``l`` puts it inside
``D`` of both walls), for which the recovery rate ``gamma |h|`` asks more
than the wheel limit gives.  With ``relax`` (default) it is solved again
with every (3) relaxed to ``hdot >= 0`` ("come no nearer", which ``u = 0``
satisfies), so the robot still backs out as its brain wants; without it,
or if that fails too, the robot brakes, wheels to 0.  Both are counted in
:attr:`BarrierCertificates.stats` (``relaxed``, ``infeasible``).  Braking
for ever was what happened at the corner start of seed 4 of Section 5.7's
Scenario 1 before ``relax``: the follower never moved.

The guard.  (3) is a continuous-time condition on the projection point, and
a pair's split is a reading, not a proof: the relaxed QP and the other
robot's unknown heading let centres close inside ``2 r + margin``, and the
arc the plant drives in one step is not ``u dt``.  So after (4), and whatever
``relax`` did, each robot cuts its own command so that over one step of the
plant (6.1) its *centre* displacement ``delta`` closes on no obstacle within
R' by more than its share of the gap::

    n . delta <= beta = s max(|c| - S, 0),                           (5)

``n = c / |c|``, ``S = r_i + r_j + margin`` for a robot (``s = 1/2``) and
``r_i + margin`` for a wall point (``s = 1``).  For a pair, ``|c'| >= n . c'
= |c| - n . delta_i - n_ji . delta_j`` (``|.|`` is convex), so if both robots
keep (5) the centre distance after the step is at least ``min(|c|, S)``: a
pair at or inside ``S`` comes no nearer, one outside does not cross it; a
wall's distance changes by exactly ``n . delta``.  (5) is kept exactly on
the plant's step: with wheels ``[v_l, v_r]`` held for ``dt`` the centre moves
along the chord ``delta = v dt sinc(theta / 2) [cos m, sin m]``, ``theta =
dt (v_l - v_r) / b``, ``m = th - theta / 2`` ((6.1), after the plant's own
scaling into the wheel limit), which for a fixed turn ``v_r - v_l`` is linear
in the forward speed ``v``.  Each row of (5) is then a bound on ``v``, all of
them an interval that holds 0 (``beta >= 0``)::

    v <- clip(v, lo, hi),  keeping v_r - v_l,                        (6)

always feasible: turning on the spot moves no centre, and a smaller ``|v|``
with the same turn stays within the wheel limit.  A robot whose command
keeps (5) is not changed; :attr:`BarrierCertificates.stats` counts the cut
ones (``guarded``).  By induction the centre distance of every pair that
both run the stage stays at least ``min(S, its start)`` and every centre at
least ``min(r + margin, its start)`` from every wall, as long as the plant
runs the command as given: an increment limit (``max_wheel_change``) that
binds, a dead zone, a delay or a motor failure can break it, and so can a
neighbour that does not run the stage (a path leader: ``scenario_safety =
False``) or an obstacle further than R' that comes within ``S`` in one step
(``R' - S`` must exceed twice the step length ``v_max dt``).  ``guard =
false`` turns it off (the stage as it was, for comparisons).

Solvers (``solver``): ``"exact-2d"`` solves every robot's (4) in closed form
by enumeration of the active set (the optimum of a strictly convex QP in two
variables is the unconstrained minimum, a projection on one row's line or the
vertex of two rows; the feasible candidate nearest ``u_nom`` is the optimum),
vectorised over robots with each robot's rows padded to the largest count in
the step; ``"daqp-direct"`` calls DAQP's own ``daqp.solve``; ``"daqp"``,
``"quadprog"``, ``"osqp"`` and ``"clarabel"`` go through
``qpsolvers.solve_qp``.  All give the same ``u`` within their tolerances
(tests/test_barrier.py); docs/PERFORMANCE.md compares their costs.  Only
``exact-2d`` and the DAQP ones come with swarmshaper: a scenario naming
another that is not installed is refused when it loads, with the command
that installs it (:meth:`BarrierCertificates.check_setup`), as are point
robots without an explicit ``range`` and ``projection`` and robots without
wheels.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any, Literal

import numpy as np

from swarmshaper.engine.safety import SAFETY, SafetyStage
from swarmshaper.options import NonNegative, Positive, StrictModel

__all__ = [
    "BarrierCertificates",
    "BarrierOptions",
    "nominal_u",
    "SOLVER_PACKAGES",
    "qp_solver",
    "solve_exact_2d",
    "solver_problem",
    "u_to_wheels",
]

_TINY = 1e-12
#: a row holds when ``a . u <= b + _FEAS_TOL (1 + |b|)`` (rows are unit normals)
_FEAS_TOL = 1e-9
#: largest batch of robots solved at once by ``exact-2d`` (bounds the memory)
_CHUNK = 256

Solver = Literal["exact-2d", "daqp-direct", "daqp", "quadprog", "osqp", "clarabel"]


class BarrierOptions(StrictModel):
    """``range``: the avoidance range R' (m; default four body radii, as the
    cones); ``margin`` (m) added to the sum of radii; ``gamma`` (1/s): the
    barrier gain of (3); ``projection``: l (m; default half the body radius);
    ``solver``: the QP solver (module docstring); ``borders``: avoid the walls
    the ``borders`` sensor reports; ``relax``: when (4) is infeasible, solve it
    again with every (3) relaxed to ``hdot >= 0`` (come no nearer) instead of
    braking at once (false: the strict reading, brake); ``guard``: the exact
    one-step guard (module docstring, "The guard") after the QP (false: the QP
    alone, the stage as it was before the guard, for comparison only)."""

    range: Positive | None = None
    margin: NonNegative = 0.0
    gamma: Positive = 2.0
    projection: Positive | None = None
    solver: Solver = "exact-2d"
    borders: bool = True
    relax: bool = True
    guard: bool = True


def nominal_u(
    wheels: np.ndarray, e: np.ndarray, wheel_base: float, projection: float
) -> np.ndarray:
    """``(n, 2)`` projection-point velocities (1) of wheel commands ``(n, 2)``.

    ``e`` ``(n, 2)`` are the unit headings.
    """
    v = 0.5 * (wheels[:, 0] + wheels[:, 1])
    omega = (wheels[:, 1] - wheels[:, 0]) / wheel_base
    lw = projection * omega
    return np.stack([v * e[:, 0] - lw * e[:, 1], v * e[:, 1] + lw * e[:, 0]], axis=1)


def u_to_wheels(u: np.ndarray, e: np.ndarray, wheel_base: float, projection: float) -> np.ndarray:
    """``(n, 2)`` wheel speeds ``[v_l, v_r]`` of projection-point velocities, inverting (1)."""
    v = u[:, 0] * e[:, 0] + u[:, 1] * e[:, 1]
    omega = (u[:, 1] * e[:, 0] - u[:, 0] * e[:, 1]) / projection
    half = 0.5 * wheel_base * omega
    return np.stack([v - half, v + half], axis=1)


def solve_exact_2d(
    A: np.ndarray, b: np.ndarray, u_nom: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form (4) for a batch: ``min |u - u_nom|^2 s.t. A u <= b`` in two variables.

    The optimum of a strictly convex QP in two variables has zero, one or two
    active rows (KKT), so it is the unconstrained minimum ``u_nom``, the
    projection of ``u_nom`` on one row's line, or the vertex of two rows; it
    is the feasible one of these candidates nearest ``u_nom``.  At least one
    active row is broken by ``u_nom`` (if every active row held at ``u_nom``,
    ``|u_nom - u*|^2 = sum lambda_i a_i . (u_nom - u*) <= 0``), so only the
    projections on broken rows and the vertices with one broken row are
    candidates: ``1 + v + v m`` of them for ``v`` broken rows of ``m``.

    Parameters
    ----------
    A
        ``(k, m, 2)`` rows (padding rows zero with ``b > 0``).
    b
        ``(k, m)`` right-hand sides.
    u_nom
        ``(k, 2)`` nominal velocities.

    Returns
    -------
    u, ok
        ``(k, 2)`` solutions and ``(k,)`` bool: False where no candidate is
        feasible (the QP is infeasible; ``u`` is then 0).
    """
    k, m, _ = A.shape
    tol = b + _FEAS_TOL * (1.0 + np.abs(b))
    viol = np.matmul(A, u_nom[:, :, None])[..., 0] - b
    broken = viol > tol - b
    # the broken rows first in each robot's list
    order = np.argsort(~broken, axis=1, kind="stable")
    A = np.take_along_axis(A, order[..., None], axis=1)
    b = np.take_along_axis(b, order, axis=1)
    tol = np.take_along_axis(tol, order, axis=1)
    viol = np.take_along_axis(viol, order, axis=1)
    v = max(1, int(broken.sum(axis=1).max()))
    nn = np.einsum("kmi,kmi->km", A[:, :v], A[:, :v])
    single_ok = nn > _TINY
    with np.errstate(divide="ignore", invalid="ignore"):
        single = (
            u_nom[:, None, :] - (viol[:, :v] / np.where(single_ok, nn, 1.0))[..., None] * A[:, :v]
        )
    iu, ju = np.nonzero(np.arange(v)[:, None] < np.arange(m)[None, :])  # i < v, j > i
    ai, aj = A[:, iu], A[:, ju]
    bi, bj = b[:, iu], b[:, ju]
    det = ai[..., 0] * aj[..., 1] - ai[..., 1] * aj[..., 0]
    pair_ok = np.abs(det) > 1e-9 * np.sqrt(nn[:, iu] * np.einsum("kpi,kpi->kp", aj, aj) + _TINY)
    sdet = np.where(pair_ok, det, 1.0)
    pair = np.stack(
        [(bi * aj[..., 1] - bj * ai[..., 1]) / sdet, (ai[..., 0] * bj - aj[..., 0] * bi) / sdet],
        axis=-1,
    )
    cand = np.concatenate([u_nom[:, None, :], single, pair], axis=1)  # (k, C, 2)
    valid = np.concatenate([np.ones((k, 1), bool), single_ok, pair_ok], axis=1)
    cand = np.where(valid[..., None], cand, 0.0)
    lhs = np.matmul(cand, A.transpose(0, 2, 1))  # (k, C, m)
    feas = np.all(lhs <= tol[:, None, :], axis=2) & valid
    diff = cand - u_nom[:, None, :]
    dist = np.where(feas, np.einsum("kci,kci->kc", diff, diff), np.inf)
    best = np.argmin(dist, axis=1)
    rows = np.arange(k)
    ok = np.isfinite(dist[rows, best])
    u = np.where(ok[:, None], cand[rows, best], 0.0)
    return u, ok


#: the package each optional solver needs, and the command that installs it
SOLVER_PACKAGES = {
    "daqp-direct": ("daqp", "pip install daqp"),
    "daqp": ("daqp", "pip install daqp"),
    "quadprog": ("quadprog", "pip install quadprog"),
    "osqp": ("osqp", "pip install osqp"),
    "clarabel": ("clarabel", "pip install clarabel"),
}


def solver_problem(solver: str) -> str | None:
    """Why ``solver`` cannot run here (not installed, with the install command), or None.

    ``"exact-2d"`` needs nothing; ``"daqp-direct"`` needs the ``daqp``
    package; the others go through qpsolvers, which must list them in
    ``qpsolvers.available_solvers``.
    """
    if solver == "exact-2d":
        return None
    package, install = SOLVER_PACKAGES[solver]
    if solver == "daqp-direct":
        import importlib.util

        found = importlib.util.find_spec(package) is not None
    else:
        try:
            import qpsolvers
        except ImportError:
            return f"'{solver}' needs qpsolvers, which is not installed: pip install qpsolvers"
        found = solver in qpsolvers.available_solvers
    if found:
        return None
    return (
        f"'{solver}' is not installed (the {package} package): {install}, "
        'or use solver = "exact-2d" (no dependency)'
    )


def qp_solver(solver: str) -> Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray | None]:
    """A solver of (4) for one robot, ``(A, b, u_nom) -> u`` (None: no solution found).

    The solver's module is imported here, once, not at each call.
    """
    eye = np.eye(2)
    if solver == "daqp-direct":
        import daqp

        def direct(A: np.ndarray, b: np.ndarray, u_nom: np.ndarray) -> np.ndarray | None:
            # |u - u_nom|^2 / 2 = u^T u / 2 - u_nom^T u + const
            x, _, flag, _ = daqp.solve(eye, -u_nom, A, b, np.full(b.size, -1e30))
            return np.asarray(x, dtype=float) if flag >= 1 else None

        return direct
    from qpsolvers import solve_qp

    kw: dict[str, Any] = {}
    sparse = solver in ("osqp", "clarabel")  # sparse solvers: give them CSC matrices
    if sparse:
        from scipy.sparse import csc_matrix
    if solver == "osqp":
        kw = {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 20000}
    P: Any = csc_matrix(eye) if sparse else eye

    def general(A: np.ndarray, b: np.ndarray, u_nom: np.ndarray) -> np.ndarray | None:
        try:
            with warnings.catch_warnings():  # an infeasible QP is expected, and counted
                warnings.simplefilter("ignore")
                x = solve_qp(P, -u_nom, G=csc_matrix(A) if sparse else A, h=b, solver=solver, **kw)
        except (ValueError, ArithmeticError):  # quadprog: "constraints are inconsistent"
            return None
        if x is None or not np.all(np.isfinite(x)):
            return None
        return np.asarray(x, dtype=float)

    return general


@SAFETY.register("barrier-certificates")
class BarrierCertificates(SafetyStage):
    """Decentralised unicycle barrier certificates on the projection point (module docstring).

    :attr:`stats` counts, over the stage's life, ``qp`` (robots whose nominal
    broke a row, so that (4) was solved) and ``infeasible`` (of those, the
    ones braked because (4) had no solution).
    """

    name = "barrier-certificates"
    Options = BarrierOptions
    acts_on = "wheels"

    @classmethod
    def check_setup(cls, options: BarrierOptions, context) -> None:
        """Refuse at load what the stage cannot run: robots without wheels (the
        stage filters wheel speeds, it would never act), point robots
        (``robots.radius = 0``) without an explicit ``range`` or
        ``projection`` (both default to a fraction of the body radius), and a
        solver that is not installed (with the command that installs it)."""
        from swarmshaper.errors import InputError

        if context.wheel_base is None:
            raise InputError(
                "stage",
                "'barrier-certificates' filters wheel speeds: it needs two-wheeled robots "
                '(dynamics.model = "two-wheeled")',
            )
        if float(context.radius) <= 0.0:
            for key, default in (("range", "four body radii"), ("projection", "half a radius")):
                if getattr(options, key) is None:
                    raise InputError(
                        key,
                        f"required on point robots (robots.radius = 0): its default is {default}",
                    )
        problem = solver_problem(options.solver)
        if problem is not None:
            raise InputError("solver", problem)

    def __init__(self, context, options=None) -> None:
        super().__init__(context, options)
        if self.avoidance_range <= 0.0:
            raise ValueError("the barrier-certificates stage needs a range or a body radius")
        if self.projection <= 0.0:
            raise ValueError("the barrier-certificates stage needs a projection or a body radius")
        self.stats = {"qp": 0, "relaxed": 0, "infeasible": 0, "guarded": 0}
        o = self.options
        self._qp = None if o.solver == "exact-2d" else qp_solver(o.solver)

    @property
    def avoidance_range(self) -> float:
        """R' (m)."""
        o = self.options
        return 4.0 * float(self.context.radius) if o.range is None else float(o.range)

    @property
    def projection(self) -> float:
        """l (m)."""
        o = self.options
        return 0.5 * float(self.context.radius) if o.projection is None else float(o.projection)

    def rows(self, batch, e: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every robot's obstacle rows (3), normalised, vectorised over the batch.

        Returns
        -------
        row, A, b
            ``(K,)`` the robot each row belongs to (sorted), ``(K, 2)`` unit
            normals (zero where the obstacle sits on the projection point) and
            ``(K,)`` right-hand sides.
        """
        o = self.options
        r = float(self.context.radius)
        l_ = self.projection
        gamma = float(o.gamma)
        r2 = self.avoidance_range**2
        # one pass over the sensed links picks those within R'; the rest is O(rows)
        disp = batch.displacements
        near = np.flatnonzero(disp[:, 0] * disp[:, 0] + disp[:, 1] * disp[:, 1] <= r2)
        parts = [(np.searchsorted(batch.offsets, near, side="right") - 1, disp[near])]
        dsafe = [2.0 * r + o.margin + l_]
        share = [0.5]  # each robot of a pair takes half of (3)
        off = batch.extra.get("border_offsets") if o.borders else None
        if off is not None:
            walls = batch.extra["borders"].reshape(-1, 2)
            near = np.flatnonzero(walls[:, 0] * walls[:, 0] + walls[:, 1] * walls[:, 1] <= r2)
            parts.append((np.searchsorted(off, near, side="right") - 1, walls[near]))
            dsafe.append(r + o.margin + l_)
            share.append(1.0)  # walls do not move: the whole of (3)
        own = np.concatenate([p[0] for p in parts])
        c = np.concatenate([p[1] for p in parts])
        ds = np.repeat(dsafe, [p[0].size for p in parts])
        sh = np.repeat(share, [p[0].size for p in parts])
        if len(parts) > 1:
            order = np.argsort(own, kind="stable")
            own, c, ds, sh = own[order], c[order], ds[order], sh[order]
        d = c - l_ * e[own]  # from the own projection point (2)
        nd = np.hypot(d[:, 0], d[:, 1])
        h = nd * nd - ds * ds
        good = nd > _TINY
        scale = np.where(good, 2.0 * nd, 1.0)
        A = np.where(good[:, None], 2.0 * d / scale[:, None], 0.0)  # 2 d . u <= s gamma h (3)
        b = sh * gamma * h / scale
        return own, A, b

    def _wheel_rows(self, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(k, 4, 2)`` unit rows and ``(k, 4)`` bounds of ``|v_l|, |v_r| <= v_max`` by (1)."""
        vmax = self.context.max_wheel_speed
        k_ = 0.5 * float(self.context.wheel_base) / self.projection
        ep = np.stack([-e[:, 1], e[:, 0]], axis=1)
        right = e + k_ * ep  # v_r = (e + k e_perp) . u
        left = e - k_ * ep  # v_l = (e - k e_perp) . u
        norm = np.sqrt(1.0 + k_ * k_)
        A = np.stack([right, -right, left, -left], axis=1) / norm
        b = np.full(A.shape[:2], float(vmax) / norm)
        return A, b

    def apply(self, batch, command, rng):
        # checked here, not at construction: a wheels stage never runs on velocity robots
        if batch.heading is None or self.context.wheel_base is None:
            raise ValueError(
                "the barrier-certificates stage needs two-wheeled robots "
                "(headings and SafetyContext.wheel_base)"
            )
        n = batch.n
        command = np.asarray(command, dtype=float)
        out = np.array(command, copy=True)
        if n == 0:
            return out, np.zeros(n, dtype=bool)
        head = np.asarray(batch.heading, dtype=float)
        e = np.stack([np.cos(head), np.sin(head)], axis=1)
        own, A, b = self.rows(batch, e)
        if own.size:
            self._filter(out, command, e, own, A, b)
        if self.options.guard:
            out = self._guard(batch, head, out)
        diff = np.abs(out - command).max(axis=1)
        changed = diff > 1e-9 * (1.0 + np.abs(command).max(axis=1))
        out[~changed] = command[~changed]  # a row left alone keeps its command exactly
        return out, changed

    def _filter(self, out, command, e, own, A, b) -> None:
        """The QP (4) for every robot whose nominal breaks a row (3); writes ``out``."""
        n = out.shape[0]
        base = float(self.context.wheel_base)
        l_ = self.projection
        vmax = self.context.max_wheel_speed
        # the nominal, scaled into the wheel limit as the plant scales it
        nom = command
        if vmax is not None:
            peak = np.abs(command).max(axis=1)
            over = peak > vmax
            if over.any():
                nom = command.copy()
                nom[over] *= (vmax / peak[over])[:, None]
        u_nom = nominal_u(nom, e, base, l_)
        # rows the nominal breaks; robots that break none keep their command
        lhs = np.einsum("ki,ki->k", A, u_nom[own])
        broken = lhs > b + _FEAS_TOL * (1.0 + np.abs(b))
        robots = np.unique(own[broken])
        if robots.size == 0:
            return
        counts = np.bincount(own, minlength=n)
        starts = np.zeros(n + 1, dtype=np.intp)
        np.cumsum(counts, out=starts[1:])
        u, ok = self._solve(robots, own, A, b, starts, counts, u_nom, e)
        relaxed = 0
        if self.options.relax and not ok.all():
            # (4) infeasible (already inside D, the wheel limit too tight to recover at
            # the rate gamma asks): relax (3) to "come no nearer", hdot >= 0, which
            # u = 0 satisfies, and move as near the nominal as that allows
            bad = np.flatnonzero(~ok)
            # an obstacle on the projection point (a zero row) gives no direction: it
            # stays unsatisfiable, and the robot brakes
            b_relaxed = np.where(A.any(axis=1), np.maximum(b, 0.0), b)
            u2, ok2 = self._solve(robots[bad], own, A, b_relaxed, starts, counts, u_nom, e)
            u[bad[ok2]], ok[bad[ok2]] = u2[ok2], True
            relaxed = int(np.count_nonzero(ok2))
        wheels = u_to_wheels(u, e[robots], base, l_)
        if vmax is not None:
            wheels = np.clip(wheels, -vmax, vmax)
        wheels[~ok] = 0.0  # infeasible: brake
        self.stats["qp"] += int(robots.size)
        self.stats["relaxed"] += relaxed
        self.stats["infeasible"] += int(np.count_nonzero(~ok))
        out[robots] = wheels

    def guard_rows(self, batch) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every robot's guard rows (5): the obstacles within R' seen from its centre.

        Returns
        -------
        row, n, beta
            ``(K,)`` the robot each row belongs to (sorted), ``(K, 2)`` unit
            vectors from the robot's centre toward the obstacle (zero for an
            obstacle on the centre) and ``(K,)`` budgets
            ``s max(|c| - S, 0)`` (m).
        """
        o = self.options
        r = float(self.context.radius)
        r2 = self.avoidance_range**2
        disp = batch.displacements
        near = np.flatnonzero(disp[:, 0] * disp[:, 0] + disp[:, 1] * disp[:, 1] <= r2)
        parts = [(np.searchsorted(batch.offsets, near, side="right") - 1, disp[near])]
        safe = [2.0 * r + o.margin]
        share = [0.5]  # each robot of a pair closes at most half the gap
        off = batch.extra.get("border_offsets") if o.borders else None
        if off is not None:
            walls = batch.extra["borders"].reshape(-1, 2)
            near = np.flatnonzero(walls[:, 0] * walls[:, 0] + walls[:, 1] * walls[:, 1] <= r2)
            parts.append((np.searchsorted(off, near, side="right") - 1, walls[near]))
            safe.append(r + o.margin)
            share.append(1.0)  # walls do not move: the whole gap
        own = np.concatenate([p[0] for p in parts])
        c = np.concatenate([p[1] for p in parts])
        size = [p[0].size for p in parts]
        ds, sh = np.repeat(safe, size), np.repeat(share, size)
        if len(parts) > 1:
            order = np.argsort(own, kind="stable")
            own, c, ds, sh = own[order], c[order], ds[order], sh[order]
        dist = np.hypot(c[:, 0], c[:, 1])
        good = dist > _TINY
        nrm = np.where(good[:, None], c / np.where(good, dist, 1.0)[:, None], 0.0)
        return own, nrm, sh * np.maximum(dist - ds, 0.0)

    def _guard(self, batch, head: np.ndarray, wheels: np.ndarray) -> np.ndarray:
        """The guard (5)-(6): each robot's forward speed cut into its exact one-step interval."""
        own, nrm, beta = self.guard_rows(batch)
        if own.size == 0:
            return wheels
        n = wheels.shape[0]
        w = np.array(wheels, dtype=float, copy=True)
        vmax = self.context.max_wheel_speed
        if vmax is not None:  # what the plant runs: scaled into the limit, same factor
            peak = np.abs(w).max(axis=1)
            over = peak > vmax
            w[over] *= (vmax / peak[over])[:, None]
        dt = float(self.context.dt)
        v = 0.5 * (w[:, 0] + w[:, 1])
        half = 0.5 * (w[:, 1] - w[:, 0])
        theta = dt * (w[:, 0] - w[:, 1]) / float(self.context.wheel_base)  # clockwise, (6.1)
        mid = head - 0.5 * theta  # the chord's direction
        chord = dt * np.sinc(theta / (2.0 * np.pi))  # the chord per unit forward speed
        gk = chord[own] * (nrm[:, 0] * np.cos(mid[own]) + nrm[:, 1] * np.sin(mid[own]))
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = beta / gk
        hi, lo = np.full(n, np.inf), np.full(n, -np.inf)
        first = np.flatnonzero(np.r_[True, own[1:] != own[:-1]])  # rows sorted by robot
        hi[own[first]] = np.minimum.reduceat(np.where(gk > _TINY, ratio, np.inf), first)
        lo[own[first]] = np.maximum.reduceat(np.where(gk < -_TINY, ratio, -np.inf), first)
        v_new = np.clip(v, lo, hi)  # lo <= 0 <= hi: v = 0 always holds
        cut = v_new != v
        if not cut.any():
            return wheels
        self.stats["guarded"] += int(np.count_nonzero(cut))
        out = np.array(wheels, dtype=float, copy=True)
        out[cut, 0] = v_new[cut] - half[cut]
        out[cut, 1] = v_new[cut] + half[cut]
        return out

    def _solve(self, robots, own, A, b, starts, counts, u_nom, e):
        """(4) for the given robots: ``(k, 2)`` solutions and ``(k,)`` feasibility."""
        vmax = self.context.max_wheel_speed
        solver = self.options.solver
        k = robots.size
        u = np.zeros((k, 2))
        ok = np.zeros(k, dtype=bool)
        wA, wb = self._wheel_rows(e[robots]) if vmax is not None else (None, None)
        if solver == "exact-2d":
            by_count = np.argsort(counts[robots], kind="stable")  # chunks of like counts
            for s in range(0, k, _CHUNK):
                idx = by_count[s : s + _CHUNK]
                rr = robots[idx]
                c = counts[rr]
                m = int(c.max())
                # pad every robot's rows to m: zero rows with b = 1 always hold
                pos = np.arange(m)[None, :]
                take = starts[rr][:, None] + pos
                mask = pos < c[:, None]
                take = np.where(mask, take, 0)
                Ak = np.where(mask[..., None], A[take], 0.0)
                bk = np.where(mask, b[take], 1.0)
                if wA is not None:
                    Ak = np.concatenate([Ak, wA[idx]], axis=1)
                    bk = np.concatenate([bk, wb[idx]], axis=1)
                u[idx], ok[idx] = solve_exact_2d(Ak, bk, u_nom[rr])
            return u, ok
        # an obstacle on the projection point: a zero row with a negative bound, no u helps
        dead = np.bincount(own[~A.any(axis=1) & (b < 0.0)], minlength=starts.size - 1)
        for t, r in enumerate(robots.tolist()):
            if dead[r]:
                continue
            Ar, br = A[starts[r] : starts[r + 1]], b[starts[r] : starts[r + 1]]
            if wA is not None:
                Ar = np.concatenate([Ar, wA[t]])
                br = np.concatenate([br, wb[t]])
            x = self._qp(Ar, br, u_nom[r])
            if x is not None and np.all(Ar @ x <= br + 1e-6 * (1.0 + np.abs(br))):
                u[t], ok[t] = x, True
        return u, ok
