"""Inspection statistics on small hand-computed grids, the pass criteria, and the plots."""

from __future__ import annotations

from types import SimpleNamespace

import cv2
import numpy as np
import pytest
from pydantic import TypeAdapter

from earthcut.model import terrain
from earthcut.model.frames import Transform
from earthcut.model.grid import GridSpec, HeightMap
from earthcut.model.messages import CameraIntrinsics, StereoPair
from earthcut.plugins.inspection import plots
from earthcut.plugins.inspection.base import Reconstruction
from earthcut.plugins.inspection.evaluation import error_map, inspection_stats, roi_cells, truth_stats

GRID = GridSpec((0.0, 0.0), 1.0, (2, 3))  # cells centred at x = 0.5, 1.5, 2.5 and y = 0.5, 1.5
ROI = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])  # the four cells with x < 2
HEIGHTS = np.array([[0.01, -0.02, 5.0],  # row y = 0.5; the cell at x = 2.5 is outside the ROI
                    [0.03, np.nan, 5.0]])  # row y = 1.5; one ROI cell not reconstructed


def recon(heights: np.ndarray = HEIGHTS) -> Reconstruction:
    known = np.isfinite(heights)
    return Reconstruction(GRID, heights, np.where(known, 1e-6, np.inf), np.zeros_like(heights),
                          known.astype(np.int64), [])


def test_hand_computed_statistics():
    stats = inspection_stats(recon(), lambda x, y: np.zeros_like(x), ROI, tolerance=0.015)
    errors = np.array([0.01, 0.02, 0.03])  # |error| of the three reconstructed ROI cells
    assert stats.cells == 3
    assert stats.mean_abs == pytest.approx(0.02)
    assert stats.median_abs == pytest.approx(0.02)
    assert stats.std_abs == pytest.approx(np.std(errors))
    assert stats.max_abs == pytest.approx(0.03)
    assert stats.mean == pytest.approx((0.01 - 0.02 + 0.03) / 3)
    assert stats.fraction_within == 1 / 3  # exactly: only 0.01 is within 1.5 cm
    assert stats.coverage == 3 / 4  # exactly: 3 of the ROI's 4 cells
    assert stats.area_m2 == pytest.approx(3.0)
    assert stats.tolerance == 0.015


def test_targets_of_every_kind_agree():
    plane = TypeAdapter(terrain.TerrainSpec).validate_python({"kind": "plane", "height": 0.005})
    as_map = HeightMap(GridSpec((-1.0, -1.0), 0.5, (10, 10)), np.full((10, 10), 0.005))
    results = [inspection_stats(recon(), t, ROI, 0.01) for t in (plane, as_map, lambda x, y: 0.005 + 0 * x,
                                                                  np.full(GRID.shape, 0.005))]
    for other in results[1:]:
        assert other == results[0]
    assert results[0].mean_abs == pytest.approx((0.005 + 0.025 + 0.025) / 3)


def test_truth_stats_take_a_function_of_points_or_an_array():
    def truth(xy):
        return 0.01 * xy[..., 0]  # 0.005 at x = 0.5, 0.015 at x = 1.5

    by_function = truth_stats(recon(), truth, ROI)
    xs, _ = GRID.centres()
    by_array = truth_stats(recon(), 0.01 * xs, ROI)
    assert by_function == by_array
    assert by_function.mean_abs == pytest.approx((0.005 + 0.035 + 0.025) / 3)


def test_error_map_is_nan_outside_the_roi_and_where_unknown():
    error = error_map(recon(), lambda x, y: np.zeros_like(x), ROI)
    np.testing.assert_allclose(error, [[0.01, -0.02, np.nan], [0.03, np.nan, np.nan]])
    np.testing.assert_array_equal(roi_cells(GRID, ROI), [[True, True, False], [True, True, False]])


def test_pass_criteria():
    stats = inspection_stats(recon(), lambda x, y: np.zeros_like(x), ROI)
    loose = SimpleNamespace(max_mean_abs_error=0.03, max_error_std=0.01, min_coverage=0.7)
    assert stats.passed(loose)
    assert stats.judge(0.03, 0.01, 0.7) == (True, [])
    passed, reasons = stats.judge(0.01, 0.001, 0.9)
    assert not passed and len(reasons) == 3
    assert "mean" in reasons[0] and "std" in reasons[1] and "coverage" in reasons[2]
    nothing = inspection_stats(recon(np.full(GRID.shape, np.nan)), lambda x, y: 0 * x, ROI)
    assert nothing.cells == 0 and nothing.coverage == 0.0 and np.isnan(nothing.mean_abs)
    assert not nothing.passed(loose)
    assert set(stats.as_dict()) >= {"mean_abs", "median_abs", "std_abs", "max_abs", "fraction_within", "coverage",
                                    "area_m2", "cells"}


# ----------------------------------------------------------------------------- plots


def looking_down(height: float = 4.0) -> Transform:
    """A camera straight down over the origin: image x along site x, image y along site -y."""
    return Transform(np.diag([1.0, -1.0, -1.0]), np.array([0.0, 0.0, height]))


def gradient_pair() -> StereoPair:
    k = CameraIntrinsics(640, 480, 500.0, 500.0, 319.5, 239.5)
    u = np.tile(np.arange(640, dtype=float), (480, 1))
    image = np.clip(u / 3.0, 0, 255).astype(np.uint8)
    return StereoPair(0.0, image, image, k, 0.3, looking_down(), np.zeros(4))


def test_orthophoto_samples_the_most_frontal_image():
    grid = GridSpec((-1.0, -1.0), 0.05, (40, 40))
    heights = np.zeros(grid.shape)
    heights[:3, :3] = np.nan  # not reconstructed: 0 in the orthophoto
    image = plots.orthophoto(HeightMap(grid, heights), [gradient_pair()], scale=1)
    xs, _ = grid.centres()
    expected = (500.0 * xs / 4.0 + 319.5) / 3.0  # the grey of the gradient where each centre projects
    known = np.isfinite(heights)
    assert np.max(np.abs(image[known] - expected[known])) <= 1.0
    assert (image[~known] == 0).all()
    # a second, oblique view of the same ground does not replace the frontal one
    tilted = Transform(looking_down().rotation @ cv2.Rodrigues(np.array([0.0, 0.3, 0.0]))[0],
                       np.array([1.0, 0.0, 4.0]))
    dark = gradient_pair()
    dark = StereoPair(0.0, np.zeros_like(dark.left), dark.right, dark.intrinsics, 0.3, tilted, dark.q)
    both = plots.orthophoto(HeightMap(grid, heights), [gradient_pair(), dark], scale=1)
    np.testing.assert_array_equal(both, image)
    # by default finer than the cells: 4 samples per cell side, each where its own point projects
    fine = plots.orthophoto(HeightMap(grid, heights), [gradient_pair()])
    assert fine.shape == (160, 160)
    fx, _ = plots.orthophoto_grid(grid, 4).centres()
    inside = np.kron(known, np.ones((4, 4), dtype=bool))
    assert np.max(np.abs(fine[inside] - ((500.0 * fx / 4.0 + 319.5) / 3.0)[inside])) <= 1.0


def test_plots_are_written(tmp_path):
    grid = GridSpec((4.0, -1.0), 0.03, (60, 80))
    xs, ys = grid.centres()
    error = 0.004 * np.sin(xs * 3.0) * np.cos(ys * 2.0)
    error[:5, :5] = np.nan
    roi = np.array([[4.2, -0.8], [6.2, -0.8], [6.2, 0.6], [4.2, 0.6]])
    path = plots.plot_error_map(tmp_path / "error.png", grid, error, roi, title="test")
    rng = np.random.default_rng(0)
    ortho = rng.integers(1, 255, grid.shape).astype(np.uint8)
    path2 = plots.plot_orthophoto(tmp_path / "ortho.png", grid, ortho, roi)
    for p in (path, path2):
        assert p.exists() and p.stat().st_size > 10_000
        picture = cv2.imread(str(p))
        assert picture is not None and picture.std() > 20  # not blank
    heat = cv2.imread(str(path))
    assert (heat[..., 2].astype(int) - heat[..., 0] > 100).any()  # red cells drawn
    assert (heat[..., 0].astype(int) - heat[..., 2] > 100).any()  # and blue ones
