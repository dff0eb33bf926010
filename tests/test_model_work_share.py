"""Each base location's share of the ROI and the planes covering it, against hand-worked answers."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.path import Path as PolygonPath

from earthcut.model.frames import BasePose, wrap_angle
from earthcut.model.work_share import clip_half_plane, polygon_contains, share_polygons, work_shares

SQUARE = np.array([[5.0, -1.0], [7.0, -1.0], [7.0, 5.0], [5.0, 5.0]])


def _area(p):
    x, y = p[:, 0], p[:, 1]
    return 0.5 * abs(float(x @ np.roll(y, -1) - y @ np.roll(x, -1)))


def test_two_bases_split_the_roi_half_way_between_them():
    left, right = share_polygons(SQUARE, [BasePose(0.0, 0.0), BasePose(0.0, 4.0)])
    # the bisector of (0, 0) and (0, 4) is y = 2: areas 2 x 3 each
    assert _area(left) == pytest.approx(6.0) and _area(right) == pytest.approx(6.0)
    assert left[:, 1].max() == pytest.approx(2.0) and right[:, 1].min() == pytest.approx(2.0)


def test_a_base_far_from_the_roi_gets_nothing_and_one_base_gets_all():
    near, far = share_polygons(SQUARE, [BasePose(0.0, 2.0), BasePose(0.0, 30.0)])
    assert _area(near) == pytest.approx(12.0) and len(far) == 0
    [whole] = share_polygons(SQUARE, [BasePose()])
    assert _area(whole) == pytest.approx(12.0)


def test_polygon_contains_matches_matplotlib_on_a_concave_polygon():
    polygon = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [2.0, 1.5], [0.0, 4.0]])
    rng = np.random.default_rng(3)
    points = rng.uniform(-0.5, 4.5, (2000, 2))
    expected = PolygonPath(polygon).contains_points(points)
    got = polygon_contains(polygon, points[:, 0], points[:, 1])
    assert np.array_equal(got, expected)


def test_clip_half_plane_keeps_the_side_asked_for():
    kept = clip_half_plane(SQUARE, np.array([1.0, 0.0]), 6.0)  # x <= 6
    assert _area(kept) == pytest.approx(6.0) and kept[:, 0].max() == pytest.approx(6.0)


def test_planes_cover_every_point_of_the_share_with_a_bucket_strip():
    width = 1.45
    [share] = work_shares(np.array([[6.0, -1.0], [8.0, -1.0], [8.0, 1.0], [6.0, 1.0]]), [BasePose()], width)
    assert len(share.planes) >= 2
    assert share.planes == tuple(sorted(share.planes))
    assert share.planes[0] == pytest.approx(-share.planes[-1])  # symmetric ROI, symmetric planes
    gx, gy = np.meshgrid(np.linspace(6.0, 8.0, 41), np.linspace(-1.0, 1.0, 41))
    bearing = np.arctan2(gy, gx)
    radius = np.hypot(gx, gy)
    lateral = np.min([np.abs(np.sin(wrap_angle(bearing - s))) * radius for s in share.planes], axis=0)
    assert lateral.max() <= width / 2 + 1e-9


def test_contains_is_the_share_polygon():
    [share, other] = work_shares(SQUARE, [BasePose(0.0, 0.0), BasePose(0.0, 4.0)], 1.45)
    assert share.contains(np.array([6.0]), np.array([0.0]))[0] and not share.contains(np.array([6.0]), np.array([3.0]))[0]
    assert other.index == 1 and other.base == BasePose(0.0, 4.0)
