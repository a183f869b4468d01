"""Pieces every study uses: a parallel map over runs with a progress bar, figure saving."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any, TypeVar

J = TypeVar("J")

__all__ = ["run_parallel", "save_figure", "save_video"]


def run_parallel(
    fn: Callable[[J], Any],
    jobs: Sequence[J],
    *,
    workers: int | None = None,
    progress: bool = False,
    chunksize: int = 1,
) -> list[Any]:
    """``[fn(job) for job in jobs]`` in worker processes, results in job order.

    ``workers`` defaults to the number of CPUs, at most 4; ``progress`` shows a
    tqdm bar over the jobs.
    """
    workers = workers or min(4, os.cpu_count() or 1)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), unit="run", leave=False)
    out: list[Any] = []
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for r in pool.map(fn, jobs, chunksize=chunksize):
            out.append(r)
            if bar is not None:
                bar.update()
    if bar is not None:
        bar.close()
    return out


def save_figure(fig: Any, path: Path) -> Path:
    """Save ``fig`` at 120 dpi, close it, return ``path``."""
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def save_video(recording: Any, path: Path, sensing_range: float | None = None) -> Path:
    """Write the short GIF of a recorded run (:func:`swarmshaper.runner.short_video`)."""
    from swarmshaper.runner import short_video

    path.write_bytes(short_video(recording, sensing_range))
    return path
