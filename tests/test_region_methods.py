"""The thesis's methods on a region (issue 19, part 4): map protocols on the region's
farthest-point samples, judged where the team builds the shape; the region variant of
the seeded lattice growth (``region-growth``); bad input, locality, translation
invariance and determinism.  Every expected value is computed here independently of
the code under test (cells by hand, the translation as a mean, lattice coordinates by
division)."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from PIL import Image
from test_locality import check_locality

from swarmshaper.build import build_simulation, make_brain
from swarmshaper.errors import InputError
from swarmshaper.formations.region import Region, load_grey
from swarmshaper.measures.region_team import team_frame
from swarmshaper.protocols.reference import centralised_reference
from swarmshaper.protocols.region_growth import growth_lattice
from swarmshaper.runner import result_of, run
from swarmshaper.scenario import scenario_from_dict

#: the map protocols a region offers its samples to
MAP_PROTOCOLS = [
    "ch2-conflict",
    "ch2-conflict-plus",
    "ch2-most-neighbour",
    "ch2-most-neighbour-plus",
    "centralised",
    "ch4-arbitrary",
    "ch4-arbitrary-plus",
    "ch4-probabilistic",
]
N = 16


@pytest.fixture
def shape_dir(tmp_path):
    """An L of 64 inside pixels (dark) drawn for these tests."""
    m = np.full((14, 14), 255, np.uint8)
    m[2:12, 2:6] = 0
    m[8:12, 2:12] = 0
    Image.fromarray(m).save(tmp_path / "L.png")
    return tmp_path


def _strip(seed: int, n: int = N) -> list[list[float]]:
    """A start spread along 16 m, three times the L's width, so that a part of the
    team starts outside whatever frame the shape is judged in."""
    rng = np.random.default_rng(seed)
    return np.column_stack([np.linspace(-8.0, 8.0, n), rng.uniform(-1.0, 1.0, n)]).tolist()


def _raw(protocol: str, *, seed: int = 1, t_max: float = 6.0, **over) -> dict:
    growth = protocol == "region-growth"
    raw = {
        "protocol": protocol,
        "seed": seed,
        "sensing": {"range": 2.5 if growth else 4.0},
        "control": {"dt": 0.01} if growth else {"range": 3.5, "dt": 0.01},
        "formation": {"image": "L.png", "cell": "auto", "negotiate": False, "heading": 0.0},
        "robots": {"count": N, "init": "positions", "positions": _strip(seed)},
        "stop": {"rule": "converged", "t_max": t_max},
    }
    if not growth:
        raw["objective"] = "region"
    if protocol == "ch4-probabilistic":
        raw["activation_probability"] = 0.3
    for k, v in over.items():
        raw[k] = {**raw.get(k, {}), **v} if isinstance(v, dict) else v
    return raw


def _load(raw: dict, base):
    return scenario_from_dict(raw, file="region.toml", base_dir=base)


def _run(sc):
    sim = build_simulation(sc)
    out = sim.run()
    return result_of(sc, sim, out), out


# -- an independent judge: cells by hand, the frame as a mean ---------------------------


def _round(v: np.ndarray) -> np.ndarray:
    return np.sign(v) * np.floor(np.abs(v) + 0.5)


def _judge(grey, cell, origin, heading, samples, x, avoid=1.5):
    """(entering, coverage, offset) of positions ``x`` with the region translated so
    that the samples' centroid is the team's, then by closest-point rounds onto the
    inside cell centres (docs/regions.md, by hand: a full distance matrix)."""
    rows, cols = grey.shape
    i0, j0 = rows // 2, (cols - 1) // 2
    c, s = math.cos(heading), math.sin(heading)
    ii, jj = np.nonzero(grey == 0)
    local_centres = np.column_stack([(jj - j0) * cell, (i0 - ii) * cell])
    level = grey[(grey > 0) & (grey < 1)].min()

    def place(o):
        entered, cells = 0, []
        for p in x:
            dx, dy = p - o
            lx, ly = c * dx + s * dy, -s * dx + c * dy
            col, row = j0 + int(_round(np.array(lx / cell))), i0 - int(_round(np.array(ly / cell)))
            on = 0 <= row < rows and 0 <= col < cols
            entered += (grey[row, col] if on else 1.0) <= level
            if on:
                cells.append((row, col))
        return entered, cells

    shift = x.mean(axis=0) - samples.mean(axis=0)
    for _ in range(20):
        o = np.asarray(origin) + shift
        dx, dy = (x - o).T
        lx = np.column_stack([c * dx + s * dy, -s * dx + c * dy])
        near = local_centres[np.argmin(((lx[:, None] - local_centres[None]) ** 2).sum(-1), 1)]
        r = (near - lx).mean(axis=0)
        if np.hypot(*r) < 1e-6:
            break
        shift = shift - np.array([c * r[0] - s * r[1], s * r[0] + c * r[1]])
    entered, cells = place(np.asarray(origin) + shift)
    if entered < len(x):  # the best offset within a cell each way, quarter cells apart
        grid = [(a / 4, b / 4) for a in range(-4, 5) for b in range(-4, 5)]
        grid.sort(key=lambda d: (math.hypot(*d), d[0], d[1]))
        tried = [
            (
                place(np.asarray(origin) + shift + cell * np.array([c * a - s * b, s * a + c * b]))[
                    0
                ],
                -k,
            )
            for k, (a, b) in enumerate(grid)
        ]
        a, b = grid[-max(tried)[1]]
        shift = shift + cell * np.array([c * a - s * b, s * a + c * b])
        entered, cells = place(np.asarray(origin) + shift)
    k = math.floor(avoid / cell)
    inside = list(zip(*np.nonzero(grey == 0), strict=True))
    covered = sum(any(abs(r - a) <= k and abs(q - b) <= k for a, b in cells) for r, q in inside)
    return entered / len(x), covered / len(inside), shift


def _region(shape_dir, n=N) -> Region:
    grey = load_grey(shape_dir / "L.png", "image")
    n_in = int((grey == 0).sum())
    cell = math.sqrt(math.pi / 4 * n / n_in) * 1.5  # MSE's rule, by hand
    return Region(grey, cell)


# -- map protocols on the region's samples ----------------------------------------------


@pytest.mark.parametrize("protocol", MAP_PROTOCOLS)
def test_a_map_protocol_stores_the_regions_samples_as_its_map(protocol, shape_dir):
    sc = _load(_raw(protocol), shape_dir)
    D = make_brain(sc).D
    region = _region(shape_dir)
    samples = region.sample(N)
    assert D.shape == (N, 2)
    # every sample an inside cell centre, distinct; the first the one nearest the centroid
    centres = region.inside_centres()
    assert len({tuple(p) for p in samples.round(9)}) == N
    assert all(np.hypot(*(centres - p).T).min() < 1e-9 for p in samples)
    first = centres[np.argmin(np.hypot(*(centres - centres.mean(axis=0)).T))]
    np.testing.assert_allclose(samples[0], first, atol=1e-12)
    if protocol.startswith("ch4-"):  # moved within 1e-6 of the spacing (Assumption 4.3.1)
        gap = np.hypot(*(samples[:, None] - samples[None]).T)
        spacing = gap[gap > 0].min()
        assert 0 < np.abs(D - samples).max() <= 1e-6 * spacing
    else:
        np.testing.assert_array_equal(D, samples)


@pytest.mark.parametrize("protocol", MAP_PROTOCOLS)
def test_a_map_protocol_runs_on_a_region_judged_where_the_team_built_it(protocol, shape_dir):
    # Protocol 4.3.1 costs about 0.1 s a step for 16 robots deciding: a few steps only
    slow = protocol in ("ch4-arbitrary", "ch4-probabilistic")
    sc = _load(_raw(protocol, t_max=0.2 if slow else 1.5), shape_dir)
    res, out = _run(sc)
    m = res.metrics
    region = _region(shape_dir)
    samples = make_brain(sc).D  # the region's samples (Chapter 4: perturbed by 1e-6)
    final = out.extra["final_positions"]
    enter, cover, shift = _judge(region.grey, region.cell, (0.0, 0.0), 0.0, samples, final)
    assert m["region_frame"] == "team"
    assert m["entering_rate"] == pytest.approx(enter, abs=1e-12)
    assert m["coverage_rate"] == pytest.approx(cover, abs=1e-12)
    np.testing.assert_allclose(m["region_offset"], shift, atol=1e-9)
    ref = centralised_reference(np.asarray(_strip(1)), samples).total_length
    assert m["path_ratio"] == pytest.approx(float(out.extra["path_lengths"].sum()) / ref)
    assert set(m["region_series"]) == {"t", "entering", "coverage"}
    assert isinstance(m["one_to_one"], bool) and m["remaps"] >= 0
    for key in ("t_enter", "t_cover", "distance_variance", "min_pair_distance"):
        assert key in m
    assert m["connected_throughout"] in (True, False)


@pytest.mark.parametrize("protocol", ["ch2-conflict-plus", "centralised"])
def test_a_map_protocol_fills_the_region(protocol, shape_dir):
    # measured: both fill the L from this strip (seed 1) in about 4 s
    res, out = _run(_load(_raw(protocol, t_max=8.0), shape_dir))
    m = res.metrics
    assert m["converged"] and m["outcome"] == "filled" and m["one_to_one"]
    assert m["entering_rate"] == 1.0 and m["coverage_rate"] >= 0.99
    assert m["t_enter"] is not None and m["t_cover"] is not None and m["sim_time"] < 8.0
    assert m["formation_error"] < 0.1


def test_the_team_frame_by_hand(shape_dir):
    region = _region(shape_dir).placed((3.0, -2.0), 0.4)
    samples = region.sample(N)
    c = np.array([-7.25, 11.5])
    x = (samples + c)[np.random.default_rng(0).permutation(N)]
    placed = team_frame(region, samples, x)
    np.testing.assert_allclose(np.subtract(placed.origin, region.origin), c, atol=1e-12)
    assert placed.heading == region.heading
    assert placed.inside_at(x).all()  # the team on the samples is inside, wherever it is


# -- the region's lattice growth ----------------------------------------------------------


def _sites(region, seed, spacing):
    """How many lattice sites ``seed + spacing k`` are on inside cells, by brute force
    over a wide block of ``k`` (whether they are joined to the seed aside)."""
    k = np.stack(np.meshgrid(np.arange(-40, 41), np.arange(-40, 41)), -1).reshape(-1, 2)
    return int(region.inside_at(seed + spacing * k).sum())


def test_the_growth_lattice_has_a_site_for_every_robot_and_few_to_spare(shape_dir):
    region = _region(shape_dir)
    anchor = region.sample(1)[0]
    s, seed = growth_lattice(region, anchor, 1.5)
    # under cell = "auto" the region is sized for the team itself: n_s = N
    s0 = region.cell * math.sqrt(region.n_inside / N)
    assert 0.9 * s0 - 1e-12 <= s <= 1.05 * s0 + 1e-12
    phase = (seed - anchor) / s
    assert all(min(abs(f - q) for q in (0, 0.25, 0.5, 0.75)) < 1e-9 for f in phase)
    assert region.inside_at(seed[None])[0]
    # no lattice of the scan (seed on the anchor) with sites enough has fewer to spare
    # (the L is in one piece at this spacing, so every inside site is reachable)
    best = _sites(region, seed, s)
    assert best >= N
    for j in range(31):
        count = _sites(region, anchor, s0 * (1.05 - 0.005 * j))
        assert count < N or count >= best


@pytest.mark.parametrize("heading", [0.0, 0.4])
def test_the_growth_fills_the_shape_with_a_lattice_inside_it(heading, shape_dir):
    raw = _raw("region-growth", t_max=12.0, formation={"heading": heading})
    res, out = _run(_load(raw, shape_dir))
    m = res.metrics
    assert m["converged"] and m["outcome"] == "filled", m["outcome"]
    assert m["t_enter"] is not None and m["t_cover"] is not None
    # every robot on a lattice site of the seed's, inside the shape
    region = _region(shape_dir)
    s, seed = growth_lattice(region, region.sample(1)[0], 1.5)
    x = out.extra["final_positions"]
    c, sn = math.cos(heading), math.sin(heading)
    rel = x - x[0]  # robot 0 is the seed
    local = np.column_stack([c * rel[:, 0] + sn * rel[:, 1], -sn * rel[:, 0] + c * rel[:, 1]])
    k = np.rint(local / s)
    np.testing.assert_allclose(local, s * k, atol=1e-6)
    assert len({tuple(r) for r in k.astype(int)}) == N
    assert region.inside_at(seed + s * k).all()
    assert m["distance_variance"] == pytest.approx(0.0, abs=1e-9)
    # the region is built where the seed stands: the frame follows the team
    assert np.hypot(*m["region_offset"]) > 0.5


def test_the_growth_fills_with_noisy_sensing_given_an_arrival_tolerance(shape_dir):
    # measured on the star example: 0.01 m of noise and arrive_tol = 0 never fill it
    raw = _raw(
        "region-growth",
        t_max=12.0,
        sensing={"noise_std": 0.01},
        protocol_options={"arrive_tol": 0.05},
    )
    res, out = _run(_load(raw, shape_dir))
    assert res.metrics["converged"] and res.metrics["outcome"] == "filled"


def test_a_robot_out_of_range_of_a_pushed_robot_decides_the_same(shape_dir):
    sc = _load(_raw("region-growth"), shape_dir)
    start = np.column_stack([np.linspace(0.0, 12.5, 14), np.linspace(0.0, 1.0, 14)])
    sc = dataclasses.replace(sc, n_robots=14, start=start)

    def make():
        return build_simulation(sc, start=start)

    # push the east end: the robots it reaches only through messages decide alike
    east = int(make().world.uid[-1])
    report = check_locality(make, east, (0.4, -0.3), steps=10)
    assert report.violations == []
    assert report.exempt > 0 and report.compared > 0


def test_the_growth_is_translation_invariant(shape_dir):
    sc = _load(_raw("region-growth", t_max=3.0), shape_dir)
    a = run(sc)
    shift = np.array([1234.5, -987.25])
    b = run(dataclasses.replace(sc, start=a.start + shift))
    rel_a = a.recording.positions - a.recording.positions[:, :1]
    rel_b = b.recording.positions - b.recording.positions[:, :1]
    np.testing.assert_allclose(rel_a, rel_b, atol=1e-6)
    np.testing.assert_allclose(
        np.subtract(b.metrics["region_offset"], a.metrics["region_offset"]), shift, atol=1e-6
    )
    for key in ("entering_rate", "coverage_rate", "t_enter", "t_cover", "region_series"):
        assert a.metrics[key] == b.metrics[key], key


def _summary_bytes(res) -> bytes:
    m = {k: v for k, v in res.metrics.items() if k != "wall_time_s"}
    return json.dumps(m, sort_keys=True, default=float).encode()


@pytest.mark.parametrize("protocol", ["region-growth", "ch2-conflict"])
def test_same_seed_same_summary_bytes(protocol, shape_dir):
    sc = _load(_raw(protocol, seed=3, t_max=2.0), shape_dir)
    assert _summary_bytes(run(sc)) == _summary_bytes(run(sc))


# -- bad input: one line naming the field --------------------------------------------------


@pytest.mark.parametrize(
    ("protocol", "over", "field"),
    [
        ("ch2-conflict", {"formation": {"negotiate": True}}, "formation.negotiate"),
        ("centralised", {"formation": {"negotiate": True}}, "formation.negotiate"),
        ("ch4-arbitrary", {"formation": {"negotiate": True}}, "formation.negotiate"),
        ("region-growth", {"formation": {"negotiate": True}}, "formation.negotiate"),
        ("ch2-conflict", {"objective": "lattice"}, "objective"),
        ("ch2-conflict", {"objective": "regoin"}, "objective"),
        ("mse", {"objective": "map"}, "objective"),
        ("ch2-conflict", {"robots": {"count": 65, "init": "random-connected"}}, "robots.count"),
        ("region-growth", {"protocol_options": {"seed_robot": 16}}, "protocol_options.seed_robot"),
        ("region-growth", {"protocol_options": {"spacing": -1.0}}, "protocol_options.spacing"),
        ("region-growth", {"protocol_options": {"spacing": "wide"}}, "protocol_options.spacing"),
        ("region-growth", {"protocol_options": {"spacing": 2.2}}, "protocol_options.margin"),
        (
            "region-growth",
            {"protocol_options": {"arrive_tol": -0.1}},
            "protocol_options.arrive_tol",
        ),
    ],
)
def test_bad_input_names_the_field(protocol, over, field, shape_dir):
    raw = _raw(protocol)
    raw.update({k: v for k, v in over.items() if k in ("objective", "robots")})
    for k, v in over.items():
        if k not in ("objective", "robots"):
            raw[k] = {**raw.get(k, {}), **v}
    with pytest.raises(InputError) as e:
        build_simulation(_load(raw, shape_dir))
    assert e.value.field == field, str(e.value)
    assert "\n" not in str(e.value)
