"""`reproduce peers` (issue 19): the study's files, its numbers against its runs, bad input."""

from __future__ import annotations

import json
import statistics

import numpy as np
import pytest
from conftest import cli_in_process

from swarmshaper.errors import InputError
from swarmshaper.experiments import peers


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    out = tmp_path_factory.mktemp("peers")
    paths = peers.reproduce(
        out,
        sizes=(10,),
        seeds=2,
        shapes=("star",),
        methods=("mse", "centralised"),
        video=False,
        workers=1,
    )
    return out, paths


def test_the_study_writes_its_files(small):
    out, paths = small
    names = {p.name for p in paths}
    assert {"peers.md", "peers.json", "curves_star.png", "snapshots.png"} <= names
    grey = np.loadtxt(out / "shapes" / "star.csv", delimiter=",")
    assert (grey == 0).sum() == 1888  # the inside cells of examples/mse-star.png
    assert set(np.unique(grey)) <= {k / 30 for k in range(31)}  # read back exactly


def test_our_crescent_is_a_padded_grey_field_of_its_mask():
    mask = peers.crescent_mask()
    grey = peers._grey_of("crescent", None)
    assert (grey == 0).sum() == mask.sum() > 0
    # the whole 30-ring ramp is inside the array: its border is background
    assert min(grey[0].min(), grey[-1].min(), grey[:, 0].min(), grey[:, -1].min()) == 1.0
    assert grey.shape[0] - mask.shape[0] == grey.shape[1] - mask.shape[1] >= 0  # even padding


def test_the_tables_are_the_medians_of_the_runs(small):
    out, _ = small
    data = json.loads((out / "peers.json").read_text())
    runs = data["runs"]
    assert len(runs) == 4 and {r["seed"] for r in runs} == {0, 1}
    md = (out / "peers.md").read_text()
    for method in ("mse", "centralised"):
        rs = [r for r in runs if r["method"] == method]
        ratio = statistics.median(r["path_ratio"] for r in rs)
        cover = statistics.median(r["coverage_rate"] for r in rs)
        row = next(line for line in md.splitlines() if f"| star | `{method}` |" in line)
        cells = [c.strip() for c in row.split("|")]
        assert cells[7] == f"{cover:.4f}" and cells[9] == f"{ratio:.2f}"
        assert data["stats"][f"10/star/{method}"]["path_ratio"] == pytest.approx(ratio)
    target = md.split("## Target")[1]
    assert "| 10 | star |" in target and "`centralised`" in target


def test_published_shapes_are_read_from_the_authors_folder(tmp_path):
    from scipy.io import savemat

    folder = tmp_path / "code" / "ShapeImage"
    folder.mkdir(parents=True)
    grey = np.ones((40, 40))
    grey[18:22, 18:22] = 0.0
    savemat(folder / peers.PUBLISHED["R"], {"gray_mtr": grey})
    np.testing.assert_array_equal(peers.published_grey(tmp_path / "code", "R"), grey)
    (folder / peers.PUBLISHED["O"]).write_bytes(b"MATLAB 5.0 but not really")
    with pytest.raises(InputError) as e:
        peers.published_grey(tmp_path / "code", "O")
    assert e.value.field == "--code"
    with pytest.raises(InputError, match="holds no"):
        peers.published_grey(tmp_path / "code", "B")


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (("--sizes", "2"), "--sizes"),
        (("--sizes", "ten"), "--sizes"),
        (("--shapes", "moon"), "--shapes"),
        (("--methods", "rrt"), "--methods"),
        (("--shapes", "R"), "--code"),
        (("--sizes", "5000", "--shapes", "star"), "robots.count"),
    ],
)
def test_bad_input_exits_2_with_one_line_and_writes_nothing(tmp_path, monkeypatch, args, field):
    monkeypatch.delenv("SWARMSHAPER_MSE_CODE", raising=False)
    out = tmp_path / "out"
    r = cli_in_process("reproduce", "peers", "--out", str(out), "--seeds", "1", *args)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and field in r.stderr, r.stderr
    assert not out.exists()


def test_a_resumed_study_reads_its_runs_back_whatever_its_folder(tmp_path, monkeypatch):
    kw = dict(sizes=(10,), seeds=2, shapes=("star",), methods=("centralised",), video=False)
    db = tmp_path / "peers.sqlite"
    peers.reproduce(tmp_path / "a", workers=1, db=db, **kw)

    def boom(shapes_dir, job):
        raise AssertionError(f"{job} ran again")

    monkeypatch.setattr(peers, "_trial", boom)  # only the recorded run may run again
    peers.reproduce(tmp_path / "b", workers=1, db=db, **kw)
    a = json.loads((tmp_path / "a" / "peers.json").read_text())["runs"]
    b = json.loads((tmp_path / "b" / "peers.json").read_text())["runs"]
    drop = ("wall_per_sim_s",)
    assert [{k: v for k, v in r.items() if k not in drop} for r in a] == [
        {k: v for k, v in r.items() if k not in drop} for r in b
    ]
