"""The two baselines of the paper's Table II on rendered sweeps: single-view stereo and LiDAR only.

Both work from the kinematic priors (the sweep's perturbed poses), so both stay at
centimetre level, while the dense surface of a few pairs with the TRUE poses is at
about a millimetre — the gap bundle adjustment is there to close. The LiDAR scans
are cast by the simulator's boom LiDAR along the same sweep (true poses for the
casting, perturbed configurations for the scans' poses, as the sim backend does).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import pytest

from earthcut.backends.sim.inspection_scene import InspectionScene, render_sweep, sweep_scans
from earthcut.model.frames import Transform
from earthcut.model.messages import LidarScan
from earthcut.plugins.inspection.base import InspectionCapture, PoseSigma, roi_grid
from earthcut.plugins.inspection.dense import dense_points
from earthcut.plugins.inspection.evaluation import InspectionStats, truth_stats
from earthcut.plugins.inspection.gridding import grid_points
from earthcut.plugins.inspection.lidar_only import (LidarOnlyConfig, LidarOnlyInspection, ScanAligner,
                                                    constrained_basis)
from earthcut.plugins.inspection.single_view import SingleViewStereo, choose_pair

SWING_RANGE = math.radians(60.0)
BOOM_ANGLE = math.radians(20.0)


@lru_cache(maxsize=2)
def scene(scenario: str) -> InspectionScene:
    return render_sweep(scenario, pairs=12, swing_range=SWING_RANGE, boom_angle=BOOM_ANGLE)


@lru_cache(maxsize=2)
def lidar_sweep(scenario: str, scans: int = 30, seed: int = 0) -> tuple[LidarScan, ...]:
    """The boom LiDAR's scans over the scene's sweep: cast from the true poses, stamped with perturbed ones."""
    return sweep_scans(scene(scenario), scans, seed)


@lru_cache(maxsize=2)
def dense_with_true_poses(scenario: str) -> InspectionStats:
    s = scene(scenario)
    chosen = (0, 4, 7, 11)
    points = np.concatenate([dense_points(s.pairs[i], s.true_poses[i]).points for i in chosen])
    return truth_stats(grid_points(points, roi_grid(s.roi, 0.03, 0.2)), s.true_heights, s.roi)


def report(name: str, scenario: str, stats: InspectionStats) -> None:
    print(f"{name} {scenario}: median {100 * stats.median_abs:.2f} cm, mean {100 * stats.mean_abs:.2f} cm, "
          f"std {100 * stats.std_abs:.2f} cm, coverage {stats.coverage:.3f}")


@pytest.mark.parametrize("scenario", ["smooth_slope", "crater"])
def test_single_view_from_the_prior_pose_is_centimetre_level(machine, scenario):
    s = scene(scenario)
    result = SingleViewStereo(machine).reconstruct(InspectionCapture(s.pairs, s.roi))
    stats = truth_stats(result, s.true_heights, s.roi)
    reference = dense_with_true_poses(scenario)
    report("single view", scenario, stats)
    report("dense, true poses", scenario, reference)
    assert 0.003 < stats.median_abs < 0.03
    assert stats.coverage > 0.85  # one pair: the ROI's far corners are out of view
    assert stats.median_abs > 3 * reference.median_abs
    assert result.orthophoto is not None and (result.orthophoto > 0).mean() > 0.8
    assert result.info["pair"] in (5.0, 6.0)  # the middle of the sweep sees most of the ROI
    assert result.timings["total_s"] > 0 and len(result.poses) == len(s.pairs)


@pytest.mark.parametrize("scenario", ["smooth_slope", "crater"])
def test_lidar_only_is_centimetre_level_and_worse_than_dense_stereo(machine, scenario):
    s = scene(scenario)
    capture = InspectionCapture(s.pairs, s.roi, scans=lidar_sweep(scenario))
    result = LidarOnlyInspection(machine).reconstruct(capture)
    stats = truth_stats(result, s.true_heights, s.roi)
    report("LiDAR only", scenario, stats)
    print(f"  {result.info}")
    assert 0.003 < stats.median_abs < 0.03
    assert stats.coverage > 0.9
    assert stats.median_abs > 3 * dense_with_true_poses(scenario).median_abs
    assert result.grid.cell == LidarOnlyConfig().cell
    assert result.info["scans"] == 30


def test_choose_pair_prefers_the_view_of_most_of_the_roi():
    s = scene("crater")
    assert choose_pair(s.pairs, s.roi) in (5, 6)
    beyond = np.array([[4.5, 3.5], [6.4, 3.5], [6.4, 4.5], [4.5, 4.5]])  # off the ROI's +y end
    assert choose_pair(s.pairs, beyond) == 9  # the first pair swung far enough towards +y to see it all


# ----------------------------------------------------------------------------- the aligner


def planes(*normals_offsets: tuple[tuple[float, float, float], float], n: int = 4000,
           seed: int = 0) -> np.ndarray:
    """Points on planes n . p = offset within 6 m of the origin."""
    rng = np.random.default_rng(seed)
    out = []
    for normal, offset in normals_offsets:
        normal = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
        a = np.cross(normal, [0.3, 0.5, 0.8])
        a /= np.linalg.norm(a)
        b = np.cross(normal, a)
        st = rng.uniform(-6, 6, (n, 2))
        out.append(normal * offset + st[:, :1] * a + st[:, 1:] * b)
    return np.concatenate(out)


def test_constrained_directions_of_planar_scenes():
    ground = ((0, 0, 1), -3.0)
    face = ((1, 0, 1), 4.0)
    wall = ((0, 1, 0), 5.0)
    assert constrained_basis(planes(ground), 0.5, 5.0, 0.02).shape[1] == 3  # z, roll, pitch
    assert constrained_basis(planes(ground, face), 0.5, 5.0, 0.02).shape[1] == 5  # free to slide along y
    assert constrained_basis(planes(ground, face, wall), 0.5, 5.0, 0.02).shape[1] == 6


def corner_scans(errors: list[Transform]) -> tuple[list[np.ndarray], list[Transform], list[Transform]]:
    """Scans of a three-plane corner with bumps from sensors along a line; poses perturbed by ``errors``."""
    rng = np.random.default_rng(5)
    world = planes(((0, 0, 1), 0.0), ((1, 0, 0), 6.0), ((0, 1, 0), 5.0), n=30000)
    bumps = rng.uniform([-4, -4, 0], [5, 4, 0.5], (4000, 3))
    world = np.concatenate([world, bumps])
    truths, priors, clouds = [], [], []
    for index, error in enumerate(errors):
        truth = Transform.from_xyz_rpy([0.2 * index, 0.1 * index, 3.0], [0.0, 0.0, 0.05 * index])
        local = truth.inverse().apply(world)
        near = np.linalg.norm(local, axis=1) < 9.0
        clouds.append(local[near] + 0.005 * rng.standard_normal((int(near.sum()), 3)))
        truths.append(truth)
        priors.append(truth @ error)
    return clouds, truths, priors


def test_aligner_corrects_a_bad_prior_where_the_scene_constrains_it():
    errors = [Transform(np.eye(3), np.zeros(3))] + [Transform.from_xyz_rpy(
        [0.04 * (-1) ** i, 0.03, -0.02], np.radians([0.3, -0.4, 0.5 * (-1) ** i])) for i in range(1, 6)]
    clouds, truths, priors = corner_scans(errors)
    aligner = ScanAligner(LidarOnlyConfig(), PoseSigma())
    found = [aligner.register(c, p) for c, p in zip(clouds, priors)]
    assert aligner.degenerate == 0 and aligner.fallbacks == 0
    for truth, prior, pose, cloud in zip(truths[1:], priors[1:], found[1:], clouds[1:]):
        before = np.abs(prior.apply(cloud) - truth.apply(cloud)).max()
        after = np.abs(pose.apply(cloud) - truth.apply(cloud)).max()
        assert before > 0.05 and after < 0.015, (before, after)


def test_aligner_keeps_the_kinematic_pose_where_the_scene_is_degenerate():
    rng = np.random.default_rng(6)
    ground = planes(((0, 0, 1), 0.0), n=20000)
    priors = [Transform.from_xyz_rpy([0.3 * i, 0.0, 3.0]) for i in range(4)]
    clouds = [p.inverse().apply(ground) + 0.005 * rng.standard_normal(ground.shape) for p in priors]
    aligner = ScanAligner(LidarOnlyConfig(), PoseSigma())
    found = [aligner.register(c, p) for c, p in zip(clouds, priors)]
    assert aligner.degenerate == 3
    for prior, pose in zip(priors, found):
        np.testing.assert_allclose(pose.matrix(), prior.matrix(), atol=1e-9)


def test_lidar_only_needs_scans(machine):
    s = scene("crater")
    with pytest.raises(ValueError, match="LiDAR"):
        LidarOnlyInspection(machine).reconstruct(InspectionCapture(s.pairs, s.roi))


def test_plugins_identify_themselves():
    assert (SingleViewStereo.name, SingleViewStereo.family) == ("single_view", "inspection")
    assert (LidarOnlyInspection.name, LidarOnlyInspection.family) == ("lidar_only", "inspection")
    assert SingleViewStereo.Config().dense.refine and LidarOnlyConfig().cell == 0.05
