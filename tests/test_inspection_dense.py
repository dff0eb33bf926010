"""Dense stereo of rendered pairs against the simulator's true terrain.

With the TRUE camera poses the dense surface of a few pairs must be within 3 mm
(median over the ROI's cells) of the truth and cover the ROI; SGBM's own sub-pixel
disparity, shown beside it, is locked towards whole pixels and several times worse.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest

from earthcut.backends.sim.inspection_scene import InspectionScene, render_sweep
from earthcut.model.frames import Transform
from earthcut.model.grid import GridSpec, HeightMap
from earthcut.plugins.inspection.base import roi_grid
from earthcut.plugins.inspection.dense import (DenseSettings, cast_depths, dense_points, disparity_range,
                                               pixel_rays, triangulate)
from earthcut.plugins.inspection.evaluation import truth_stats
from earthcut.plugins.inspection.gridding import grid_points

PAIRS = (0, 4, 7, 11)  # four of the twelve pairs of the sweep: together they see the whole ROI


@lru_cache(maxsize=2)
def scene(scenario: str) -> InspectionScene:
    return render_sweep(scenario, pairs=12)


def lidar_like_prior(s: InspectionScene, offset: float = 0.05) -> HeightMap:
    """What the real-time map would offer: the ground on a 20 cm grid, 5 cm off."""
    grid = GridSpec.covering((1.0, 11.0), (-6.0, 6.0), 0.2)
    return HeightMap(grid, s.true_grid(grid) + offset)


def true_surface(s: InspectionScene) -> HeightMap:
    """The simulator's ground exactly: its own grid, bilinear between centres."""
    return HeightMap(s.terrain.grid, s.terrain.heights)


def surface(s: InspectionScene, refine: bool):
    prior = lidar_like_prior(s)
    clouds = [dense_points(s.pairs[i], s.true_poses[i], prior, DenseSettings(refine=refine)) for i in PAIRS]
    grid = roi_grid(s.roi, 0.03, 0.2)
    return grid_points(np.concatenate([c.points for c in clouds]), grid, [s.true_poses[i] for i in PAIRS])


@pytest.mark.parametrize("scenario", ["smooth_slope", "crater"])
def test_dense_surface_with_true_poses_is_within_3mm_and_beats_raw_sgbm(scenario):
    s = scene(scenario)
    refined = truth_stats(surface(s, refine=True), s.true_heights, s.roi)
    raw = truth_stats(surface(s, refine=False), s.true_heights, s.roi)
    print(f"{scenario}: refined median {1e3 * refined.median_abs:.2f} mm, mean {1e3 * refined.mean_abs:.2f} mm, "
          f"coverage {refined.coverage:.3f}; raw SGBM median {1e3 * raw.median_abs:.2f} mm")
    assert refined.median_abs <= 0.003
    assert refined.coverage > 0.9
    assert abs(refined.mean) < 0.001  # no bias left
    assert raw.median_abs > 2.5 * refined.median_abs  # pixel locking costs millimetres


def disparity_errors(s: InspectionScene, index: int, refine: bool) -> tuple[np.ndarray, np.ndarray]:
    """Per point of one pair: the true disparity at its pixel and the matched one's error [px]."""
    pair, pose = s.pairs[index], s.true_poses[index]
    cloud = dense_points(pair, pose, lidar_like_prior(s), DenseSettings(refine=refine, stride=3))
    depth = cast_depths(true_surface(s), pose, pixel_rays(pair.intrinsics, cloud.uv[:, 0], cloud.uv[:, 1]))
    truth = pair.intrinsics.fx * pair.baseline / depth
    ok = np.isfinite(truth)
    return truth[ok], cloud.disparity[ok] - truth[ok]


def test_refinement_removes_pixel_locking():
    """SGBM's error depends on the true disparity's fraction (locking); the refined one's does not."""
    s = scene("crater")
    for refine, most in ((False, None), (True, 0.03)):
        truth, error = disparity_errors(s, 4, refine)
        bins = np.minimum((np.mod(truth, 1.0) * 10).astype(int), 9)
        means = np.array([error[bins == b].mean() for b in range(10)])
        swing = means.max() - means.min()
        if most is None:
            assert swing > 0.2  # whole-pixel attraction: +-0.1 px and more
        else:
            assert swing < most
            assert np.median(np.abs(error)) < 0.05


def test_flat_grey_and_black_regions_give_no_points():
    """The machine's flat grey (and the black beyond the terrain) is untextured: masked in both images."""
    s = scene("smooth_slope")
    pair = s.pairs[5]
    left, right = pair.left.copy(), pair.right.copy()
    rng = np.random.default_rng(1)
    for image in (left, right):  # a body panel near the camera (same place in both: any disparity fits)
        image[100:300, 200:500] = np.clip(70 + 1.5 * rng.standard_normal((200, 300)), 0, 255).astype(np.uint8)
        image[500:650, 800:1100] = 0
    masked = type(pair)(pair.time, left, right, pair.intrinsics, pair.baseline, pair.pose_prior, pair.q)
    cloud = dense_points(masked, s.true_poses[5], lidar_like_prior(s))
    u, v = cloud.uv.T
    half = DenseSettings().window // 2
    in_grey = (u >= 200 + half) & (u < 500 - half) & (v >= 100 + half) & (v < 300 - half)
    in_black = (u >= 800 + half) & (u < 1100 - half) & (v >= 500 + half) & (v < 650 - half)
    assert not in_grey.any() and not in_black.any()
    assert cloud.valid_fraction > 0.7  # the rest is still matched


def test_disparity_range_covers_the_truth_with_and_without_prior():
    s = scene("crater")
    index = 6
    truth, _ = disparity_errors(s, index, True)
    lo, hi = np.percentile(truth, [0.5, 99.5])
    for prior in (lidar_like_prior(s), None):
        low, high = disparity_range(s.pairs[index], s.true_poses[index], prior)
        assert low <= lo and hi <= high, (low, high, lo, hi)
        assert (high - low) % 16 == 0 and high - low <= 64  # a narrow search


def test_triangulate_inverts_the_projection():
    pair = scene("smooth_slope").pairs[0]
    k = pair.intrinsics
    points = np.array([[0.3, -0.2, 4.0], [-1.0, 0.5, 5.5]])
    u = k.fx * points[:, 0] / points[:, 2] + k.cx
    v = k.fy * points[:, 1] / points[:, 2] + k.cy
    d = k.fx * pair.baseline / points[:, 2]
    np.testing.assert_allclose(triangulate(k, pair.baseline, u, v, d), points, atol=1e-12)


def test_cast_depths_meets_the_surface():
    s = scene("crater")
    pose: Transform = s.true_poses[3]
    k = s.pairs[3].intrinsics
    rng = np.random.default_rng(0)
    rays = pixel_rays(k, rng.uniform(0, k.width - 1, 2000), rng.uniform(0, k.height - 1, 2000))
    depth = cast_depths(true_surface(s), pose, rays)
    ok = np.isfinite(depth)
    assert ok.mean() > 0.95
    points = pose.apply(rays[ok] * depth[ok, None])
    assert np.max(np.abs(points[:, 2] - s.true_heights(points[:, :2]))) < 1e-6
