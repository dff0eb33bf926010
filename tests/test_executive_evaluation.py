"""The report's numbers against hand calculations: ROI mask, final error, limits, demand ratios, grids.npz."""

from __future__ import annotations

import numpy as np
import pytest

from earthcut.executive.evaluation import demand_ratios, final_error, limits_summary, roi_mask
from earthcut.executive.grids import read_grids, write_grids
from earthcut.model.grid import GridSpec

GRID = GridSpec((0.0, 0.0), 1.0, (4, 4))  # cell centres at 0.5, 1.5, 2.5, 3.5 both ways
SQUARE = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 3.0], [0.0, 3.0]])  # holds the 3 x 3 lower-left centres


# ----------------------------------------------------------------------------- ROI mask


def test_roi_mask_square_takes_the_cells_whose_centre_is_inside():
    expected = np.zeros((4, 4), dtype=bool)
    expected[:3, :3] = True
    assert np.array_equal(roi_mask(GRID, SQUARE), expected)


def test_roi_mask_triangle_on_an_offset_grid():
    grid = GridSpec((10.0, -2.0), 0.5, (6, 8))  # centres x = 10.25 + 0.5 i, y = -1.75 + 0.5 j
    triangle = np.array([[10.0, -2.0], [12.1, -2.0], [10.0, 0.1]])  # inside: (x - 10) + (y + 2) < 2.1
    # centre i, j: 0.25 + 0.5 i + 0.25 + 0.5 j < 2.1  <=>  i + j <= 3
    expected = np.add.outer(np.arange(6), np.arange(8)) <= 3  # [iy, ix]
    assert np.array_equal(roi_mask(grid, triangle), expected)
    assert roi_mask(grid, triangle).sum() == 10


def test_roi_mask_rejects_a_degenerate_polygon():
    with pytest.raises(ValueError):
        roi_mask(GRID, np.array([[0.0, 0.0], [1.0, 1.0]]))


# ----------------------------------------------------------------------------- final error


def _surface_with_errors() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Target, surface and mask on GRID: known errors (exact in binary) inside, junk outside."""
    target = 1.5 + np.arange(16.0).reshape(4, 4)
    errors = np.array([[0.0, 0.125, -0.25, 100.0],
                       [0.5, -0.75, 0.25, -100.0],
                       [np.nan, 1.0, -0.125, 100.0],
                       [np.nan, 50.0, -50.0, 7.0]])
    return target, target + errors, roi_mask(GRID, SQUARE)


def test_final_error_by_hand():
    target, surface, mask = _surface_with_errors()
    result = final_error(surface, target, mask, tolerance=0.25, source="true_terrain")
    # ROI errors without the NaN cell: 0, .125, -.25, .5, -.75, .25, 1.0, -.125
    # |e| sorted: 0, .125, .125, .25, .25, .5, .75, 1.0  (sum 3.0, signed sum 0.75)
    assert result["cells"] == 9 and result["unknown_cells"] == 1 and result["no_target_cells"] == 0
    assert result["mean_abs_m"] == pytest.approx(3.0 / 8)
    assert result["median_abs_m"] == pytest.approx(0.25)
    assert result["p95_abs_m"] == pytest.approx(0.75 + 0.65 * 0.25)  # rank 0.95 * 7 = 6.65
    assert result["max_abs_m"] == pytest.approx(1.0)
    assert result["within_tolerance_fraction"] == pytest.approx(5 / 8)  # |e| <= 0.25, the boundary included
    assert result["mean_signed_m"] == pytest.approx(0.75 / 8)
    assert result["source"] == "true_terrain"


def test_final_error_counts_a_missing_target_apart():
    target, surface, mask = _surface_with_errors()
    target[0, 0] = np.nan  # the zero-error cell now has no target
    result = final_error(surface, target, mask, tolerance=0.25, source="map")
    assert result["no_target_cells"] == 1 and result["unknown_cells"] == 1
    assert result["mean_abs_m"] == pytest.approx(3.0 / 7)
    assert result["within_tolerance_fraction"] == pytest.approx(4 / 7)


@pytest.mark.parametrize("case", ["empty mask", "all unknown"])
def test_final_error_without_cells_gives_nulls(case):
    target, surface, mask = _surface_with_errors()
    if case == "empty mask":
        mask = np.zeros_like(mask)
    else:
        surface = np.full_like(surface, np.nan)
    result = final_error(surface, target, mask, tolerance=0.1, source="map")
    stats = ("mean_abs_m", "median_abs_m", "p95_abs_m", "max_abs_m", "within_tolerance_fraction", "mean_signed_m")
    assert all(result[k] is None for k in stats)
    assert result["cells"] == (0 if case == "empty mask" else 9)
    assert result["unknown_cells"] == (0 if case == "empty mask" else 9)


def test_final_error_rejects_bad_input():
    target, surface, mask = _surface_with_errors()
    with pytest.raises(ValueError):
        final_error(surface, target, mask, 0.1, source="guess")
    with pytest.raises(ValueError):
        final_error(surface[:3], target, mask, 0.1, source="map")


# ----------------------------------------------------------------------------- limits


def test_limits_summary_by_hand():
    times = [0.0, 1.0, 3.0, 4.0]
    saturated = [True, False, True, False]
    # each sample holds until the next, the last one for the interval before it: weights 1, 2, 1, 1
    result = limits_summary(times, flow_ratio=[0.5, 1.2, np.nan, 0.9], power_ratio=[0.3, 0.8, 1.5, 0.2],
                            saturated=saturated)
    assert result == {"max_power_ratio": pytest.approx(1.5), "max_flow_ratio": pytest.approx(1.2),
                      "saturated_fraction": pytest.approx(2.0 / 5.0), "samples": 4}


def test_limits_summary_edges():
    empty = limits_summary([], [], [], [])
    assert empty == {"max_power_ratio": None, "max_flow_ratio": None, "saturated_fraction": None, "samples": 0}
    one = limits_summary([2.0], [0.4], [1.1], [True])
    assert one["saturated_fraction"] == 1.0 and one["max_power_ratio"] == pytest.approx(1.1)
    with pytest.raises(ValueError):
        limits_summary([0.0, 2.0, 1.0], [0, 0, 0], [0, 0, 0], [False] * 3)
    with pytest.raises(ValueError):
        limits_summary([0.0, 1.0], [0.0], [0.0, 0.0], [False, False])


def test_demand_ratios_by_hand(machine):
    spec = machine.spec
    cyl = spec.cylinders

    def areas(c):  # head and rod side areas [m^2] of a cylinder (or a pair) from the machine file
        bore, rod = c.bore_mm / 1000, c.rod_mm / 1000
        return c.count * np.pi * bore**2 / 4, c.count * np.pi * (bore**2 - rod**2) / 4

    boom_head, _ = areas(cyl.boom)
    _, stick_rod = areas(cyl.stick)
    bucket_head, bucket_rod = areas(cyl.bucket)
    flow_max = spec.hydraulics.pumps * spec.hydraulics.pump_flow_lpm / 60000.0  # m^3/s
    power_max = spec.hydraulics.efficiency * spec.hydraulics.engine_power_kw * 1000.0  # W
    bar = 1e5
    # tick 0: swing +0.2 rad/s, boom extends 0.1 m/s, stick retracts 0.2 m/s, bucket still
    # tick 1: everything still; tick 2: bucket retracts 0.3 m/s (rod side fed)
    velocities = np.array([[0.2, 0.1, -0.2, 0.0], [0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, -0.3]])
    pressures = np.zeros((3, 4, 2))
    pressures[0] = [[60 * bar, 10 * bar], [200 * bar, 30 * bar], [40 * bar, 150 * bar], [300 * bar, 300 * bar]]
    pressures[2, 3] = [90 * bar, 250 * bar]
    flows = [spec.swing.displacement * 0.2 + boom_head * 0.1 + stick_rod * 0.2, 0.0, bucket_rod * 0.3]
    powers = [spec.swing.displacement * 0.2 * 60 * bar + boom_head * 0.1 * 200 * bar + stick_rod * 0.2 * 150 * bar,
              0.0, bucket_rod * 0.3 * 250 * bar]
    speeds = [max(0.2 / np.radians(spec.swing.max_rate), 0.1 / cyl.boom.max_speed, 0.2 / cyl.stick.max_speed),
              0.0, 0.3 / cyl.bucket.max_speed]
    flow_ratio, power_ratio, velocity_ratio = demand_ratios(machine.hydraulics, velocities, pressures)
    assert flow_ratio == pytest.approx(np.array(flows) / flow_max)
    assert power_ratio == pytest.approx(np.array(powers) / power_max)
    assert velocity_ratio == pytest.approx(speeds)
    assert bucket_head > bucket_rod  # the head side would have drawn more: the side matters
    with pytest.raises(ValueError):
        demand_ratios(machine.hydraulics, velocities, pressures[:2])


# ----------------------------------------------------------------------------- grids.npz


def test_grids_round_trip_recomputes_the_same_final_error(tmp_path):
    target, surface, mask = _surface_with_errors()
    grid = GridSpec((-3.5, 12.25), 1.0, (4, 4))
    initial = target + 2.0
    path = write_grids(tmp_path, grid, mask, target, initial, surface, true_terrain=surface - 0.5)
    assert path == tmp_path / "grids.npz" and not list(tmp_path.glob(".*tmp"))
    data = read_grids(path)
    assert data["grid"] == grid
    assert "reconstruction" not in data and data["roi_mask"].dtype == bool
    assert np.array_equal(data["initial"], initial)
    assert np.array_equal(data["true_terrain"], surface - 0.5, equal_nan=True)
    before = final_error(surface, target, mask, 0.25, "map")
    after = final_error(data["map"], data["target"], data["roi_mask"], 0.25, "map")
    assert after == before


def test_write_grids_checks_shapes_and_names_the_file(tmp_path):
    target, surface, mask = _surface_with_errors()
    path = write_grids(tmp_path / "sub" / "run_grids.npz", GRID, mask, target, target, surface,
                       reconstruction=surface)
    assert path.name == "run_grids.npz" and "reconstruction" in read_grids(path)
    with pytest.raises(ValueError, match="initial"):
        write_grids(tmp_path, GRID, mask, target, target[:2], surface)
