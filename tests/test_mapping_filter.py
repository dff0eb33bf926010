"""kalman_grid: the filter itself — convergence, eq. (2) fusion, variance dynamics, never-observed cells."""

from __future__ import annotations

import numpy as np
import pytest

import mapping_scenes as ms
from earthcut.model.frames import Transform
from earthcut.model.messages import LidarScan
from earthcut.plugins.mapping import queries
from earthcut.plugins.mapping.kalman_grid import KalmanGridMapper


def _scan_at(points_site: np.ndarray, time: float, sensor: str = "cabin_lidar") -> LidarScan:
    """A scan whose sensor sits 10 m up at (0, 0) looking down (identity rotation), bucket far away."""
    pose = Transform(np.eye(3), np.array([0.0, 0.0, 10.0]))
    q = ms.raised_pose(180.0)  # arm swung behind: no body box near the test points
    return LidarScan(sensor, time, np.asarray(points_site, float) - pose.translation, pose, q)


def _static_errors(updates: int = 8, **config):
    mp = ms.mapper(**config)
    sc = ms.scene("bank")
    ms.run(mp, sc, np.random.default_rng(1), updates=updates)
    est = mp.estimate()
    roi = queries.roi_mask(mp.grid, ms.ROI)
    truth = sc.truth(mp.grid)
    known = est.known() & roi
    xs, _ = mp.grid.centres()
    flat = known & (xs < 6.9)  # level ground
    face = known & (xs > 7.1) & (xs < 9.9)  # the 45 deg face
    return (est, known.sum() / roi.sum(), est.heights[flat] - truth[flat], est.heights[face] - truth[face],
            est.variance[flat])


def test_static_scene_converges_to_truth_within_sensor_noise():
    _, coverage, err_flat, err_face, var_flat = _static_errors()
    assert coverage > 0.99
    # level ground: noise-limited, far below the 3 cm ranging noise; no bias
    assert np.sqrt(np.mean(err_flat**2)) < 0.008
    assert abs(err_flat.mean()) < 0.002
    # 45 deg face: a 10 cm cell spans 10 cm of height; with the slope correction the
    # cell-centre error is a fraction of that, unbiased
    assert np.sqrt(np.mean(err_face**2)) < 0.02
    assert abs(err_face.mean()) < 0.005
    # the estimator's own variance is consistent with the error on level ground
    z = err_flat / np.sqrt(var_flat)
    assert 0.3 < np.std(z) < 3.0


def test_slope_correction_removes_the_bias_of_one_sided_cells():
    _, _, flat_on, face_on, _ = _static_errors()
    _, _, flat_off, face_off, _ = _static_errors(slope_correction=False)
    rms = lambda e: float(np.sqrt(np.mean(e**2)))  # noqa: E731
    assert rms(face_on) < 0.8 * rms(face_off)  # the paper's model alone: about 2 cm here
    assert rms(flat_on) < rms(flat_off) + 0.001  # and no harm on level ground


def test_slope_correction_does_not_feed_itself_on_a_ring_along_a_cell_edge():
    """Level ground seen only by a ring of points along the edge between two rows of cells (beside the crawler).

    A one-sided gradient there uses the cell's own estimate: a difference between the
    rows tilts it, which moves each row's points away from the other, and the noise
    accumulates (measured: pairs at +-5..10 cm on the simulator). Known answer: the
    ground is at 0 and each cell is the average of ~hundreds of 3 cm points.
    """
    mp = ms.mapper()
    cell = mp.grid.cell
    x0, y0 = np.array(mp.grid.origin) + np.array([100, 80]) * cell
    rng = np.random.default_rng(5)
    for k in range(60):
        n = 200
        xy = np.column_stack([x0 + rng.uniform(0.0, 12 * cell, n), y0 + cell + rng.uniform(-0.01, 0.01, n)])
        points = np.column_stack([xy, rng.normal(0.0, 0.03, n)])
        mp.update([_scan_at(points, 0.1 * (k + 1))], time=0.1 * (k + 1))
    est = mp.estimate()
    seen = est.known()
    assert seen.sum() >= 24 and seen[79:83, 99:113].sum() == seen.sum()  # the two rows only
    # ~8 points per cell and update: within a centimetre (seeds 0-5: 0.5-0.6 cm; one-sided gradients: 1.5-2.3 cm)
    assert np.abs(est.heights[seen]).max() < 0.01


def test_map_fusion_matches_equation_2_in_closed_form():
    mp = ms.mapper(q_walk=0.0, air_band=None)
    cell = mp.grid.cell
    v = mp.range_variance("cabin_lidar")
    c = mp.config.slope_c
    centre = np.array(mp.grid.origin) + (np.array([100, 80]) + 0.5) * cell  # cell (iy=80, ix=100)
    offsets = np.array([[0.0, 0.0], [0.03, 0.0], [-0.02, 0.04], [0.045, -0.045]])
    heights = np.array([1.00, 1.02, 0.97, 1.05])
    points = np.column_stack([centre + offsets, heights])
    mp.update([_scan_at(points, 0.1)], time=0.1)
    d2 = np.sum(offsets**2, axis=1)
    w = 1.0 / ((1.0 + c * d2) * v)
    expected_mean = np.sum(w * heights) / np.sum(w)
    expected_var = 1.0 / np.sum(w)
    est = mp.estimate()
    assert est.heights[80, 100] == pytest.approx(expected_mean, abs=1e-12)
    assert est.variance[80, 100] == pytest.approx(expected_var, rel=1e-9)
    # a second batch is fused with the first as the prior (MAP), not averaged with it
    more = np.column_stack([np.repeat(centre[None], 2, 0), [1.01, 1.03]])
    mp.update([_scan_at(more, 0.2)], time=0.2)
    w2 = np.full(2, 1.0 / v)
    info = 1.0 / expected_var + w2.sum()
    mean = (expected_mean / expected_var + np.sum(w2 * more[:, 2])) / info
    est = mp.estimate()
    assert est.heights[80, 100] == pytest.approx(mean, abs=1e-12)
    assert est.variance[80, 100] == pytest.approx(1.0 / info, rel=1e-9)


def test_never_observed_cells_have_infinite_variance_and_no_height():
    mp = ms.mapper()
    est = mp.estimate()
    assert np.all(np.isinf(est.variance)) and np.all(np.isnan(est.heights))
    centre = np.array(mp.grid.origin) + (np.array([30, 40]) + 0.5) * mp.grid.cell
    mp.update([_scan_at(np.array([[*centre, 0.5]]), 0.1)], time=0.1)
    est = mp.estimate()
    assert np.isfinite(est.variance).sum() == 1 and np.isfinite(est.heights).sum() == 1
    assert est.heights[40, 30] == pytest.approx(0.5)
    assert mp.variance_at([[0.0, 9.9], [100.0, 0.0]]).tolist() == [np.inf, np.inf]  # unseen, off the map
    assert np.isnan(mp.elevation_at([0.0, 9.9]))


def test_variance_decreases_with_measurements_and_grows_with_time():
    q_walk = 2e-4
    mp = ms.mapper(q_walk=q_walk)
    sc = ms.scene("bank")
    rng = np.random.default_rng(2)
    roi = queries.roi_mask(mp.grid, ms.ROI)
    medians = []
    for k in range(4):
        ms.run(mp, sc, rng, updates=1, start=0.1 * k)
        var = mp.estimate().variance
        medians.append(np.median(var[roi & np.isfinite(var)]))
    assert all(b < a for a, b in zip(medians, medians[1:]))  # more points, more confidence
    before = mp.estimate().variance.copy()
    seen = np.isfinite(before)
    mp.update([], time=0.4 + 10.0)  # ten seconds without points: a pure random walk
    after = mp.estimate().variance
    np.testing.assert_allclose(after[seen], before[seen] + q_walk * 10.0, rtol=1e-9)
    assert np.all(np.isinf(after[~seen]))


def test_due_follows_the_time_window():
    mp = ms.mapper(time_window=0.2)
    assert mp.due(0.0)
    mp.update([], time=1.0)
    assert not mp.due(1.1) and mp.due(1.2)


def test_reset_forgets_everything():
    mp = ms.mapper()
    ms.run(mp, ms.scene("bank"), np.random.default_rng(3), updates=1)
    assert mp.estimate().known().any()
    mp.reset()
    assert not mp.estimate().known().any()


def test_config_is_validated():
    with pytest.raises(ValueError):
        KalmanGridMapper.Config(x_range=(5.0, -5.0))
    with pytest.raises(ValueError):
        KalmanGridMapper.Config(cel=0.2)  # typo: unknown key
    with pytest.raises(ValueError):
        KalmanGridMapper.Config(cell=0.001)  # 1.6e9 cells


def test_registered_under_the_mapping_entry_point():
    from importlib.metadata import entry_points

    (point,) = [p for p in entry_points(group="earthcut.mapping") if p.name == "kalman_grid"]
    cls = point.load()
    assert cls is KalmanGridMapper and cls.family == "mapping" and cls.name == "kalman_grid"


def test_empty_and_invalid_scans_change_nothing():
    mp = ms.mapper()
    clean = ms.scene("bank").clean[0]
    empty = LidarScan(clean.sensor, 0.1, np.zeros((0, 3)), clean.pose, clean.q, clean.base)
    junk = LidarScan(clean.sensor, 0.2, np.array([[np.nan, 1.0, 1.0], [np.inf, 0.0, 0.0], [0.1, 0.0, 0.0]]),
                     clean.pose, clean.q, clean.base)
    for scan, t in ((empty, 0.1), (junk, 0.2)):
        stats = mp.update([scan], swept_q=np.zeros((0, 4)), time=t)
        assert stats.fused == 0 and stats.rejected_range == stats.points
    assert not mp.estimate().known().any()
