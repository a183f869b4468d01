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

from swarmshaper.analysis.metrics import corner_reference, lattice_metrics, run_metrics
from swarmshaper.build import build_simulation, seeds, start_positions
from swarmshaper.engine.recorder import Recording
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
]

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
    "n_robots_start",
    "n_robots_end",
    "events_applied",
    "dynamics",
    "safety_interventions",
    "reference_method",
)


#: the keys a leader-follower run (Chapter 5) adds
LEADER_FOLLOWER_KEYS = (
    "collisions",
    "collision_pairs",
    "border_violations",
    "min_separation",
    "final_displacement_error",
    "final_angle_error",
    "t_formation",
    "follower_uids",
    "tracking_error_mean",
    "tracking_error_max",
    "tracking_lag",
    "tracking_lag_s",
    "tracking_time",
    "error_series",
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
    """

    metrics: dict[str, Any]
    recording: Recording
    start: np.ndarray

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
            from swarmshaper.analysis.plots import plot_run

            png = io.BytesIO()
            plot_run(self.recording, png)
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
    sim = build_simulation(scenario)
    sim.reset(progress)
    return result_of(scenario, sim, sim.run(progress))


def result_of(scenario: Scenario, sim: Any, out: Any = None) -> RunResult:
    """The :class:`RunResult` (metrics, recording) of a simulation of ``scenario``
    stepped as far as the caller wanted; ``out`` is its ``output()`` if at hand."""
    out = sim.output() if out is None else out
    x = out.extra
    assign = out.measures.get("assignment")
    summ: dict[str, Any] = {}
    for m in out.measures.values():
        summ.update(m.summary())
    lattice = out.measures.get("lattice")
    if lattice is not None:
        extra = lattice_metrics(
            start=x["start_positions"],
            final_positions=x["final_positions"],
            path_lengths=x["path_lengths"],
            lattice_measure=lattice,
            R=scenario.sensing.range,
            connected=bool(out.measures["connectivity"].connected),
        )
        ferr = extra["formation_error"]
        converged = bool(lattice.converged)
        assign = lattice
    elif scenario.formation.shape[0]:
        extra = run_metrics(
            start=x["start_positions"],
            final_positions=x["final_positions"],
            final_points=x["final_points"],
            D=scenario.formation,
            path_lengths=x["path_lengths"],
            R=scenario.sensing.range,
            r=scenario.control_range,
            tolerance=scenario.stop.tolerance,
        )
        ferr = extra["formation_error"]
        converged = bool(
            extra["one_to_one"] and ferr is not None and ferr <= scenario.stop.tolerance
        )
    elif "leader_follower" in out.measures:  # Chapter 5: cornering the leaders
        extra = _no_formation_metrics(x["path_lengths"], summ)
        extra["outcome"] = "cornered" if summ["formation_reached"] else "not-cornered"
        lf = out.measures["leader_follower"]
        fol = np.isin(x["final_uids"], lf.follower_uids)
        if lf.centre is not None and fol.any():
            ref = corner_reference(x["start_positions"][fol], lf.kappa, lf.centre)
            if ref is not None:
                total = float(x["path_lengths"][fol].sum())
                extra["reference_path_length"] = ref
                extra["path_ratio"] = total / ref if ref > 0 else None
                extra["reference_method"] = "corners-turned"
        ferr = None
        converged = bool(summ["formation_reached"])
    else:  # no formation to reach (a path follower): the goal is the objective
        extra = _no_formation_metrics(x["path_lengths"], summ)
        ferr = None
        converged = bool(summ.get("reached", False))
    metrics: dict[str, Any] = {
        "scenario": scenario.name,
        "protocol": scenario.protocol,
        "seed": scenario.seed,
        "n_robots": scenario.n_robots,
        "converged": converged,
        "one_to_one": extra["one_to_one"],
        "formation_error": ferr,
        "shape_error": extra["shape_error"],
        "t_m": _round(getattr(assign, "t_m", None)),
        "t_s": _round(getattr(assign, "t_s", None) or summ.get("t_s_edges")),
        "t_converged": _round(getattr(assign, "t_converged", None)),
        "sim_time": _round(out.sim_time),
        "steps": out.steps,
        "total_path_length": extra["total_path_length"],
        "reference_path_length": extra["reference_path_length"],
        "path_ratio": extra["path_ratio"],
        "min_pair_distance": summ["min_pair_distance"],
        "connected_throughout": summ["connected_throughout"],
        "protocol_activations": out.activations,
        "remaps": out.remaps,
        "memory_exhausted": out.memory_exhausted,
        "valid_activations": x["valid_activations"],
        "outcome": extra["outcome"],
        "final_connectivity": extra["final_connectivity"],
        "theorem_2_3_3": extra["theorem_2_3_3"],
        "final_mapping": extra.get("final_mapping", [int(p) + 1 for p in x["final_points"]]),
        "n_robots_start": out.n_robots_start,
        "n_robots_end": int(x["final_uids"].size),
        "events_applied": out.events_applied,
        "dynamics": sim.dynamics.describe(),
        "safety_interventions": out.safety_interventions,
        "reference_method": extra["reference_method"],
        "wall_time_s": out.wall_time_s,
    }
    for key in ("min_body_gap", "collision_steps", "reached", "time_to_goal", "recoveries"):
        if key in summ:
            metrics[key] = summ[key]
    for key in LEADER_FOLLOWER_KEYS:
        if key in summ:
            metrics[key] = summ[key]
    if "lattice_defects" in extra:
        metrics["lattice_defects"] = extra["lattice_defects"]
    out.recording.meta.update(start=sim.start.tolist())
    return RunResult(metrics=metrics, recording=out.recording, start=sim.start)


def _no_formation_metrics(path_lengths: np.ndarray, summ: dict[str, Any]) -> dict[str, Any]:
    """The assignment keys of the summary for a run without a formation (all null)."""
    outcome = "goal-reached" if summ.get("reached") else "not-reached"
    return {
        "one_to_one": False,
        "formation_error": None,
        "shape_error": None,
        "total_path_length": float(path_lengths.sum()),
        "reference_path_length": None,
        "path_ratio": None,
        "reference_method": None,
        "final_connectivity": None,
        "theorem_2_3_3": None,
        "outcome": outcome if "reached" in summ else "ended",
    }


def _round(t: float | None) -> float | None:
    return None if t is None else round(float(t), 10)


def run_file(path: str | Path, *, seed: int | None = None) -> RunResult:
    """Load a scenario file and run it."""
    return run(load_scenario(path), seed=seed)
