"""Levelling the ground for a tilted crawler: known answers on planes, and the round trip to the site."""

from __future__ import annotations

import math

import numpy as np
import pytest

from earthcut.model.frames import BasePose
from earthcut.model.grid import GridSpec, HeightMap
from earthcut.model.levelling import level_base, levelled_function, levelled_heights, untilt_matrix


def wavy(x, y):
    return 0.3 * np.sin(0.8 * x) + 0.2 * np.cos(0.5 * y) + 0.05 * x


def test_ground_that_tilts_the_crawler_is_level_in_its_frame():
    """A plane through the base point with the crawler's own tilt reads as level ground at the base's height."""
    base = BasePose(2.0, -1.0, 0.4, 0.6, roll=math.radians(1.5), pitch=math.radians(-2.0))
    normal = base.rotation()[:, 2]
    plane = lambda x, y: base.z - (normal[0] * (x - base.x) + normal[1] * (y - base.y)) / normal[2]  # noqa: E731
    x, y = np.meshgrid(np.linspace(-6, 10, 9), np.linspace(-8, 6, 9))
    np.testing.assert_allclose(levelled_function(plane, base)(x, y), base.z, atol=1e-4)
    assert levelled_function(plane, level_base(base))(x, y) == pytest.approx(plane(x, y))  # level: unchanged


def test_a_levelled_point_goes_back_onto_the_true_ground():
    """What a planner puts on the levelled ground, the tilted machine puts on the real one (to a millimetre)."""
    base = BasePose(1.0, 0.5, 0.2, -0.4, roll=math.radians(-2.0), pitch=math.radians(2.0))
    grid = GridSpec.covering((-8.0, 12.0), (-8.0, 9.0), 0.05)
    xs, ys = grid.centres()
    levelled = levelled_heights(HeightMap(grid, wavy(xs, ys)), base)
    rng = np.random.default_rng(0)
    xl, yl = rng.uniform(-5, 9, 200), rng.uniform(-5, 6, 200)
    zl = levelled.at(np.stack([xl, yl], axis=-1))
    origin = np.array([base.x, base.y, base.z])
    site = (np.stack([xl, yl, zl], axis=-1) - origin) @ untilt_matrix(base) + origin  # M^T (p_L - b) + b
    assert np.max(np.abs(site[:, 2] - wavy(site[:, 0], site[:, 1]))) < 2e-3
    # without levelling the same points would be off by about r sin(2 deg)
    assert np.max(np.abs(zl - wavy(xl, yl))) > 0.1


def test_unknown_cells_stay_unknown_and_known_ones_known():
    base = BasePose(pitch=math.radians(1.0))
    grid = GridSpec.covering((-5.0, 5.0), (-5.0, 5.0), 0.1)
    xs, ys = grid.centres()
    heights = wavy(xs, ys)
    heights[40:60, 40:60] = np.nan
    out = levelled_heights(HeightMap(grid, heights), base).heights
    np.testing.assert_array_equal(np.isfinite(out), np.isfinite(heights))
