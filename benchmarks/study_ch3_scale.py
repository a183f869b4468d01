"""Large Chapter 3 teams: success rate over seeds, and a figure of the final patch.

Each run is ``experiments.ch3.random_scenario(n, protocol, seed=k)``: a random
connected start at the density of the 9-robot case (one robot per about
178 m^2), R = 21 m, the lattice of (3.26), tau = 0.01 s, stop rule
``converged`` (every sensed link within 0.5 m of Upsilon, connected, no shared
site, at rest) or ``t_max``.  Seeds are ``0..k-1``.  For each size the script
prints one markdown row (success, median time to convergence, final lattice
defects, connectivity, path ratio, minimum separation, wall time) and saves
``ch3_patch_<n>.png`` (final positions of seed 0 with the free sites of the
fitted lattice next to them) and ``ch3_defects_<n>.png`` (seed 0's lattice
defects over time) in ``--out``.

Usage::

    python benchmarks/study_ch3_scale.py --sizes 100 1000 --seeds 20 --t-max 60
    python benchmarks/study_ch3_scale.py --sizes 10000 --seeds 1 --t-max 60
    python benchmarks/study_ch3_scale.py --sizes 100 --options '{"min_interval": 0.1}'
    python benchmarks/study_ch3_scale.py --protocol ch3-scalable-seeded --tau 0.05 \
        --sizes 10000 --seeds 1 --t-max 400

``ch3-scalable-seeded`` runs are ``experiments.ch3.seeded_scenario``: the same
start, the robot nearest its centroid told it is the seed, and ``--tau``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from swarmshaper.experiments.ch3 import TAU, random_scenario, seeded_scenario
from swarmshaper.runner import run


def _one(args: tuple[int, str, int, float, bool, dict, float]) -> dict:
    n, protocol, seed, t_max, keep, options, tau = args
    t0 = time.perf_counter()
    progress = None
    if n >= 5000:  # one long run: a bar over its simulated seconds
        from tqdm import tqdm

        bar = tqdm(total=round(t_max, 2), desc=f"n={n} seed {seed}", unit="sim s")

        def progress(phase: str, done: float, total: float) -> None:
            if phase == "run":
                bar.n = round(min(done, total), 2)
                bar.refresh()

    every = 50 if n >= 5000 else 0  # a recording of 10,000 robots per step is 1 GB
    if protocol == "ch3-scalable-seeded":  # the robot nearest the centre is the seed
        sc = seeded_scenario(
            n, seed=seed, tau=tau, t_max=t_max, options=options, record_every=every
        )
    else:
        sc = random_scenario(
            n, protocol, seed=seed, t_max=t_max, options=options, record_every=every
        )
    res = run(sc, progress=progress)
    m = res.metrics
    row = {
        k: m.get(k)
        for k in (
            "converged",
            "t_converged",
            "lattice_defects",
            "connected_throughout",
            "path_ratio",
            "min_pair_distance",
            "sim_time",
            "formation_error",
            "shape_error",
        )
    }
    row["seed"] = seed
    row["wall_s"] = time.perf_counter() - t0
    if keep:
        rec = res.recording
        last = rec.positions[-1]
        row["final"] = last[~np.isnan(last[:, 0])]
        row["defects_t"] = (np.asarray(rec.step_times), np.asarray(rec.lattice_defects))
    return row


def _med(v: list) -> str:
    v = [x for x in v if x is not None]
    return f"{np.median(v):.2f}" if v else "-"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 1000])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--t-max", type=float, default=60.0)
    ap.add_argument("--protocol", default="ch3-scalable-plus")
    ap.add_argument(
        "--options", type=json.loads, default={}, help="protocol options, JSON (e.g. '{}')"
    )
    ap.add_argument(
        "--tau", type=float, default=TAU, help="sampling period (s), ch3-scalable-seeded only"
    )
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--out", type=Path, default=Path("out/ch3-scale"))
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)

    print(
        f"python {platform.python_version()}, numpy {np.__version__}, {os.cpu_count()} cores; "
        f"{args.protocol} {json.dumps(args.options)}, tau {args.tau:g} s, t_max {args.t_max:g} s, "
        f"seeds 0..{args.seeds - 1}"
    )
    print()
    print(
        "| n | converged | median t_conv (s) | median final defects (%) | connected throughout "
        "| median path ratio | min separation (m) | median wall (s) |"
    )
    print("|---:|---|---:|---:|---|---:|---:|---:|")
    from swarmshaper.analysis.ch3_plots import plot_lattice_formation
    from swarmshaper.analysis.plots import _plt
    from swarmshaper.formations.scalable import ScalableFormation

    for n in args.sizes:
        jobs = [
            (n, args.protocol, k, args.t_max, k == 0, args.options, args.tau)
            for k in range(args.seeds)
        ]
        workers = 1 if n >= 5000 else args.workers
        from tqdm import tqdm

        with ProcessPoolExecutor(workers) as ex:
            rows = list(tqdm(ex.map(_one, jobs), total=len(jobs), desc=f"n={n}", unit="run"))
        ok = [r for r in rows if r["converged"]]
        defects = [100.0 * r["lattice_defects"] / n for r in rows]
        print(
            f"| {n} | {len(ok)}/{len(rows)} | {_med([r['t_converged'] for r in ok])} | "
            f"{_med(defects)} | {sum(bool(r['connected_throughout']) for r in rows)}/{len(rows)} | "
            f"{_med([r['path_ratio'] for r in rows])} | "
            f"{min(r['min_pair_distance'] for r in rows):.2f} | "
            f"{_med([r['wall_s'] for r in rows])} |",
            flush=True,
        )
        for r in rows:
            if not r["converged"]:
                print(
                    f"  seed {r['seed']} not converged at {r['sim_time']:.1f} s: "
                    f"{r['lattice_defects']} defects, formation error "
                    f"{r['formation_error']:.3g} m",
                    flush=True,
                )
        plt = _plt()
        fig, ax = plt.subplots(figsize=(7, 7))
        r0 = rows[0]
        state = "converged" if r0["converged"] else f"{r0['lattice_defects']} defects"
        plot_lattice_formation(
            r0["final"],
            ScalableFormation.thesis_3_26(),
            ax,
            labels=False,
            title=f"{n} robots, {args.protocol}, seed 0, t = {r0['sim_time']:.1f} s: {state}",
        )
        fig.savefig(args.out / f"ch3_patch_{n}.png", dpi=120)
        plt.close(fig)
        t, d = r0["defects_t"]
        fig, ax = plt.subplots(figsize=(7, 3))
        ax.plot(t, 100.0 * d / n, lw=1.2)
        ax.axhline(1.0, color="0.5", ls="--", lw=0.8)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("lattice defects (% of robots)")
        ax.set_ylim(0, 100)
        ax.set_title(f"{n} robots, {args.protocol}, seed 0")
        fig.tight_layout()
        fig.savefig(args.out / f"ch3_defects_{n}.png", dpi=120)
        plt.close(fig)


if __name__ == "__main__":
    main()
