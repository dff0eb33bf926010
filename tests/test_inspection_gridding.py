"""Points to cells: known synthetic point sets (planes, noise, outliers) give the right cell statistics."""

from __future__ import annotations

import numpy as np
import pytest

from earthcut.model.frames import Transform
from earthcut.model.grid import GridSpec
from earthcut.plugins.inspection.gridding import (GriddingSettings, cell_medians, cell_stats, grid_points,
                                                  reconstruction)

GRID = GridSpec((2.0, -1.0), 0.05, (8, 10))  # 10 x 8 cells of 5 cm
PER_CELL = 400
SIGMA = 0.002


def plane(x, y):
    return 0.1 + 0.3 * (x - 2.0) - 0.2 * (y + 1.0)


def cloud(rng: np.random.Generator, per_cell: int = PER_CELL, sigma: float = SIGMA) -> np.ndarray:
    """Exactly ``per_cell`` points uniform in every cell of GRID, on the plane plus Gaussian noise."""
    iy, ix = np.divmod(np.repeat(np.arange(GRID.size), per_cell), GRID.shape[1])
    x = GRID.origin[0] + (ix + rng.uniform(0, 1, ix.size)) * GRID.cell
    y = GRID.origin[1] + (iy + rng.uniform(0, 1, iy.size)) * GRID.cell
    return np.column_stack([x, y, plane(x, y) + sigma * rng.standard_normal(x.size)])


def centre_heights() -> np.ndarray:
    xs, ys = GRID.centres()
    return plane(xs, ys)


@pytest.mark.parametrize("fit", ["mean", "plane"])
def test_plane_with_noise_gives_cell_heights_counts_and_spreads(fit):
    rng = np.random.default_rng(0)
    stats = cell_stats(cloud(rng), GRID, GriddingSettings(fit=fit, reject_sigma=6.0))
    assert stats.counts.shape == GRID.shape
    np.testing.assert_array_equal(stats.counts, PER_CELL)
    # both carry the points to the cell centre along the slope (the plane its own, the mean the neighbours')
    np.testing.assert_allclose(stats.heights, centre_heights(), atol=5 * SIGMA / np.sqrt(PER_CELL))
    np.testing.assert_allclose(stats.std, SIGMA, rtol=0.15)  # the noise, not the slope's 5 mm over a cell
    settings = GriddingSettings()
    expected = np.maximum(stats.std, settings.min_spread) ** 2 * settings.correlation / PER_CELL
    np.testing.assert_allclose(stats.variance, expected)
    assert stats.rejected == 0 and stats.points == GRID.size * PER_CELL


def test_outliers_are_rejected_and_do_not_move_the_cells():
    rng = np.random.default_rng(1)
    points = cloud(rng, sigma=0.003)
    grid_of = np.repeat(np.arange(GRID.size), PER_CELL)
    bad = rng.uniform(0, 1, len(points)) < 0.05  # 5 %: mismatches half a metre up or down
    points[bad, 2] += rng.choice([0.5, -0.3], int(bad.sum()))
    # a 5-sigma gate: exactly the outliers go (Gaussian noise reaches 5 sigma once in 3.5 million)
    stats = cell_stats(points, GRID, GriddingSettings(fit="plane", reject_sigma=5.0))
    assert stats.rejected == int(bad.sum())
    np.testing.assert_array_equal(stats.counts.ravel(), PER_CELL - np.bincount(grid_of[bad], minlength=GRID.size))
    np.testing.assert_allclose(stats.heights, centre_heights(), atol=0.001)
    assert np.all(stats.std < 0.004)
    # the default 3 sigma also drops the noise's own tail: 0.27 % of the good points, give or take
    mean = cell_stats(points, GRID)
    extra = mean.rejected - int(bad.sum())
    assert 0 <= extra < 0.006 * int((~bad).sum())
    np.testing.assert_allclose(mean.heights, centre_heights(), atol=0.001)


def test_hand_computed_cell():
    """[1, 2, 3, 4, 100]: median 3, MAD 1 -> 100 is 65 robust sigmas out; the rest: mean 2.5, std 1.29."""
    grid = GridSpec((0.0, 0.0), 1.0, (1, 2))
    z = np.array([1.0, 2.0, 3.0, 4.0, 100.0])
    points = np.column_stack([np.full(5, 0.5), np.full(5, 0.5), z])
    two = np.array([[1.5, 0.5, 7.0], [1.2, 0.3, 9.0]])  # the second cell: too few points to count
    settings = GriddingSettings(fit="mean", min_spread=0.01, correlation=2.0, min_count=3)
    stats = cell_stats(np.vstack([points, two]), grid, settings)
    assert stats.heights[0, 0] == pytest.approx(2.5)
    assert stats.std[0, 0] == pytest.approx(np.std([1.0, 2.0, 3.0, 4.0], ddof=1))
    assert stats.counts[0, 0] == 4 and stats.rejected == 1
    assert stats.variance[0, 0] == pytest.approx(np.var([1.0, 2.0, 3.0, 4.0], ddof=1) * 2.0 / 4)
    assert stats.median[0, 0] == pytest.approx(3.0) and stats.median[0, 1] == pytest.approx(8.0)
    assert np.isnan(stats.heights[0, 1]) and stats.counts[0, 1] == 0 and stats.variance[0, 1] == np.inf


def test_cell_medians_match_numpy():
    rng = np.random.default_rng(2)
    cell = rng.integers(0, 50, 3000)
    values = rng.normal(0.0, 1.0, 3000) + cell
    median, counts = cell_medians(cell, values, 60)
    expected = [np.median(values[cell == c]) if (cell == c).any() else np.nan for c in range(60)]
    np.testing.assert_allclose(median, expected)
    np.testing.assert_array_equal(counts, np.bincount(cell, minlength=60))


def test_points_off_the_grid_and_non_finite_are_ignored():
    rng = np.random.default_rng(3)
    points = cloud(rng, per_cell=10)
    extra = np.array([[0.0, 0.0, 1.0], [2.01, -0.99, np.nan], [100.0, 100.0, 0.0]])
    stats = cell_stats(np.vstack([points, extra]), GRID, GriddingSettings(reject_sigma=10.0))
    np.testing.assert_array_equal(stats.counts, 10)
    assert stats.points == GRID.size * 10 and stats.rejected == 0


def test_reconstruction_carries_grid_poses_and_counts():
    rng = np.random.default_rng(4)
    poses = [Transform(np.eye(3), np.array([0.0, 0.0, 4.0]))]
    result = grid_points(cloud(rng, per_cell=20), GRID, poses, timings={"grid_s": 0.01}, info={"pairs": 1.0})
    assert result.grid == GRID and result.poses == poses
    assert result.info["points"] == GRID.size * 20 and result.info["pairs"] == 1.0
    assert result.timings == {"grid_s": 0.01}
    height_map = result.height_map()
    assert height_map.known().all()
    empty = reconstruction(cell_stats(np.zeros((0, 3)), GRID), [])
    assert np.isnan(empty.heights).all() and np.isinf(empty.height_map().variance).all()
