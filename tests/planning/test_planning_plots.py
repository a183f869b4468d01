"""Chapter 6 figures render without error."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")

from swarmshaper.planning import follow, identify_clusters, plan, plots  # noqa: E402


def test_core_does_not_import_matplotlib():
    code = (
        "import sys, swarmshaper.planning, swarmshaper.planning.plots; "
        "sys.exit('matplotlib' in sys.modules)"
    )
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_all_figures(tmp_path):
    import matplotlib.pyplot as plt

    rng = np.random.default_rng(3)
    d = np.column_stack([rng.uniform(0, 20, (15, 2)), rng.uniform(1, 3, 15)])
    res = plan([-3, -3], [23, 23], d)
    ax = plots.plot_discs(d, removed=res.removed, labels=True)
    plots.plot_path(res.path, ax=ax)
    ax.figure.savefig(tmp_path / "discs.png")
    cl = identify_clusters(d[res.kept])
    ax = plots.plot_clusters(d[res.kept], cl.convex)
    ax.figure.savefig(tmp_path / "clusters.png")
    out = follow(res.path)
    ax = plots.plot_trajectory(out, robot_radius=3.0, every=50)
    plots.plot_path(res.path, ax=ax)
    ax = plots.plot_wheel_speeds(out)
    ax.figure.savefig(tmp_path / "wheels.png")
    plots.plot_path(None, start=np.zeros(2), goal=np.ones(2))
    plt.close("all")
