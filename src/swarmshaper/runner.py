"""Scenario -> run -> result: the Python API behind ``swarmshaper simulate``."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from swarmshaper import formations as fm
from swarmshaper.analysis.metrics import run_metrics
from swarmshaper.engine.recorder import Recording
from swarmshaper.engine.simulation import simulate
from swarmshaper.protocols import PROTOCOLS
from swarmshaper.scenario import Scenario, load_scenario

__all__ = ["RunResult", "run", "run_file", "start_positions", "JSON_KEYS"]

#: the keys ``simulate --json`` always prints
JSON_KEYS = (
    "scenario",
    "protocol",
    "seed",
    "n_robots",
    "converged",
    "one_to_one",
    "formation_error",
    "shape_error",
    "t_m",
    "t_s",
    "sim_time",
    "steps",
    "total_path_length",
    "reference_path_length",
    "path_ratio",
    "min_pair_distance",
    "connected_throughout",
    "protocol_activations",
    "remaps",
    "wall_time_s",
)


@dataclass
class RunResult:
    """Result of one run.

    Attributes
    ----------
    metrics
        JSON-able summary (every key of :data:`JSON_KEYS` and more).
    recording
        Trajectories, decisions and events.
    start
        ``(n, 2)`` start positions.
    """

    metrics: dict[str, Any]
    recording: Recording
    start: np.ndarray

    def save(self, out_dir: str | Path, *, figure: bool = True) -> list[Path]:
        """Write ``summary.json``, ``recording.npz`` and (optionally) ``trajectories.png``."""
        import json

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        paths = [out / "summary.json", self.recording.save(out / "recording.npz")]
        paths[0].write_text(json.dumps(self.metrics, indent=2) + "\n")
        if figure:
            from swarmshaper.analysis.plots import plot_run

            paths.append(plot_run(self.recording, out / "trajectories.png"))
        return paths


def seeds(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """Generators for the start and for the run, spawned from ``seed``.

    The formation's generator is the first child of ``SeedSequence(seed)``
    (see :mod:`swarmshaper.scenario`); these are the second and third.
    """
    children = np.random.SeedSequence(seed).spawn(3)
    return np.random.default_rng(children[1]), np.random.default_rng(children[2])


def start_positions(scenario: Scenario, rng: np.random.Generator) -> np.ndarray:
    """The scenario's explicit start, or a random start connected under R."""
    if scenario.start is not None:
        return np.array(scenario.start, dtype=float)
    return fm.random_connected_points(
        scenario.n_robots,
        region=scenario.region,
        connect_range=scenario.sensing.range,
        rng=rng,
        min_spacing=scenario.min_spacing,
        max_tries=scenario.max_tries,
    )


def run(
    scenario: Scenario,
    *,
    seed: int | None = None,
    progress: Callable[[float], None] | None = None,
) -> RunResult:
    """Run a scenario once.

    Parameters
    ----------
    scenario
        A validated scenario (see :func:`~swarmshaper.scenario.load_scenario`).
    seed
        Overrides the scenario's seed.
    progress
        Called with the simulated time now and then.

    Returns
    -------
    RunResult
    """
    if seed is not None and seed != scenario.seed:
        scenario = scenario.with_seed(seed)
    start_rng, run_rng = seeds(scenario.seed)
    start = start_positions(scenario, start_rng)
    protocol = PROTOCOLS.get(scenario.protocol)(scenario.formation, scenario.protocol_options)
    meta = {"scenario": scenario.name, "protocol": scenario.protocol, "seed": scenario.seed}
    out = simulate(
        start,
        protocol,
        sensing=scenario.sensing,
        comms=scenario.comms,
        engine=scenario.engine,
        stop=scenario.stop,
        rng=run_rng,
        meta=meta,
        progress=progress,
    )
    mon = out.monitor
    extra = run_metrics(
        start=start,
        final_positions=out.extra["final_positions"],
        final_points=out.extra["final_points"],
        D=scenario.formation,
        path_lengths=mon.path_length,
        R=scenario.sensing.range,
        r=scenario.protocol_options.control_range,
        tolerance=scenario.stop.tolerance,
    )
    converged = bool(extra["one_to_one"] and extra["formation_error"] <= scenario.stop.tolerance)
    metrics: dict[str, Any] = {
        "scenario": scenario.name,
        "protocol": scenario.protocol,
        "seed": scenario.seed,
        "n_robots": scenario.n_robots,
        "converged": converged,
        "one_to_one": extra["one_to_one"],
        "formation_error": extra["formation_error"],
        "shape_error": extra["shape_error"],
        "t_m": _round(mon.t_m),
        "t_s": _round(mon.t_s),
        "t_converged": _round(mon.t_converged),
        "sim_time": _round(out.sim_time),
        "steps": out.steps,
        "total_path_length": extra["total_path_length"],
        "reference_path_length": extra["reference_path_length"],
        "path_ratio": extra["path_ratio"],
        "min_pair_distance": mon.min_pair_distance,
        "connected_throughout": bool(mon.connected_throughout),
        "protocol_activations": out.activations,
        "remaps": out.remaps,
        "memory_exhausted": out.memory_exhausted,
        "valid_activations": out.extra["valid_activations"],
        "outcome": extra["outcome"],
        "final_connectivity": extra["final_connectivity"],
        "theorem_2_3_3": extra["theorem_2_3_3"],
        "final_mapping": [int(p) + 1 for p in out.extra["final_points"]],
        "wall_time_s": out.wall_time_s,
    }
    out.recording.meta.update(start=start.tolist())
    return RunResult(metrics=metrics, recording=out.recording, start=start)


def _round(t: float | None) -> float | None:
    return None if t is None else round(float(t), 10)


def run_file(path: str | Path, *, seed: int | None = None) -> RunResult:
    """Load a scenario file and run it."""
    return run(load_scenario(path), seed=seed)
