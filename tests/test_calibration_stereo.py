"""Stereo (camera-to-camera) calibration, issue 15: known answers recovered, degenerate captures refused clearly.

Synthetic corners (projected analytically through a known lens pair with distortion) test
the solver alone; the full simulated calibration renders 640 x 360 raw pairs (a quarter of
the pixels: ~2 s instead of ~8 s at 1280 x 720; the figures at full size are in
docs/calibration.md) and checks the issue's goals against the simulator's truth.
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
import pytest
import yaml

from earthcut.backends.sim.raw_camera import true_rig
from earthcut.executive.calibrate import run_calibrate
from earthcut.executive.calibrate_cli import add_calibrate_parser
from earthcut.model.calibration.board import BoardSpec
from earthcut.model.calibration.compare import rig_errors
from earthcut.model.calibration.detect import match_order
from earthcut.model.calibration.errors import CalibrationError
from earthcut.model.calibration.lens import Lens, StereoRig, nominal_rig
from earthcut.model.calibration.plan import fits, instructions, plan_captures
from earthcut.model.calibration.stereo import ViewCorners, calibrate_stereo, detect_views
from earthcut.model.frames import Transform, rot_x
from earthcut.model.inspection_pose import camera_pose, inspection_configuration

BOARD = BoardSpec()
GOALS = {"calibration.stereo_rms_px": 0.3, "calibration.stereo_translation_error_m": 0.005,
         "calibration.stereo_rotation_error_deg": 0.1}


@pytest.fixture(scope="module")
def setup(machine):
    """The boom camera at boom 30 deg, the sim's true pair (full size) and the nominal one."""
    spec = machine.spec.sensors.stereo_camera
    camera = camera_pose(machine, inspection_configuration(machine, 0.0, math.radians(30.0)))
    return camera, true_rig(spec), nominal_rig(spec.width, spec.height, spec.focal_px, spec.baseline)


def project_views(poses, camera: Transform, rig: StereoRig, noise: float = 0.05, seed: int = 0):
    """Analytic corners of the board at ``poses`` in both cameras, with Gaussian noise [px]."""
    rng = np.random.default_rng(seed)
    views = []
    for pose in poses:
        points = pose.apply(BOARD.object_points())
        left = rig.left.project(camera.inverse().apply(points))
        right = rig.right.project(rig.right_pose(camera).inverse().apply(points))
        views.append(ViewCorners(left + noise * rng.standard_normal(left.shape),
                                 right + noise * rng.standard_normal(right.shape)))
    return views


def test_the_lens_model_is_opencvs_and_its_inverse_is_exact():
    cv2 = pytest.importorskip("cv2")
    lens = Lens(1280, 720, 905.0, 903.0, 645.0, 355.0, (-0.11, 0.045, 0.0006, -0.0004, -0.008))
    rng = np.random.default_rng(1)
    points = np.column_stack([rng.uniform(-2.5, 2.5, 200), rng.uniform(-1.5, 1.5, 200), rng.uniform(3, 6, 200)])
    ours = lens.project(points)
    theirs = cv2.projectPoints(points, np.zeros(3), np.zeros(3), lens.matrix(), lens.coefficients())[0].reshape(-1, 2)
    assert np.abs(ours - theirs).max() < 1e-6
    rays = lens.rays(ours[:, 0], ours[:, 1])
    assert np.abs(rays[:, :2] - points[:, :2] / points[:, 2:]).max() < 1e-10


def test_the_plan_keeps_every_board_in_view_of_both_cameras_and_says_where_to_hold_it(machine, setup):
    camera, truth, nominal = setup
    plan = plan_captures(camera, nominal, BOARD, count=15)
    assert len(plan) == 15
    assert all(fits(BOARD, view.pose, camera, truth) for view in plan)  # also through the true lenses
    normals = np.array([np.asarray(v.pose.rotation)[:, 2] for v in plan])
    assert math.degrees(math.acos(np.clip(normals @ normals.mean(0) / np.linalg.norm(normals.mean(0)), -1, 1)
                                  .min())) > 20  # tilted well away from the mean
    cabin = machine.link_transforms(inspection_configuration(machine, 0.0, math.radians(30.0)))["cabin"]
    text = instructions(plan, BOARD, cabin)
    assert len(text) == 16 and "7 x 10 inner corners" in text[0]
    assert all("in front of the swing axis" in line and "above the ground" in line for line in text[1:])


def test_corners_projected_through_a_known_pair_give_it_back(setup):
    camera, truth, nominal = setup
    plan = plan_captures(camera, nominal, BOARD, count=15)
    result = calibrate_stereo(project_views([v.pose for v in plan], camera, truth), BOARD,
                              (truth.left.width, truth.left.height), nominal.left)
    errors = rig_errors(result.rig, truth)
    assert result.rms_px < 0.08 and len(result.used_views) == 15 and not result.skipped
    assert errors["translation_error_m"] < 0.001 and errors["rotation_error_deg"] < 0.02
    assert errors["focal_error_px"] < 1.0 and errors["principal_point_error_px"] < 2.5  # its 1-sigma spread: ~0.8 px
    for estimate, true in ((result.rig.left, truth.left), (result.rig.right, truth.right)):
        assert abs(estimate.distortion[0] - true.distortion[0]) < 0.005  # k1


def test_a_falsely_detected_corner_leaves_its_view_out(setup):
    camera, truth, nominal = setup
    plan = plan_captures(camera, nominal, BOARD, count=12)
    views = project_views([v.pose for v in plan], camera, truth)
    wrong = views[3].left.copy()
    wrong[20] += [9.0, -6.0]
    views[3] = ViewCorners(wrong, views[3].right)
    result = calibrate_stereo(views, BOARD, (truth.left.width, truth.left.height), nominal.left)
    assert 3 not in result.used_views and "view 4: a corner in the left image" in result.skipped[0]
    assert rig_errors(result.rig, truth)["translation_error_m"] < 0.001


def test_too_few_views_are_refused(setup):
    camera, truth, nominal = setup
    plan = plan_captures(camera, nominal, BOARD, count=15)
    views = project_views([v.pose for v in plan], camera, truth)
    views = views[:4] + [ViewCorners(None, None)] * 2
    with pytest.raises(CalibrationError, match="only 4 of 6 views") as err:
        calibrate_stereo(views, BOARD, (1280, 720), nominal.left)
    assert err.value.problem == "too_few_views" and "view 5: the board was not found in either image" in str(err.value)


def test_a_board_out_of_one_cameras_view_is_named(setup):
    camera, truth, nominal = setup
    plan = plan_captures(camera, nominal, BOARD, count=12)
    views = [ViewCorners(v.left, None if i >= 3 else v.right)
             for i, v in enumerate(project_views([p.pose for p in plan], camera, truth))]
    with pytest.raises(CalibrationError, match="out of the right camera's view in 9 of 12 views") as err:
        calibrate_stereo(views, BOARD, (1280, 720), nominal.left)
    assert err.value.problem == "board_out_of_view"


def test_boards_all_parallel_or_tilted_about_one_axis_are_refused(setup):
    camera, truth, nominal = setup
    r = np.asarray(camera.rotation)

    def pose(offset, tilt_x: float = 0.0) -> Transform:
        rotation = r @ rot_x(math.radians(tilt_x))
        return Transform(rotation, camera.apply(offset) - rotation @ BOARD.centre())

    spots = [[x, y, z] for x, y, z in [(-1.0, -0.4, 3.5), (1.0, -0.4, 3.5), (0.0, 0.0, 3.0), (-1.0, 0.4, 4.0),
                                       (1.0, 0.4, 4.0), (0.0, -0.4, 4.5), (0.0, 0.4, 3.2), (0.5, 0.0, 3.8)]]
    parallel = project_views([pose(s) for s in spots], camera, truth)
    with pytest.raises(CalibrationError, match="faced the camera the same way in every view") as err:
        calibrate_stereo(parallel, BOARD, (1280, 720), nominal.left)
    assert err.value.problem == "poor_conditioning"
    tilts = [30.0, -30.0, 15.0, -15.0, 25.0, -25.0, 0.0, 10.0]
    one_axis = project_views([pose(s, t) for s, t in zip(spots, tilts)], camera, truth)
    with pytest.raises(CalibrationError, match="tilted about one axis only") as err:
        calibrate_stereo(one_axis, BOARD, (1280, 720), nominal.left)
    assert "horizontal axis" not in str(err.value)  # tilted about x: about y (left/right) is missing


def test_a_capture_with_unequal_image_counts_is_refused():
    blank = np.zeros((40, 60), np.uint8)
    with pytest.raises(CalibrationError, match="2 left images but 1 right") as err:
        detect_views([blank, blank], [blank], BOARD)
    assert err.value.problem == "mismatched_capture"
    assert detect_views([blank], [blank], BOARD)[0] == ViewCorners(None, None)


def test_the_right_images_corners_are_put_in_the_left_ones_order():
    grid = BOARD.object_points()[:, :2] * 200.0 + [300.0, 200.0]
    right = grid - [40.0, 1.0]
    assert np.array_equal(match_order(grid, right[::-1]), right)
    assert np.array_equal(match_order(grid, right), right)


def test_the_simulated_calibration_meets_the_goals_and_writes_its_file(tmp_path, capsys, quick_mission_file):
    parser = argparse.ArgumentParser(prog="earthcut")
    add_calibrate_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["calibrate", "sim", str(quick_mission_file), "--out", str(tmp_path), "--json",
                              "--width", "640", "--height", "360"])
    assert run_calibrate(args) == 0
    figures = json.loads(capsys.readouterr().out)
    for key, goal in GOALS.items():
        assert figures[key] <= goal, (key, figures[key])
    assert figures["calibration.focal_error_px"] < 1.5 and figures["calibration.principal_point_error_px"] < 2.0
    doc = yaml.safe_load((tmp_path / "calibration.yaml").read_text())
    assert doc["kind"] == "earthcut.calibration.stereo" and doc["source"]["kind"] == "sim"
    assert doc["source"]["image_size"] == [640, 360] and len(doc["residuals"]["per_view_rms_px"]) >= 12
    assert abs(doc["residuals"]["stereo_rms_px"] - figures["calibration.stereo_rms_px"]) < 1e-3
    assert abs(doc["stereo_camera"]["right_in_left"]["xyz"][0] - 0.3021) < 0.005
    assert len(doc["stereo_camera"]["left"]["distortion"]) == 5 and "date" in doc
