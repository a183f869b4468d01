"""Locality: a robot decides and commands from its own inputs, and from nothing else.

The hard line of docs/design.md: a robot's decision (its claim), the payload
it broadcasts and its command depend only on its own view (its sensed
displacements and what it received) and its own memory.  For every
registered protocol two runs are built from the same scenario and seed and
stepped together; after a few steps one robot is pushed in one of them.  At
every compared step each robot whose inputs are the same in both runs, bit
for bit, must decide, send and command the same.  A robot whose inputs
differ (it senses the pushed robot, or hears a neighbour whose claim
changed, or remembers something else) is exempt.

What a robot decided from is observed where it happens: each brain's
``decide``, ``decide_batch`` and ``control`` are wrapped (on the instance,
through :attr:`Simulation.brains <swarmshaper.engine.simulation.Simulation.brains>`)
to keep the view and memory each robot was handed and what came out.  With
the sequential schedule a robot may hear, within the step, the claim of a
neighbour that decided before it, so the view at its decision is what counts.

The checker is shown to fail: brains that read other robots' rows of the
batch, or keep state shared across robots, are caught by it.
"""

from __future__ import annotations

import dataclasses
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from swarmshaper.build import build_simulation
from swarmshaper.engine.brain import Brain, Decision
from swarmshaper.engine.localview import LocalView, ViewBatch
from swarmshaper.engine.simulation import Simulation
from swarmshaper.engine.world import role_code
from swarmshaper.experiments.ch2 import thesis_scenario as ch2_scenario
from swarmshaper.experiments.ch3 import thesis_scenario as ch3_scenario
from swarmshaper.experiments.ch4 import thesis_scenario as ch4_scenario
from swarmshaper.protocols import PROTOCOLS
from swarmshaper.protocols.ch2_conflict import ConflictProtocol
from swarmshaper.protocols.ch3_seeded import SeededMemory
from swarmshaper.protocols.ch4_arbitrary import ArbitraryProtocol
from swarmshaper.scenario import Scenario, scenario_from_dict

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

# -- exact, comparable copies of what a robot holds ---------------------------------------

#: memories whose values live elsewhere: the seeded brain keeps each robot's
#: values in its slot of a structure-of-arrays bank (in the group's workspace),
#: which also holds the other robots' slots; the robot's own memory is its slot
_OWN_STATE: dict[type, Callable[[Any], Any]] = {SeededMemory: SeededMemory.values}


def frozen(x: Any) -> Any:
    """A hashable, exactly comparable copy of ``x`` (arrays by dtype, shape and
    bytes, floats by their bits, so NaN equals NaN and -0.0 differs from 0.0).

    Raises
    ------
    TypeError
        For an object whose state cannot be read (rather than calling two such
        objects equal).
    """
    if isinstance(x, np.ndarray):
        return ("array", x.dtype.str, x.shape, np.ascontiguousarray(x).tobytes())
    if isinstance(x, np.generic):
        return ("scalar", x.dtype.str, x.tobytes())
    if isinstance(x, float):
        return ("float", x.hex())
    if x is None or isinstance(x, bool | int | str | bytes):
        return x
    if isinstance(x, list | tuple):
        return (type(x).__name__, tuple(frozen(v) for v in x))
    if isinstance(x, set | frozenset):
        return ("set", tuple(sorted((frozen(v) for v in x), key=repr)))
    if isinstance(x, dict):
        return ("dict", tuple(sorted(((frozen(k), frozen(v)) for k, v in x.items()), key=repr)))
    own = _OWN_STATE.get(type(x))
    if own is not None:
        return (type(x).__name__, frozen(own(x)))
    if dataclasses.is_dataclass(x):
        fields = dataclasses.fields(x)
        return (type(x).__name__, tuple((f.name, frozen(getattr(x, f.name))) for f in fields))
    names = list(getattr(x, "__dict__", {}))
    for cls in type(x).__mro__:
        names += [s for s in getattr(cls, "__slots__", ()) if s not in ("__dict__", "__weakref__")]
    if not names:
        raise TypeError(f"cannot compare the state of a {type(x).__name__}")
    return (type(x).__name__, tuple((n, frozen(getattr(x, n))) for n in sorted(set(names))))


def row_state(batch: ViewBatch, i: int) -> Any:
    """Row ``i``'s view of a batch, frozen, with its rows of every optional
    sensor's array (cut by their layouts), whether or not a view shows them."""
    rows = {}
    for name, a in batch.extra.items():
        lay = batch.layout[name]
        if lay.kind == "robot":
            rows[name] = a[i]
        elif lay.kind != "offsets":
            off = batch.offsets if lay.kind == "link" else batch.extra[lay.offsets]
            rows[name] = a[off[i] : off[i + 1]]
    return frozen(batch.view(i)), frozen(rows)


# -- observing the brains ------------------------------------------------------------------


@dataclasses.dataclass
class StepLog:
    """What each robot (by uid) was handed and did in one step.

    Attributes
    ----------
    before
        ``(view, memory)`` at the start of the step (what its trigger reads).
    decided
        ``(view, memory, decision, memory after)`` of each robot that ran its
        protocol, the view being the one it decided from.
    controlled
        ``(view, memory, brain command, memory after)`` of each robot at the
        control phase.
    claims, sent
        Each robot's claim after the step, and the payload it broadcast (brains
        that communicate).
    commands, velocities
        Each robot's command to the plant and its velocity after the safety
        stages (None without).
    activations
        Protocol runs in the step.
    """

    before: dict[int, tuple] = dataclasses.field(default_factory=dict)
    decided: dict[int, tuple] = dataclasses.field(default_factory=dict)
    controlled: dict[int, tuple] = dataclasses.field(default_factory=dict)
    claims: dict[int, int] = dataclasses.field(default_factory=dict)
    sent: dict[int, int] = dataclasses.field(default_factory=dict)
    commands: dict[int, Any] = dataclasses.field(default_factory=dict)
    velocities: dict[int, Any] = dataclasses.field(default_factory=dict)
    activations: int = 0


class Probe:
    """Steps a run and logs, per robot, the inputs and outputs of its brain.

    The brains' ``decide``, ``decide_batch`` and ``control`` and the
    channel's ``broadcast`` are wrapped on the instances; the wrappers only
    read (views are the batch's copies, memories are frozen before and after
    the call) and log nothing while the probe is not stepping, or when a
    brain calls its own methods.
    """

    def __init__(self, sim: Simulation) -> None:
        self.sim = sim
        self.log: StepLog | None = None
        self._depth = 0
        for brain in {id(b): b for b in sim.brains.values()}.values():
            self._wrap(brain)
        broadcast = sim.channel.broadcast

        def logged_broadcast(uid, payload, *args):
            if self.log is not None:
                self.log.sent.update(zip(uid.tolist(), payload.tolist(), strict=True))
            return broadcast(uid, payload, *args)

        sim.channel.broadcast = logged_broadcast

    def _quiet(self) -> bool:
        return self.log is None or self._depth > 0

    def _call(self, fn, *args):
        self._depth += 1
        try:
            return fn(*args)
        finally:
            self._depth -= 1

    def _wrap(self, brain: Brain) -> None:
        decide, decide_batch, control = brain.decide, brain.decide_batch, brain.control

        def logged_decide(view: LocalView, memory: Any) -> Decision:
            if self._quiet():
                return decide(view, memory)
            before = frozen(view), frozen(memory)
            dec = self._call(decide, view, memory)
            self.log.decided[view.own_id] = (*before, frozen(dec), frozen(memory))
            return dec

        def logged_decide_batch(batch, rows, memories, workspace):
            if self._quiet():
                return decide_batch(batch, rows, memories, workspace)
            before = [(row_state(batch, r), frozen(memories[r])) for r in rows.tolist()]
            out = self._call(decide_batch, batch, rows, memories, workspace)
            if out is not None:
                for (v, m), r, dec in zip(before, rows.tolist(), out, strict=True):
                    self.log.decided[int(batch.uid[r])] = (v, m, frozen(dec), frozen(memories[r]))
            return out

        def logged_control(batch, memories, workspace):
            if self._quiet():
                return control(batch, memories, workspace)
            before = [(row_state(batch, i), frozen(memories[i])) for i in range(batch.n)]
            u = self._call(control, batch, memories, workspace)
            rows = np.asarray(u, dtype=float).reshape(-1, 2)
            for i, (v, m) in enumerate(before):
                out = frozen(rows[i].copy()), frozen(memories[i])
                self.log.controlled[int(batch.uid[i])] = (v, m, *out)
            return u

        brain.decide = logged_decide
        brain.decide_batch = logged_decide_batch
        brain.control = logged_control

    def step(self) -> StepLog:
        """One step of the run, logged."""
        sim = self.sim
        views = sim.views()
        uids = sim.world.uid.tolist()
        memories = sim.world.objects("memory")
        log = StepLog(
            before={u: (frozen(views[u]), frozen(memories[r])) for r, u in enumerate(uids)}
        )
        self.log = log
        try:
            info = sim.step()
        finally:
            self.log = None
        assert sim.world.uid.tolist() == uids  # no joins or leaves in these runs
        claims = sim.world.column("claim")
        vel = sim.last_velocity
        for r, u in enumerate(uids):
            log.claims[u] = int(claims[r])
            log.commands[u] = frozen(sim.last_command[r].copy())
            log.velocities[u] = None if vel is None else frozen(vel[r].copy())
        log.activations = info.activations
        return log


# -- the checker -------------------------------------------------------------------------


@dataclasses.dataclass
class Report:
    """What :func:`check_locality` compared and what it found.

    Attributes
    ----------
    violations
        One line per robot and step whose outputs differ although its inputs
        were the same in both runs.
    compared, exempt
        Robot-steps whose control inputs were the same (compared), or differed.
    decisions
        Protocol runs compared (same inputs in both runs) in steps where some
        robot was exempt (the push had reached the views).
    activations
        Protocol runs in the compared steps, in each run.
    """

    violations: list[str] = dataclasses.field(default_factory=list)
    compared: int = 0
    exempt: int = 0
    decisions: int = 0
    activations: tuple[int, int] = (0, 0)


def compare_step(k: int, a: StepLog, b: StepLog, report: Report) -> None:
    """Add one step's comparison of two logs to ``report``."""
    bad = report.violations.append
    pushed = any(a.controlled[u][:2] != b.controlled[u][:2] for u in a.controlled)
    for u in a.before:
        same_start = a.before[u] == b.before[u]
        if same_start and ((u in a.decided) != (u in b.decided)):
            bad(f"step {k}, robot {u}: same view and memory, ran its protocol in one run only")
        decision_same = same_start
        if u in a.decided and u in b.decided:
            da, db = a.decided[u], b.decided[u]
            decision_same = da[:2] == db[:2]
            if decision_same:
                report.decisions += pushed
                if da[2] != db[2]:
                    bad(f"step {k}, robot {u}: same inputs, decisions {da[2]} and {db[2]}")
                elif da[3] != db[3]:
                    bad(f"step {k}, robot {u}: same inputs, its decision left other memories")
        if decision_same and a.claims[u] != b.claims[u]:
            bad(f"step {k}, robot {u}: same inputs, claims {a.claims[u]} and {b.claims[u]}")
        if decision_same and a.sent.get(u) != b.sent.get(u):
            bad(f"step {k}, robot {u}: same inputs, payloads {a.sent.get(u)} and {b.sent.get(u)}")
        ca, cb = a.controlled.get(u), b.controlled.get(u)
        assert ca is not None and cb is not None, f"robot {u} was not controlled"
        if ca[:2] != cb[:2]:
            report.exempt += 1
            continue
        report.compared += 1
        if ca[2] != cb[2]:
            bad(f"step {k}, robot {u}: same inputs, brain commands differ")
        elif ca[3] != cb[3]:
            bad(f"step {k}, robot {u}: same inputs, control left other memories")
        elif a.commands[u] != b.commands[u] or a.velocities[u] != b.velocities[u]:
            bad(f"step {k}, robot {u}: same inputs, commands after safety differ")


def check_locality(
    make: Callable[[], Simulation],
    mover: int,
    shift: tuple[float, float],
    *,
    warmup: int = 2,
    steps: int = 8,
) -> Report:
    """Two runs from ``make()``, the same for ``warmup`` steps; then robot ``mover``
    is pushed by ``shift`` in the second one (after the sensors sampled, so
    the push shows in the next step's views) and both run ``steps`` more
    steps, compared robot by robot (:func:`compare_step`)."""
    a, b = make(), make()
    for _ in range(warmup):
        a.step()
        b.step()
    row = int(b.world.rows_of([mover])[0])
    b.world.state[row, :2] += np.asarray(shift, dtype=float)
    pa, pb = Probe(a), Probe(b)
    report = Report()
    acts = [0, 0]
    for k in range(warmup, warmup + steps):
        la, lb = pa.step(), pb.step()
        compare_step(k, la, lb, report)
        acts[0] += la.activations
        acts[1] += lb.activations
    report.activations = (acts[0], acts[1])
    return report


# -- the runs: every registered protocol -------------------------------------------------


def _strip(n: int, length: float, width: float, seed: int) -> np.ndarray:
    """``(n, 2)`` starts spread along a strip, so that the team spans several hops
    of the sensing range and a push reaches only some robots in a few steps."""
    rng = np.random.default_rng(seed)
    x = np.column_stack([np.linspace(0.0, length, n), rng.uniform(0.0, width, n)])
    return x + rng.uniform(-0.2, 0.2, x.shape)


def _example(name: str, **over: Any) -> Scenario:
    data = tomllib.loads((EXAMPLES / name).read_text())
    for k, v in over.items():
        data[k] = {**data.get(k, {}), **v} if isinstance(v, dict) else v
    return scenario_from_dict(data, base_dir=EXAMPLES)


def _case(protocol: str, schedule: str | None = None) -> tuple[Scenario, np.ndarray | None]:
    """The scenario of a protocol's locality run (the shapes the other tests use
    for it), with ``schedule`` if given, and its start (None: the scenario's)."""
    cls = PROTOCOLS.get(protocol)
    start = None
    if protocol == "ch5-leader-follower":
        # more followers in a larger arena, a shorter range, one follower acting a step
        sc = _example(
            "ch5-leaders.toml",
            robots={"count": 8},
            arena={"bounds": [-30.0, -30.0, 30.0, 30.0]},
            sensing={"range": 6.0},
            protocol_options={"update": "one-at-a-time"},
        )
    elif protocol == "ch6-path-follower":
        sc = _example("follow-waypoints.toml", sensing={"range": 2.5})
    elif protocol == "region-growth":
        # the region's lattice growth: a strip several sensing ranges long, point
        # robots; the seed (robot 0) is at its west end, the robot the test pushes
        sc = _example("ch3-region-growth.toml", robots={"count": 14, "radius": 0.0})
        start = _strip(14, 5.0 * sc.sensing.range, 3.0, 2)
    elif cls.objective == "region":
        # mean-shift exploration: a strip of robots several sensing ranges long
        sc = _example("mse-region.toml", robots={"count": 14})
        start = _strip(14, 5.0 * sc.sensing.range, 3.0, 2)
    elif cls.fixed_team:
        p = None if protocol == "ch4-arbitrary" else 1.0
        sc = ch4_scenario(2, protocol, activation_probability=p)
        start = _strip(sc.n_robots, 4.0 * sc.sensing.range, 10.0, 1)
    elif cls.objective == "lattice":
        sc = ch3_scenario(protocol)
        start = _strip(12, 5.0 * sc.sensing.range, 15.0, 2)
    elif cls.payload == "map point":
        # Chapter 2: more robots than map points, so that conflicts keep robots deciding
        sc = ch2_scenario(protocol, 2)
        start = _strip(14, 5.0 * sc.sensing.range, 15.0, 2)
    else:
        pytest.fail(f"no locality run for protocol '{protocol}': add its scenario to _case")
    if schedule is not None:
        sc = dataclasses.replace(sc, engine=dataclasses.replace(sc.engine, schedule=schedule))
    return sc, start


def _maker(protocol: str, schedule: str | None = None) -> Callable[[], Simulation]:
    sc, start = _case(protocol, schedule)
    return lambda: build_simulation(sc, start=start)


def _mover(sim: Simulation) -> int:
    """The uid of the robot at the team's western end, leaders aside (every
    follower senses a leader at any range)."""
    x = np.where(sim.world.role == role_code("leader"), np.inf, sim.world.positions[:, 0])
    return int(sim.world.uid[int(np.argmin(x))])


def _decides(sim: Simulation) -> bool:
    """Whether some brain of the run has a protocol to run (decide or decide_batch)."""
    return any(
        type(b).decide is not Brain.decide or type(b).decide_batch is not Brain.decide_batch
        for b in sim.brains.values()
    )


def _cases() -> list:
    """Every registered protocol (its scenario's schedule); brains whose claims
    other robots hear within a step also on the synchronous schedule."""
    out = []
    for p in PROTOCOLS.names():
        cls = PROTOCOLS.get(p)
        if cls.omniscient:
            reason = f"'{p}' is a declared omniscient baseline (handed the world at t0)"
            out.append(pytest.param(p, None, marks=pytest.mark.skip(reason=reason)))
            continue
        out.append(pytest.param(p, None, id=p))
        if cls.payload is not None and cls.claims is not None:
            out.append(pytest.param(p, "synchronous", id=f"{p}-synchronous"))
    return out


PUSH = (0.4, -0.3)


@pytest.mark.parametrize(("protocol", "schedule"), _cases())
def test_a_robot_with_the_same_inputs_decides_and_commands_the_same(protocol, schedule):
    make = _maker(protocol, schedule)
    sim = make()
    report = check_locality(make, _mover(sim), PUSH)
    assert report.violations == []
    assert report.exempt > 0, "the push reached no robot's view"
    assert report.compared > 0, "every robot's view changed: nothing was compared"
    if _decides(sim):
        assert min(report.activations) > 0
        assert report.decisions > 0, "no protocol run was compared after the push"


# -- the checker catches leaks -----------------------------------------------------------


class _TeamMean(ConflictProtocol):
    """Leaks: every robot's command leans on how far apart the whole team's links
    are (the mean size of every robot's sensed displacements)."""

    def control(self, batch, memories=None, workspace=None):
        u = super().control(batch, memories, workspace)
        if batch.displacements.shape[0]:
            u = u + 1e-3 * np.abs(batch.displacements).mean(axis=0)
        return u


class _SharedScratch(ArbitraryProtocol):
    """Leaks: a scratch value kept on the brain, shared by all its robots: each
    robot's memory takes in a digest of the view of the robot that decided before it."""

    def decide(self, view, memory):
        dec = super().decide(view, memory)
        carry = getattr(self, "_carry", 0)
        self._carry = int(np.round(view.displacements, 6).sum() * 1e6) % 7
        memory.activations += carry
        return dec


@pytest.mark.parametrize(
    ("protocol", "leaky"),
    [("ch2-conflict", _TeamMean), ("ch4-arbitrary", _SharedScratch)],
)
def test_the_checker_catches_a_leaky_brain(protocol, leaky, monkeypatch):
    make = _maker(protocol)
    mover = _mover(make())
    honest = check_locality(make, mover, PUSH)
    assert honest.violations == [] and honest.compared > 0

    # the run's builder looks its protocol up in the registry: hand it the leaky
    # subclass instead, for this test only (the instance attribute goes on undo)
    real_get = PROTOCOLS.get
    monkeypatch.setitem(
        vars(PROTOCOLS), "get", lambda name: leaky if name == protocol else real_get(name)
    )
    assert isinstance(next(iter(make().brains.values())), leaky)
    report = check_locality(make, mover, PUSH)
    assert report.violations, f"{leaky.__name__} was not caught"


# -- translation -------------------------------------------------------------------------


@pytest.mark.parametrize("protocol", ["ch2-conflict", "ch3-scalable", "ch4-arbitrary-plus"])
def test_translating_the_whole_team_changes_no_decision(protocol):
    """Sanity: moving every robot by the same vector changes no decision, and the
    views and commands only by rounding."""
    make = _maker(protocol)
    a, b = make(), make()
    for _ in range(2):
        a.step()
        b.step()
    b.world.state[:, :2] += [1234.5, -987.25]
    b.step(), a.step()  # the push shows in the views of the step after
    pa, pb = Probe(a), Probe(b)
    decisions = 0
    for _ in range(4):
        va = {u: v.displacements for u, v in a.views().items()}
        vb = {u: v.displacements for u, v in b.views().items()}
        for u in va:
            np.testing.assert_allclose(va[u], vb[u], atol=1e-9)
        la, lb = pa.step(), pb.step()
        assert la.claims == lb.claims
        assert {u: d[2] for u, d in la.decided.items()} == {u: d[2] for u, d in lb.decided.items()}
        decisions += len(la.decided)
        np.testing.assert_allclose(a.last_command, b.last_command, atol=1e-9)
    if _decides(a):
        assert decisions > 0
