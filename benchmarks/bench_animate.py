"""Render times and sizes of ``swarmshaper animate`` on a 1,000-robot run.

The recording is the Chapter 3 random scenario (``random_scenario(1000)``, the
thesis density, ``ch3-scalable-plus``) run through :func:`swarmshaper.runner.run`
for ``--sim-time`` simulated seconds, sampled every ``--record-every`` steps; it
is cached (``--cache``) so that only the first call simulates.  Then every
requested video is rendered and its wall time, frame count and size printed
(and written as JSON with ``--json``).

Usage::

    nice -n 10 .venv/bin/python benchmarks/bench_animate.py
    nice -n 10 .venv/bin/python benchmarks/bench_animate.py --n 1000 --sim-time 60 \\
        --video gif:1 --video gif --video mp4:1 --json /tmp/bench_animate.json

``--video FORMAT[:SPEED]``: ``gif:1`` is a 60-second GIF of a 60 s run (real
time), ``gif`` the default speed (a video of at most 20 s).  ``--range R`` also
draws the sensing links (the recording does not carry R).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path


def recording(n: int, sim_time: float, record_every: int, seed: int, cache: Path) -> Path:
    """The cached ``recording.npz`` of ``n`` robots for ``sim_time`` s (simulated if absent)."""
    path = cache / f"ch3-random-{n}-t{sim_time:g}-every{record_every}-seed{seed}.npz"
    if path.exists():
        return path
    from swarmshaper.experiments.ch3 import random_scenario
    from swarmshaper.runner import run

    sc = random_scenario(n, seed=seed, t_max=sim_time, rule="t-max", record_every=record_every)
    t = time.perf_counter()
    result = run(sc)
    print(f"simulated {n} robots for {sim_time:g} s in {time.perf_counter() - t:.1f} s")
    cache.mkdir(parents=True, exist_ok=True)
    result.recording.save(path)
    return path


def main(argv: list[str] | None = None) -> dict:
    """Run the benchmark; returns (and prints) the measurements."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=1000, help="robots (default 1000)")
    ap.add_argument("--sim-time", type=float, default=60.0, help="simulated seconds (60)")
    ap.add_argument("--record-every", type=int, default=5, help="steps per sample (5)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--fps", type=float, default=20.0)
    ap.add_argument("--trail", type=float, default=5.0)
    ap.add_argument("--range", type=float, default=None, help="draw sensing links within R")
    ap.add_argument(
        "--video",
        action="append",
        default=None,
        help="FORMAT[:SPEED], repeatable (default: gif:1 and gif)",
    )
    ap.add_argument("--cache", type=Path, default=Path("/tmp/swarmshaper-bench-animate"))
    ap.add_argument("--json", type=Path, default=None, help="also write the results here")
    args = ap.parse_args(argv)

    from swarmshaper.analysis.animate import animate
    from swarmshaper.engine.recorder import Recording

    rec_path = recording(args.n, args.sim_time, args.record_every, args.seed, args.cache)
    rec = Recording.load(rec_path)
    results = {
        "n_robots": rec.n_uids,
        "sim_time_s": float(rec.times[-1] - rec.times[0]),
        "samples": rec.n_samples,
        "recording": str(rec_path),
        "range": args.range,
        "videos": [],
    }
    print(f"{rec_path}: {rec.n_uids} robots, {rec.n_samples} samples")
    for spec in args.video or ["gif:1", "gif"]:
        fmt, _, speed = spec.partition(":")
        links = f"-R{args.range:g}" if args.range else ""
        out = args.cache / f"bench-{args.n}{links}-{fmt}-{speed or 'default'}.{fmt}"
        t = time.perf_counter()
        info = animate(
            rec,
            out,
            fps=args.fps,
            speed=float(speed) if speed else None,
            trail=args.trail,
            sensing_range=args.range,
        )
        wall = time.perf_counter() - t
        row = {
            "video": spec,
            "path": str(out),
            "frames": info.n_frames,
            "video_s": info.duration,
            "speed": info.speed,
            "render_s": wall,
            "ms_per_frame": 1e3 * wall / info.n_frames,
            "size_mb": out.stat().st_size / 1e6,
        }
        results["videos"].append(row)
        print(
            f"{spec:>8}: {info.n_frames} frames ({info.duration:.1f} s video at x{info.speed:.3g})"
            f" in {wall:.1f} s ({row['ms_per_frame']:.1f} ms/frame), {row['size_mb']:.1f} MB"
        )
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=2))
    return results


if __name__ == "__main__":
    main()
