"""Plan (and follow) a :class:`~swarmshaper.planning.scenario.PlanScenario`; summarise; save."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from swarmshaper.planning.api import PlanResult, plan
from swarmshaper.planning.clusters import identify_clusters
from swarmshaper.planning.follow import FollowResult, follow_path
from swarmshaper.planning.scenario import PlanScenario

__all__ = ["PlanReport", "run_plan", "CONVEX_CLUSTER_LIMIT"]

#: convex clusters (Section 6.3) are reported for at most this many kept discs
CONVEX_CLUSTER_LIMIT = 200


@dataclass(frozen=True, eq=False)
class PlanReport:
    """A planning run: the summary, the plan and (if asked) the follower's run."""

    metrics: dict[str, Any]
    plan: PlanResult
    follow: FollowResult | None
    scenario: PlanScenario

    def save(self, out_dir: str | Path) -> list[Path]:
        """Write ``summary.json``, ``path.csv``, ``plan.png`` (and ``follow.png``)."""
        from swarmshaper.planning.plots import (
            plot_clusters,
            plot_discs,
            plot_path,
            plot_trajectory,
            plot_wheel_speeds,
        )

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        written = [out / "summary.json"]
        written[0].write_text(json.dumps(self.metrics, indent=2) + "\n")
        if self.plan.path is not None:
            np.savetxt(
                out / "path.csv", self.plan.path.polyline, delimiter=",", header="x,y", comments=""
            )
            written.append(out / "path.csv")
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        sc = self.scenario
        discs = sc.discs.copy()
        discs[:, 2] += sc.robot_radius
        fig, axes = plt.subplots(1, 2, figsize=(13, 6), constrained_layout=True)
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
        fig.savefig(out / "plan.png", dpi=120)
        plt.close(fig)
        written.append(out / "plan.png")
        if self.follow is not None:
            fig, axes = plt.subplots(1, 2, figsize=(13, 5.5), constrained_layout=True)
            plot_discs(discs, removed=list(self.plan.removed), ax=axes[0])
            plot_path(self.plan.path, start=sc.start, goal=sc.goal, ax=axes[0])
            plot_trajectory(self.follow, robot_radius=sc.follow.radius, ax=axes[0])
            axes[0].set_title("robot following the path")
            plot_wheel_speeds(self.follow, ax=axes[1])
            fig.savefig(out / "follow.png", dpi=120)
            plt.close(fig)
            written.append(out / "follow.png")
        return written


def run_plan(sc: PlanScenario) -> PlanReport:
    """Plan the scenario's path and, with a ``[follow]`` table, follow it.

    Returns
    -------
    PlanReport
        ``metrics`` holds ``length, n_discs_in, n_discs_kept, n_clusters,
        n_segments, n_arcs, plan_time_s, reachable`` and, when following,
        ``reached, follow_time_s, max_tracking_error`` (and more).
    """
    res = plan(sc.start, sc.goal, sc.discs, robot_radius=sc.robot_radius, prune=sc.prune)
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
            fr = follow_path(res.path, sc.follow, initial_heading=sc.initial_heading)
            m.update(
                reached=bool(fr.reached),
                follow_time_s=float(fr.time_to_goal) if fr.reached else None,
                max_tracking_error=float(np.max(fr.tracking_error)),
                mean_tracking_error=float(np.mean(fr.tracking_error)),
                max_wheel_speed=float(np.max(np.abs(fr.wheel_speeds))),
            )
    return PlanReport(metrics=m, plan=res, follow=fr, scenario=sc)
