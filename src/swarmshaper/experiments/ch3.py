"""Section 3.6 reproduced: scalable formations with no communication, R = 21 m.

Scenario builders (used by the study, the tests and the benchmarks):

* :func:`thesis_scenario`: the Section 3.6 case, 9 robots, the Delta-Upsilon
  of (3.26), R = 21 m, a random connected start in a 40 m square;
* :func:`random_scenario`: n robots at the same start density (one robot per
  about 178 m^2, the lattice of (3.26) has one site per 162 m^2);
* :func:`growth_scenario` and :func:`failure_scenario`: the thesis case
  with robots added in waves until the team doubles, or a third removed.

The thesis prints no sampling period; we use tau = 0.01 s (the dt of
Chapters 2 and 4), so that (3.7) moves a robot at most ``tau * q`` m per
sample with q control edges.  :func:`reproduce` writes the study; its
figures are drawn by :mod:`swarmshaper.analysis.ch3_plots`.
"""

from __future__ import annotations

import dataclasses
import json
import math
from importlib import resources
from typing import TYPE_CHECKING, Any

import numpy as np

from swarmshaper.scenario import Scenario, scenario_from_dict

if TYPE_CHECKING:
    from swarmshaper.experiments._common import Progress

__all__ = [
    "THESIS",
    "VARIANTS",
    "SEEDED",
    "TAU",
    "thesis_scenario",
    "random_scenario",
    "growth_scenario",
    "failure_scenario",
    "central_robot",
    "region_for",
    "seeded_scenario",
    "control_neighbours",
    "edge_agreement",
    "reproduce",
]

THESIS: dict[str, Any] = json.loads(
    resources.files("swarmshaper.experiments").joinpath("thesis_ch3.json").read_text()
)
VARIANTS = ("ch3-scalable", "ch3-scalable-plus")
#: beyond the chapter: a seed robot, stillness as a signal (docs/ch3.md)
SEEDED = "ch3-scalable-seeded"
#: our sampling period of (3.7) (the thesis prints none)
TAU = 0.01
#: side of the start square of the 9-robot case (m)
THESIS_REGION = 40.0


def region_for(n: int) -> float:
    """Side (m) of the start square of ``n`` robots at the 9-robot case's density."""
    return THESIS_REGION * math.sqrt(n / THESIS["n_robots"])


def _base(protocol: str, n: int, seed: int, t_max: float, rule: str) -> dict[str, Any]:
    return {
        "name": f"thesis-ch3-{n}" if n == THESIS["n_robots"] else f"random-ch3-{n}",
        "protocol": protocol,
        "seed": seed,
        "sensing": {"range": THESIS["sensing_range"]},
        "control": {"tau": TAU},
        "formation": {"lattice": "thesis-3-26"},
        # a whole uniform set of thousands of robots is almost never connected: repair it
        "robots": {
            "count": n,
            "init": "random-connected" if n <= 2000 else "random-connected-repair",
            "region": region_for(n),
        },
        "stop": {"rule": rule, "t_max": t_max, "tolerance": 0.5},
    }


def thesis_scenario(
    protocol: str = "ch3-scalable",
    *,
    seed: int = 0,
    t_max: float = 30.0,
    rule: str = "thesis-ch3",
    options: dict[str, Any] | None = None,
) -> Scenario:
    """The Section 3.6 case as a scenario.

    ``rule = "thesis-ch3"`` stops at the thesis's t_s (the average square root
    of the control edges below 0.1 m); ``"converged"`` runs on until every
    sensed link is in Upsilon within the tolerance (0.5 m), the team is
    connected and no two robots share a site, and the team is at rest.
    """
    data = _base(protocol, THESIS["n_robots"], seed, t_max, rule)
    if options:
        data["protocol_options"] = dict(options)
    return scenario_from_dict(data)


def random_scenario(
    n: int,
    protocol: str = "ch3-scalable-plus",
    *,
    seed: int = 0,
    t_max: float = 60.0,
    rule: str = "converged",
    record_every: int = 0,
    options: dict[str, Any] | None = None,
) -> Scenario:
    """``n`` robots from a random connected start at the thesis case's density
    (``options``: the protocol's ``[protocol_options]``)."""
    data = _base(protocol, n, seed, t_max, rule)
    if record_every:
        data["record"] = {"every": record_every}
    if options:
        data["protocol_options"] = dict(options)
    return scenario_from_dict(data)


def central_robot(scenario: Scenario) -> int:
    """The uid of the robot nearest the centroid of the scenario's start (the
    experimenter's choice of the seed robot for ``ch3-scalable-seeded``)."""
    from swarmshaper.build import seeds, start_positions

    x0 = start_positions(scenario, seeds(scenario.seed)[0])
    return int(np.argmin(np.hypot(*(x0 - x0.mean(axis=0)).T)))


def seeded_scenario(
    n: int,
    *,
    seed: int = 0,
    tau: float = TAU,
    t_max: float = 60.0,
    record_every: int = 0,
    options: dict[str, Any] | None = None,
) -> Scenario:
    """:func:`random_scenario` for ``ch3-scalable-seeded``, with the robot
    nearest the start's centroid told it is the seed, and sampling period
    ``tau``."""
    sc = random_scenario(n, "ch3-scalable-seeded", seed=seed, t_max=t_max)
    data = _base("ch3-scalable-seeded", n, seed, t_max, "converged")
    data["control"] = {"tau": tau}
    if record_every:
        data["record"] = {"every": record_every}
    data["protocol_options"] = {"seed_robot": central_robot(sc), **(options or {})}
    return scenario_from_dict(data)


def growth_scenario(
    protocol: str = "ch3-scalable-plus",
    *,
    seed: int = 0,
    waves: int = 3,
    first: float = 8.0,
    every: float = 12.0,
    t_max: float = 60.0,
) -> Scenario:
    """The thesis case, then robots added in ``waves`` until the team doubles.

    Wave ``w`` arrives at ``first + w * every`` s; each robot is placed by
    ``join = { count, near = 18 m }``: within 18 m of a random member and at
    least 9 m from every robot, so it senses the patch it should extend.
    Waves due after ``t_max`` are left out (a shorter run, for quick checks).
    """
    n = THESIS["n_robots"]
    sizes = [n // waves + (1 if w < n % waves else 0) for w in range(waves)]
    data = _base(protocol, n, seed, t_max, "t-max")
    data["name"] = "thesis-ch3-growth"
    data["events"] = [
        {"t": first + w * every, "join": {"count": k, "near": 18.0}}
        for w, k in enumerate(sizes)
        if first + w * every < t_max
    ]
    return scenario_from_dict(data)


def failure_scenario(
    protocol: str = "ch3-scalable-plus",
    *,
    seed: int = 0,
    at: float = 10.0,
    n: int = 18,
    t_max: float = 40.0,
) -> Scenario:
    """``n`` robots form; at ``at`` s a third of them, drawn with the seed, leave."""
    data = _base(protocol, n, seed, t_max, "t-max")
    data["name"] = f"ch3-failure-{n}"
    data["events"] = [{"t": at, "leave": {"fraction": 1.0 / 3.0}}]
    return scenario_from_dict(data)


# ---------------------------------------------------------------------------
# the study
# ---------------------------------------------------------------------------

_KEYS = (
    "converged",
    "outcome",
    "t_s",
    "t_converged",
    "formation_error",
    "shape_error",
    "lattice_defects",
    "path_ratio",
    "min_pair_distance",
    "connected_throughout",
    "n_robots_end",
    "protocol_activations",
    "wall_time_s",
)


def control_neighbours(sim: Any) -> list[list[int]]:
    """Per robot (row order), the robots (1-based uids) at the other end of its control edges.

    Read from each robot's memory (the track labels of its edges), with the
    labels resolved to robots by the experimenter (:meth:`Simulation.resolve_labels`).
    """
    names = sim.resolve_labels()
    out = []
    for u, mem in zip(sim.world.uid.tolist(), sim.world.objects("memory"), strict=True):
        labels = getattr(mem, "labels", np.empty(0, dtype=np.int64))
        who = {names[int(u)].get(int(lab)) for lab in labels.tolist()}
        out.append(sorted(int(w) + 1 for w in who if w is not None))
    return out


def edge_agreement(sim: Any) -> dict[str, int]:
    """How the two ends of the control edges agree (why a team drifts or stalls).

    For every ordered control edge ``i -> j`` with desired displacement
    ``d_ij``: ``mutual`` if ``j`` also has an edge to ``i``; of those,
    ``opposed`` if ``d_ji = -d_ij`` (to 1e-6 m), else ``conflicting`` (the two
    robots want different relative positions, so (3.8) cannot settle and
    the pair pushes itself along); ``one_sided`` if ``j`` has no edge to ``i``.
    """
    names = sim.resolve_labels()
    want: dict[tuple[int, int], list[np.ndarray]] = {}
    for u, mem in zip(sim.world.uid.tolist(), sim.world.objects("memory"), strict=True):
        labels = getattr(mem, "labels", np.empty(0, dtype=np.int64))
        desired = getattr(mem, "desired", np.empty((0, 2)))
        for lab, d in zip(labels.tolist(), desired, strict=True):
            j = names[int(u)].get(int(lab))
            if j is not None:
                want.setdefault((int(u), j), []).append(np.asarray(d, dtype=float))
    out = {"edges": 0, "one_sided": 0, "opposed": 0, "conflicting": 0}
    for (i, j), ds in want.items():
        out["edges"] += 1
        back = want.get((j, i))
        if back is None:
            out["one_sided"] += 1
        elif any(np.allclose(d, -b, atol=1e-6) for d in ds for b in back) and all(
            np.allclose(ds[0], d, atol=1e-6) for d in ds
        ):
            out["opposed"] += 1
        else:
            out["conflicting"] += 1
    return out


def _recorded(sc: Scenario, every: int) -> Scenario:
    """``sc`` with trajectories sampled every ``every`` steps."""
    return dataclasses.replace(sc, engine=dataclasses.replace(sc.engine, record_every=every))


def _thesis_one(args: tuple[str, int, str, float, int]) -> dict[str, Any]:
    """One 9-robot run: the metrics and the final control neighbours."""
    from swarmshaper.build import build_simulation
    from swarmshaper.runner import result_of

    protocol, seed, rule, t_max, record = args
    sc = thesis_scenario(protocol, seed=seed, rule=rule, t_max=t_max)
    if record:
        sc = _recorded(sc, record)
    sim = build_simulation(sc)
    res = result_of(sc, sim, sim.run())
    row = {"protocol": protocol, "seed": seed, "rule": rule}
    row |= {k: res.metrics.get(k) for k in _KEYS}
    row["neighbours"] = control_neighbours(sim)
    row["edge_agreement"] = edge_agreement(sim)
    if record:
        row["_recording"] = res.recording
    return row


def _team_one(args: tuple[str, str, int, float | None]) -> dict[str, Any]:
    from swarmshaper.runner import run

    kind, protocol, seed, t_max = args
    kw = {} if t_max is None else {"t_max": t_max}
    sc = (
        growth_scenario(protocol, seed=seed, **kw)
        if kind == "growth"
        else failure_scenario(protocol, seed=seed, **kw)
    )
    return _team_row(kind, protocol, seed, run(sc).metrics)


def _team_row(kind: str, protocol: str, seed: int, m: dict[str, Any]) -> dict[str, Any]:
    """A growth or failure run's row of ``teams.md``, from its metrics."""
    rec = m.get("recoveries") or []
    row = {"kind": kind, "protocol": protocol, "seed": seed}
    row |= {k: m.get(k) for k in _KEYS}
    row["events"] = len(rec)
    row["reconverged_all"] = bool(rec) and all(e["reconverged"] for e in rec)
    row["reconverged_last"] = bool(rec) and bool(rec[-1]["reconverged"])
    row["after_s"] = [e["after_s"] for e in rec]
    return row


def _fmt(v: Any, nd: int = 2) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.{nd}f}"
    return str(v)


def _sets(neigh: list[list[int]]) -> str:
    return ", ".join("{" + ", ".join(map(str, s)) + "}" + f"_{i + 1}" for i, s in enumerate(neigh))


def _median(vals: list[Any]) -> float | None:
    v = [x for x in vals if x is not None]
    return float(np.median(v)) if v else None


def reproduce(
    out_dir: Any,
    *,
    runs: int = 9,
    seeds: int = 20,
    team_seeds: int = 50,
    t_max: float = 30.0,
    progress: bool | Progress | None = False,
    workers: int | None = None,
    video: bool = True,
    team_t_max: float | None = None,
) -> list[Any]:
    """Regenerate Section 3.6 and the growth and failure runs into ``out_dir``
    (with ``video``, also ``fig_3_1_trajectories.gif``, the Figure 3.1 run).

    Writes ``table_3_1.md`` (our ``runs`` runs of each variant stopped at the
    thesis's t_s, beside the thesis's rows), ``fig_3_1_trajectories.png``,
    ``fig_3_2_formation.png``, ``fig_3_3_neighbours.png``, ``success.md``
    (``seeds`` starts of the 9-robot case per variant under the
    ``converged`` rule), ``growth.png`` / ``failure.png`` and ``teams.md``
    (``team_seeds`` seeds each), and ``summary.json`` with every row.
    ``t_max`` bounds the 9-robot runs (simulated s); ``team_t_max``, when
    given, the growth and failure runs instead of their own 60 and 40 s (for
    quick checks).  Seeds are ``0..k-1`` (the scenario seed drives the start).
    """
    from pathlib import Path

    from swarmshaper.analysis.ch3_plots import (
        plot_lattice_formation,
        plot_neighbour_counts,
        plot_team_size,
    )
    from swarmshaper.analysis.plots import _plt, plot_paths
    from swarmshaper.experiments._common import run_parallel, save_figure, save_video
    from swarmshaper.formations.scalable import ScalableFormation

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    R = THESIS["sensing_range"]
    lattice = ScalableFormation.thesis_3_26()
    written: list[Path] = []

    # Table 3.1: runs stopped at the thesis's t_s; run 0 of the faithful protocol is recorded
    jobs = [
        (p, k, "thesis-ch3", t_max, 5 if (k == 0 and p == VARIANTS[0]) else 0)
        for p in VARIANTS
        for k in range(runs)
    ]
    table = run_parallel(
        _thesis_one, jobs, workers=workers, progress=progress, label="Table 3.1 runs"
    )
    first = next(r for r in table if r["protocol"] == VARIANTS[0] and r["seed"] == 0)
    rec = first["_recording"]
    for r in table:
        r.pop("_recording", None)
    if video:
        written.append(save_video(rec, out / "fig_3_1_trajectories.gif", R))
    plt = _plt()

    fig, ax = plt.subplots(figsize=(6.5, 6))
    plot_paths(
        rec, ax, title=f"Figure 3.1 analogue: {VARIANTS[0]}, seed 0, t_s = {_fmt(first['t_s'])} s"
    )
    written.append(save_figure(fig, out / "fig_3_1_trajectories.png"))
    last = rec.positions[-1]
    fig, ax = plt.subplots(figsize=(6.5, 6))
    plot_lattice_formation(
        last[~np.isnan(last[:, 0])], lattice, ax, title="Figure 3.2 analogue: final formation"
    )
    written.append(save_figure(fig, out / "fig_3_2_formation.png"))
    fig, ax = plt.subplots(figsize=(7, 4))
    plot_neighbour_counts(rec, R, ax, title="Figure 3.3 analogue: neighbours of each robot")
    written.append(save_figure(fig, out / "fig_3_3_neighbours.png"))

    md = [
        "# Table 3.1: t_s and the final groups of neighbours, thesis beside ours",
        "",
        "t_s: the average square root of the control edges below 0.1 m (Section 3.6).",
        "Our neighbour sets are each robot's control neighbours (the robots at the",
        f"other ends of its control edges) at t_s; '-' means t_s was not reached in {t_max:g} s.",
        "",
        "| run | thesis t_s (s) | thesis neighbours | "
        "ours: variant | t_s (s) | lattice defects | path ratio | neighbours |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for k in range(runs):
        th = THESIS["table_3_1"][k] if k < len(THESIS["table_3_1"]) else None
        for j, p in enumerate(VARIANTS):
            r = next(x for x in table if x["protocol"] == p and x["seed"] == k)
            lead = (
                [str(k + 1), _fmt(th["t_s"]), _sets(th["neighbours"])]
                if th and j == 0
                else ["", "", ""]
            )
            md.append(
                "| "
                + " | ".join(
                    lead
                    + [p, _fmt(r["t_s"]), _fmt(r["lattice_defects"]), _fmt(r["path_ratio"])]
                    + [_sets(r["neighbours"])]
                )
                + " |"
            )
    th_ts = [row["t_s"] for row in THESIS["table_3_1"]]
    md += [
        "",
        f"Thesis t_s: median {np.median(th_ts):.2f} s, range {min(th_ts):.2f}-{max(th_ts):.2f} s.",
    ]
    for p in VARIANTS:
        ts = [r["t_s"] for r in table if r["protocol"] == p and r["t_s"] is not None]
        if ts:
            md.append(
                f"{p}: t_s reached in {len(ts)}/{runs} runs, median {np.median(ts):.2f} s, "
                f"range {min(ts):.2f}-{max(ts):.2f} s."
            )
        else:
            md.append(f"{p}: t_s reached in 0/{runs} runs.")
    md += [
        "",
        "Edge agreement at the stop (all runs of a variant, summed): an edge i -> j is",
        "opposed when j's edge to i wants exactly the opposite displacement, conflicting",
        "when it wants another, one-sided when j has no edge to i.",
        "",
        "| variant | edges | opposed | conflicting | one-sided |",
        "|---|---|---|---|---|",
    ]
    for p in VARIANTS:
        agg = {"edges": 0, "opposed": 0, "conflicting": 0, "one_sided": 0}
        for r in table:
            if r["protocol"] == p:
                for k in agg:
                    agg[k] += r["edge_agreement"][k]
        md.append(
            f"| {p} | {agg['edges']} | {agg['opposed']} | {agg['conflicting']} | "
            f"{agg['one_sided']} |"
        )
    (out / "table_3_1.md").write_text("\n".join(md) + "\n")
    written.append(out / "table_3_1.md")

    # success of the 9-robot case under the converged rule
    jobs = [(p, k, "converged", t_max, 0) for p in (*VARIANTS, SEEDED) for k in range(seeds)]
    success = run_parallel(
        _thesis_one, jobs, workers=workers, progress=progress, label="9-robot starts"
    )
    md = [
        f"# The 9-robot case of Section 3.6: {seeds} random starts per variant",
        "",
        "converged: at the end of the run, every sensed link within 0.5 m of Upsilon, the",
        "team connected and no shared site (the run stops when that holds with the team at",
        f"rest, or at {t_max:g} s; tau = 0.01 s).  t_conv: when it first held.",
        "",
        "| variant | converged | median t_conv (s) | median path ratio | "
        "min separation (m) | connected throughout | median defects at the end |",
        "|---|---|---|---|---|---|---|",
    ]
    for p in (*VARIANTS, SEEDED):
        sel = [r for r in success if r["protocol"] == p]
        ok = [r for r in sel if r["converged"]]
        md.append(
            f"| {p} | {len(ok)}/{len(sel)} | {_fmt(_median([r['t_converged'] for r in ok]))} | "
            f"{_fmt(_median([r['path_ratio'] for r in ok]))} | "
            f"{_fmt(min(r['min_pair_distance'] for r in sel))} | "
            f"{sum(bool(r['connected_throughout']) for r in sel)}/{len(sel)} | "
            f"{_fmt(_median([r['lattice_defects'] for r in sel]), 1)} |"
        )
    (out / "success.md").write_text("\n".join(md) + "\n")
    written.append(out / "success.md")

    # growth and failure: one recorded run each, then the fractions over team_seeds
    from swarmshaper.runner import run

    # the recorded runs are seed 0 of VARIANTS[1]: their rows come from them, not run again
    # (the recorder's sampling does not steer a run: the same metrics)
    recorded: dict[tuple[str, str, int], dict[str, Any]] = {}
    for kind, build in (("growth", growth_scenario), ("failure", failure_scenario)):
        sc = _recorded(
            build(VARIANTS[1], seed=0, **({} if team_t_max is None else {"t_max": team_t_max})), 5
        )
        res = run(sc)
        if team_seeds > 0:
            recorded[(kind, VARIANTS[1], 0)] = _team_row(kind, VARIANTS[1], 0, res.metrics)
        fig, axes = plt.subplots(1, 2, figsize=(12, 5.5))
        plot_paths(res.recording, axes[0], title=f"{kind}: {VARIANTS[1]}, seed 0", labels=False)
        plot_team_size(res.recording, axes[1])
        axes[1].set_title("team size and formation error")
        written.append(save_figure(fig, out / f"{kind}.png"))
    jobs = [
        (kind, p, k, team_t_max)
        for p in (VARIANTS[1], SEEDED)
        for kind in ("growth", "failure")
        for k in range(team_seeds)
    ]
    todo = [j for j in jobs if j[:3] not in recorded]
    done = run_parallel(
        _team_one, todo, workers=workers, progress=progress, label="growth/failure seeds"
    )
    by_job = dict(zip((j[:3] for j in todo), done, strict=True)) | recorded
    teams = [by_job[j[:3]] for j in jobs]
    md = [
        f"# Robots joining and leaving: {team_seeds} seeds each, {VARIANTS[1]} and {SEEDED}",
        "",
        "growth: 9 robots, then 3 waves of 3 at t = 8, 20, 32 s placed within 18 m of a",
        "member (join = {count, near}); failure: 18 robots, a third removed at t = 10 s.",
        "Re-converged: the lattice measure's converged (links in Upsilon, connected, no",
        "shared site) holds again after the event, before the next event or t_max.",
        "",
        f"{SEEDED}: robot 0 is the seed; newcomers start free.",
        "",
        "| run | variant | every event re-converged | last event re-converged | "
        "converged at the end | median time after the last event (s) | connected throughout "
        "| re-converged, of the runs that stayed connected |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for p, kind in ((p, kind) for p in (VARIANTS[1], SEEDED) for kind in ("growth", "failure")):
        sel = [r for r in teams if r["kind"] == kind and r["protocol"] == p]
        md.append(
            f"| {kind} | {p} | {sum(r['reconverged_all'] for r in sel)}/{len(sel)} | "
            f"{sum(r['reconverged_last'] for r in sel)}/{len(sel)} | "
            f"{sum(bool(r['converged']) for r in sel)}/{len(sel)} | "
            f"{_fmt(_median([r['after_s'][-1] for r in sel if r['after_s']]))} | "
            f"{sum(bool(r['connected_throughout']) for r in sel)}/{len(sel)} | "
            f"{sum(r['reconverged_last'] for r in sel if r['connected_throughout'])}/"
            f"{sum(bool(r['connected_throughout']) for r in sel)} |"
        )
    (out / "teams.md").write_text("\n".join(md) + "\n")
    written.append(out / "teams.md")

    (out / "summary.json").write_text(
        json.dumps(
            {"table_3_1": table, "success": success, "teams": teams}, indent=1, default=float
        )
    )
    written.append(out / "summary.json")
    return written
