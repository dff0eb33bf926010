"""The simulated camera sees a checkerboard: detected, its corners where the lens projects them (sub-pixel),
occluding the ground and hidden by the machine; without a board the images are as before."""

from __future__ import annotations

import math

import numpy as np
import pytest

from earthcut.backends.sim.board import PlacedBoard, pixel_box
from earthcut.backends.sim.camera import MACHINE_GREY, StereoRenderer
from earthcut.backends.sim.config import CameraSettings
from earthcut.backends.sim.raw_camera import true_rig
from earthcut.backends.sim.terrain import Terrain
from earthcut.model.bodies import BoxSet
from earthcut.model.calibration.board import BoardSpec
from earthcut.model.calibration.detect import find_corners
from earthcut.model.calibration.lens import nominal_rig
from earthcut.model.frames import Transform, rot_x, rot_y
from earthcut.model.grid import GridSpec
from earthcut.model.inspection_pose import camera_pose, inspection_configuration

BOARD = BoardSpec()


@pytest.fixture(scope="module")
def scene(machine):
    """The boom camera at the inspection pose (boom 30 deg) over a gentle slope."""
    q = inspection_configuration(machine, 0.0, math.radians(30.0))
    grid = GridSpec.covering((-2.0, 14.0), (-7.0, 7.0), 0.1)
    x, _ = grid.centres()
    terrain = Terrain(grid, np.clip((x - 5.0) * 0.18, 0.0, 1.0))
    return machine, camera_pose(machine, q), terrain


def board_at(camera: Transform, offset, tilt_x: float, tilt_y: float) -> PlacedBoard:
    """The board's centre at ``offset`` in the camera's optical frame, tilted from facing the camera [deg]."""
    rotation = np.asarray(camera.rotation) @ rot_x(math.radians(tilt_x)) @ rot_y(math.radians(tilt_y))
    centre = camera.apply(offset)
    return PlacedBoard(BOARD, Transform(rotation, centre - rotation @ BOARD.centre()))


def corner_errors(found: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Distances [px] from each found corner to the true one, in the better of the grid's two readings."""
    same, turned = (np.linalg.norm(c - truth, axis=1) for c in (found, found[::-1]))
    return same if same.mean() <= turned.mean() else turned


@pytest.mark.parametrize("raw", [False, True], ids=["rectified", "raw"])
def test_the_rendered_board_is_found_where_the_lens_projects_its_corners(machine, scene, raw):
    _, camera, terrain = scene
    spec = machine.spec.sensors.stereo_camera
    rig = true_rig(spec) if raw else None
    renderer = StereoRenderer(spec, None, rig)
    board = board_at(camera, [0.4, -0.2, 3.6], 25.0, -20.0)
    left, right = renderer.render(terrain, camera, np.random.default_rng(0), board=board)
    for side, image, pose in (("left", left, camera), ("right", right, renderer.right_pose(camera))):
        corners = find_corners(image, BOARD)
        assert corners is not None, side
        truth = renderer.lens(side).project(pose.inverse().apply(board.corners()))
        error = corner_errors(corners, truth)
        assert error.mean() < 0.1 and error.max() < 0.3, (side, error.mean(), error.max())


def test_the_board_hides_the_ground_and_the_machine_hides_the_board(machine, scene):
    _, camera, terrain = scene
    spec = machine.spec.sensors.stereo_camera
    renderer = StereoRenderer(spec, CameraSettings(pixel_noise=0.0))
    board = board_at(camera, [0.0, 0.0, 3.5], 0.0, 0.0)
    rng = np.random.default_rng(0)
    plain = renderer.render_one(terrain, camera, rng).astype(int)
    with_board = renderer.render_one(terrain, camera, rng, board=board).astype(int)
    u0, u1, v0, v1 = pixel_box(board, renderer.lens(), camera)
    outside = np.ones(plain.shape, bool)
    outside[v0:v1, u0:u1] = False
    assert np.array_equal(plain[outside], with_board[outside])  # only the board's pixels change
    # in the middle of a square: the board's flat grey, not the ground
    s = BOARD.square
    inside = renderer.lens().project(camera.inverse().apply(board.pose.apply([3.5 * s, 2.5 * s, 0.0])))
    u, v = np.round(inside).astype(int)
    patch = with_board[v - 2:v + 3, u - 2:u + 3]
    assert np.all(np.isin(patch, [int(g * light(board) + 0.5) for g in (28.0, 205.0)]))
    # a box 1 m in front of the camera, in the middle of the view, hides the board
    centre = camera.apply([0.0, 0.0, 1.0])
    boxes = BoxSet(("pole",), centre[None], np.eye(3)[None], np.array([[0.1, 0.1, 0.1]]))
    hidden = renderer.render_one(terrain, camera, rng, boxes, board=board)
    cy, cx = int(renderer.lens().cy), int(renderer.lens().cx)
    assert np.all(hidden[cy - 3:cy + 3, cx - 3:cx + 3] == int(MACHINE_GREY + 0.5))


def light(board: PlacedBoard) -> float:
    from earthcut.backends.sim.board import AMBIENT, SUN

    return AMBIENT + (1.0 - AMBIENT) * abs(float(np.asarray(board.pose.rotation)[:, 2] @ SUN))


def test_a_board_out_of_view_leaves_the_images_unchanged_and_is_not_found(machine, scene):
    _, camera, terrain = scene
    spec = machine.spec.sensors.stereo_camera
    renderer = StereoRenderer(spec)
    behind = board_at(camera, [0.0, 0.0, -3.0], 0.0, 0.0)
    plain = renderer.render(terrain, camera, np.random.default_rng(3))
    again = renderer.render(terrain, camera, np.random.default_rng(3), board=behind)
    assert all(np.array_equal(a, b) for a, b in zip(plain, again))
    half_out = board_at(camera, [2.4, 0.0, 3.5], 0.0, 0.0)  # its right half beyond the image's edge
    left, _ = renderer.render(terrain, camera, np.random.default_rng(3), board=half_out)
    assert find_corners(left, BOARD) is None


def test_an_ideal_rig_renders_what_the_rectified_camera_does(machine, scene):
    _, camera, terrain = scene
    spec = machine.spec.sensors.stereo_camera
    settings = CameraSettings(width=640, height=360)
    plain = StereoRenderer(spec, settings)
    ideal = StereoRenderer(spec, settings, nominal_rig(640, 360, plain.focal, spec.baseline))
    boxes = machine.body_boxes(inspection_configuration(machine, 0.0, math.radians(30.0)))
    board = board_at(camera, [0.2, 0.1, 3.5], 20.0, 10.0)
    a = plain.render(terrain, camera, np.random.default_rng(4), boxes, board=board)
    b = ideal.render(terrain, camera, np.random.default_rng(4), boxes, board=board)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
