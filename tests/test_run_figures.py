"""The per-objective run figures (``trajectories.png``) and the one colour rule of a run."""

import base64
import io
import re
from pathlib import Path

import numpy as np
import pytest
from matplotlib.patches import Circle
from matplotlib.ticker import MaxNLocator

from swarmshaper import load_scenario, run
from swarmshaper.analysis import ch3_plots, ch5_plots, plots
from swarmshaper.analysis.animate import uid_colors
from swarmshaper.analysis.colours import LEADER_RED, robot_colours
from swarmshaper.analysis.replay import encode_data
from swarmshaper.scenario import scenario_from_dict

ROOT = Path(__file__).resolve().parents[1]


def _scenario(name, **stop):
    sc = load_scenario(ROOT / "examples" / f"{name}.toml")
    if not stop:
        return sc
    data = dict(sc.raw, stop={**sc.raw.get("stop", {}), **stop})
    return scenario_from_dict(data, file=sc.source, base_dir=Path(sc.base_dir))


@pytest.fixture(scope="module")
def corners():
    sc = _scenario("ch5-leaders")
    return sc, run(sc)


@pytest.fixture(scope="module")
def lattice_run():
    sc = _scenario("thesis-ch3", t_max=2.0)
    return sc, run(sc)


@pytest.fixture(scope="module")
def map_run():
    return run(_scenario("thesis-ch2-conflict", t_max=5.0))


@pytest.fixture()
def figures(monkeypatch):
    """The figures the plot functions save (still open), in order."""
    saved = []
    real = plots.save_png

    def keep(fig, path):
        saved.append(fig)
        fig.canvas.draw()
        fig.savefig(io.BytesIO(), format="png")
        return path

    monkeypatch.setattr(plots, "save_png", keep)
    yield saved
    monkeypatch.setattr(plots, "save_png", real)


def _legend_texts(ax):
    leg = ax.get_legend()
    return [t.get_text() for t in leg.get_texts()] if leg else []


def _integer(axis):
    loc = axis.get_major_locator()
    return isinstance(loc, MaxNLocator) and loc._integer


def test_corners_figure_draws_every_body_at_its_radius(corners, figures):
    sc, res = corners
    rec = res.recording
    ch5_plots.plot_corners_run(rec, res.metrics, io.BytesIO(), sc.arena)
    (fig,) = figures
    ax = fig.axes[0]
    bodies = [
        p for p in ax.patches if isinstance(p, Circle) and (p.get_gid() or "").startswith("body-")
    ]
    assert len(bodies) == rec.n_uids
    for p in bodies:
        u = int(p.get_gid().split("-")[1])
        assert p.get_radius() == pytest.approx(rec.uid_radius[u])
        assert np.allclose(p.get_facecolor()[:3], robot_colours(rec.n_uids, rec.uid_role)[u][:3])
    leader = int(np.flatnonzero(rec.uid_role == 1)[0])
    assert np.allclose(
        bodies[[int(b.get_gid()[5:]) for b in bodies].index(leader)].get_facecolor()[:3],
        LEADER_RED[:3],
    )
    texts = _legend_texts(ax)
    assert {"start (body to scale)", "end (body to scale)", "arena wall", "leader L1.."} <= set(
        texts
    )
    # the arena's walls are drawn where the scenario puts them
    xmin, ymin, xmax, ymax = sc.arena
    walls = [ln for ln in ax.lines if len(ln.get_xdata()) == 5]
    assert walls and set(walls[0].get_xdata()) == {xmin, xmax}
    # one displacement-error curve per follower, from metrics["error_series"]
    disp = fig.axes[1]
    assert len(disp.lines) == len(res.metrics["follower_uids"])
    assert "(m)" in disp.get_ylabel() and "(rad)" in fig.axes[2].get_ylabel()
    # no flat "robots" panel: every panel's y label has a unit and none counts the team
    for a in fig.axes[1:]:
        assert "robots" not in a.get_ylabel() and re.search(r"\((m|rad)\)", a.get_ylabel())


def test_lattice_figure_marks_the_fitted_sites_and_the_defects(lattice_run, figures):
    sc, res = lattice_run
    rec = res.recording
    ch3_plots.plot_lattice_run(
        rec, res.metrics, io.BytesIO(), sc.objective.lattice, tolerance=sc.stop.tolerance
    )
    (fig,) = figures
    ax, err_ax, defects_ax = fig.axes[:3]
    texts = _legend_texts(ax)
    assert "fitted lattice site" in texts and "robot at the end" in texts
    (defect,) = [t for t in texts if t.startswith("lattice defect")]
    # the figure's defects are the measure's: the recorded count at the last step
    n_defects = int(re.search(r"\((\d+) at the end\)", defect).group(1))
    assert n_defects == int(rec.series["lattice_defects"][-1]) == res.metrics["lattice_defects"]
    assert _integer(defects_ax.yaxis)
    assert defects_ax.get_ylabel() == "lattice defects (robots)"
    assert "(m)" in err_ax.get_ylabel()


def test_lattice_figure_of_a_large_team_draws_no_paths(lattice_run, figures, monkeypatch):
    sc, res = lattice_run
    rec = res.recording
    monkeypatch.setattr(plots, "MAX_PATH_TEAM", rec.n_uids - 1)
    ch3_plots.plot_lattice_run(rec, res.metrics, io.BytesIO(), sc.objective.lattice)
    long_lines = [ln for ln in figures[0].axes[0].lines if len(ln.get_xdata()) > 2]
    assert long_lines == []


def test_lattice_defects_are_the_measures_definition(lattice_run):
    sc, res = lattice_run
    final = res.recording.positions[-1]
    bad = ch3_plots.lattice_defect_robots(
        final, sc.objective.lattice, sc.stop.tolerance, sc.sensing.range
    )
    assert bad.size == res.metrics["lattice_defects"]
    # a robot moved off its site by more than the tolerance becomes a defect
    moved = final.copy()
    good = np.setdiff1d(np.arange(final.shape[0]), bad)[0]
    moved[good] += 3.0 * sc.stop.tolerance
    assert good in ch3_plots.lattice_defect_robots(moved, sc.objective.lattice, sc.stop.tolerance)


def test_map_figure_explains_markers_and_labels(map_run, figures):
    rec = map_run.recording
    buf = io.BytesIO()
    plots.plot_map_run(rec, map_run.metrics, buf)
    (fig,) = figures
    texts = _legend_texts(fig.axes[0])
    assert texts[:2] == ["start", "end"]
    assert any(re.fullmatch(r"\d+\(\d+\): robot \d+ at map point \d+", t) for t in texts)
    assert "map point (fitted)" in texts
    err_ax, deg_ax = fig.axes[1:3]
    assert err_ax.get_ylabel() == "formation error (m)"
    assert deg_ax.get_ylabel() == "degree of d(X) (points)" and _integer(deg_ax.yaxis)
    assert fig.axes[0].get_xlabel() == "x (m)" and deg_ax.get_xlabel() == "t (s)"


def test_plot_run_writes_a_png_to_a_file_object_and_a_path(map_run, tmp_path):
    buf = io.BytesIO()
    plots.plot_run(map_run.recording, buf)
    assert buf.getvalue()[:8] == b"\x89PNG\r\n\x1a\n"
    out = plots.plot_map_run(map_run.recording, map_run.metrics, tmp_path / "t.png")
    assert out.read_bytes()[:4] == b"\x89PNG"


def test_goal_figure_draws_the_planned_path_and_obstacles(figures):
    from swarmshaper.planning.api import plan
    from swarmshaper.planning.follow import follow_path
    from swarmshaper.planning.wheel_law import FollowParams

    discs = np.array([[15.0, 0.5, 3.0], [30.0, -1.0, 3.0]])
    params = FollowParams()
    planned = plan([0.0, 0.0], [45.0, 0.0], discs, robot_radius=params.radius)
    fr = follow_path(planned.path, params, obstacles=discs)
    rec = fr.recording
    assert "paths" in rec.meta and "obstacles" in rec.meta
    plots.plot_goal_run(rec, {"converged": bool(fr.reached)}, io.BytesIO())
    (fig,) = figures
    ax = fig.axes[0]
    assert {"start", "end", "obstacle", "planned path", "goal"} <= set(_legend_texts(ax))
    (coll,) = [c for c in ax.collections if len(c.get_paths()) == discs.shape[0]]
    assert coll is not None
    dashed = [ln for ln in ax.lines if ln.get_linestyle() == "--"]
    assert np.allclose(dashed[0].get_xydata(), np.asarray(rec.meta["paths"][0]))
    assert re.search(r"\(m/s\)|\(m\)", fig.axes[2].get_ylabel())


@pytest.mark.parametrize("which", ["corners", "map"])
def test_png_video_and_replay_give_each_robot_the_same_colour(which, corners, map_run):
    rec = corners[1].recording if which == "corners" else map_run.recording
    rule = robot_colours(rec.n_uids, rec.uid_role)
    # the GIF/MP4
    assert np.allclose(uid_colors(rec), rule)
    # the HTML replay: palette index per uid
    data = encode_data(rec)
    idx = np.frombuffer(base64.b64decode(data["color"]), np.uint8)
    css = [data["palette"][i] for i in idx]
    assert css == ["#{:02x}{:02x}{:02x}".format(*np.round(c[:3] * 255).astype(int)) for c in rule]
    # the PNG: each robot's path line
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    plots.plot_paths(rec, ax)
    paths = [ln for ln in ax.lines if len(ln.get_xdata()) > 2]
    assert len(paths) == rec.n_uids
    for u, ln in enumerate(paths):
        assert np.allclose(matplotlib.colors.to_rgba(ln.get_color())[:3], rule[u][:3])
    plt.close(fig)


def test_robot_colours_are_distinct_and_leaders_red():
    c = robot_colours(9)
    assert np.unique(c.round(6), axis=0).shape[0] == 9
    assert not any(np.allclose(x, LEADER_RED) for x in c)
    roles = np.array([1, 2, 2, 2])
    c = robot_colours(4, roles)
    assert np.allclose(c[0], LEADER_RED) and np.unique(c.round(6), axis=0).shape[0] == 4
    big = robot_colours(300)
    assert big.shape == (300, 4) and np.unique(big.round(6), axis=0).shape[0] > 200  # viridis: 256
