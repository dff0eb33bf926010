"""``SimBackend.place_board``: a checkerboard held in the mission sim's scene, seen by its camera where the true lens
projects its corners and by its LiDARs as a thin plane; the camera with ``mount_errors`` is the true pair (raw), and
the calibration file's rectification of its pairs puts the board's corners on common rows."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from earthcut.backends.sim import scenarios
from earthcut.backends.sim.backend import SimBackend
from earthcut.backends.sim.raw_camera import true_rig
from earthcut.model.calibration.board import BoardSpec
from earthcut.model.calibration.detect import find_corners
from earthcut.model.calibration.extrinsics import load_extrinsics
from earthcut.model.calibration.rectify import Rectification
from earthcut.model.frames import Transform, rot_x, rot_y
from earthcut.model.inspection_pose import inspection_configuration

CALIBRATED = Path(__file__).resolve().parents[1] / "missions" / "calibration" / "calibration_files" / "quick_sim.yaml"
BOARD = BoardSpec()


def backend(machine, mount_errors: bool) -> SimBackend:
    site = scenarios.flat_site(x_range=(-15.0, 25.0), y_range=(-20.0, 20.0))
    config = {"collision_rate": 0.0, "dust_fraction": 0.0, "noise_scale": 0.0, "mount_errors": mount_errors}
    b = SimBackend(machine, site, config, seed=1)
    b.start()
    b.place_arm(inspection_configuration(machine, 0.0, math.radians(30.0)))
    return b


def board_in_front(b: SimBackend, distance: float = 3.8) -> Transform:
    """A pose of the board ``distance`` ahead of the true left camera, tilted 20 and -15 deg from facing it."""
    camera = b._sensor_pose("stereo_camera", "true")
    rotation = np.asarray(camera.rotation) @ rot_x(math.radians(20.0)) @ rot_y(math.radians(-15.0))
    centre = camera.apply([0.2, -0.1, distance])
    return Transform(rotation, centre - rotation @ BOARD.centre())


def pair_now(b: SimBackend):
    b.advance(0.5)  # the camera's rate
    pair = b.capture_stereo()
    assert pair is not None
    return pair


def corner_errors(found: np.ndarray, truth: np.ndarray) -> np.ndarray:
    same, turned = (np.linalg.norm(c - truth, axis=1) for c in (found, found[::-1]))
    return same if same.mean() <= turned.mean() else turned


@pytest.mark.parametrize("mount_errors", [False, True], ids=["nominal", "mount_errors"])
def test_the_camera_sees_the_placed_board_where_its_true_lens_projects_it(machine, mount_errors):
    b = backend(machine, mount_errors)
    assert b.board is None and find_corners(pair_now(b).left, BOARD) is None
    placed = b.place_board(board_in_front(b))
    assert b.board is placed and placed.spec == BOARD
    pair = pair_now(b)
    camera = b.camera
    assert (camera.rig is not None) == mount_errors
    if mount_errors:
        truth = true_rig(machine.spec.sensors.stereo_camera)
        assert camera.rig.left == truth.left and camera.rig.right == truth.right
    left_pose = b._sensor_pose("stereo_camera", "true")
    for image, pose, side in ((pair.left, left_pose, "left"), (pair.right, camera.right_pose(left_pose), "right")):
        found = find_corners(image, BOARD)
        assert found is not None, side
        expected = camera.lens(side).project(pose.inverse().apply(placed.corners()))
        errors = corner_errors(found, expected)
        assert np.mean(errors) < 0.15 and np.max(errors) < 0.5, side
    b.place_board(None)
    assert b.board is None and find_corners(pair_now(b).left, BOARD) is None


def test_the_lidars_see_the_placed_board_as_a_plane(machine):
    b = backend(machine, False)
    b.advance(0.2)
    b.lidar_scans()
    b.place_board(board_in_front(b, 4.2))
    b.advance(0.2)
    scans = b.lidar_scans()
    placed = b.board
    normal, origin = np.asarray(placed.pose.rotation)[:, 2], np.asarray(placed.pose.translation)
    hits = {}
    for scan in scans:
        if scan.sensor in hits:
            continue
        points = scan.points_site()  # nominal mounts = true ones here, exact ranges
        local = placed.pose.inverse().apply(points)
        x0, x1, y0, y1 = BOARD.extent()
        on = (np.abs(local[:, 2]) < 1e-6) & (local[:, 0] >= x0) & (local[:, 0] <= x1) & (local[:, 1] >= y0) & (
            local[:, 1] <= y1)
        hits[scan.sensor] = int(on.sum())
        assert np.allclose((points[on] - origin) @ normal, 0.0, atol=1e-6)
    assert hits["boom_lidar"] > 50 and hits["cabin_lidar"] > 20, hits
    b.place_board(None)
    b.advance(0.2)
    for scan in b.lidar_scans():
        local = placed.pose.inverse().apply(scan.points_site())
        assert not np.any(np.abs(local[:, 2]) < 1e-6)


def test_the_calibration_rectifies_the_mount_errors_cameras_pair_onto_common_rows(machine):
    """The true pair (mount_errors) sees the board's corners 11-13 px apart in rows; rectified by the
    calibration file's lenses and right camera they share a row to a tenth of a pixel."""
    b = backend(machine, True)
    b.place_board(board_in_front(b))
    pair = pair_now(b)
    raw = [find_corners(image, BOARD) for image in (pair.left, pair.right)]
    rig = load_extrinsics(CALIBRATED, machine).stereo
    rectified = Rectification.of(rig, pair.left.shape[1], pair.left.shape[0]).pair(pair)
    rect = [find_corners(image, BOARD) for image in (rectified.left, rectified.right)]
    assert all(c is not None for c in raw + rect)

    def rows_apart(left: np.ndarray, right: np.ndarray) -> np.ndarray:
        right = right if np.linalg.norm(left - right, axis=1).mean() <= np.linalg.norm(left - right[::-1], axis=1
                                                                                         ).mean() else right[::-1]
        return np.abs(left[:, 1] - right[:, 1])

    assert np.min(rows_apart(*raw)) > 8.0
    assert np.median(rows_apart(*rect)) < 0.1 and np.max(rows_apart(*rect)) < 0.3
