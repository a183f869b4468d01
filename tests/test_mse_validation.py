"""The ``mse`` port against the authors' code in distribution (issue 19, part 3).

``benchmarks/mse_validate.py`` ran the authors' code in Octave on two published shapes
at n = 50 and 100, 10 seeds each, and the port from the same starts with its own random
informed robots and heading beliefs; docs/peers.md states the tolerance and the result.
``tests/data/mse/validation/`` keeps what a test needs of the Octave side: the quartiles
of its entering and coverage curves every 0.1 s and its ``t_enter`` / ``t_cover`` per
seed for each configuration, and the start positions of the R, n = 50 runs (no image).

Here the port runs again from the first three of those starts (fixed seeds, so the test
is deterministic) and must stay within the study's tolerance of the recorded Octave
distribution.  The grey image is the authors' and is not in this repository: that test
finds it through ``$SWARMSHAPER_MSE_CODE`` and is skipped without it.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
from test_mse import authors_grey

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "mse" / "validation"
SEEDS = 3


def _validate_module():
    spec = importlib.util.spec_from_file_location(
        "mse_validate", ROOT / "benchmarks" / "mse_validate.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _first(values: np.ndarray, level: float, step: float, t: float) -> float:
    """First time (s) on a grid of ``step`` that ``values >= level``, or ``t``."""
    hit = np.flatnonzero(values >= level - 1e-12)
    return float(hit[0] * step) if hit.size else float(t)


def _reference() -> dict:
    return json.loads((DATA / "octave_curves.json").read_text())


def test_the_recorded_octave_distribution_hangs_together():
    ref = _reference()
    v = _validate_module()
    assert set(ref["configs"]) == {f"{s}-n{n}" for s in v.SHAPES for n in v.SIZES}
    for name, c in ref["configs"].items():
        o = c["octave"]
        assert len(o["t_enter"]) == len(o["t_cover"]) == v.SEEDS, name
        assert all(0 <= t <= c["T"] for t in o["t_enter"] + o["t_cover"]), name
        points = round(c["T"] / ref["grid_s"]) + 1
        for key in ("entering_quartiles", "coverage_quartiles"):
            q = np.array(o[key])
            assert q.shape == (3, points), (name, key)
            assert np.all(np.diff(q, axis=0) >= 0), (name, key)  # lower <= median <= upper
            assert np.all((q >= 0) & (q <= 1)), (name, key)
            assert q[1, -1] >= 0.99, (name, key)  # saturated by T
    starts = np.load(DATA / f"starts-{ref['starts']['config']}.npz")["start_pos"]
    assert starts.shape == (v.SEEDS, ref["starts"]["n"], 2)


def test_the_port_from_recorded_starts_stays_within_the_tolerance():
    ref = _reference()
    st = ref["starts"]
    grey = authors_grey(st["image_file"], st["gray_sha256"])
    v = _validate_module()
    c = ref["configs"][st["config"]]
    t = c["T"]
    starts = np.load(DATA / f"starts-{st['config']}.npz")["start_pos"]
    summary = {k: st[k] for k in ("shape", "n", "cell", "reference", "params", "dt")}
    every = round(v.GRID / v.DT)
    ent, cov, te, tc = [], [], [], []
    for seed in range(SEEDS):
        # the curves on the study's 0.1 s grid only (the times to 0.1 s, not 0.01 s)
        e, k = v.port_curves(summary, starts[seed], grey, seed, t, every=every)
        ent.append(e)
        cov.append(k)
        te.append(_first(e, 1.0, ref["grid_s"], t))
        tc.append(_first(k, v.COVER_LEVEL, ref["grid_s"], t))
    o = c["octave"]
    gap_e = np.abs(np.median(ent, axis=0) - np.array(o["entering_quartiles"][1])).max()
    gap_c = np.abs(np.median(cov, axis=0) - np.array(o["coverage_quartiles"][1])).max()
    assert gap_e <= v.CURVE_TOL and gap_c <= v.CURVE_TOL, (gap_e, gap_c)
    assert abs(np.median(te) - np.median(o["t_enter"])) <= v.TIME_TOL, te
    assert abs(np.median(tc) - np.median(o["t_cover"])) <= v.TIME_TOL, tc
    # the port fills the shape, as the code does, in every run
    assert max(te) < t and max(tc) < t, (te, tc)


@pytest.mark.parametrize("key", ["D_entering", "D_coverage"])
def test_the_curve_statistic_is_the_largest_gap_of_the_medians(key):
    v = _validate_module()
    a = {"entering": np.zeros((3, 4)), "coverage": np.ones((3, 4)), "t_enter": np.zeros(3)}
    a["t_cover"] = np.zeros(3)
    b = {k: x.copy() for k, x in a.items()}
    which = key.split("_")[1]
    b[which][:2, 2] += 0.3  # two of three runs differ at one time: the median moves
    s = v.statistics(a, b)
    assert s[key] == pytest.approx(0.3)
    # one swap of three pairs changes who is who; the exact test sees all 2^3
    p = v.paired_permutation(a, b)
    assert 0 < p[key] <= 1


def test_holm_rejects_step_down():
    v = _validate_module()
    r = v.holm({"a": 0.001, "b": 0.02, "c": 0.04}, 0.05)
    assert r == {"a": True, "b": True, "c": True}
    r = v.holm({"a": 0.001, "b": 0.03, "c": 0.04}, 0.05)
    assert r == {"a": True, "b": False, "c": False}
