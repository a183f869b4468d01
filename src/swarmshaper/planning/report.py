"""Plan (and follow) a :class:`~swarmshaper.planning.scenario.PlanScenario`; summarise; save."""

from __future__ import annotations

import io
import json
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from swarmshaper.planning.api import PlanResult, plan
from swarmshaper.planning.clusters import identify_clusters
from swarmshaper.planning.follow import FollowResult, follow_path
from swarmshaper.planning.scenario import PlanScenario

__all__ = ["PlanReport", "run_plan", "search_progress", "CONVEX_CLUSTER_LIMIT"]

#: convex clusters (Section 6.3) are reported for at most this many kept discs
CONVEX_CLUSTER_LIMIT = 200

#: seconds a search must last before its progress bar appears
PROGRESS_DELAY_S = 1.0


@contextmanager
def search_progress(enabled: bool) -> Iterator[Callable[[int, int], None] | None]:
    """A tqdm bar on stderr for the search: circles done of those that may carry the path.

    Yields the ``progress`` callback for :func:`run_plan` (None when not
    ``enabled``).  The bar appears only once the search has lasted
    :data:`PROGRESS_DELAY_S`, and is removed when done; the count is an upper
    bound, since the search usually stops before every circle is done.
    """
    if not enabled:
        yield None
        return
    from tqdm import tqdm

    bar = tqdm(
        total=0,
        unit="circle",
        desc="plan: search",
        leave=False,
        delay=PROGRESS_DELAY_S,
        file=sys.stderr,
    )

    def update(done: int, total: int) -> None:
        if bar.total != total:
            bar.total = total
        bar.update(done - bar.n)

    try:
        yield update
    finally:
        bar.close()


@dataclass(frozen=True, eq=False)
class PlanReport:
    """A planning run: the summary, the plan and (if asked) the follower's run."""

    metrics: dict[str, Any]
    plan: PlanResult
    follow: FollowResult | None
    scenario: PlanScenario

    def files(self) -> dict[str, bytes]:
        """The contents of ``summary.json``, ``path.csv``, ``plan.png`` (and ``follow.png``).

        Everything is rendered in memory, so that :meth:`save` writes nothing
        when rendering fails.
        """
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from swarmshaper.planning.plots import (
            plot_clusters,
            plot_discs,
            plot_path,
            plot_trajectory,
            plot_wheel_speeds,
        )

        def png(fig: Any) -> bytes:
            buf = io.BytesIO()
            try:
                fig.savefig(buf, format="png", dpi=120)
            finally:
                plt.close(fig)
            return buf.getvalue()

        out = {"summary.json": (json.dumps(self.metrics, indent=2) + "\n").encode()}
        if self.plan.path is not None:
            buf = io.StringIO()
            np.savetxt(buf, self.plan.path.polyline, delimiter=",", header="x,y", comments="")
            out["path.csv"] = buf.getvalue().encode()
        sc = self.scenario
        discs = sc.discs.copy()
        discs[:, 2] += sc.robot_radius
        fig, axes = plt.subplots(1, 2, figsize=(13, 6), constrained_layout=True)
        try:
            plot_discs(discs, removed=list(self.plan.removed), labels=len(discs) <= 40, ax=axes[0])
            axes[0].set_title(
                f"filtering: {len(self.plan.kept)} kept, {len(self.plan.removed)} removed (dashed)"
            )
            kept = discs[self.plan.kept]
            remap = {int(k): i for i, k in enumerate(self.plan.kept)}
            clusters = [[remap[int(i)] for i in c if int(i) in remap] for c in self.plan.clusters]
            plot_clusters(kept, clusters, ax=axes[1])
            plot_path(self.plan.path, start=sc.start, goal=sc.goal, ax=axes[1])
            m = self.metrics
            axes[1].set_title(
                f"shortest path: {m['length']:.3f} m" if m["reachable"] else "goal unreachable"
            )
        except BaseException:
            plt.close(fig)
            raise
        out["plan.png"] = png(fig)
        if self.follow is not None:
            fig, axes = plt.subplots(1, 2, figsize=(13, 5.5), constrained_layout=True)
            try:
                plot_discs(discs, removed=list(self.plan.removed), ax=axes[0])
                plot_path(self.plan.path, start=sc.start, goal=sc.goal, ax=axes[0])
                plot_trajectory(self.follow, robot_radius=sc.follow.radius, ax=axes[0])
                axes[0].set_title("robot following the path")
                plot_wheel_speeds(self.follow, ax=axes[1])
            except BaseException:
                plt.close(fig)
                raise
            out["follow.png"] = png(fig)
        return out

    def save(self, out_dir: str | Path) -> list[Path]:
        """Write ``summary.json``, ``path.csv``, ``plan.png`` (and ``follow.png``).

        All files are rendered first and then written together
        (:func:`~swarmshaper.outdir.write_files`): on any failure nothing is
        left in ``out_dir``.
        """
        from swarmshaper.outdir import write_files

        return write_files(out_dir, self.files())


def run_plan(sc: PlanScenario, progress: Callable[[int, int], None] | None = None) -> PlanReport:
    """Plan the scenario's path and, with a ``[follow]`` table, follow it.

    Parameters
    ----------
    sc
        The scenario.
    progress
        Passed to :func:`~swarmshaper.planning.api.plan`.

    Returns
    -------
    PlanReport
        ``metrics`` holds ``length, n_discs_in, n_discs_kept, n_clusters,
        n_segments, n_arcs, plan_time_s, reachable`` and, when following,
        ``reached, follow_time_s, max_tracking_error`` (and more).

    Raises
    ------
    InputError
        Bad input; also a follower run of more than
        :data:`~swarmshaper.limits.MAX_FOLLOW_STEPS` periods (checked before it
        starts, from the default time limit for the planned length).
    """
    res = plan(
        sc.start,
        sc.goal,
        sc.discs,
        robot_radius=sc.robot_radius,
        prune=sc.prune,
        progress=progress,
    )
    m: dict[str, Any] = {
        "scenario": sc.name,
        "length": float(res.length) if res.reachable else None,
        "reachable": bool(res.reachable),
        "n_discs_in": int(len(sc.discs)),
        "n_discs_kept": int(len(res.kept)),
        "removed": [int(i) for i in res.removed],
        "n_clusters": len(res.clusters),
        "clusters": [[int(i) for i in c] for c in res.clusters],
        "n_segments": int(res.n_segments),
        "n_arcs": int(res.n_arcs),
        "plan_time_s": float(res.plan_time_s),
        "robot_radius": sc.robot_radius,
    }
    if len(res.kept) <= CONVEX_CLUSTER_LIMIT and len(res.kept):
        discs = sc.discs[res.kept].copy()
        discs[:, 2] += sc.robot_radius
        t0 = time.perf_counter()
        cr = identify_clusters(discs)
        m["convex_clusters"] = [[int(res.kept[i]) for i in c] for c in cr.convex]
        m["non_convex_conglomerates"] = [
            [int(res.kept[i]) for i in cr.components[k]] for k in cr.non_convex
        ]
        m["cluster_time_s"] = time.perf_counter() - t0
    fr = None
    if sc.follow is not None:
        if res.path is None:
            m.update(reached=False, follow_time_s=None, max_tracking_error=None)
        else:
            if sc.follow.max_time is None:
                # follow_path's default limit, known only now that the length is
                poly = res.path.polyline
                length = float(np.hypot(*np.diff(poly, axis=0).T).sum()) if len(poly) > 1 else 0.0
                sc.follow.check_steps(
                    20.0 + 5.0 * length / (0.5 * sc.follow.v_up), "follow.max_time", default=True
                )
            fr = follow_path(res.path, sc.follow, initial_heading=sc.initial_heading)
            m.update(
                reached=bool(fr.reached),
                follow_time_s=float(fr.time_to_goal) if fr.reached else None,
                max_tracking_error=float(np.max(fr.tracking_error)),
                mean_tracking_error=float(np.mean(fr.tracking_error)),
                max_wheel_speed=float(np.max(np.abs(fr.wheel_speeds))),
            )
    return PlanReport(metrics=m, plan=res, follow=fr, scenario=sc)
