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


# ---------------------------------------------------------------------- what the figures show, from their objects


@pytest.fixture
def close_figures():
    yield
    matplotlib.pyplot.close("all")


def _values(image) -> np.ndarray:
    """An image's data with its masked cells as NaN."""
    return np.ma.filled(np.ma.asarray(image.get_array(), dtype=float), np.nan)


def test_elevation_figure_shows_both_grids_on_one_scale_with_the_roi_and_bases(close_figures):
    x, _ = GRID.centres()
    before = 0.3 * x
    after = before.copy()
    after[(x > 1) & (x < 3)] = 0.0
    after[:5, :5] = np.nan
    fig = plots.elevation_figure(GRID, before, after, ROI, [BasePose(0.0, 0.0, 0.0, 0.0), (0.0, 2.0)])
    maps = [ax for ax in fig.axes if ax.images]
    assert [ax.get_title() for ax in maps] == ["elevation before", "elevation after"]
    for ax, shown in zip(maps, (before, after)):
        (image,) = ax.images
        np.testing.assert_array_equal(_values(image), shown)  # the grid itself, NaN where unknown
        assert image.get_extent() == [-2.0, 6.0, -3.0, 3.0]
        # one scale for both: the finite range of the two, 0.3 x the first and last cell centres
        np.testing.assert_allclose(image.get_clim(), (0.3 * -1.95, 0.3 * 5.95))
        roi, bases = ax.lines[:2]
        np.testing.assert_allclose(np.column_stack(roi.get_data()), np.vstack([ROI, ROI[:1]]))
        np.testing.assert_allclose(np.column_stack(bases.get_data()), [[0.0, 0.0], [0.0, 2.0]])
    assert [a.get_ylabel() for a in fig.axes if not a.images] == ["elevation [m]"]  # the colour bar
    assert "unknown" in [t.get_text() for t in maps[0].get_legend().get_texts()]


def test_error_figure_shows_the_error_over_the_roi_on_a_symmetric_scale(close_figures):
    x, y = GRID.centres()
    error = np.where(x < 2.0, 0.3, -0.3)
    hole = (x > 2.5) & (x < 2.7) & (np.abs(y) < 0.2)  # unknown cells inside the ROI
    error[hole] = np.nan
    fig = plots.error_figure(GRID, error, ROI, tolerance=0.1)
    ax = next(a for a in fig.axes if a.images)
    unknown, shown = ax.images
    # the ROI's bounding box plus the 1 m margin, on the grid's cells: x 0..4, y -2..2
    assert shown.get_extent() == [0.0, 4.0, -2.0, 2.0]
    box = (x > 0.0) & (x < 4.0) & (y > -2.0) & (y < 2.0)
    inside = (x > 1.0) & (x < 3.0) & (y > -1.0) & (y < 1.0)
    expected = np.where(inside, error, np.nan)[box].reshape(40, 40)
    np.testing.assert_array_equal(_values(shown), expected)  # the error in the ROI, nothing outside it
    assert shown.get_clim() == (-0.3, 0.3)  # symmetric about 0: red above the target, blue below
    assert not np.ma.getmaskarray(unknown.get_array())[hole[box].reshape(40, 40)].any()  # grey where unknown
    assert np.ma.getmaskarray(unknown.get_array()).sum() == 40 * 40 - hole.sum()
    bar = next(a for a in fig.axes if a.get_ylabel() == "surface - target [m]")
    assert sorted(float(line.get_ydata()[0]) for line in bar.lines) == [-0.1, 0.1]  # the tolerance marks
    share = np.mean(np.abs(error[inside & ~hole]) <= 0.1)
    assert ax.get_title() == (f"Elevation error, tolerance ±0.10 m\nmean |e| 0.300 m, max |e| 0.300 m, "
                              f"{100 * share:.0f}% within")


def test_limits_figure_draws_each_ratio_against_one_with_the_excess_shaded(close_figures):
    t = np.linspace(0.0, 60.0, 601)
    power = 0.6 + 0.6 * np.sin(t / 5.0) ** 2  # peaks at 1.2 x limit
    flow = np.where(t > 30.0, 4.0, 0.5)  # a spike beyond the 2.5 ceiling
    fig = plots.limits_figure(t, flow, power)
    power_ax, flow_ax = fig.axes
    # the axis' top: 5 % over the peak, at least 1.2, at most the 2.5 ceiling
    for ax, ratio, peak, top in ((power_ax, power, 1.2, 1.05 * power.max()), (flow_ax, flow, 4.0, 2.5)):
        demand, limit = ax.lines
        np.testing.assert_allclose(demand.get_xdata(), t)
        np.testing.assert_allclose(demand.get_ydata(), np.minimum(ratio, top))  # clipped at the axis' top
        assert demand.get_label().endswith(f"(peak {peak:.2f} x limit)")
        assert list(limit.get_ydata()) == [1.0, 1.0]
        assert ax.get_ylim()[1] == pytest.approx(1.02 * top)
        (shade,) = ax.collections
        vertices = np.concatenate([p.vertices for p in shade.get_paths()])
        over = t[ratio > 1.0]
        assert vertices[:, 1].min() == pytest.approx(1.0)  # from the limit up to the (clipped) demand
        assert vertices[:, 1].max() == pytest.approx(min(ratio.max(), top), rel=1e-9)
        assert over.min() - 0.1 <= vertices[:, 0].min() and vertices[:, 0].max() <= over.max() + 0.1
    assert power_ax.get_ylabel() == "power / limit [-]" and flow_ax.get_ylabel() == "pump flow / limit [-]"


def test_timeline_figure_has_a_bar_per_span_in_its_lane_and_colour(close_figures):
    spans = [{"start": 0.0, "end": 10.0, "lane": "base 1", "label": "approach", "ok": True},
             {"start": 10.0, "end": 30.0, "lane": "base 1", "label": "cut", "ok": True},
             {"start": 30.0, "end": 40.0, "lane": "base 1", "label": "dump", "ok": False},
             {"start": 40.0, "end": 55.0, "lane": "moves", "label": "move", "ok": True},
             {"start": 55.0, "end": 70.0, "lane": "base 2", "label": "something_new", "ok": True}]
    fig = plots.timeline_figure(spans)
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_yticklabels()] == ["base 1", "moves", "base 2"]
    assert ax.get_ylim() == (2.5, -0.5)  # the first lane on top
    bars = ax.collections
    assert len(bars) == len(spans)  # one (lane, phase, ok) group each here
    row = {"base 1": 0, "moves": 1, "base 2": 2}
    colours = {**plots.PHASE_COLOURS, "something_new": plots.SPARE_COLOURS[0]}
    for span in spans:
        rgba = matplotlib.colors.to_rgba(colours[span["label"]])
        (bar,) = [b for b in bars if np.allclose(b.get_facecolor()[0], rgba)]
        (path,) = bar.get_paths()
        (x0, y0), (x1, y1) = path.vertices.min(axis=0), path.vertices.max(axis=0)
        assert (x0, x1) == (span["start"], span["end"])
        assert (y0 + y1) / 2 == pytest.approx(row[span["lane"]])
        failed = not span["ok"]
        assert (bar.get_hatch() == "///") == failed
        if failed:
            assert np.allclose(bar.get_edgecolor()[0], matplotlib.colors.to_rgba("red"))
    assert [t.get_text() for t in ax.get_legend().get_texts()][-1] == "failed"
