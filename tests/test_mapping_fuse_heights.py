"""Fusing a finer height map (an inspection's reconstruction) into the Kalman grid."""

from __future__ import annotations

import numpy as np
import pytest

from earthcut.model.grid import GridSpec, HeightMap
from earthcut.model.machine import load_machine
from earthcut.plugins.mapping.fusion import coarsen
from earthcut.plugins.mapping.kalman_grid import KalmanGridConfig, KalmanGridMapper


def fine_map(heights: float, cell: float = 0.025, std: float = 0.002) -> HeightMap:
    grid = GridSpec.covering((2.0, 3.0), (-0.5, 0.5), cell)
    return HeightMap(grid, np.full(grid.shape, heights), np.full(grid.shape, std**2))


def test_coarsen_averages_the_fine_cells_of_each_map_cell() -> None:
    grid = GridSpec.covering((0.0, 4.0), (-1.0, 1.0), 0.1)
    fine = fine_map(0.3)
    xs, _ = fine.grid.centres()
    fine = HeightMap(fine.grid, 0.3 + 0.1 * (xs - 2.0), fine.variance)  # a ramp: each cell's mean is known
    cells, heights, information = coarsen(fine, grid)
    assert cells.size == 100  # 1 m x 1 m of 10 cm cells
    centres_x = grid.x_centres()[cells % grid.shape[1]]
    np.testing.assert_allclose(heights, 0.3 + 0.1 * (centres_x - 2.0), atol=1e-9)
    np.testing.assert_allclose(1.0 / information, 0.005**2)  # 16 cells of 2 mm: floored at 5 mm


def test_coarsen_skips_map_cells_the_measurement_barely_touches() -> None:
    grid = GridSpec.covering((0.0, 4.0), (-1.0, 1.0), 0.1)
    fine = fine_map(0.3)
    heights = fine.heights.copy()
    heights[:, :] = np.nan
    heights[0, 0] = 0.3  # one fine cell of the 16 in its map cell
    cells, _, _ = coarsen(HeightMap(fine.grid, heights, fine.variance), grid)
    assert cells.size == 0


def test_fuse_pulls_the_map_to_the_better_measurement() -> None:
    mapper = KalmanGridMapper(load_machine(), KalmanGridConfig(x_range=(0.0, 4.0), y_range=(-1.0, 1.0)))
    state = mapper.state
    state.mean[:-1] = 0.20
    state.info[:-1] = 1.0 / 0.05**2  # a LiDAR cell: 5 cm
    updated = mapper.fuse(fine_map(0.30))
    assert updated == 100
    estimate = mapper.estimate()
    inside = estimate.at(np.array([[2.5, 0.0]]))[0]
    outside = estimate.at(np.array([[1.0, 0.0]]))[0]
    expected = 0.20 + (0.30 - 0.20) * (1 / 0.005**2) / (1 / 0.05**2 + 1 / 0.005**2)
    assert inside == pytest.approx(expected, abs=1e-9)
    assert outside == pytest.approx(0.20)
