"""Running a study's trials, skipping the finished ones, writing each row as it ends."""

from __future__ import annotations

import copy
import itertools
import os
import socket
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any

from swarmshaper.errors import InputError, one_line
from swarmshaper.sweeps.db import ResultsDB
from swarmshaper.sweeps.study import Study, Trial, versioned_key

__all__ = ["dask_client", "job_key", "require_dask", "run_trial", "stored_runs", "sweep"]

Progress = Callable[[str, float, float], None]


def run_trial(job: tuple[Trial, str]) -> dict[str, Any]:
    """One trial, as a database row (a failure is a row too, with its one-line error).

    The summary is the run's JSON summary without ``wall_time_s`` (the row's
    ``wall_s`` holds it), so rows of the same trial agree wherever they ran.
    """
    from swarmshaper.runner import run
    from swarmshaper.scenario import scenario_from_dict

    trial, base_dir = job
    t0 = time.perf_counter()
    try:
        sc = scenario_from_dict(copy.deepcopy(trial.raw), base_dir=Path(base_dir))
        metrics = dict(run(sc).metrics)
        metrics.pop("wall_time_s", None)
        status, summary = "done", metrics
    except Exception as e:  # noqa: BLE001 -- a failed trial is recorded, the sweep goes on
        status, summary = "failed", {"error": f"{type(e).__name__}: {one_line(e, 400)}"}
    return {
        "key": trial.key,
        "seed": trial.seed,
        "params": trial.params,
        "status": status,
        "summary": summary,
        "wall_s": time.perf_counter() - t0,
        "host": socket.gethostname(),
    }


def require_dask() -> None:
    """Refuse ``--backend dask`` when Dask's distributed scheduler is not installed."""
    import importlib.util

    if importlib.util.find_spec("distributed") is None:
        raise InputError("--backend", "dask is not installed: pip install 'swarmshaper[dask]'")


def dask_client(scheduler: str | None, workers: int, timeout: str = "10s") -> Any:
    """A ``distributed.Client``: on the cluster at ``scheduler``, or on a new
    ``LocalCluster`` of ``workers`` single-threaded processes bound to loopback.

    Raises
    ------
    InputError
        Dask is not installed (``--backend``), or the scheduler cannot be
        reached (``--scheduler``).
    """
    require_dask()
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            return Client(scheduler, timeout=timeout)
        except (OSError, TimeoutError, ValueError) as e:
            raise InputError("--scheduler", f"cannot reach '{scheduler}' ({one_line(e)})") from None
    cluster = LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
    )
    return Client(cluster)


def _dask_rows(client: Any, jobs: list[tuple[Trial, str]], depth: int):
    """Rows of ``jobs`` as they end on the cluster, at most ``depth`` in flight."""
    from distributed import as_completed

    it = iter(jobs)
    first = [client.submit(run_trial, j, pure=False) for j in itertools.islice(it, depth)]
    done = as_completed(first)
    for fut in done:
        row = fut.result()
        fut.release()
        nxt = next(it, None)
        if nxt is not None:
            done.add(client.submit(run_trial, nxt, pure=False))
        yield row


def sweep(
    study: Study,
    db: ResultsDB,
    *,
    workers: int | None = None,
    progress: Progress | None = None,
    backend: str = "local",
    scheduler: str | None = None,
) -> dict[str, int]:
    """Run every trial of ``study`` that ``db`` does not hold yet.

    Only this process writes the database: workers (local processes, or Dask
    workers with ``backend = "dask"``) return rows.  Rows are written in the
    order trials end, each in its own transaction.

    Returns
    -------
    dict
        ``{"trials": all, "skipped": already held, "done": ..., "failed": ...}``.
    """
    have = db.done_keys()
    todo = [t for t in study.trials if t.key not in have]
    counts = {"trials": len(study.trials), "skipped": len(study.trials) - len(todo)}
    counts.update(done=0, failed=0)
    total = len(todo)
    if progress is not None:
        progress("trials", 0, total)

    def record(row: dict[str, Any]) -> None:
        db.write({**row, "study": study.name})
        counts[row["status"]] += 1
        if progress is not None:
            progress("trials", counts["done"] + counts["failed"], total)

    workers = workers or min(4, os.cpu_count() or 1)
    jobs = [(t, study.base_dir) for t in todo]
    if backend == "dask":
        if not jobs:
            return counts
        client = dask_client(scheduler, workers)
        try:
            for row in _dask_rows(client, jobs, 2 * workers):
                record(row)
        finally:
            cluster = client.cluster
            client.close()
            if scheduler is None and cluster is not None:
                cluster.close()
        return counts
    if backend != "local":
        raise InputError("--backend", f"unknown backend '{backend}'; valid: local, dask")
    for row in _local_results(run_trial, jobs, workers):
        record(row)
    return counts


def _local_results(fn: Callable[[Any], Any], jobs: list[Any], workers: int):
    """``fn(job)`` of every job as each ends: in this process with one worker,
    else in a pool of ``workers`` processes with at most twice that in flight."""
    if workers == 1 or len(jobs) <= 1:
        for job in jobs:
            yield fn(job)
        return
    with ProcessPoolExecutor(max_workers=workers) as pool:
        it = iter(jobs)
        pending = {pool.submit(fn, job) for job in itertools.islice(it, 2 * workers)}
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in finished:
                nxt = next(it, None)
                if nxt is not None:
                    pending.add(pool.submit(fn, nxt))
                yield f.result()


def _keyed(job: tuple[Callable[[Any], Any], str, Any]) -> tuple[str, Any, float, str]:
    fn, key, payload = job
    t0 = time.perf_counter()
    result = fn(payload)
    return key, result, time.perf_counter() - t0, socket.gethostname()


def job_key(study: str, job: Any) -> str:
    """A study job's key: the study's name and the job (JSON), with the package version."""
    return versioned_key({"study": study, "job": job})


def stored_runs(
    db: ResultsDB,
    study: str,
    fn: Callable[[Any], dict[str, Any]],
    jobs: list[Any],
    describe: Callable[[Any], tuple[int, dict[str, Any]]],
    *,
    workers: int | None = None,
    progress: Progress | None = None,
    label: str = "trials",
) -> list[dict[str, Any]]:
    """``[fn(job) for job in jobs]`` kept in ``db``: jobs already there are read
    back, the others run (``workers`` processes) and each result is written as
    it ends, so a study killed mid-way resumes where it stopped.

    ``fn`` must be a picklable module function whose result is JSON-able;
    ``describe(job)`` gives the row's ``(seed, params)``.  An exception in
    ``fn`` stops the study (finished rows stay).
    """
    keys = [job_key(study, job) for job in jobs]
    held = db.summaries(keys)
    todo = [(fn, k, j) for k, j in zip(keys, jobs, strict=True) if k not in held]
    if progress is not None:
        progress(label, 0, len(todo))
    by_key = {k: j for k, j in zip(keys, jobs, strict=True)}
    done = 0
    for key, result, wall, host in _local_results(
        _keyed, todo, workers or min(4, os.cpu_count() or 1)
    ):
        seed, params = describe(by_key[key])
        result = json_roundtrip(result)
        row = {"key": key, "seed": seed, "params": params, "status": "done"}
        db.write({**row, "summary": result, "wall_s": wall, "host": host, "study": study})
        held[key] = result
        done += 1
        if progress is not None:
            progress(label, done, len(todo))
    return [held[k] for k in keys]


def json_roundtrip(value: Any) -> Any:
    """``value`` as the database gives it back (so fresh and stored results agree;
    numpy scalars become Python numbers, tuples lists; keys keep their order,
    so tables built from stored rows keep their columns)."""
    import json

    def plain(x: Any) -> Any:
        if hasattr(x, "item"):
            return x.item()
        raise TypeError(f"not JSON-able: {type(x).__name__}")

    return json.loads(json.dumps(value, default=plain))
