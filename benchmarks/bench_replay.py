"""Benchmark of the HTML replay (``swarmshaper replay``) at a large team.

Writes the page of a recording of ``--n`` robots and measures the time to write it,
its size, the time headless Chromium takes to load it (navigation until the page's
``window.swarmshaper.ready``, i.e. decoded and first frame drawn) and the time of one
frame (``seek`` to a new time and redraw, averaged in the page with ``performance.now``).

The recording is either synthesized (``--source synthetic``, the default: ``--n``
two-wheeled robots with discs, headings and wheel speeds on slow circles, ``--samples``
samples, a leader, a fitted formation) or a real run of
``swarmshaper.experiments.ch3.random_scenario(n)`` for ``--t-max`` simulated seconds
(``--source ch3``; cached as ``--cache`` since it may take minutes).

Usage::

    .venv/bin/python benchmarks/bench_replay.py                      # 10,000 robots, 200 samples
    .venv/bin/python benchmarks/bench_replay.py --n 2000 --samples 500
    .venv/bin/python benchmarks/bench_replay.py --source ch3 --t-max 2 --cache /tmp/ch3_10k.npz

Needs Playwright (``pip install playwright``) and a system Chromium (``chromium`` or
``chromium-browser`` on PATH, or ``--chromium PATH``); without them only the write time
and the size are reported.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from swarmshaper.analysis.replay import replay
from swarmshaper.engine.recorder import Recorder, Recording


def synthetic(n: int, samples: int, dt: float = 0.1, seed: int = 0) -> Recording:
    """``n`` two-wheeled robots on slow circles, ``samples`` samples ``dt`` apart."""
    rng = np.random.default_rng(seed)
    side = np.sqrt(n) * 2.0
    centre = rng.uniform(0, side, (n, 2))
    phase = rng.uniform(0, 2 * np.pi, n)
    rec = Recorder()
    uid = np.arange(n)
    for k in range(samples):
        t = k * dt
        ang = phase + 0.2 * t
        p = centre + 1.5 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        wheels = np.stack([np.full(n, 0.3), np.full(n, 0.33)], axis=1)
        rec.sample(k, t, uid, p, uid.copy(), ang + np.pi / 2, wheels)
        rec.series({"step_times": t, "formation_error": 10.0 * np.exp(-0.1 * t) + 0.01})
    return rec.finish(
        dt,
        centre,
        {"scenario": f"synthetic-{n}", "protocol": "none", "seed": seed, "sensing_range": 3.0},
        [1] + [0] * (n - 1),
        [0.3] * n,
    )


def ch3_run(n: int, t_max: float, cache: Path | None) -> Recording:
    """A run of ``random_scenario(n)`` for ``t_max`` s (loaded from ``cache`` if there)."""
    if cache is not None and cache.exists():
        return Recording.load(cache)
    from swarmshaper.experiments.ch3 import random_scenario
    from swarmshaper.runner import run

    rec = run(random_scenario(n, t_max=t_max, rule="t-max")).recording
    if cache is not None:
        rec.save(cache)
    return rec


def browser_times(page_path: Path, exe: str, frames: int = 20) -> dict[str, float]:
    """Load time (s) of the page in headless Chromium and the mean time of a frame (ms)."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=exe, args=["--no-sandbox"])
        page = b.new_page(viewport={"width": 1000, "height": 1100}, device_scale_factor=1)
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        t = time.perf_counter()
        page.goto(page_path.as_uri(), timeout=120_000)
        page.wait_for_function("window.swarmshaper && window.swarmshaper.ready", timeout=120_000)
        load = time.perf_counter() - t
        frame_ms = page.evaluate(
            """(frames) => {
                const s = window.swarmshaper, ts = s.times, t0 = ts[0], t1 = ts[ts.length - 1];
                const a = performance.now();
                for (let i = 0; i < frames; i++) s.seek(t0 + (t1 - t0) * (i + 0.37) / frames);
                return (performance.now() - a) / frames;
            }""",
            frames,
        )
        n_alive = page.evaluate("window.swarmshaper.nRobots()")
        b.close()
    if errors:
        raise RuntimeError(f"page errors: {errors}")
    return {"load_s": load, "frame_ms": frame_ms, "n_alive": n_alive}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10_000, help="robots [10000]")
    ap.add_argument("--samples", type=int, default=200, help="synthetic samples [200]")
    ap.add_argument("--source", choices=("synthetic", "ch3"), default="synthetic")
    ap.add_argument("--t-max", type=float, default=2.0, help="ch3: simulated seconds [2]")
    ap.add_argument("--cache", type=Path, default=None, help="ch3: recording cache (.npz)")
    ap.add_argument("--out", type=Path, default=None, help="keep the page here")
    ap.add_argument("--repeat", type=int, default=3, help="browser loads; the median [3]")
    ap.add_argument("--chromium", default=None, help="Chromium executable [from PATH]")
    args = ap.parse_args()

    t = time.perf_counter()
    if args.source == "synthetic":
        rec = synthetic(args.n, args.samples)
    else:
        rec = ch3_run(args.n, args.t_max, args.cache)
    make_s = time.perf_counter() - t
    tmpdir = None
    out = args.out
    if out is None:
        tmpdir = tempfile.mkdtemp(prefix="bench-replay-")
        out = Path(tmpdir) / "replay.html"
    t = time.perf_counter()
    replay(rec, out)
    write_s = time.perf_counter() - t
    res: dict[str, object] = {
        "source": args.source,
        "n_uids": rec.n_uids,
        "samples": rec.n_samples,
        "recording_s": round(make_s, 2),
        "write_s": round(write_s, 2),
        "size_mb": round(out.stat().st_size / 1e6, 2),
    }
    exe = args.chromium or shutil.which("chromium") or shutil.which("chromium-browser")
    try:
        import playwright  # noqa: F401
    except ImportError:
        exe = None
    if exe:
        runs = [browser_times(out, exe) for _ in range(max(1, args.repeat))]
        res["load_s"] = round(statistics.median(r["load_s"] for r in runs), 2)
        res["load_s_all"] = [round(r["load_s"], 2) for r in runs]
        res["frame_ms"] = round(statistics.median(r["frame_ms"] for r in runs), 1)
        res["n_alive"] = runs[0]["n_alive"]
    else:
        res["browser"] = "no Playwright or Chromium: load time not measured"
    print(json.dumps(res))
    if tmpdir is not None:
        out.unlink()
        Path(tmpdir).rmdir()


if __name__ == "__main__":
    main()
