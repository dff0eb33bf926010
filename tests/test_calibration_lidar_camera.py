"""LiDAR-to-camera calibration, issue 15: the board in the LiDAR scans, known answers recovered, degenerate
captures refused clearly, and the whole simulated calibration meeting the goals.

Synthetic epochs: board poses in the camera frame and LiDAR points on those boards (ranges along
exact ray directions with Gaussian range noise, as a LiDAR measures), through a known
camera-from-LiDAR transform; the solver must give that transform back from a nominal one a few
centimetres and half a degree off.
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
import pytest
import yaml

from earthcut.backends.sim.board import PlacedBoard, ray_ranges
from earthcut.backends.sim.lidar import LidarSensor, TerrainBlocks
from earthcut.backends.sim.terrain import Terrain
from earthcut.executive.calibrate import run_calibrate
from earthcut.executive.calibrate_cli import add_calibrate_parser
from earthcut.model.calibration.board import BoardSpec
from earthcut.model.calibration.board_plane import camera_board_pose, segment_board
from earthcut.model.calibration.compare import transform_errors
from earthcut.model.calibration.errors import CalibrationError
from earthcut.model.calibration.lens import Lens
from earthcut.model.calibration.lidar_camera import LidarCameraView, calibrate_lidar_camera
from earthcut.model.frames import Transform, rot_x, rot_y, rot_z, rpy_matrix
from earthcut.model.grid import GridSpec

BOARD = BoardSpec()
NOISE = 0.03
#: the LiDAR 1.5 m to the side and 0.6 m behind the camera, turned so its spin axis is the camera's -y
TRUTH = Transform(rpy_matrix(math.radians(-90.3), math.radians(0.4), math.radians(0.25)),
                  np.array([1.52, -0.31, -0.58]))
NOMINAL = Transform(rpy_matrix(math.radians(-90.0), 0.0, 0.0), np.array([1.50, -0.30, -0.60]))
TILTS = ((0, 0), (30, 0), (-30, 0), (0, 30), (0, -30), (25, 25), (-25, 25), (25, -25), (-25, -25))


def board_pose(tilt_x: float, tilt_y: float, centre=(0.0, 0.0, 4.0)) -> Transform:
    """A board (board -> camera) facing the camera from ``centre``, tilted about its x and y [deg]."""
    rotation = rot_x(math.radians(tilt_x)) @ rot_y(math.radians(tilt_y)) @ rot_z(math.radians(5.0))
    return Transform(rotation, np.asarray(centre, dtype=float) - rotation @ BOARD.centre())


def lidar_points(pose_in_camera: Transform, truth: Transform, rng: np.random.Generator,
                 noise: float = NOISE, beams: int = 64, columns: int = 2048) -> np.ndarray:
    """Points (LiDAR frame) a spinning LiDAR at ``truth`` (LiDAR -> camera) gets off the board, with range noise."""
    elev = np.radians(np.linspace(-22.5, 22.5, beams))[:, None]
    azim = np.linspace(-math.pi, math.pi, columns, endpoint=False)[None, :]
    dirs = np.stack(np.broadcast_arrays(np.cos(elev) * np.cos(azim), np.cos(elev) * np.sin(azim), np.sin(elev)),
                    axis=-1).reshape(-1, 3)
    ranges = ray_ranges(PlacedBoard(BOARD, pose_in_camera), truth, dirs)
    hit = np.isfinite(ranges)
    return dirs[hit] * (ranges[hit] + noise * rng.standard_normal(int(hit.sum())))[:, None]


def views_for(tilts, truth: Transform = TRUTH, seed: int = 0, **kwargs) -> list[LidarCameraView]:
    rng = np.random.default_rng(seed)
    out = []
    for i, (tx, ty) in enumerate(tilts):
        pose = board_pose(tx, ty, centre=(0.4 * math.cos(i), 0.3 * math.sin(i), 4.0 + 0.2 * (i % 3)))
        out.append(LidarCameraView(pose, lidar_points(pose, truth, rng, **kwargs)))
    return out


def test_a_known_transform_is_recovered_from_exact_planes():
    noise = 0.01  # 3 cm over ~8000 points leaves ~5 mm and 0.09 deg (1 sigma) in this geometry: the sim stacks scans
    result = calibrate_lidar_camera(views_for(TILTS, noise=noise), BOARD, NOMINAL, noise, "lidar")
    errors = transform_errors(result.camera_from_lidar, TRUTH)
    assert errors["translation_error_m"] < 0.004 and errors["rotation_error_deg"] < 0.06, errors
    assert transform_errors(NOMINAL, TRUTH)["rotation_error_deg"] > 0.4  # it did move
    assert 5.0 < result.rms_mm < 10.0 and min(result.view_points) > 300
    # the predicted 1-sigma uncertainty is what the error is
    assert errors["translation_error_m"] < 3 * 1e-3 * result.sigma_translation_mm * math.sqrt(3)
    assert errors["rotation_error_deg"] < 3 * result.sigma_rotation_deg * math.sqrt(3)
    exact = calibrate_lidar_camera(views_for(TILTS, noise=0.0), BOARD, NOMINAL, 0.003, "lidar")
    errors = transform_errors(exact.camera_from_lidar, TRUTH)
    assert errors["translation_error_m"] < 1e-6 and errors["rotation_error_deg"] < 1e-5


def test_the_board_is_segmented_from_ground_points_and_its_plane_fitted():
    rng = np.random.default_rng(1)
    pose = board_pose(20, -10)
    points = lidar_points(pose, TRUTH, rng)
    ground = rng.uniform([-3, -3, -3], [3, 3, 3], (4000, 3))  # clutter all round
    found = segment_board(np.concatenate([points, ground]), NOMINAL.inverse() @ pose, BOARD, NOISE)
    normal_true = TRUTH.inverse().rotation @ np.asarray(pose.rotation)[:, 2]
    assert abs(abs(float(found.plane.normal @ normal_true)) - 1.0) < 1e-3
    assert len(points) - 5 <= len(found.points) <= len(points) + 40
    assert found.rms < NOISE


def test_camera_board_pose_from_corners():
    lens = Lens(1280, 720, 900.0, 901.0, 640.0, 360.0, (-0.1, 0.03, 0.0, 0.0, 0.0))
    pose = board_pose(20, -15)
    corners = lens.project(pose.apply(BOARD.object_points()))
    found = camera_board_pose(corners, BOARD, lens)
    assert transform_errors(found, pose)["translation_error_m"] < 1e-6


def test_too_few_views_are_refused():
    with pytest.raises(CalibrationError, match="at least 3 are needed") as err:
        calibrate_lidar_camera(views_for(TILTS[:2]), BOARD, NOMINAL, NOISE)
    assert err.value.problem == "too_few_views"


def test_boards_facing_one_way_are_refused():
    with pytest.raises(CalibrationError, match="faced nearly the same way") as err:
        calibrate_lidar_camera(views_for([(0, 0)] * 5), BOARD, NOMINAL, NOISE)
    assert err.value.problem == "poor_conditioning"
    with pytest.raises(CalibrationError, match="faced nearly the same way"):  # tilted about one axis only
        calibrate_lidar_camera(views_for([(0, 0), (30, 0), (-30, 0), (15, 0)]), BOARD, NOMINAL, NOISE)


def test_a_board_out_of_the_lidars_view_is_named():
    views = views_for(TILTS[:4])
    views = [LidarCameraView(v.board_in_camera, v.points[:10]) for v in views[:2]] + views[2:]
    with pytest.raises(CalibrationError, match="board was not found in the lidar's scan of view 1") as err:
        calibrate_lidar_camera(views, BOARD, NOMINAL, NOISE, "lidar")
    assert err.value.problem == "board_not_found"


def test_a_board_not_planar_in_the_scan_is_named():
    views = views_for(TILTS[:4])
    bent = []
    for v in views:
        local = v.points @ TRUTH.rotation.T + TRUTH.translation  # camera frame
        board_xy = v.board_in_camera.inverse().apply(local)
        sag = 0.15 * np.sin(board_xy[:, 0] * 4.0)  # a board warped by 15 cm
        moved = v.board_in_camera.apply(board_xy + np.c_[0 * sag, 0 * sag, sag])
        bent.append(LidarCameraView(v.board_in_camera, TRUTH.inverse().apply(moved)))
    with pytest.raises(CalibrationError, match="not planar") as err:
        calibrate_lidar_camera(bent, BOARD, NOMINAL, NOISE, "lidar")
    assert err.value.problem == "board_not_planar"


def test_the_lidar_sees_the_board_as_a_thin_plane_and_nothing_changes_without_it(machine):
    grid = GridSpec.covering((-5.0, 15.0), (-8.0, 8.0), 0.1)
    terrain = Terrain(grid, np.zeros(grid.shape))
    blocks = TerrainBlocks(terrain)
    spec = machine.spec.sensors.cabin_lidar
    sensor = LidarSensor("cabin_lidar", spec)
    pose = Transform(rot_y(math.radians(10.0)), np.array([0.0, 0.0, 2.5]))
    plain = sensor.scan(terrain, blocks, pose, None, np.random.default_rng(5))
    again = sensor.scan(terrain, blocks, pose, None, np.random.default_rng(5), board=None)
    assert np.array_equal(plain, again)
    board = PlacedBoard(BOARD, Transform(rot_y(math.radians(-90.0)) @ rot_z(math.radians(90.0)),
                                         np.array([5.0, 0.5, 0.5])))  # upright, facing the sensor
    seen = sensor.scan(terrain, blocks, pose, None, np.random.default_rng(5), noise_scale=0.0, board=board)
    local = board.pose.inverse().apply(pose.apply(seen))
    x0, x1, y0, y1 = BOARD.extent()
    on = (np.abs(local[:, 2]) < 1e-6) & (local[:, 0] >= x0) & (local[:, 0] <= x1) & (local[:, 1] >= y0) \
        & (local[:, 1] <= y1)
    assert on.sum() > 100
    site = pose.apply(seen[~on])
    assert np.abs(site[:, 2]).max() < 1e-3  # the rest is ground; the board hides what is behind it
    behind = (site[:, 0] > 5.0) & (site[:, 0] < 8.0) & (np.abs(site[:, 1] - 0.5 + 0.1) < 0.3)
    assert behind.sum() < 0.5 * on.sum()


@pytest.mark.slow
def test_the_simulated_lidar_camera_calibration_meets_the_goals(tmp_path, capsys, quick_mission_file):
    parser = argparse.ArgumentParser(prog="earthcut")
    add_calibrate_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["calibrate", "sim", str(quick_mission_file), "--out", str(tmp_path), "--json"])
    assert run_calibrate(args) == 0
    figures = json.loads(capsys.readouterr().out)
    for key, goal in {"calibration.lidar_camera_translation_error_m": 0.005,
                      "calibration.lidar_camera_rotation_error_deg": 0.1,
                      "calibration.max_translation_error_m": 0.005, "calibration.max_rotation_error_deg": 0.1,
                      "calibration.stereo_rms_px": 0.3}.items():
        assert figures[key] <= goal, (key, figures[key])
    assert figures["calibration.lidar_board_points_min"] >= 300
    doc = yaml.safe_load((tmp_path / "calibration.yaml").read_text())
    for name in ("cabin_lidar", "boom_lidar"):
        section = doc["lidar_camera"][name]
        assert len(section["residuals"]["views_used"]) >= 12 and len(section["camera_from_lidar"]["t"]) == 3
    assert doc["comparison"]["boom_lidar_camera_translation_error_m"] <= 0.005
