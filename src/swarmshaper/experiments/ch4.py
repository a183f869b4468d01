"""Section 4.5 reproduced: arbitrary formations with no communication, R = 35 m.

``reproduce(out_dir)`` writes

* ``fig_4_2_team1_<variant>.png`` / ``fig_4_4_team2_<variant>.png``: paths of
  the 8- and 5-robot teams from the thesis's exact starts (4.46)-(4.47), with
  the formations D_1, D_2 (Figures 4.3 and 4.5) drawn beside them;
* ``fig_4_6_edge_norm.png``: the norm sum of control edges over time for six
  robots under Protocol 4.4.1 with the thesis's p = 0.94 (activation
  probability 0.06), showing the escapes from false mappings;
* ``fig_4_7_sweep.png`` and ``sweep.csv``: activations and time to formation
  against the probability for six robots, several seeds per value;
* ``teams.md/.csv``: every variant on both teams with its outcome and the
  evidence of why it fails where it fails (remaps, returns to earlier
  points, time spent with two robots on one point).

The six-robot team (the thesis does not print it) is the first six points
of D_1 and of the start X_1, which is again D_1 turned by 120 degrees.
"""

from __future__ import annotations

import csv
import json
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from swarmshaper.experiments._common import (
    Progress,
    results_db,
    run_parallel,
    save_figure,
    save_video,
)
from swarmshaper.runner import run
from swarmshaper.scenario import Scenario, scenario_from_dict

__all__ = [
    "reproduce",
    "random_study",
    "random_scenario",
    "thesis_scenario",
    "THESIS",
    "VARIANTS",
    "mapping_evidence",
]

THESIS: dict[str, Any] = json.loads(
    resources.files("swarmshaper.experiments").joinpath("thesis_ch4.json").read_text()
)
#: thesis p = 0.94 is read as the probability of NOT running: activation 0.06
THESIS_P = 0.94
VARIANTS = ("ch4-arbitrary", "ch4-probabilistic", "ch4-arbitrary-plus")


def team(k: int) -> tuple[list[list[float]], list[list[float]]]:
    """Start and formation of team ``k``: 1 (eight robots), 2 (five) or 6 (six)."""
    if k == 1:
        return THESIS["team_1_start"], THESIS["formation_1"]
    if k == 2:
        return THESIS["team_2_start"], THESIS["formation_2"]
    if k == 6:
        return THESIS["team_1_start"][:6], THESIS["formation_1"][:6]
    raise ValueError(f"no team {k}")


def thesis_scenario(
    k: int,
    protocol: str,
    *,
    activation_probability: float | None = None,
    seed: int = 0,
    t_max: float = 120.0,
) -> Scenario:
    """Team ``k`` of Section 4.5 as a scenario (exact start, R = 35 m, dt = 0.01 s)."""
    start, D = team(k)
    data: dict[str, Any] = {
        "name": f"thesis-ch4-team{k}",
        "protocol": protocol,
        "seed": seed,
        "sensing": {"range": THESIS["sensing_range"]},
        "formation": {"points": D},
        "robots": {"positions": start},
        "stop": {"t_max": t_max, "tolerance": 0.1},
    }
    if protocol == "ch4-probabilistic" and activation_probability is None:
        activation_probability = 1.0 - THESIS_P
    if activation_probability is not None:
        data["activation_probability"] = activation_probability
    return scenario_from_dict(data)


def mapping_evidence(rec) -> dict[str, Any]:
    """Why a run failed, from its recording.

    Returns
    -------
    dict
        ``remaps``; ``returns`` (remaps to a point the robot held before: mapping
        loops); ``duplicate_time_fraction`` (share of steps with two robots
        claiming one point: disagreeing decisions); ``final_rest`` (whether the
        team was at rest at the end with the formation unreached: a local
        minimum).
    """
    ev = rec.events
    remap = ev[ev[:, 2] == 1] if ev.size else ev
    seen: dict[int, set[int]] = {}
    returns = 0
    for _step, robot, _, old, new in remap.tolist():
        s = seen.setdefault(robot, set())
        if old >= 0:
            s.add(old)
        if new in s:
            returns += 1
    deg = rec.degree
    n = rec.points.shape[1]
    dup = float(np.mean(deg < n)) if deg.size else 0.0
    rest = bool(rec.max_control[-1] < 0.05) if rec.max_control.size else False
    return {
        "remaps": int(len(remap)),
        "returns": returns,
        "duplicate_time_fraction": dup,
        "final_rest": rest,
    }


def decision_disagreement(rec, scenario: Scenario, every_s: float = 5.0) -> dict[str, float]:
    """How often robots' mapping decisions disagree, replayed from a recording.

    At snapshots every ``every_s`` seconds each robot's decision is recomputed
    from its own view (decisions are deterministic functions of the view).
    For every robot i and sensed neighbour j it records whether i's groups give
    j more than one point (``within``: the robot's own cliques disagree) and
    whether none of them is the point j gives itself (``across``: neighbours
    disagree about j).

    Returns
    -------
    dict
        ``within`` and ``across`` as fractions of (i, j) pairs.
    """
    from swarmshaper.build import make_brain
    from swarmshaper.engine.localview import LocalView
    from swarmshaper.engine.sensors.neighbours import sense

    prot = make_brain(scenario)
    step = max(1, int(round(every_s / max(rec.times[1] - rec.times[0], 1e-9))))
    within = across = total = 0
    for k in range(0, rec.times.size, step):
        x = rec.positions[k]
        links = sense(x, scenario.sensing)
        own_pts, given = {}, {}
        for i in range(x.shape[0]):
            a, b = links.offsets[i], links.offsets[i + 1]
            v = LocalView.make(links.displacement[a:b], own_id=i)
            own, mapped = prot.map_neighbourhood(v)
            own_pts[i] = own
            tg = links.target[a:b]
            for g, pts in mapped:
                for member, pt in zip(g, pts, strict=True):
                    if member > 0:
                        given.setdefault((i, int(tg[member - 1])), set()).add(int(pt))
        for (_i, j), pts in given.items():
            total += 1
            within += len(pts) > 1
            across += own_pts[j] not in pts
    return {"within": within / max(total, 1), "across": across / max(total, 1)}


def j_orientation_evidence(k: int) -> dict[str, int]:
    """At team k's exact start (its formation turned by 120 degrees), how often the
    faithful decision prefers, by J (4.12), another mapping over the shape-true one
    (robot r to point r, the correspondence of the turn)."""
    from swarmshaper.build import make_brain
    from swarmshaper.engine.localview import LocalView
    from swarmshaper.engine.sensors.neighbours import sense
    from swarmshaper.protocols.ch4_arbitrary import _j_scores
    from swarmshaper.protocols.ch4_groups import local_points

    start, D = team(k)
    x, D = np.asarray(start, float), np.asarray(D, float)
    sc = thesis_scenario(k, "ch4-arbitrary")
    prot = make_brain(sc)
    links = sense(x, sc.sensing)
    prefer = groups = own_true = 0
    for i in range(x.shape[0]):
        a, b = links.offsets[i], links.offsets[i + 1]
        v = LocalView.make(links.displacement[a:b], own_id=i)
        own, mapped = prot.map_neighbourhood(v)
        own_true += own == i
        ids = np.concatenate([[i], links.target[a:b]])
        xl = local_points(links.displacement[a:b])
        for g, pts in mapped:
            j_true = _j_scores(xl[g], D[ids[g]][None])[0]
            j_chosen = _j_scores(xl[g], D[pts][None])[0]
            groups += 1
            prefer += j_chosen > j_true + 1e-9
    return {
        "groups": groups,
        "j_prefers_other": prefer,
        "robots": x.shape[0],
        "own_point_shape_true": own_true,
    }


def _one(args: tuple[int, str, float | None, int, float]) -> dict[str, Any]:
    return _one_with_recording(args)[0]


def _one_with_recording(args: tuple[int, str, float | None, int, float]):
    k, protocol, act, seed, t_max = args
    res = run(thesis_scenario(k, protocol, activation_probability=act, seed=seed, t_max=t_max))
    m = res.metrics
    out = {
        "team": k,
        "protocol": protocol,
        "activation_probability": act,
        "seed": seed,
        **{
            key: m[key]
            for key in (
                "converged",
                "outcome",
                "t_m",
                "t_converged",
                "sim_time",
                "formation_error",
                "shape_error",
                "path_ratio",
                "min_pair_distance",
                "protocol_activations",
                "valid_activations",
                "wall_time_s",
            )
        },
    }
    out.update(mapping_evidence(res.recording))
    sc = thesis_scenario(k, protocol, activation_probability=act, seed=seed, t_max=t_max)
    out.update(
        {f"disagree_{key}": v for key, v in decision_disagreement(res.recording, sc).items()}
    )
    return out, res.recording


def _describe_sweep(job: list[Any]) -> tuple[int, dict[str, Any]]:
    """A Figure 4.7 job's database row: its seed and parameters."""
    n, protocol, a, seed, t_max = job
    return int(seed), {"n": n, "protocol": protocol, "activation_probability": a, "t_max": t_max}


def _describe_random(job: list[Any]) -> tuple[int, dict[str, Any]]:
    """A random-formation job's database row: its seed and parameters."""
    n, protocol, seed, t_max = job
    return int(seed), {"n": n, "protocol": protocol, "t_max": t_max}


def reproduce(
    out_dir: str | Path,
    *,
    t_max: float = 120.0,
    sweep_probabilities: tuple[float, ...] = (0.02, 0.04, 0.06, 0.1, 0.2, 0.3, 0.5),
    sweep_seeds: int = 3,
    sweep_t_max: float = 60.0,
    progress: bool | Progress | None = False,
    workers: int | None = None,
    video: bool = True,
    db: str | Path | None = None,
) -> list[Path]:
    """Run the Section 4.5 study; see the module docstring for the files written
    (with ``video``, also a short GIF of team 1 under each protocol).

    ``db``: a results database (docs/sweeps.md) that keeps the Figure 4.7
    sweep's runs (study ``"ch4-sweep"``); the four team runs, whose
    recordings make the figures, always run."""
    from swarmshaper.analysis.plots import _plt, plot_objective_map, plot_paths

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    jobs = [(k, p, None, 0, t_max) for k in (1, 2) for p in VARIANTS]
    done = run_parallel(
        _one_with_recording, jobs, workers=workers, progress=progress, label="team runs"
    )
    teams = [row for row, _ in done]
    recordings = {(row["team"], row["protocol"]): rec for row, rec in done}
    keys = list(teams[0])
    with open(out / "teams.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(teams)
    written.append(out / "teams.csv")
    md = [
        f"# Section 4.5 teams from the thesis's exact starts (t_max {t_max:g} s)",
        "",
        "| team | variant | converged | outcome | t_conv (s) | formation error (m) | "
        "activations | valid | remaps | returns | time with a shared point | at rest at end | "
        "groups disagree | neighbours disagree |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in teams:
        md.append(
            f"| {r['team']} ({'8' if r['team'] == 1 else '5'} robots) | {r['protocol']} | "
            f"{r['converged']} | {r['outcome']} | {r['t_converged'] or '-'} | "
            f"{r['formation_error']:.3f} | {r['protocol_activations']} | "
            f"{r['valid_activations']} | {r['remaps']} | {r['returns']} | "
            f"{100 * r['duplicate_time_fraction']:.0f}% | {r['final_rest']} | "
            f"{100 * r['disagree_within']:.0f}% | {100 * r['disagree_across']:.0f}% |"
        )
    md += [
        "",
        f"ch4-probabilistic runs with activation probability {1 - THESIS_P:.2f} "
        f"(the thesis's p = {THESIS_P} read as the probability of not running).",
        "returns: remaps to a point the robot held before (mapping loops); time with a",
        "shared point: share of steps in which two robots claim one point (disagreeing",
        "decisions); at rest at end with the formation unreached: a local minimum.",
        "groups disagree: share of (robot, neighbour) pairs, at snapshots every 5 s, in which",
        "the robot's own cliques give the neighbour different points; neighbours disagree:",
        "share in which no clique gives the neighbour the point it takes itself.",
        "",
    ]
    for k in (1, 2):
        e = j_orientation_evidence(k)
        md.append(
            f"At team {k}'s exact start (its formation turned by 120 degrees), J (4.12) "
            f"prefers another mapping over the shape-true one in {e['j_prefers_other']} of "
            f"{e['groups']} groups, and {e['own_point_shape_true']} of {e['robots']} robots "
            "take their shape-true point."
        )
    (out / "teams.md").write_text("\n".join(md) + "\n")
    written.append(out / "teams.md")

    plt = _plt()
    for k, fig_no in ((1, "4_2"), (2, "4_4")):
        start, D = team(k)
        for p in VARIANTS:
            rec = recordings[(k, p)]
            if video and k == 1:
                written.append(
                    save_video(rec, out / f"fig_4_2_team1_{p}.gif", THESIS["sensing_range"])
                )
            fig, axes = plt.subplots(
                1,
                2,
                figsize=(13, 6),
                constrained_layout=True,
                gridspec_kw={"width_ratios": [1.4, 1]},
            )
            plot_paths(
                rec,
                axes[0],
                title=f"Figure {fig_no.replace('_', '.')} analogue: team {k} under {p}",
            )
            plot_objective_map(np.asarray(D, float), axes[1])
            axes[1].set_title(f"Figure {'4.3' if k == 1 else '4.5'}: formation D_{k}")
            written.append(save_figure(fig, out / f"fig_{fig_no}_team{k}_{p}.png"))
    # Figure 4.6: norm sum of control edges, six robots, p = 0.94
    fig, ax = plt.subplots(figsize=(9, 4.5), constrained_layout=True)
    for p in ("ch4-probabilistic", "ch4-arbitrary-plus"):
        act = 1.0 - THESIS_P
        rec = run(thesis_scenario(6, p, activation_probability=act, t_max=sweep_t_max)).recording
        ax.plot(rec.step_times, rec.edge_norm_sum, label=f"{p} (activation {act:.2f})")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("norm sum of control edges (m)")
    ax.set_yscale("symlog", linthresh=1e-2)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title("Figure 4.6 analogue: six robots, thesis p = 0.94")
    written.append(save_figure(fig, out / "fig_4_6_edge_norm.png"))
    # Figure 4.7: the sweep
    jobs = [
        (6, p, a, s, sweep_t_max)
        for p in ("ch4-probabilistic", "ch4-arbitrary-plus")
        for a in sweep_probabilities
        for s in range(sweep_seeds)
    ]
    with results_db(db) as store:
        sweep = run_parallel(
            _one,
            jobs,
            workers=workers,
            progress=progress,
            label="Figure 4.7 sweep",
            db=store,
            study="ch4-sweep",
            describe=_describe_sweep,
        )
    with open(out / "sweep.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(sweep[0]))
        w.writeheader()
        w.writerows(sweep)
    written.append(out / "sweep.csv")
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8), constrained_layout=True)
    summary = []
    for p, mk in (("ch4-probabilistic", "o-"), ("ch4-arbitrary-plus", "s--")):
        rows = [r for r in sweep if r["protocol"] == p]
        xs, acts, times, succ = [], [], [], []
        for a in sweep_probabilities:
            sel = [r for r in rows if r["activation_probability"] == a]
            xs.append(1.0 - a)
            acts.append(float(np.mean([r["protocol_activations"] for r in sel])))
            times.append(
                float(np.mean([r["t_converged"] if r["converged"] else r["sim_time"] for r in sel]))
            )
            succ.append(sum(r["converged"] for r in sel))
            summary.append((p, 1.0 - a, a, succ[-1], len(sel), acts[-1], times[-1]))
        axes[0].plot(xs, acts, mk, label=p)
        axes[1].plot(xs, times, mk, label=p)
    axes[0].set_ylabel("protocol activations (mean count)")
    axes[1].set_ylabel(f"time to formation (s; {sweep_t_max:g} = not reached)")
    for ax in axes:
        ax.set_xlabel("thesis p (= 1 - activation probability)")
        ax.grid(alpha=0.3)
        ax.legend()
    fig.suptitle("Figure 4.7 analogue: six robots")
    written.append(save_figure(fig, out / "fig_4_7_sweep.png"))
    md = [
        f"# Figure 4.7 sweep: six robots, {sweep_seeds} seeds per value, t_max {sweep_t_max:g} s",
        "",
        "| variant | thesis p | activation probability | converged | mean activations | "
        "mean time (s) |",
        "|---|---|---|---|---|---|",
    ]
    md += [
        f"| {p} | {tp:.2f} | {a:.2f} | {s}/{n} | {ac:.0f} | {t:.1f} |"
        for p, tp, a, s, n, ac, t in summary
    ]
    md += [
        "",
        "Thesis: a U-shaped time curve over p, and 'when the probability is smaller than",
        "0.7, the robot team is always trapped in some infinite loop'.",
    ]
    (out / "sweep.md").write_text("\n".join(md) + "\n")
    written.append(out / "sweep.md")
    return written


def random_scenario(n: int, protocol: str, seed: int, *, t_max: float = 60.0) -> Scenario:
    """n robots, a random formation (spacing 10 m, connected under R = 35 m) and a
    random connected start (mean sensing degree about 8), both drawn from ``seed``."""
    import math

    R = THESIS["sensing_range"]
    data: dict[str, Any] = {
        "name": f"random-ch4-{n}",
        "protocol": protocol,
        "seed": seed,
        "sensing": {"range": R},
        "formation": {"shape": "random", "n": n, "spacing": 10.0},
        "robots": {"count": n, "region": math.sqrt(n * math.pi * R * R / 8.0)},
        "stop": {"t_max": t_max, "tolerance": 0.1},
    }
    if protocol == "ch4-probabilistic":
        data["activation_probability"] = 1.0 - THESIS_P
    return scenario_from_dict(data)


def _one_random(args: tuple[int, str, int, float]) -> dict[str, Any]:
    n, protocol, seed, t_max = args
    m = run(random_scenario(n, protocol, seed, t_max=t_max)).metrics
    return {"n": n, "protocol": protocol, "seed": seed} | {
        k: m[k]
        for k in (
            "converged",
            "outcome",
            "t_converged",
            "path_ratio",
            "formation_error",
            "protocol_activations",
            "wall_time_s",
        )
    }


def random_study(
    out_dir: str | Path,
    *,
    sizes: tuple[int, ...] = (8, 20, 50),
    runs: int = 20,
    protocols: tuple[str, ...] = ("ch4-probabilistic", "ch4-arbitrary-plus"),
    faithful_sizes: tuple[int, ...] = (8,),
    t_max: float = 60.0,
    root_seed: int = 0,
    progress: bool | Progress | None = False,
    workers: int | None = None,
    db: str | Path | None = None,
) -> list[Path]:
    """Random arbitrary formations of several sizes: success, path ratio, time.

    Seeds come from ``SeedSequence(root_seed).spawn(runs)``; run k of every
    variant and size uses the same seed.  The faithful protocols cost about
    13 ms per activation at n = 20 (minutes per run), so they run only at
    ``faithful_sizes``.  ``db``: a results database that keeps every run
    (study ``"ch4-random"``).
    """
    from swarmshaper.experiments.ch2 import run_seeds

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    seeds = run_seeds(root_seed, runs)
    jobs = [
        (n, p, s, t_max)
        for n in sizes
        for p in protocols
        for s in seeds
        if p == "ch4-arbitrary-plus" or n in faithful_sizes
    ]
    with results_db(db) as store:
        rows = run_parallel(
            _one_random,
            jobs,
            workers=workers,
            progress=progress,
            label="random formations",
            db=store,
            study="ch4-random",
            describe=_describe_random,
        )
    with open(out / "random.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    md = [
        f"# Random arbitrary formations: {runs} seeds per size and variant, t_max {t_max:g} s",
        "",
        "| n | variant | converged | outcomes | path ratio median | t_conv median (s) |",
        "|---|---|---|---|---|---|",
    ]
    for n in sizes:
        for p in protocols:
            sel = [r for r in rows if r["n"] == n and r["protocol"] == p]
            if not sel:
                continue
            ok = [r for r in sel if r["converged"]]
            oc: dict[str, int] = {}
            for r in sel:
                oc[r["outcome"]] = oc.get(r["outcome"], 0) + 1
            pr = np.median([r["path_ratio"] for r in ok]) if ok else None
            tc = np.median([r["t_converged"] for r in ok]) if ok else None
            md.append(
                f"| {n} | {p} | {len(ok)}/{len(sel)} | "
                f"{', '.join(f'{k}: {v}' for k, v in sorted(oc.items()))} | "
                f"{'-' if pr is None else f'{pr:.2f}'} | {'-' if tc is None else f'{tc:.1f}'} |"
            )
    (out / "random.md").write_text("\n".join(md) + "\n")
    return [out / "random.csv", out / "random.md"]
