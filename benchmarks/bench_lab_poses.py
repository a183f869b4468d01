"""Pose-extraction accuracy and speed on rendered frames (the lab bridge).

Each trial renders a frame of the emulator's camera (``swarmshaper.lab.render``)
with the four calibration markers at the table's corners and five robot
markers (8 cm) at random non-overlapping poses, then calibrates, detects and
compares with the true poses.  Prints, per camera set-up, the largest and
mean position error (m and pixels), the largest heading error (degrees), the
share of robot markers found and the time per frame (render excluded).

Usage::

    python benchmarks/bench_lab_poses.py [--trials 50]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from swarmshaper.lab.config import aruco_dictionary
from swarmshaper.lab.poses import PoseTracker, calibrate, detect_markers
from swarmshaper.lab.render import FrameCamera, render_frame

REF = {40: (0.05, 0.05), 41: (1.95, 0.05), 42: (1.95, 1.45), 43: (0.05, 1.45)}
CAMERAS = {
    "1280 x 960, 560 px/m, noise 2, blur 0.8 (default)": FrameCamera(),
    "640 x 480, 280 px/m, noise 4, blur 1.0": FrameCamera(
        width=640, height=480, px_per_m=280.0, noise=4.0, blur=1.0
    ),
    "1920 x 1440, 840 px/m, noise 6, blur 1.2": FrameCamera(
        width=1920, height=1440, px_per_m=840.0, noise=6.0, blur=1.2
    ),
}


def measure(camera: FrameCamera, trials: int, seed: int = 0) -> dict:
    d = aruco_dictionary("DICT_4X4_50")
    rng = np.random.default_rng(seed)
    pos, head, found, total, secs = [], [], 0, 0, 0.0
    for _ in range(trials):
        robots: list[tuple[int, float, float, float]] = []
        while len(robots) < 5:
            p = rng.uniform([0.3, 0.3], [1.7, 1.2])
            if all(np.hypot(p[0] - q[1], p[1] - q[2]) > 0.2 for q in robots):
                robots.append((len(robots) + 1, *map(float, p), float(rng.uniform(-np.pi, np.pi))))
        markers = [(i, x, y, 0.0) for i, (x, y) in REF.items()] + robots
        frame = render_frame(camera, markers, 0.08, d, rng)
        t0 = time.perf_counter()
        dets = detect_markers(frame, d)
        h = calibrate(dets, REF)
        poses = {p.id: p for p in PoseTracker(0.5, reference=set(REF)).update(dets, h, 0.0)}
        secs += time.perf_counter() - t0
        for i, x, y, hd in robots:
            total += 1
            if i in poses:
                found += 1
                pos.append(np.hypot(poses[i].x - x, poses[i].y - y))
                head.append(abs((poses[i].heading - hd + np.pi) % (2 * np.pi) - np.pi))
    pos_a = np.array(pos)
    return {
        "max_m": float(pos_a.max()),
        "mean_m": float(pos_a.mean()),
        "max_px": float(pos_a.max() * camera.px_per_m),
        "max_deg": float(np.degrees(max(head))),
        "found": found / total,
        "ms_per_frame": 1e3 * secs / trials,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=50)
    args = ap.parse_args()
    print(
        "| camera | largest error (mm) | mean (mm) | largest (px) | largest heading error (deg) "
        "| markers found | ms per frame |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|")
    for name, cam in CAMERAS.items():
        r = measure(cam, args.trials)
        print(
            f"| {name} | {1e3 * r['max_m']:.2f} | {1e3 * r['mean_m']:.2f} | {r['max_px']:.2f} "
            f"| {r['max_deg']:.2f} | {100 * r['found']:.1f} % | {r['ms_per_frame']:.1f} |"
        )


if __name__ == "__main__":
    main()
