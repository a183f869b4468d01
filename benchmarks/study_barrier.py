"""Study: the barrier-certificates stage's minimum distances, before and after its guard.

Runs crowds of two-wheeled robots in the project's :class:`Simulation` with its
``two-wheeled`` plant (6.1), every robot driving to a goal with the same
go-to-point command (the ``rps`` style: a single-integrator velocity toward
the goal, limited to the wheel limit, mapped to ``v = e . dx`` and
``omega = pi atan2(e_perp . dx, e . dx) / (pi / 2)``), through one of the
avoidance settings:

- ``none``: the desired command as it is;
- ``before``: ``barrier-certificates`` with ``guard = false`` (the stage
  before issue 22's guard), ``relax`` on;
- ``before-strict``: the same with ``relax = false``;
- ``after``: the stage as it is now (guard on), ``relax`` on;
- ``after-strict``: guard on, ``relax = false``;
- ``rps``: the Robotarium's own centralised unicycle barrier certificate
  (``create_uni_barrier_certificate_with_boundary`` of the version-2 head,
  or ``create_unicycle_barrier_certificate_with_boundary`` of version 1),
  only with ``--rps DIR`` (the folder that holds its ``rps/`` package; it
  needs ``cvxopt``: ``--site DIR`` appends a site-packages folder that has
  it).  It is an optional reference, never imported otherwise.

Cases (``--cases``): ``crowd20`` (20 robots of radius 0.055 m converging on
one point, Robotarium scale: wheel limit 0.2 m/s, dt 0.033 s, margin
0.01 m), ``crowd20-fast`` (the same with a wheel limit of 0.5 m/s),
``crowd20-ch5`` (the same at the Chapter 5
scale, r = 0.5 m, R' = 2 m, margin 0.2 m), ``random50``, ``random200``
(random crowds at the Chapter 5 scale, every robot to a random goal),
``corner`` (20 robots of radius 0.055 m driven into the arena's corner),
``inside`` (pairs started inside the safety distance, driven at each
other).  For every run it prints the smallest centre distance, the pairs and
pair-steps in contact (centre distance below 2 r), the smallest distance from
a centre to a wall, the stage's counts, the mean deviation from the desired
wheel speeds and the stage's cost per robot-step.

Usage::

    .venv/bin/python benchmarks/study_barrier.py                       # our stage only
    .venv/bin/python benchmarks/study_barrier.py --cases crowd20 corner --settings before after
    .venv/bin/python benchmarks/study_barrier.py --rps /tmp/rps_v2 \
        --site /tmp/venv/lib/python3.11/site-packages

(``--rps`` adds the ``rps`` row to every case; run it once per ``rps`` version.)
``--cost`` prints instead the stage's cost per robot-step with and without
the guard, timed on the same batches (:func:`cost`)::

    .venv/bin/python benchmarks/study_barrier.py --cost --cases crowd20 random50 random200
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
import warnings

import numpy as np

from swarmshaper.engine.brain import Brain, BrainContext
from swarmshaper.engine.dynamics.two_wheeled import TwoWheeled
from swarmshaper.engine.safety import SAFETY, SafetyContext, SafetyStage
from swarmshaper.engine.sensors import SENSORS
from swarmshaper.engine.sensors.neighbours import SensingParams
from swarmshaper.engine.simulation import EngineParams, Simulation
from swarmshaper.engine.stop import StopParams

BARRIER = SAFETY.get("barrier-certificates")

#: (radius, wheel base, wheel limit, dt, range R', margin, arena half sizes) of the two scales
SCALES = {
    "robotarium": (0.055, 0.11, 0.2, 0.033, None, 0.01, (1.6, 1.0)),
    "robotarium-fast": (0.055, 0.11, 0.5, 0.033, None, 0.01, (1.6, 1.0)),
    "ch5": (0.5, 1.0, 1.0, 0.05, 2.0, 0.2, (14.5, 9.1)),
}


class GoTo(Brain):
    """Every robot to its own goal: the go-to-point command of the module docstring."""

    name = "study-go-to"
    command = "wheels"
    sensors = ("localisation",)

    def __init__(self, context, goals, wheel_base, vmax):
        super().__init__(context)
        self.goals, self.base, self.vmax = np.asarray(goals, float), wheel_base, vmax

    def control(self, batch, memories, workspace):
        pose = batch.extra["pose"]
        dx = self.goals[batch.uid] - pose[:, :2]
        norm = np.hypot(dx[:, 0], dx[:, 1])
        dx *= np.minimum(1.0, self.vmax / np.maximum(norm, 1e-12))[:, None]
        c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
        along, across = c * dx[:, 0] + s * dx[:, 1], -s * dx[:, 0] + c * dx[:, 1]
        v = along
        omega = np.pi * np.arctan2(across, along) / (np.pi / 2)
        w = np.stack([v - 0.5 * omega * self.base, v + 0.5 * omega * self.base], axis=1)
        peak = np.abs(w).max(axis=1)
        over = peak > self.vmax
        w[over] *= (self.vmax / peak[over])[:, None]
        return w


class RpsStage(SafetyStage):
    """The ``rps`` centralised unicycle barrier certificate as a wheels stage (reference)."""

    name = "rps-reference"
    acts_on = "wheels"

    def __init__(self, context, fn, wheel_base, vmax):
        super().__init__(context)
        self.fn, self.base, self.vmax = fn, wheel_base, vmax
        #: ``infeasible``: the steps whose centralised QP failed (rps commands zero then)
        self.stats = {"infeasible": 0}

    def apply(self, batch, command, rng):
        pose = batch.extra["pose"]
        v = 0.5 * (command[:, 0] + command[:, 1])
        omega = (command[:, 1] - command[:, 0]) / self.base
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            out = self.fn(np.stack([v, omega]), pose.T.copy())
        self.stats["infeasible"] += int(any("QP failed" in str(w.message) for w in caught))
        v, omega = out[0], out[1]
        w = np.stack([v - 0.5 * omega * self.base, v + 0.5 * omega * self.base], axis=1)
        peak = np.abs(w).max(axis=1)
        over = peak > self.vmax
        w[over] *= (self.vmax / peak[over])[:, None]
        return w, np.abs(w - command).max(axis=1) > 1e-12


def _rps_factory(folder, site):
    """A function ``(scale) -> rps barrier function`` from the ``rps`` under ``folder``."""
    for p in (folder, site):
        if p and p not in sys.path:
            sys.path.append(p)
    mod = importlib.import_module("rps.utilities.barrier_certificates")
    if hasattr(mod, "create_uni_barrier_certificate_with_boundary"):  # version 2

        def make(r, margin, l_, vmax, bounds):
            return mod.create_uni_barrier_certificate_with_boundary(
                safety_radius=2 * r + margin,
                projection_distance=l_,
                velocity_magnitude_limit=vmax,
                boundary_points=np.array([bounds[0], bounds[2], bounds[1], bounds[3]]),
            ), "rps v2"

        return make

    def make1(r, margin, l_, vmax, bounds):  # version 1 asserts the GRITSbot's limits
        return mod.create_unicycle_barrier_certificate_with_boundary(
            safety_radius=max(2 * r + margin, 0.12),
            projection_distance=l_,
            magnitude_limit=min(vmax, 0.2),
            boundary_points=np.array([bounds[0], bounds[2], bounds[1], bounds[3]]),
        ), "rps v1"

    return make1


def _starts(rng, n, box, gap):
    """``n`` random points in ``box`` = (xmin, ymin, xmax, ymax) at least ``gap`` apart."""
    pts = []
    while len(pts) < n:
        p = rng.uniform(box[:2], box[2:])
        if all(np.hypot(*(p - q)) >= gap for q in pts):
            pts.append(p)
    return np.array(pts)


def case(name, seed=0):
    """``(scale, start, headings, goals, arena, steps)`` of a case."""
    rng = np.random.default_rng(seed)
    if name in ("crowd20", "crowd20-fast", "crowd20-ch5", "corner"):
        scale = {"crowd20-ch5": "ch5", "crowd20-fast": "robotarium-fast"}.get(name, "robotarium")
        r, _, _, _, _, margin, (hx, hy) = SCALES[scale]
        arena = (-hx, -hy, hx, hy)
        inner = (-hx + 2 * r, -hy + 2 * r, hx - 2 * r, hy - 2 * r)
        x0 = _starts(rng, 20, np.array(inner), 2 * r + margin + 0.5 * r)
        goal = np.zeros(2) if name != "corner" else np.array([hx + 0.5, hy + 0.5])
        steps = 500 if scale == "ch5" else 600
        return scale, x0, rng.uniform(-np.pi, np.pi, 20), np.tile(goal, (20, 1)), arena, steps
    if name in ("random50", "random200"):
        n = 50 if name == "random50" else 200
        r, _, _, _, _, margin, _ = SCALES["ch5"]
        half = 0.5 * np.sqrt(n * 9.0)  # about 9 m^2 a robot
        arena = (-half - 1.0, -half - 1.0, half + 1.0, half + 1.0)
        box = np.array([-half, -half, half, half])
        x0 = _starts(rng, n, box, 2 * r + margin + 0.05)
        goals = x0[rng.permutation(n)]
        return "ch5", x0, rng.uniform(-np.pi, np.pi, n), goals, arena, 300 if n == 50 else 150
    if name == "inside":
        r, _, _, _, _, margin, (hx, hy) = SCALES["robotarium"]
        d = 2 * r + 0.5 * margin  # inside the safety distance 2 r + margin, outside contact
        x0 = np.array([[-0.5 * d, 0.0], [0.5 * d, 0.0], [-0.5 * d, 0.5], [0.5 * d, 0.5 + 0.2 * d]])
        heads = np.array([0.0, np.pi, 0.3, np.pi - 0.3])
        goals = x0[[1, 0, 3, 2]] * np.array([[1.5, 1.0]])
        return "robotarium", x0, heads, goals, (-hx, -hy, hx, hy), 300
    raise ValueError(f"unknown case {name!r}")


def run(name, setting, rps=None, seed=0, wrap=None):
    """One run: a dict of the measures of the module docstring.

    ``wrap(stage)``, if given, returns the function that replaces the
    stage's ``apply`` (:func:`cost` times through it).
    """
    scale, x0, heads, goals, arena, steps = case(name, seed)
    r, base, vmax, dt, rng_, margin, _ = SCALES[scale]
    ctx = SafetyContext(1e3, dt, None, r, wheel_base=base, max_wheel_speed=vmax)
    stage = None
    if setting.startswith(("before", "after")):
        opts = {"margin": margin, "guard": setting.startswith("after")}
        if rng_ is not None:
            opts["range"] = rng_
        if setting.endswith("strict"):
            opts["relax"] = False
        stage = BARRIER(ctx, BARRIER.Options(**opts))
    elif setting == "rps":
        fn, label = rps(r, margin, 0.5 * r, vmax, arena)
        stage = RpsStage(ctx, fn, base, vmax)
        setting = label
    timed = [0.0]
    if stage is not None and wrap is not None:
        stage.apply = wrap(stage)
    elif stage is not None:
        inner = stage.apply

        def apply(batch, command, rng):
            t0 = time.perf_counter()
            res = inner(batch, command, rng)
            timed[0] += time.perf_counter() - t0
            return res

        stage.apply = apply
    brain = GoTo(BrainContext(sensing_range=1e3, dt=dt), goals, base, vmax)
    sim = Simulation(
        x0,
        brain,
        sensing=SensingParams(1e3),
        rng=np.random.default_rng(seed),
        engine=EngineParams(dt=dt, record_every=10**6),
        stop=StopParams(rule="t-max", t_max=steps * dt * (1 + 1e-9)),
        dynamics=TwoWheeled(TwoWheeled.Options(wheel_base=base, max_wheel_speed=vmax)),
        safety=[stage] if stage is not None else [],
        radius=r,
        headings=heads,
        arena=arena,
        sensors=[SENSORS.get("borders")(None, 1e3), SENSORS.get("localisation")(None, 1e3)],
    )
    n = x0.shape[0]
    iu, ju = np.triu_indices(n, 1)
    d0 = np.hypot(*(x0[iu] - x0[ju]).T)
    min_d, min_wall, dev = np.inf, np.inf, 0.0
    closed_inside = 0.0  # the most any pair started inside 2 r + margin closed below its start
    touching = np.zeros(iu.size, bool)
    contact_steps, k = 0, 0
    while not sim.done:
        sim.step()
        k += 1
        x = sim.world.positions
        d = np.hypot(*(x[iu] - x[ju]).T)
        min_d = min(min_d, float(d.min()))
        contact = d < 2 * r
        touching |= contact
        contact_steps += int(contact.sum())
        inside0 = d0 < 2 * r + margin
        if inside0.any():
            closed_inside = max(closed_inside, float((d0[inside0] - d[inside0]).max()))
        wall = np.minimum.reduce(
            [x[:, 0] - arena[0], x[:, 1] - arena[1], arena[2] - x[:, 0], arena[3] - x[:, 1]]
        )
        min_wall = min(min_wall, float(wall.min()))
        dev += float(np.abs(sim.last_command - sim.last_brain_command).sum())
    out = {
        "case": name,
        "setting": setting,
        "robots": n,
        "steps": k,
        "min_distance": min_d,
        "pairs_in_contact": int(touching.sum()),
        "contact_pair_steps": contact_steps,
        "min_wall_distance": min_wall,
        "closed_inside": closed_inside,
        "deviation": dev / (n * k),
        "us_per_robot_step": 1e6 * timed[0] / (n * k) if stage is not None else None,
    }
    if stage is not None:
        out.update(stage.stats)
    return out


def cost(name, seed=0, repeat=5):
    """The stage's cost per robot-step with the guard and without, on the same batches.

    Runs the case with the guard on; at every step the same batch and command
    go through the stage with ``guard = false`` too, the two timed alternately
    (best of ``repeat`` each), so that a loaded machine slows both alike.
    Returns ``(us with, us without, robot-steps)``.
    """
    scale, *_ = case(name, seed)
    r, base, vmax, dt, rng_, margin, _ = SCALES[scale]
    ctx = SafetyContext(1e3, dt, None, r, wheel_base=base, max_wheel_speed=vmax)
    opts = {"margin": margin} | ({} if rng_ is None else {"range": rng_})
    twin = BARRIER(ctx, BARRIER.Options(**opts, guard=False))
    tot = {True: 0.0, False: 0.0}
    count = [0]

    def timed(stage_apply, batch, command, rng):
        best = np.inf
        for _ in range(repeat):
            t0 = time.perf_counter()
            res = stage_apply(batch, command, rng)
            best = min(best, time.perf_counter() - t0)
        return best, res

    def make(stage):
        inner = stage.apply

        def apply(batch, command, rng):
            t_off, _ = timed(twin.apply, batch, command, rng)
            t_on, res = timed(inner, batch, command, rng)
            tot[True] += t_on
            tot[False] += t_off
            count[0] += batch.n
            return res

        return apply

    run(name, "after", None, seed, wrap=make)
    return 1e6 * tot[True] / count[0], 1e6 * tot[False] / count[0], count[0]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--cases",
        nargs="+",
        default=[
            "crowd20",
            "crowd20-fast",
            "crowd20-ch5",
            "random50",
            "random200",
            "corner",
            "inside",
        ],
    )
    ap.add_argument(
        "--settings",
        nargs="+",
        default=["none", "before", "before-strict", "after", "after-strict"],
    )
    ap.add_argument("--rps", help="folder holding the rps package (optional reference)")
    ap.add_argument("--site", help="a site-packages folder with cvxopt, appended to sys.path")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--cost", action="store_true", help="only the stage's cost with and without the guard"
    )
    a = ap.parse_args(argv)
    if a.cost:
        print("| case | robot-steps | us per robot-step, guard | without | ratio |")
        print("|---|---|---|---|---|")
        for c in a.cases:
            on, off, k = cost(c, a.seed)
            print(f"| {c} | {k} | {on:.1f} | {off:.1f} | {on / off:.2f} |", flush=True)
        return
    rps = _rps_factory(a.rps, a.site) if a.rps else None
    settings = list(a.settings) + (["rps"] if rps else [])
    cols = (
        "case",
        "setting",
        "robots",
        "steps",
        "min_distance",
        "pairs_in_contact",
        "contact_pair_steps",
        "min_wall_distance",
        "closed_inside",
        "relaxed",
        "infeasible",
        "guarded",
        "deviation",
        "us_per_robot_step",
    )
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for c in a.cases:
        for s in settings:
            m = run(c, s, rps, a.seed)
            cells = []
            for k in cols:
                v = m.get(k, "-")
                cells.append(f"{v:.4f}" if isinstance(v, float) else ("-" if v is None else str(v)))
            print("| " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
