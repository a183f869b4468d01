"""Scenario -> run -> result: the Python API behind ``swarmshaper simulate``.

A thin driver of the stepper: :func:`run` builds the
:class:`~swarmshaper.engine.simulation.Simulation` of a scenario, steps it to
the end and summarises the run.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from swarmshaper.build import build_simulation, seeds, start_positions
from swarmshaper.engine.recorder import Recording
from swarmshaper.objectives.base import round_time
from swarmshaper.scenario import Scenario, load_scenario

__all__ = [
    "RunResult",
    "run",
    "result_of",
    "run_file",
    "short_video",
    "start_positions",
    "seeds",
    "JSON_KEYS",
    "KEY_ORDER",
]

#: the keys ``simulate --json`` prints for every run, whatever its objective;
#: each objective adds its own (docs/scenarios.md lists them)
JSON_KEYS = (
    "scenario",
    "protocol",
    "seed",
    "n_robots",
    "converged",
    "sim_time",
    "steps",
    "total_path_length",
    "min_pair_distance",
    "connected_throughout",
    "protocol_activations",
    "outcome",
    "n_robots_start",
    "n_robots_end",
    "events_applied",
    "dynamics",
    "safety_interventions",
    "wall_time_s",
)

#: the order of the keys in a summary (keys absent from a run are skipped;
#: keys not listed follow in the order the objective gives them)
KEY_ORDER = (
    "scenario",
    "protocol",
    "seed",
    "n_robots",
    "n_leaders",
    "n_followers",
    "converged",
    "one_to_one",
    "formation_error",
    "shape_error",
    "t_m",
    "t_s",
    "t_converged",
    "sim_time",
    "steps",
    "total_path_length",
    "reference_path_length",
    "path_ratio",
    "min_pair_distance",
    "connected_throughout",
    "protocol_activations",
    "remaps",
    "memory_exhausted",
    "valid_activations",
    "outcome",
    "final_connectivity",
    "theorem_2_3_3",
    "final_mapping",
    "n_robots_start",
    "n_robots_end",
    "events_applied",
    "dynamics",
    "safety_interventions",
    "reference_method",
    "wall_time_s",
    "min_body_gap",
    "collision_steps",
    "reached",
    "time_to_goal",
    "recoveries",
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
        ``(n, 2)`` start positions of the starting team.
    objective
        The run's resolved objective (draws ``trajectories.png``); None: the
        map figure.
    """

    metrics: dict[str, Any]
    recording: Recording
    start: np.ndarray
    objective: Any = None

    def save(self, out_dir: str | Path, *, figure: bool = True, video: bool = False) -> list[Path]:
        """Write ``summary.json``, ``recording.npz`` and (optionally) ``trajectories.png``
        and ``run.gif`` (:func:`short_video`).

        Everything is rendered first and written all together, so a failure
        leaves nothing behind (:func:`swarmshaper.outdir.write_files`).
        """
        import io
        import json

        from swarmshaper.outdir import write_files

        files: dict[str, bytes] = {
            "summary.json": (json.dumps(self.metrics, indent=2) + "\n").encode(),
        }
        buf = io.BytesIO()
        self.recording.save(buf)
        files["recording.npz"] = buf.getvalue()
        if figure:
            png = io.BytesIO()
            if self.objective is not None:
                self.objective.figure(self.recording, self.metrics, png)
            else:
                from swarmshaper.analysis.plots import plot_map_run

                plot_map_run(self.recording, self.metrics, png)
            files["trajectories.png"] = png.getvalue()
        if video:
            files["run.gif"] = short_video(self.recording)
        return write_files(out_dir, files)


#: the short GIF beside a run's figure: at most this long (s), at this frame rate
SHORT_VIDEO_SECONDS = 10.0
SHORT_VIDEO_FPS = 10.0


def short_video(recording: Recording, sensing_range: float | None = None) -> bytes:
    """A GIF of the whole run, at most :data:`SHORT_VIDEO_SECONDS` long at
    :data:`SHORT_VIDEO_FPS` (``swarmshaper animate`` makes longer or finer ones)."""
    import tempfile

    from swarmshaper.analysis.animate import animate

    span = float(recording.times[-1] - recording.times[0]) if recording.times.size else 0.0
    speed = max(1.0, span / SHORT_VIDEO_SECONDS)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "run.gif"
        animate(recording, path, fps=SHORT_VIDEO_FPS, speed=speed, sensing_range=sensing_range)
        return path.read_bytes()


Progress = Callable[[str, float, float], None]


def run(
    scenario: Scenario,
    *,
    seed: int | None = None,
    progress: Progress | None = None,
) -> RunResult:
    """Run a scenario once.

    Parameters
    ----------
    scenario
        A validated scenario (see :func:`~swarmshaper.scenario.load_scenario`).
    seed
        Overrides the scenario's seed.
    progress
        Called as ``progress(phase, done, total)`` now and then, with phase
        ``"init"`` (robots initialised) or ``"run"`` (simulated seconds).

    Returns
    -------
    RunResult
    """
    if seed is not None and seed != scenario.seed:
        scenario = scenario.with_seed(seed)
    sim = build_simulation(scenario, progress=progress)
    return result_of(scenario, sim, sim.run(progress))


def result_of(scenario: Scenario, sim: Any, out: Any = None) -> RunResult:
    """The :class:`RunResult` (metrics, recording) of a simulation of ``scenario``
    stepped as far as the caller wanted; ``out`` is its ``output()`` if at hand.

    The keys common to every run come from the engine's counters and the
    standard measures; the objective adds its own
    (:meth:`~swarmshaper.objectives.Objective.metrics`).
    """
    out = sim.output() if out is None else out
    x = out.extra
    summ: dict[str, Any] = {}
    for m in out.measures.values():
        summ.update(m.summary())
    objective = scenario.objective
    values: dict[str, Any] = {
        "scenario": scenario.name,
        "protocol": scenario.protocol,
        "seed": scenario.seed,
        "n_robots": scenario.n_robots + objective.extra_robots,
        "sim_time": round_time(out.sim_time),
        "steps": out.steps,
        "total_path_length": float(x["path_lengths"].sum()),
        "min_pair_distance": summ["min_pair_distance"],
        "connected_throughout": summ["connected_throughout"],
        "protocol_activations": out.activations,
        "n_robots_start": out.n_robots_start,
        "n_robots_end": int(x["final_uids"].size),
        "events_applied": out.events_applied,
        "dynamics": sim.dynamics.describe(),
        "safety_interventions": out.safety_interventions,
        "wall_time_s": out.wall_time_s,
    }
    for key in ("min_body_gap", "collision_steps"):
        if key in summ:
            values[key] = summ[key]
    values.update(objective.metrics(scenario, sim, out, summ))
    if getattr(sim, "faults", None):  # only runs with faults have the key
        values["faults"] = [f.summary() for f in sim.faults]
    metrics = {k: values.pop(k) for k in KEY_ORDER if k in values}
    metrics.update(values)
    out.recording.meta.update(start=sim.start.tolist())
    return RunResult(metrics=metrics, recording=out.recording, start=sim.start, objective=objective)


def run_file(path: str | Path, *, seed: int | None = None) -> RunResult:
    """Load a scenario file and run it."""
    return run(load_scenario(path), seed=seed)
