"""The simulation loop: world -> sensing, comms -> local views -> brains -> dynamics.

Each step: every robot senses its neighbours and receives their broadcasts;
robots whose protocol is triggered decide (one at a time in a random order
with ``schedule = "sequential"``, the thesis's "mapping decisions are made
once at a time"; or all from the same messages with ``"synchronous"``);
every robot's command is computed from its own view; the dynamics advance
the world by ``dt``; the monitor measures and the recorder records.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from swarmshaper.engine.comms import Channel, CommsParams
from swarmshaper.engine.dynamics import DYNAMICS
from swarmshaper.engine.localview import ViewBatch
from swarmshaper.engine.monitor import Monitor
from swarmshaper.engine.recorder import Recorder, Recording
from swarmshaper.engine.sensing import SensingParams, sense
from swarmshaper.engine.stop import STOP_RULES, StopParams
from swarmshaper.engine.tracking import Tracker
from swarmshaper.protocols.base import Protocol

__all__ = ["EngineParams", "SimulationOutput", "simulate"]

SCHEDULES = ("sequential", "synchronous")


@dataclass(frozen=True)
class EngineParams:
    """Integration and bookkeeping.

    Attributes
    ----------
    dt
        Step (s).
    schedule
        ``"sequential"`` or ``"synchronous"`` protocol decisions.
    record_every
        Trajectory sample interval in steps (0: choose from the team size).
    dynamics
        Name in :data:`~swarmshaper.engine.dynamics.DYNAMICS`.
    """

    dt: float = 0.01
    schedule: str = "sequential"
    record_every: int = 0
    dynamics: str = "single-integrator"


@dataclass
class SimulationOutput:
    """What a run returns: the monitor's measures and the recording."""

    monitor: Monitor
    recording: Recording
    steps: int
    sim_time: float
    activations: int
    remaps: int
    memory_exhausted: int
    wall_time_s: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)


def simulate(
    start: np.ndarray,
    protocol: Protocol,
    *,
    sensing: SensingParams,
    comms: CommsParams,
    engine: EngineParams,
    stop: StopParams,
    rng: np.random.Generator,
    meta: dict[str, Any] | None = None,
    progress: Callable[[float], None] | None = None,
) -> SimulationOutput:
    """Run one simulation.

    Parameters
    ----------
    start
        ``(n, 2)`` start positions.
    protocol
        The robots' brain (one instance serves every robot; per-robot
        state lives in the memories the engine hands each robot).
    sensing, comms, engine, stop
        Parameters.
    rng
        Source of all randomness of the run (noise, losses, decision order).
    meta
        Facts stored with the recording.
    progress
        Called with the simulated time now and then.

    Returns
    -------
    SimulationOutput
    """
    import time

    wall0 = time.perf_counter()
    x = np.array(start, dtype=float)
    n = x.shape[0]
    D = protocol.D
    dt = engine.dt
    stop_rule = STOP_RULES.get(stop.rule)
    step_fn = DYNAMICS.get(engine.dynamics)
    seq = engine.schedule == "sequential"
    rng_sense, rng_comms, rng_order = rng.spawn(3)
    channel = Channel(comms, sensing.range, n)
    tracker = None if protocol.uses_comms else Tracker(n)
    record_every = engine.record_every or max(1, n // 50)
    rec = Recorder(record_every)
    mon = Monitor(D, n, stop.tolerance, stop.force_threshold)
    own = np.full(n, -1, dtype=np.int64)
    memories: list[Any] = [None] * n
    n_steps = int(round(stop.t_max / dt))
    activations = remaps = 0

    def views() -> tuple[Any, ViewBatch]:
        links = sense(x, sensing, rng_sense)
        if tracker is None:
            ids, held = channel.receive(links, rng_comms)
        else:
            ids, held = tracker.labels(links), np.full(links.n_links, -1, dtype=np.int64)
        return links, ViewBatch(links.offsets, links.observer, links.displacement, ids, held, own)

    # t0: Initialisation (2.9) from each robot's own sensed displacements
    links, batch = views()
    rng_trigger = rng_order.spawn(1)[0]
    if protocol.centralised:
        own[:] = protocol.assign(x)  # type: ignore[attr-defined]
    else:
        for i in range(n):
            own[i] = protocol.initialise(batch.view(i))
    for i in range(n):
        rec.event(0, i, "init", -1, int(own[i]))
    channel.broadcast(own)
    if tracker is None and comms.delay == 0:
        links, batch = views()  # the first broadcasts arrive at t0 (memory M(t0))
    for i in range(n):
        memories[i] = protocol.init_memory(batch.view(i))

    step = 0
    t = 0.0
    while True:
        if step > 0:
            links, batch = views()
            trig = np.flatnonzero(protocol.triggered(batch, rng_trigger))
            if trig.size:
                if seq:
                    trig = rng_order.permutation(trig)
                pending: list[tuple[int, int]] = []
                for i in trig:
                    i = int(i)
                    dec = protocol.decide(batch.view(i), memories[i])
                    activations += 1
                    if dec.point is not None and dec.point != own[i]:
                        if seq:
                            rec.event(step, i, "remap", int(own[i]), dec.point)
                            own[i] = dec.point
                            channel.deliver_now(links, i, dec.point, batch.neighbour_points)
                        else:
                            pending.append((i, dec.point))
                        remaps += 1
                    elif dec.event in ("kept", "memory-exhausted-stay"):
                        rec.event(step, i, dec.event, int(own[i]), int(own[i]))
                for i, p in pending:
                    rec.event(step, i, "remap", int(own[i]), p)
                    own[i] = p
            channel.broadcast(own)
        u = protocol.control(batch, memories)
        facts = mon.observe(t, x, own, u, links)
        rec.sample(step, t, x, own)
        rec.series(
            step_times=t,
            degree=facts.degree,
            formation_error=facts.formation_error,
            mean_control=facts.mean_control,
            max_control=facts.max_control,
            connected=facts.connected,
            edge_norm_sum=float(getattr(protocol, "edge_norm_sum", float("nan"))),
        )
        if stop_rule(mon, stop) or step >= n_steps:
            break
        x_new = step_fn(x, u, dt)
        mon.moved(x, x_new)
        x = x_new
        step += 1
        t = step * dt
        if progress is not None and step % 100 == 0:
            progress(t)
    rec.force_sample(t, x, own)
    exhausted = sum(getattr(m, "exhausted", 0) for m in memories)
    valid = sum(getattr(m, "valid", 0) for m in memories)
    recording = rec.finish(dt, D, dict(meta or {}))
    return SimulationOutput(
        monitor=mon,
        recording=recording,
        steps=step,
        sim_time=t,
        activations=activations,
        remaps=remaps,
        memory_exhausted=exhausted,
        wall_time_s=time.perf_counter() - wall0,
        extra={"final_positions": x, "final_points": own.copy(), "valid_activations": valid},
    )
