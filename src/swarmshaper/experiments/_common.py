"""Pieces every study uses: a parallel map over runs with a progress bar, figure saving."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager, nullcontext
from pathlib import Path
from typing import Any, TypeVar

J = TypeVar("J")

__all__ = ["Progress", "report", "results_db", "run_parallel", "save_figure", "save_video"]


#: ``progress(phase, done, total)``: the callback a study reports its trials to
Progress = Callable[[str, float, float], None]


@contextmanager
def results_db(path: str | Path | None) -> Iterator[Any]:
    """The open :class:`~swarmshaper.sweeps.ResultsDB` at ``path`` (None: None),
    closed on exit: what a study passes to :func:`run_parallel` as ``db``."""
    if path is None:
        yield None
        return
    from swarmshaper.sweeps import ResultsDB

    store = ResultsDB(path)
    try:
        yield store
    finally:
        store.close()


def run_parallel(
    fn: Callable[[J], Any],
    jobs: Sequence[J],
    *,
    workers: int | None = None,
    progress: bool | Progress | None = False,
    chunksize: int = 1,
    label: str = "trials",
    db: Any = None,
    study: str = "",
    describe: Callable[[J], tuple[int, dict[str, Any]]] | None = None,
) -> list[Any]:
    """``[fn(job) for job in jobs]`` in worker processes, results in job order.

    Parameters
    ----------
    fn
        A picklable function of one job.
    jobs
        The jobs (trials).
    workers
        Worker processes; default the number of CPUs, at most 4.  With one
        worker (or one job) the trials run in this process.
    progress
        A callback, called as ``progress(label, done, len(jobs))`` before the
        first trial ends and after each one; or ``True`` for a tqdm bar of its
        own on stderr; or ``False``/None for nothing.
    chunksize
        Jobs sent to a worker at a time.
    label
        The phase name given to ``progress`` (which pool of trials this is).
    db
        An open :class:`~swarmshaper.sweeps.ResultsDB`, or None.  Given, the
        trials go through :func:`~swarmshaper.sweeps.run.stored_runs`: those
        it holds for ``study`` (same job, same package version) are read back,
        the others run and are written as each ends, so a killed study
        resumes.  Results then come back as the database gives them (JSON
        types).  ``progress=True`` draws no bar of its own there.
    study, describe
        With ``db``: the study's name in the job keys, and ``describe(job)``,
        the row's ``(seed, params)``.

    Returns
    -------
    list
        ``fn(job)`` of each job, in job order.
    """
    if db is not None:
        from swarmshaper.sweeps.run import stored_runs

        if describe is None or not study:
            raise ValueError("run_parallel: db needs a study name and describe")
        return stored_runs(
            db,
            study,
            fn,
            [list(j) if isinstance(j, tuple) else j for j in jobs],
            describe,
            workers=workers,
            progress=progress if callable(progress) else None,
            label=label,
        )
    workers = workers or min(4, os.cpu_count() or 1)
    bar = None
    tell = progress if callable(progress) else None
    if progress is True:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), unit="run", leave=False)
    out: list[Any] = []
    if tell is not None:
        tell(label, 0, len(jobs))
    # one worker, or one job: in this process (no pool to start, nothing pickled);
    # every trial is a function of its job alone, so the results are the same
    results = map(fn, jobs) if workers == 1 or len(jobs) <= 1 else None
    with ProcessPoolExecutor(max_workers=workers) if results is None else nullcontext() as pool:
        for r in results if results is not None else pool.map(fn, jobs, chunksize=chunksize):
            out.append(r)
            if bar is not None:
                bar.update()
            if tell is not None:
                tell(label, len(out), len(jobs))
    if bar is not None:
        bar.close()
    return out


def report(progress: bool | Progress | None, label: str, done: float, total: float) -> None:
    """Tell a study's ``progress`` callback (if it is one) of a step done."""
    if callable(progress):
        progress(label, done, total)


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
