"""The ``mse`` port against the authors' code, in distribution (issue 19, part 3).

For each shape, swarm size n and seed, the authors' MATLAB code of mean-shift
exploration (G. Sun, R. Zhou, Z. Ma et al., Nature Communications 14, 3476, 2023;
github.com/WindyLab/Shape-assembly-code, MIT licence per its README) is run in GNU
Octave by ``benchmarks/mse_octave.py`` (one Octave process at a time, under
``nice -n 10``).  Then the port (``protocol = "mse"``) is started from **the same
start positions on the same grey image and cell**, but with its **own** random
informed robots and initial heading beliefs, drawn from the port's seed (the same
integer; numpy's stream, not Octave's, so the draws differ).  Trajectories then differ
run by run, and only the distributions are compared.  (From the same draws the port
follows the code to 1e-12 m: docs/peers.md, "The port against the authors' code".)

Curves
    The entering rate M2 and the coverage rate M1 of every run, as the authors' code
    records them: in the frame of the mean of the robots' beliefs of the target pose
    (``GetShapeCenter``; docs/peers.md, row 7), on a grid every 0.1 s from 0 to T.
    ``t_enter`` is the first time M2 = 1, ``t_cover`` the first time M1 >= 0.99; a run
    that never gets there within T counts as T (censored; the tables say how many).

Tolerance (fixed before any port-versus-Octave comparison was made)
    Per configuration (shape, n), 10 seeds each, paired by start (port seed s starts
    where Octave seed s started).  The port *agrees* with the code when all of these
    hold:

    1. Curves: D = max over the time grid of |median_port(t) - median_Octave(t)|, the
       largest gap between the two median curves, is at most **0.15** for M2 and for
       M1 (M2 moves in steps of 1/n; 0.15 is 7.5 robots of 50).
    2. Times: |median_port - median_Octave| is at most **0.75 s** for ``t_enter`` and
       for ``t_cover``.
    3. No test detects a difference: an exact paired permutation test (all 2^10
       swaps of the labels within the pairs) of each of the four statistics above
       (D for M2, D for M1, and the two differences of medians) gives a p-value that
       Holm's method, over all 4 x 4 = 16 tests of the study, does not reject at a
       family-wise level of **0.05**.

    A 95 % bootstrap interval of each difference of medians (10,000 resamples of the
    pairs, fixed seed) is reported beside it; it is not part of the verdict.

Duration
    T is set per n from a first measured Octave run (the curves saturate by then; the
    total Octave CPU of the study was sized to about 90 minutes): see ``DURATION``.

Outputs (``--out``, default ``out/mse-validate``, not committed):
    ``<shape>-n<n>-s<seed>-t<T>/``: the harness's output of each Octave run, kept as a
    cache (a rerun reuses any cached run with at least the needed duration; the code's
    curves do not depend on the duration asked, docs/peers.md "Reproducibility");
    ``port-<shape>-n<n>-s<seed>-t<T>.npz``: the port's curves;
    ``validation.json``: every statistic, p-value and verdict.
With ``--figure`` the side-by-side figure (median curves, interquartile bands) and
with ``--reference DIR`` the small reference form of the Octave curves and starts
(no image) that tests/test_mse_validation.py checks the port against.

Usage::

    export SWARMSHAPER_MSE_CODE=path/to/Shape-assembly-code   # or --code
    .venv/bin/python benchmarks/mse_validate.py \\
        --figure docs/figures/mse_validation.png --reference tests/data/mse/validation
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
HARNESS = ROOT / "benchmarks" / "mse_octave.py"
SHAPES = ("R", "B")  # two of the five published shapes (the two smallest images)
SIZES = (50, 100)
SEEDS = 10
#: simulated seconds per n (sized from a first measured run; see the module docstring)
DURATION = {50: 3.5, 100: 4.0}
GRID = 0.1  # s between curve samples
DT = 0.01
CURVE_TOL = 0.15
TIME_TOL = 0.75  # s
ALPHA = 0.05
COVER_LEVEL = 0.99


# -- the authors' code, cached -------------------------------------------------------------


def _cached(out: Path, shape: str, n: int, seed: int, t: float) -> Path | None:
    """A cached Octave run of at least ``t`` seconds (the start-offset ones excluded)."""
    best = None
    for d in sorted(out.glob(f"{shape}-n{n}-s{seed}-t*")):
        f = d / "summary.json"
        if not f.is_file() or not (d / "mse_octave.npz").is_file():
            continue
        s = json.loads(f.read_text())
        if any(s.get("start_offset", [0, 0])):
            continue
        if s["steps"] * s["dt"] >= t - 1e-9 and (best is None or s["steps"] < best[0]):
            best = (s["steps"], d)
    return None if best is None else best[1]


def octave_run(out: Path, code: str, shape: str, n: int, seed: int, t: float) -> Path:
    """The folder of the Octave run (shape, n, seed) of at least ``t`` s; runs it if needed."""
    hit = _cached(out, shape, n, seed, t)
    if hit is not None:
        return hit
    dest = out / f"{shape}-n{n}-s{seed}-t{t:g}"
    cmd = ["nice", "-n", "10", sys.executable, str(HARNESS), "--shape", shape, "--n", str(n)]
    cmd += ["--seed", str(seed), "--t", f"{t:g}", "--traj-every", "1", "--out", str(dest)]
    cmd += ["--code", code]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if r.returncode != 0:
        raise SystemExit(f"mse_validate: Octave run failed: {r.stderr.strip()}")
    s = json.loads((dest / "summary.json").read_text())
    print(
        f"  octave {shape} n={n} seed={seed} T={t:g}: {time.perf_counter() - t0:.0f} s wall, "
        f"{s['octave_cpu_s']:.0f} s CPU",
        flush=True,
    )
    return dest


def octave_curves(folder: Path, t: float) -> dict:
    """Start, grey image, cell and the code's curves on the grid, from a harness output."""
    s = json.loads((folder / "summary.json").read_text())
    with np.load(folder / "mse_octave.npz") as z:
        a = {k: z[k] for k in ("start_pos", "gray", "entering", "coverage")}
    every = round(GRID / DT)
    m = round(t / DT)
    return {
        "summary": s,
        "start": a["start_pos"],
        "grey": a["gray"],
        "entering": a["entering"][: m + 1 : every],
        "coverage": a["coverage"][: m + 1 : every],
        "entering_steps": a["entering"][: m + 1],
        "coverage_steps": a["coverage"][: m + 1],
    }


# -- the port ------------------------------------------------------------------------------


def port_curves(
    summary: dict, start: np.ndarray, grey: np.ndarray, seed: int, t: float, every: int = 1
):
    """``(entering, coverage)`` of the port from ``start``, with its own draws (seed
    ``seed``), in the mean-belief frame as the code records them, every ``every`` steps
    (1: every step, as the study takes them)."""
    from swarmshaper.build import build_simulation
    from swarmshaper.formations.region import Region
    from swarmshaper.measures.region import coverage_rate, entering_rate
    from swarmshaper.scenario import scenario_from_dict

    ref, params = summary["reference"], summary["params"]
    with tempfile.TemporaryDirectory() as tmp:
        text = "\n".join(",".join(repr(float(v)) for v in row) for row in grey) + "\n"
        (Path(tmp) / "grey.csv").write_text(text)
        raw = {
            "protocol": "mse",
            "seed": seed,
            "formation": {
                "image": "grey.csv",
                "cell": summary["cell"],
                "origin": [ref["x"], ref["y"]],
                "heading": ref["heading"],
                "avoid_range": params["r_avoid"],
            },
            "robots": {
                "count": summary["n"],
                "init": "positions",
                "positions": np.asarray(start).tolist(),
                "radius": params["r_body"],
            },
            "sensing": {"range": params["r_sense"]},
            "control": {"dt": summary["dt"]},
            "stop": {"rule": "t-max", "t_max": t + 1.0},
            "protocol_options": {"max_speed": params["vel_max"]},
        }
        sim = build_simulation(scenario_from_dict(raw, file="validate.toml", base_dir=Path(tmp)))
    shape = Region(np.asarray(grey, dtype=float), summary["cell"])
    r_avoid = params["r_avoid"]
    steps = round(t / DT)
    ent = np.empty(steps // every + 1)
    cov = np.empty(steps // every + 1)
    for k in range(steps + 1):
        if k % every == 0:
            b = np.array([mem.state for mem in sim.world.objects("memory")])
            placed = shape.placed((b[:, 0].mean(), b[:, 1].mean()), b[:, 4].mean())
            x = sim.world.positions
            ent[k // every] = entering_rate(placed, x)
            cov[k // every] = coverage_rate(placed, x, r_avoid)
        if k < steps:
            sim.step()
    return ent, cov


def port_run(out: Path, summary: dict, start, grey, seed: int, t: float) -> dict:
    f = out / f"port-{summary['shape']}-n{summary['n']}-s{seed}-t{t:g}.npz"
    if f.is_file():
        with np.load(f) as z:
            ent, cov = z["entering"], z["coverage"]
    else:
        ent, cov = port_curves(summary, start, grey, seed, t)
        np.savez_compressed(f, entering=ent, coverage=cov)
    every = round(GRID / DT)
    return {
        "entering": ent[::every],
        "coverage": cov[::every],
        "entering_steps": ent,
        "coverage_steps": cov,
    }


# -- statistics ----------------------------------------------------------------------------


def first_time(values: np.ndarray, level: float, t: float) -> tuple[float, bool]:
    """First time (s) ``values >= level`` on the step grid, or ``(t, True)`` (censored)."""
    hit = np.flatnonzero(values >= level - 1e-12)
    return (float(hit[0] * DT), False) if hit.size else (float(t), True)


def statistics(port: np.ndarray, octave: np.ndarray) -> dict[str, float]:
    """The four statistics of the tolerance; ``port``, ``octave`` are dicts of arrays
    (runs first) with keys entering, coverage (grid), t_enter, t_cover."""
    return {
        "D_entering": float(
            np.abs(np.median(port["entering"], 0) - np.median(octave["entering"], 0)).max()
        ),
        "D_coverage": float(
            np.abs(np.median(port["coverage"], 0) - np.median(octave["coverage"], 0)).max()
        ),
        "dmed_t_enter": float(np.median(port["t_enter"]) - np.median(octave["t_enter"])),
        "dmed_t_cover": float(np.median(port["t_cover"]) - np.median(octave["t_cover"])),
    }


def paired_permutation(port: dict, octave: dict) -> dict[str, float]:
    """Exact p-values of the four statistics (absolute values) over all 2^k swaps of
    the labels within the k pairs."""
    k = len(port["t_enter"])
    obs = {key: abs(v) for key, v in statistics(port, octave).items()}
    ge = dict.fromkeys(obs, 0)
    total = 0
    for flips in itertools.product((False, True), repeat=k):
        f = np.array(flips)
        a = {key: np.where(_b(f, port[key]), octave[key], port[key]) for key in port}
        b = {key: np.where(_b(f, port[key]), port[key], octave[key]) for key in port}
        s = statistics(a, b)
        for key in obs:
            ge[key] += abs(s[key]) >= obs[key] - 1e-12
        total += 1
    return {key: ge[key] / total for key in obs}


def _b(f: np.ndarray, like: np.ndarray) -> np.ndarray:
    return f.reshape((-1,) + (1,) * (np.ndim(like) - 1))


def bootstrap_ci(x: np.ndarray, y: np.ndarray, rng: np.random.Generator, reps: int = 10_000):
    """95 % interval of median(x) - median(y), resampling the pairs."""
    k = len(x)
    idx = rng.integers(0, k, size=(reps, k))
    d = np.median(x[idx], axis=1) - np.median(y[idx], axis=1)
    return [float(np.quantile(d, 0.025)), float(np.quantile(d, 0.975))]


def holm(pvalues: dict[str, float], alpha: float) -> dict[str, bool]:
    """Holm's step-down: which hypotheses are rejected at family-wise ``alpha``."""
    order = sorted(pvalues, key=pvalues.get)
    m = len(order)
    rejected = dict.fromkeys(pvalues, False)
    for i, key in enumerate(order):
        if pvalues[key] <= alpha / (m - i):
            rejected[key] = True
        else:
            break
    return rejected


# -- the study -----------------------------------------------------------------------------


def run_octave(out: Path, code: str, shapes, sizes, seeds: int) -> None:
    """Every Octave run not cached yet, seed by seed across the configurations (so an
    interrupted study leaves every configuration with the same seeds)."""
    for seed in range(seeds):
        for shape, n in itertools.product(shapes, sizes):
            octave_run(out, code, shape, n, seed, DURATION[n])


def collect(out: Path, code: str, shapes, sizes, seeds: int, port_only: bool) -> dict:
    if not port_only:
        run_octave(out, code, shapes, sizes, seeds)
    data = {}
    for shape, n in itertools.product(shapes, sizes):
        t = DURATION[n]
        runs = {"octave": [], "port": []}
        for seed in range(seeds):
            folder = _cached(out, shape, n, seed, t)
            if folder is None:  # --port-only: what is there
                continue
            oc = octave_curves(folder, t)
            t0 = time.perf_counter()
            pc = port_run(out, oc["summary"], oc["start"], oc["grey"], seed, t)
            print(
                f"  {shape} n={n} seed={seed}: port {time.perf_counter() - t0:.1f} s",
                flush=True,
            )
            runs["octave"].append(oc)
            runs["port"].append(pc)
        if runs["octave"]:
            data[(shape, n)] = runs
    return data


def reduce_runs(runs: list[dict], t: float) -> dict:
    te = [first_time(r["entering_steps"], 1.0, t) for r in runs]
    tc = [first_time(r["coverage_steps"], COVER_LEVEL, t) for r in runs]
    return {
        "entering": np.array([r["entering"] for r in runs]),
        "coverage": np.array([r["coverage"] for r in runs]),
        "t_enter": np.array([x for x, _ in te]),
        "t_cover": np.array([x for x, _ in tc]),
        "censored": {"t_enter": sum(c for _, c in te), "t_cover": sum(c for _, c in tc)},
    }


def analyse(data: dict) -> dict:
    rng = np.random.default_rng(19)
    configs = {}
    pvals = {}
    for (shape, n), runs in data.items():
        t = DURATION[n]
        oc = reduce_runs(runs["octave"], t)
        pc = reduce_runs(runs["port"], t)
        keys = ("entering", "coverage", "t_enter", "t_cover")
        o = {k: oc[k] for k in keys}
        p = {k: pc[k] for k in keys}
        st = statistics(p, o)
        pv = paired_permutation(p, o)
        name = f"{shape}-n{n}"
        for key, v in pv.items():
            pvals[f"{name}:{key}"] = v
        configs[name] = {
            "shape": shape,
            "n": n,
            "T": t,
            "seeds": len(runs["octave"]),
            "statistics": st,
            "p_values": pv,
            "bootstrap_95": {
                "dmed_t_enter": bootstrap_ci(p["t_enter"], o["t_enter"], rng),
                "dmed_t_cover": bootstrap_ci(p["t_cover"], o["t_cover"], rng),
            },
            "octave": _describe(oc),
            "port": _describe(pc),
            "within_bounds": {
                "D_entering": st["D_entering"] <= CURVE_TOL,
                "D_coverage": st["D_coverage"] <= CURVE_TOL,
                "dmed_t_enter": abs(st["dmed_t_enter"]) <= TIME_TOL,
                "dmed_t_cover": abs(st["dmed_t_cover"]) <= TIME_TOL,
            },
            "octave_cpu_s": float(sum(r["summary"]["octave_cpu_s"] for r in runs["octave"])),
        }
    rejected = holm(pvals, ALPHA)
    for name, c in configs.items():
        c["rejected"] = {k: rejected[f"{name}:{k}"] for k in c["p_values"]}
        c["agree"] = all(c["within_bounds"].values()) and not any(c["rejected"].values())
    return {
        "tolerance": {
            "curve_max_median_gap": CURVE_TOL,
            "time_median_gap_s": TIME_TOL,
            "family_alpha_holm": ALPHA,
            "tests": len(pvals),
        },
        "configs": configs,
        "agree": bool(configs) and all(c["agree"] for c in configs.values()),
    }


def _describe(r: dict) -> dict:
    q = lambda a: [float(x) for x in np.quantile(a, [0.25, 0.5, 0.75])]  # noqa: E731
    return {
        "t_enter": [float(x) for x in r["t_enter"]],
        "t_cover": [float(x) for x in r["t_cover"]],
        "t_enter_quartiles": q(r["t_enter"]),
        "t_cover_quartiles": q(r["t_cover"]),
        "censored": r["censored"],
        "entering_quartiles": np.quantile(r["entering"], [0.25, 0.5, 0.75], axis=0)
        .round(4)
        .tolist(),
        "coverage_quartiles": np.quantile(r["coverage"], [0.25, 0.5, 0.75], axis=0)
        .round(4)
        .tolist(),
    }


def figure(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    configs = list(result["configs"].values())
    fig, axes = plt.subplots(2, len(configs), figsize=(3.6 * len(configs), 6.2), squeeze=False)
    for j, c in enumerate(configs):
        tgrid = np.arange(len(c["octave"]["entering_quartiles"][0])) * GRID
        for i, (key, label) in enumerate(
            (("entering", "entering rate M2"), ("coverage", "coverage rate M1"))
        ):
            ax = axes[i, j]
            for who, colour, name in (
                ("octave", "tab:blue", "authors' code (Octave)"),
                ("port", "tab:orange", "port (mse)"),
            ):
                lo, med, hi = (np.array(v) for v in c[who][f"{key}_quartiles"])
                ax.fill_between(tgrid, lo, hi, color=colour, alpha=0.25, lw=0)
                ax.plot(tgrid, med, color=colour, lw=1.6, label=f"{name}: median, IQR")
            ax.set_ylim(0.3 if key == "entering" else 0.5, 1.02)
            ax.grid(alpha=0.3)
            if i == 0:
                ax.set_title(f"{c['shape']}, n = {c['n']} ({c['seeds']} seeds)")
            if i == 1:
                ax.set_xlabel("time (s)")
            if j == 0:
                ax.set_ylabel(f"{label} (fraction)")
    axes[0, 0].legend(loc="lower right", fontsize=7)
    fig.suptitle(
        "MSE: the port against the authors' code from the same starts "
        "(curves in the mean-belief frame)",
        fontsize=10,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_reference(data: dict, result: dict, folder: Path, shape: str, n: int) -> None:
    """The small reference form for the test: the Octave curves' quartiles and times of
    every configuration, and for (shape, n) the starts (no image)."""
    folder.mkdir(parents=True, exist_ok=True)
    ref = {
        "source": "benchmarks/mse_validate.py (Octave runs of the authors' code, seeds 0-9)",
        "grid_s": GRID,
        "configs": {
            name: {
                "T": c["T"],
                "octave": {
                    k: c["octave"][k]
                    for k in ("t_enter", "t_cover", "entering_quartiles", "coverage_quartiles")
                },
            }
            for name, c in result["configs"].items()
        },
    }
    runs = data[(shape, n)]["octave"]
    s0 = runs[0]["summary"]
    ref["starts"] = {
        "config": f"{shape}-n{n}",
        "image_file": s0["image_file"],
        "gray_sha256": s0["gray_sha256"],
        "cell": s0["cell"],
        "reference": s0["reference"],
        "params": s0["params"],
        "dt": s0["dt"],
        "n": n,
        "shape": shape,
    }
    (folder / "octave_curves.json").write_text(json.dumps(ref, separators=(",", ":")) + "\n")
    np.savez_compressed(
        folder / f"starts-{shape}-n{n}.npz", start_pos=np.array([r["start"] for r in runs])
    )


def table(result: dict) -> str:
    lines = [
        "| shape, n | T | M2 gap D (p) | M1 gap D (p) | t_enter median Octave / port, "
        "diff (95% CI; p) | t_cover median Octave / port, diff (95% CI; p) | agree |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in result["configs"].values():
        st, pv, ci = c["statistics"], c["p_values"], c["bootstrap_95"]
        cells = [f"{c['shape']}, {c['n']}", f"{c['T']:g} s"]
        for key in ("D_entering", "D_coverage"):
            cells.append(f"{st[key]:.3f} (p = {pv[key]:.2f})")
        for key, tk in (("dmed_t_enter", "t_enter"), ("dmed_t_cover", "t_cover")):
            mo = c["octave"][f"{tk}_quartiles"][1]
            mp = c["port"][f"{tk}_quartiles"][1]
            cens = c["octave"]["censored"][tk] + c["port"]["censored"][tk]
            note = f", {cens} censored" if cens else ""
            cells.append(
                f"{mo:.2f} / {mp:.2f} s, {st[key]:+.2f} s ([{ci[key][0]:+.2f}, "
                f"{ci[key][1]:+.2f}]; p = {pv[key]:.2f}{note})"
            )
        cells.append("yes" if c["agree"] else "**no**")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--code", default=os.environ.get("SWARMSHAPER_MSE_CODE"))
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "mse-validate")
    ap.add_argument("--shapes", nargs="+", default=list(SHAPES))
    ap.add_argument("--n", type=int, nargs="+", default=list(SIZES))
    ap.add_argument("--seeds", type=int, default=SEEDS)
    ap.add_argument(
        "--port-only",
        action="store_true",
        help="no new Octave run: use the cached runs only (what is there)",
    )
    ap.add_argument(
        "--octave-only", action="store_true", help="only the Octave runs (fill the cache)"
    )
    ap.add_argument("--figure", type=Path, default=None)
    ap.add_argument("--reference", type=Path, default=None, metavar="DIR")
    a = ap.parse_args(argv)
    if not a.code and not a.port_only:
        print("mse_validate: --code or SWARMSHAPER_MSE_CODE (the authors' code)", file=sys.stderr)
        return 2
    a.out.mkdir(parents=True, exist_ok=True)
    if a.octave_only:
        run_octave(a.out, a.code, a.shapes, a.n, a.seeds)
        return 0
    data = collect(a.out, a.code, a.shapes, a.n, a.seeds, a.port_only)
    result = analyse(data)
    result["command"] = "benchmarks/mse_validate.py " + " ".join(
        f"{k} {v}" for k, v in (("--shapes", " ".join(a.shapes)), ("--n", " ".join(map(str, a.n))))
    )
    (a.out / "validation.json").write_text(json.dumps(result, indent=1) + "\n")
    print(table(result))
    print(f"agree: {result['agree']}")
    if a.figure is not None:
        figure(result, a.figure)
    if a.reference is not None and ("R", 50) in data:
        write_reference(data, result, a.reference, "R", 50)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
