"""Obstacle points to discs, occupancy images."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from swarmshaper.errors import InputError
from swarmshaper.planning import plan
from swarmshaper.planning.discs import union_area
from swarmshaper.planning.obstacles import discs_from_points, points_from_occupancy_image


def inside_some(points, discs):
    gap = np.hypot(points[:, None, 0] - discs[None, :, 0], points[:, None, 1] - discs[None, :, 1])
    return np.all((gap - discs[None, :, 2]).min(1) <= 1e-12)


@pytest.mark.parametrize("method", ["greedy", "grid"])
def test_discs_cover_every_point(method):
    rng = np.random.default_rng(0)
    pts = np.concatenate([rng.normal((5, 5), 1.0, (300, 2)), rng.uniform(0, 20, (100, 2))])
    d = discs_from_points(pts, max_radius=1.5, method=method)
    assert inside_some(pts, d)
    assert d[:, 2].max() <= 1.5 * (1 + 1e-9)
    assert len(d) < len(pts) / 2


def test_min_radius_and_lone_point():
    d = discs_from_points(np.array([[1.0, 2.0]]), max_radius=2.0, min_radius=0.25)
    np.testing.assert_allclose(d, [[1.0, 2.0, 0.25]])


def test_bad_point_input():
    with pytest.raises(InputError) as err:
        discs_from_points(np.array([[0.0, 0.0]]), max_radius=0.0)
    assert err.value.field == "max_radius"
    with pytest.raises(InputError):
        discs_from_points(np.array([[0.0, np.nan]]), max_radius=1.0)
    with pytest.raises(InputError):
        discs_from_points(np.array([[0.0, 0.0]]), max_radius=1.0, method="nope")


def test_occupancy_image_round_trip(tmp_path):
    img = np.full((20, 30), 255, dtype=np.uint8)
    img[2:6, 10:14] = 0  # a 4 x 4 block near the top
    img[15, 25] = 10  # a single dark pixel near the bottom right
    f = tmp_path / "map.png"
    Image.fromarray(img).save(f)
    pts = points_from_occupancy_image(f, resolution=0.5, threshold=0.5)
    assert len(pts) == 17
    # top rows map to large y; x grows with the column
    assert pts[:, 1].max() == pytest.approx((20 - 2 - 0.5) * 0.5)
    assert [25 * 0.5 + 0.25, (20 - 15 - 0.5) * 0.5] in pts.tolist()
    d = discs_from_points(pts, max_radius=1.0, min_radius=0.25 * np.sqrt(2))
    assert inside_some(pts, d)
    assert union_area(d) >= 17 * 0.25 * 0.5
    res = plan([0.5, 0.5], [14.0, 9.5], d)
    assert res.reachable


def test_occupancy_image_errors(tmp_path):
    with pytest.raises(InputError) as err:
        points_from_occupancy_image(tmp_path / "missing.png", 0.1)
    assert err.value.field == "image"
    bad = tmp_path / "bad.png"
    bad.write_text("not an image")
    with pytest.raises(InputError) as err:
        points_from_occupancy_image(bad, 0.1)
    assert err.value.field == "image"
    with pytest.raises(InputError):
        points_from_occupancy_image(bad, -1.0)
