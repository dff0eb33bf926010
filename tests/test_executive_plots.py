"""Each report figure is drawn headless into a real PNG showing what it should, also from empty inputs."""

from __future__ import annotations

import matplotlib.image
import numpy as np
import pytest

from earthcut.executive import plots
from earthcut.model.frames import BasePose
from earthcut.model.grid import GridSpec

GRID = GridSpec((-2.0, -3.0), 0.1, (60, 80))  # x -2..6, y -3..3
ROI = np.array([[1.0, -1.0], [3.0, -1.0], [3.0, 1.0], [1.0, 1.0]])


def _image(path):
    assert path.exists() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    image = matplotlib.image.imread(path)
    assert image.shape[0] > 200 and image.shape[1] > 400
    return image[..., :3]


def _share(image, rgb, tol=0.08):
    return float(np.mean(np.all(np.abs(image - np.array(rgb)) < tol, axis=-1)))


def test_elevation_before_and_after(tmp_path):
    x, y = GRID.centres()
    before = 0.3 * x
    after = before.copy()
    after[(x > 1) & (x < 3)] = 0.0
    after[:5, :5] = np.nan
    path = plots.plot_elevation(tmp_path / "elevation.png", GRID, before, after, ROI,
                                [BasePose(0.0, 0.0, 0.0, 0.0), (0.0, 2.0)])
    image = _image(path)
    assert np.std(image) > 0.1
    assert _share(image, (1.0, 0.0, 0.0), 0.15) > 1e-4  # the red ROI outline


def test_error_map_is_red_where_soil_is_left_and_blue_where_cut_deep(tmp_path):
    x, _ = GRID.centres()
    error = np.where(x < 2.0, 0.3, -0.3)  # left half of the ROI too high, right half too deep
    error[0, 0] = np.nan  # outside the ROI: masked, not drawn
    path = plots.plot_error(tmp_path / "error.png", GRID, error, ROI, tolerance=0.1)
    image = _image(path)
    red = (image[..., 0] > 0.35) & (image[..., 0] > image[..., 2] + 0.25)
    blue = (image[..., 2] > 0.35) & (image[..., 2] > image[..., 0] + 0.25)
    assert red.mean() > 0.05 and blue.mean() > 0.05
    # left half red, right half blue: compare where the bulk of each colour lies
    cols = np.arange(image.shape[1])
    assert cols[red.any(axis=0)].mean() < cols[blue.any(axis=0)].mean()


def test_error_map_with_nothing_known_still_draws(tmp_path):
    path = plots.plot_error(tmp_path / "error.png", GRID, np.full(GRID.shape, np.nan), ROI, tolerance=0.1)
    image = _image(path)
    assert _share(image, (0.3, 0.3, 0.3)) > 0.05  # the ROI is all "unknown" grey


def test_limits_plot_marks_demand_over_the_limit(tmp_path):
    t = np.linspace(0.0, 60.0, 601)
    power = 0.6 + 0.6 * np.sin(t / 5.0) ** 2  # peaks at 1.2 x limit
    path = plots.plot_limits(tmp_path / "limits.png", t, 0.5 * power, power)
    image = _image(path)
    assert _share(image, matplotlib.colors.to_rgb("tab:blue")) > 5e-4  # the two lines
    assert _share(image, matplotlib.colors.to_rgb("tab:orange")) > 5e-4
    pink = (image[..., 0] > 0.9) & (image[..., 1] > 0.6) & (image[..., 1] < 0.8) & (image[..., 2] < 0.8)
    assert pink.sum() > 50  # the shaded excess over 1.0: only the power panel has any


def test_timeline_colours_phases_and_marks_failures(tmp_path):
    spans = [{"start": 0.0, "end": 10.0, "lane": "base 1", "label": "approach", "ok": True},
             {"start": 10.0, "end": 30.0, "lane": "base 1", "label": "cut", "ok": True},
             {"start": 30.0, "end": 40.0, "lane": "base 1", "label": "dump", "ok": False},
             {"start": 40.0, "end": 55.0, "lane": "moves", "label": "move", "ok": True},
             {"start": 55.0, "end": 70.0, "lane": "base 2", "label": "something_new", "ok": True}]
    path = plots.plot_timeline(tmp_path / "timeline.png", spans)
    image = _image(path)
    for phase in ("approach", "cut", "move"):
        assert _share(image, matplotlib.colors.to_rgb(plots.PHASE_COLOURS[phase]), 0.05) > 5e-3, phase
    assert _share(image, (1.0, 0.0, 0.0), 0.1) > 1e-4  # the red edge and hatch of the failed dump


@pytest.mark.parametrize("figure", ["limits", "timeline"])
def test_empty_inputs_still_give_a_figure(tmp_path, figure):
    if figure == "limits":
        path = plots.plot_limits(tmp_path / "x.png", [], [], [])
    else:
        path = plots.plot_timeline(tmp_path / "x.png", [])
    _image(path)
