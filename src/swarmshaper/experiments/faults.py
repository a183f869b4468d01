"""Every protocol on its own chapter's task, fault-free and under each fault.

``reproduce(out_dir)`` runs each registered protocol
(:data:`swarmshaper.protocols.PROTOCOLS`) on the task of its chapter, built
by that chapter's experiment module, and writes

* ``faults.md``: one row per protocol, its fault-free success rate beside
  its rate under each fault, the runs where the fault made the task
  impossible counted apart, and each chapter's best variant;
* ``faults.json``: the same rows, the set-up and every run;
* ``faults.png``: the rates as a heat map (:mod:`swarmshaper.analysis.fault_plots`).

The faults (docs/RELIABILITY.md):

* ``noise``: ``[sensing] noise_std = 0.2`` (m, per component);
* ``loss``: ``[comms] loss = 0.2`` (protocols that communicate only);
* ``missed``: ``[[faults]] kind = "missed-neighbours"``, probability 0.1 per
  directed link per step;
* ``removal``: ``[[events]] leave = { fraction = 0.2 }`` at half the
  protocol's median fault-free time to formation (not for a protocol that
  needs a fixed team, nor for one with no fault-free formation to time);
  a run whose team's sensing graph is disconnected right after the removal,
  or that has lost every leader, is counted apart as impossible;
* ``motors``: ``[[faults]] kind = "failed-motors"``, 10% of the robots (at
  least one), each at a time uniform in ``[0, T]`` with ``T`` the protocol's
  median fault-free time to formation (its ``t_max`` when it has none); for
  a run that the objective's own check
  (:meth:`~swarmshaper.objectives.base.Objective.blocked_by`) finds
  impossible with the stopped robots where they stand is counted apart,
  with whether the other robots did their part
  (:meth:`~swarmshaper.objectives.base.Objective.reached_by_others`).

Seeds: the Chapter 2 tasks use ``ch2.run_seeds(0, seeds)`` (the starts of
``reproduce ch2``), the others seeds ``0 .. seeds - 1``.  A run is a
function of its protocol, case and seed alone, so the table can be
regenerated exactly.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np

from swarmshaper.experiments._common import Progress, run_parallel

__all__ = [
    "CASES",
    "FAILED_FRACTION",
    "LOSS",
    "MISS_PROBABILITY",
    "NOISE_STD",
    "REMOVED_FRACTION",
    "applicable",
    "chapter_of",
    "reproduce",
    "task_scenario",
    "task_seeds",
]

#: sensing noise of the ``noise`` case (m)
NOISE_STD = 0.2
#: message loss of the ``loss`` case
LOSS = 0.2
#: probability of a missed link per step, ``missed`` case
MISS_PROBABILITY = 0.1
#: fraction of the robots removed, ``removal`` case
REMOVED_FRACTION = 0.2
#: fraction of the robots whose motors fail, ``motors`` case
FAILED_FRACTION = 0.1

#: the cases, fault-free first
CASES = ("fault-free", "noise", "loss", "missed", "removal", "motors")
TITLES = {
    "fault-free": "fault-free",
    "noise": f"noise {NOISE_STD:g} m",
    "loss": f"loss {LOSS:.0%}",
    "missed": f"missed p = {MISS_PROBABILITY:g}",
    "removal": f"{REMOVED_FRACTION:.0%} removed",
    "motors": f"{FAILED_FRACTION:.0%} motors failed",
}

_EXAMPLES = Path(__file__).resolve().parents[3] / "examples"


def chapter_of(protocol: str) -> str | None:
    """The chapter whose task the protocol serves, by its name (None: no task here)."""
    if protocol == "centralised" or protocol.startswith("ch2-"):
        return "ch2"
    for ch in ("ch3", "ch4", "ch5", "ch6"):
        if protocol.startswith(ch + "-"):
            return ch
    return None


def _task(chapter: str) -> str:
    return {
        "ch2": "Section 2.4: 9 robots, the thesis's map, random connected starts",
        "ch3": "Section 3.6: 9 robots, the thesis's lattice, random connected starts, "
        "`converged` rule, 30 s",
        "ch4": "8 robots, a random formation and a random connected start (ch4 random study), 60 s",
        "ch5": "Section 5.7 Scenario 1: 4 followers around 1 standing leader, heading cones",
        "ch6": "examples/follow-waypoints.toml: 3 two-wheeled robots follow one path",
    }[chapter]


def task_seeds(protocol: str, seeds: int) -> list[int]:
    """The run seeds of a protocol's task: Chapter 2's study seeds, else ``0..seeds-1``."""
    if chapter_of(protocol) == "ch2":
        from swarmshaper.experiments.ch2 import run_seeds

        return run_seeds(0, seeds)
    return list(range(seeds))


def task_scenario(protocol: str, seed: int) -> dict[str, Any]:
    """The raw scenario (a dict, as parsed from TOML) of a protocol's chapter task.

    Raises
    ------
    ValueError
        For a protocol with no chapter task here.
    """
    ch = chapter_of(protocol)
    if ch == "ch2":
        from swarmshaper.experiments import ch2

        raw = ch2.thesis_scenario(protocol, seed).raw
    elif ch == "ch3":
        from swarmshaper.experiments import ch3

        if protocol == ch3.SEEDED:
            raw = ch3.seeded_scenario(9, seed=seed, t_max=30.0).raw
        else:
            raw = ch3.thesis_scenario(protocol, seed=seed, rule="converged").raw
    elif ch == "ch4":
        from swarmshaper.experiments import ch4

        raw = ch4.random_scenario(8, protocol, seed, t_max=60.0).raw
    elif ch == "ch5":
        from swarmshaper.experiments import ch5

        raw = ch5.team_scenario("Scenario 1 (4 / 1)", "cones", seed)
    elif ch == "ch6":
        from swarmshaper.tomlfile import read_toml

        path = _EXAMPLES / "follow-waypoints.toml"
        if not path.is_file():
            raise FileNotFoundError(f"{path.name}: the examples/ folder of a source checkout")
        raw = dict(read_toml(path), seed=int(seed))
    else:
        raise ValueError(f"protocol '{protocol}' has no chapter task in the fault study")
    return copy.deepcopy(dict(raw))


def applicable(protocol: str, case: str) -> str | None:
    """None if the case applies to the protocol, else why not (for the table)."""
    from swarmshaper.protocols import PROTOCOLS

    cls = PROTOCOLS.get(protocol)
    if case == "loss" and cls.payload is None:
        return "no comms"
    if case == "removal" and cls.fixed_team:
        return "fixed team"
    return None


def with_case(raw: dict[str, Any], case: str, t_fault: float | None) -> dict[str, Any]:
    """``raw`` under one case; ``t_fault`` is the removal time or the latest
    motor failure time (s)."""
    raw = copy.deepcopy(raw)
    if case == "noise":
        raw["sensing"] = {**raw.get("sensing", {}), "noise_std": NOISE_STD}
    elif case == "loss":
        raw["comms"] = {**raw.get("comms", {}), "loss": LOSS}
    elif case == "missed":
        fault = {"kind": "missed-neighbours", "probability": MISS_PROBABILITY}
        raw["faults"] = [*raw.get("faults", []), fault]
    elif case == "removal":
        event = {"t": float(t_fault), "leave": {"fraction": REMOVED_FRACTION}}
        raw["events"] = [*raw.get("events", []), event]
    elif case == "motors":
        fault = {"kind": "failed-motors", "fraction": FAILED_FRACTION, "before": float(t_fault)}
        raw["faults"] = [*raw.get("faults", []), fault]
    elif case != "fault-free":
        raise ValueError(f"unknown case '{case}'")
    return raw


def _refused(protocol: str, seed: int, t: float) -> str | None:
    """Why the protocol's task refuses a removal at ``t`` (its objective's own
    check: Chapter 5's leader-follower teams take no events), or None."""
    from swarmshaper.errors import InputError
    from swarmshaper.scenario import scenario_from_dict

    try:
        scenario_from_dict(with_case(task_scenario(protocol, seed), "removal", t))
    except InputError as e:
        return f"refused: {e.problem}"
    return None


def _connected(positions: np.ndarray, radius: float) -> bool:
    """Whether the disc graph of ``positions`` under ``radius`` is connected (omniscient)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from swarmshaper.engine.sensors.neighbours import pairs_within

    n = positions.shape[0]
    if n <= 1:
        return True
    p = pairs_within(positions, radius)
    g = coo_matrix((np.ones(len(p)), (p[:, 0], p[:, 1])), shape=(n, n))
    return connected_components(g, directed=False)[0] == 1


def _time_to_formation(m: dict[str, Any]) -> float | None:
    if not m.get("converged"):
        return None
    for key in ("t_converged", "t_formation", "time_to_goal"):
        if m.get(key) is not None:
            return float(m[key])
    return float(m["sim_time"])


def _trial(job: tuple[str, str, int, float | None]) -> dict[str, Any]:
    """One run: the protocol's task under one case; success and impossibility."""
    import time

    from swarmshaper.build import build_simulation
    from swarmshaper.engine.world import role_code
    from swarmshaper.runner import result_of
    from swarmshaper.scenario import scenario_from_dict

    protocol, case, seed, t_fault = tuple(job)
    wall = time.perf_counter()
    sc = scenario_from_dict(with_case(task_scenario(protocol, seed), case, t_fault))
    sim = build_simulation(sc)
    leaders0 = bool(np.any(sim.world.role == role_code("leader")))
    # a goal (Chapter 6) is reached by each robot on its own: no team to split
    formation = sc.objective.kind != "goal"
    impossible: str | None = None
    others: bool | None = None
    applied = sim.events_applied
    while not sim.done:
        sim.step()
        if sim.events_applied != applied and formation:  # right after the removal
            applied = sim.events_applied
            w = sim.world
            if not _connected(w.positions, float(sc.sensing.range)):
                impossible = "sensing graph disconnected by the removal"
            elif leaders0 and not np.any(w.role == role_code("leader")):
                impossible = "every leader removed"
    out = sim.output()
    m = result_of(sc, sim, out).metrics
    if case == "motors" and not m["converged"]:
        fm = next(f for f in sim.faults if f.name == "failed-motors")
        stopped = fm.failed(sim.t)
        stopped = stopped[sim.world.alive(stopped)]
        impossible = sc.objective.blocked_by(sim, stopped)
        if impossible is not None:
            others = sc.objective.reached_by_others(sim, stopped)
    return {
        "protocol": protocol,
        "case": case,
        "seed": int(seed),
        "t_fault": t_fault,
        "converged": bool(m["converged"]),
        "outcome": m.get("outcome"),
        "t_formation": _time_to_formation(m),
        "impossible": impossible,
        "others_reached": others,
        "sim_time": m["sim_time"],
        "wall_time_s": round(time.perf_counter() - wall, 3),
        **({"faults": m["faults"]} if "faults" in m else {}),
    }


def _describe(job: list[Any]) -> tuple[int, dict[str, Any]]:
    """A fault-study job's database row: its seed and its parameters."""
    protocol, case, seed, t_fault = job
    return int(seed), {"protocol": protocol, "case": case, "t_fault": t_fault}


def _median(vals: list[float]) -> float | None:
    return float(np.median(vals)) if vals else None


def _cell(runs: list[dict[str, Any]]) -> dict[str, Any]:
    possible = [r for r in runs if r["impossible"] is None]
    imp = [r for r in runs if r["impossible"] is not None]
    ok = sum(r["converged"] for r in possible)
    return {
        "runs": len(runs),
        "possible": len(possible),
        "converged": ok,
        "rate": ok / len(possible) if possible else None,
        "impossible": len(imp),
        "impossible_converged": sum(r["converged"] for r in imp),
        "impossible_why": sorted({r["impossible"] for r in imp}),
        # of the impossible runs, those where every other robot did its part
        "impossible_others_reached": sum(bool(r.get("others_reached")) for r in imp),
        "impossible_others_judged": sum(r.get("others_reached") is not None for r in imp),
        "median_t_formation": _median(
            [r["t_formation"] for r in possible if r["t_formation"] is not None]
        ),
    }


def _fmt_cell(c: dict[str, Any] | None, why: str | None) -> str:
    if why is not None:
        return f"n/a ({why})"
    assert c is not None
    if not c["possible"]:
        s = "-"
    else:
        s = f"{c['converged']}/{c['possible']} ({c['rate']:.0%})"
    if c["impossible"]:
        s += f"; {c['impossible']} impossible ({c['impossible_converged']} reached anyway"
        if c.get("impossible_others_judged"):
            s += (
                f"; the others did their part in {c['impossible_others_reached']}"
                f"/{c['impossible_others_judged']}"
            )
        s += ")"
    return s


def reproduce(
    out_dir: str | Path,
    *,
    seeds: int = 100,
    protocols: tuple[str, ...] | None = None,
    cases: tuple[str, ...] = CASES,
    workers: int | None = None,
    progress: bool | Progress | None = False,
    db: str | Path | None = None,
) -> list[Path]:
    """Run the fault study and write ``faults.md``, ``faults.json`` and ``faults.png``.

    Parameters
    ----------
    out_dir
        Output folder (created; the two files are written together).
    seeds
        Runs per protocol and case.
    protocols
        The protocols to run (default: every registered protocol with a
        chapter task; the others are listed as not run).
    cases
        The cases, a subset of :data:`CASES` (``"fault-free"`` always runs:
        the faulty cases are timed from it).
    workers
        Worker processes (:func:`~swarmshaper.experiments._common.run_parallel`).
    progress
        Trial progress, called as ``progress(label, done, total)`` for the
        pool of fault-free runs and then for the pool of faulty runs.
    db
        A sweep results database (docs/sweeps.md) that keeps every run as it
        ends: runs it already holds (same protocol, case, seed and fault time,
        same package version) are read back instead of run again, so a killed
        study resumes.  None: nothing is kept.

    Returns
    -------
    list[Path]
        The files written.
    """
    from swarmshaper.outdir import write_files
    from swarmshaper.protocols import PROTOCOLS

    registered = tuple(PROTOCOLS.names())
    no_task = [p for p in registered if chapter_of(p) is None]
    chosen = tuple(p for p in registered if chapter_of(p)) if protocols is None else protocols
    for p in chosen:
        PROTOCOLS.get(p)  # unknown names: an InputError naming the registry
        if chapter_of(p) is None:
            raise ValueError(f"protocol '{p}' has no chapter task in the fault study")
    bad = [c for c in cases if c not in CASES]
    if bad:
        raise ValueError(f"unknown case '{bad[0]}' (cases: {', '.join(CASES)})")
    cases = tuple(c for c in CASES if c in cases or c == "fault-free")
    seed_of = {p: task_seeds(p, seeds) for p in chosen}
    free_jobs = [(p, "fault-free", s, None) for p in chosen for s in seed_of[p]]
    store = None
    if db is not None:
        from swarmshaper.sweeps import ResultsDB

        store = ResultsDB(db)

    def runs_of(jobs: list[tuple[str, str, int, float | None]], label: str) -> list[dict]:
        return run_parallel(
            _trial,
            jobs,
            workers=workers,
            progress=progress,
            label=label,
            db=store,
            study="faults",
            describe=_describe,
        )

    free = runs_of(free_jobs, "fault-free runs")
    t_med: dict[str, float | None] = {}
    t_max: dict[str, float] = {}
    for p in chosen:
        t_med[p] = _median(
            [r["t_formation"] for r in free if r["protocol"] == p and r["converged"]]
        )
        t_max[p] = float(task_scenario(p, 0).get("stop", {}).get("t_max", 60.0))
    jobs = []
    not_run: dict[tuple[str, str], str] = {}
    for p in chosen:
        for c in cases[1:]:
            why = applicable(p, c)
            if c == "removal" and why is None and t_med[p] is None:
                why = "no fault-free formation to time it"
            if c == "removal" and why is None:
                why = _refused(p, seed_of[p][0], round(0.5 * t_med[p], 2))
            if why is not None:
                not_run[(p, c)] = why
                continue
            t = None
            if c == "removal":
                t = round(0.5 * t_med[p], 2)
            elif c == "motors":
                t = t_med[p] if t_med[p] is not None else t_max[p]
            jobs += [(p, c, s, t) for s in seed_of[p]]
    faulty = runs_of(jobs, "fault runs")
    if store is not None:
        store.close()
    runs = free + faulty
    rows = []
    for p in chosen:
        row: dict[str, Any] = {
            "protocol": p,
            "chapter": chapter_of(p),
            "seeds": len(seed_of[p]),
            "median_t_formation_fault_free": t_med[p],
        }
        for c in cases:
            if (p, c) in not_run:
                row[c] = {"not_applicable": not_run[(p, c)]}
            else:
                row[c] = _cell([r for r in runs if r["protocol"] == p and r["case"] == c])
        rows.append(row)
    md = _markdown(rows, cases, seeds, no_task)
    setup = {
        "seeds": seeds,
        "cases": list(cases),
        "noise_std": NOISE_STD,
        "loss": LOSS,
        "miss_probability": MISS_PROBABILITY,
        "removed_fraction": REMOVED_FRACTION,
        "failed_fraction": FAILED_FRACTION,
        "tasks": {ch: _task(ch) for ch in sorted({chapter_of(p) for p in chosen})},
        "not_run_no_task": no_task,
    }
    payload = {"setup": setup, "rows": rows, "runs": runs}
    from swarmshaper.analysis.fault_plots import fault_png

    files = {
        "faults.md": md.encode(),
        "faults.json": (json.dumps(payload, indent=1, default=float) + "\n").encode(),
        "faults.png": fault_png(rows, list(cases), TITLES),
    }
    return write_files(out_dir, files)


def _markdown(rows: list[dict[str, Any]], cases: tuple[str, ...], seeds: int, no_task) -> str:
    chapters = sorted({r["chapter"] for r in rows})
    md = [
        f"# Fault study: {seeds} seeds per protocol and case",
        "",
        "Success: the objective's `converged` at the end of the run.  Each cell: runs",
        "that reached the formation of those where it was possible (rate); runs the",
        "fault made impossible are counted apart, with how many reached it anyway and,",
        "where the objective has separable parts (a goal for each robot, a corner for",
        "each follower), in how many every robot but the stopped ones did its part.",
        "",
        "Tasks: " + "; ".join(f"{ch}: {_task(ch)}" for ch in chapters) + ".",
        "",
        "| protocol | seeds | median fault-free t (s) | "
        + " | ".join(TITLES[c] for c in cases)
        + " |",
        "|---|---|---|" + "---|" * len(cases),
    ]
    for r in rows:
        t = r["median_t_formation_fault_free"]
        cells = []
        for c in cases:
            v = r[c]
            cells.append(
                _fmt_cell(None, v["not_applicable"])
                if "not_applicable" in v
                else _fmt_cell(v, None)
            )
        md.append(
            f"| `{r['protocol']}` | {r['seeds']} | {'-' if t is None else f'{t:.2f}'} | "
            + " | ".join(cells)
            + " |"
        )
    md += ["", "## Best variant per chapter (highest lowest rate over its cases)", ""]
    for ch in chapters:
        sel = [r for r in rows if r["chapter"] == ch and r["protocol"] != "centralised"]
        if not sel:
            continue

        def worst(r: dict[str, Any]) -> float:
            rates = [r[c]["rate"] for c in cases if r[c].get("rate") is not None]
            return min(rates) if rates else -1.0

        best = max(sel, key=worst)
        if worst(best) < 0:
            md.append(f"- {ch}: no case with a possible run.")
            continue
        below = [
            TITLES[c] for c in cases if best[c].get("rate") is not None and best[c]["rate"] < 0.9
        ]
        md.append(
            f"- {ch}: `{best['protocol']}`, lowest rate {worst(best):.0%}; "
            + (
                "at least 90% in every case run."
                if not below
                else "below 90%: " + ", ".join(below) + "."
            )
        )
    if no_task:
        md += [
            "",
            "Registered protocols with no chapter task here (not run): "
            + ", ".join(f"`{p}`" for p in no_task)
            + ".",
        ]
    return "\n".join(md) + "\n"
