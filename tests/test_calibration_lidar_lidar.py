"""LiDAR-to-LiDAR over the boom angle and sensors-to-vehicle, issue 15: known answers recovered from synthetic
epochs, the references that make the offset observable, and degenerate captures refused clearly.

Synthetic data: the machine file's boom geometry and nominal mounts, true mounts a few centimetres and
tenths of a degree off them, a boom-angle offset; each epoch's relative pose of the two LiDARs is composed
through the true kinematics (and perturbed by pose noise of the size the camera chain gives), the swing
and stick axes are the drawing's lines seen from the true boom LiDAR.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from earthcut.model.calibration.boom_frames import BoomFrames
from earthcut.model.calibration.compare import transform_errors
from earthcut.model.calibration.errors import CalibrationError
from earthcut.model.calibration.lidar_lidar import (BoomEpoch, BoomReferences, calibrate_lidar_lidar,
                                                    camera_chain_relatives)
from earthcut.model.calibration.revolute import AxisLine, fit_revolute
from earthcut.model.calibration.vehicle import sensors_to_vehicle
from earthcut.model.frames import Transform, rot_x, rot_y, rpy_matrix

FRAMES = BoomFrames(foot_r=0.5, foot_z=1.85, arm_offset=0.0, boom_length=6.235)
OFFSET = math.radians(0.35)  # measured minus true
NOMINAL_CABIN = FRAMES.b0_in_cabin().inverse() @ Transform.from_xyz_rpy([1.10, -1.45, 2.60], np.radians([0, 15, 0]))
NOMINAL_BOOM = Transform.from_xyz_rpy([4.40, 0.0, 0.55], np.radians([-90, 0, 0]))
CAMERA_FROM_BOOM = Transform(rpy_matrix(*np.radians([-89.6, 0.3, 90.2])), np.array([0.02, 0.28, 0.41]))


def moved(pose: Transform, offset, rpy_deg) -> Transform:
    return pose @ Transform(rpy_matrix(*np.radians(rpy_deg)), np.asarray(offset, dtype=float))


TRUE_CABIN = moved(NOMINAL_CABIN, (0.031, -0.022, 0.018), (0.35, -0.25, 0.40))
TRUE_BOOM = moved(NOMINAL_BOOM, (-0.026, 0.017, 0.034), (-0.30, 0.45, -0.20))
TRUE_ANGLES = np.radians([30.0, 18.0, 22.0, 26.0, 34.0, 38.0, 42.0])
CENTRE = np.array([0.45, 0.3, 0.0])  # the 7 x 10 board's middle, in its frame


def noisy(pose: Transform, rng: np.random.Generator, rot: float, trans: float) -> Transform:
    from scipy.spatial.transform import Rotation

    delta = Rotation.from_rotvec(rot * rng.standard_normal(3)).as_matrix()
    return Transform(delta @ np.asarray(pose.rotation), np.asarray(pose.translation) + trans * rng.standard_normal(3))


def noisy_at_centre(pose: Transform, rng: np.random.Generator, rot: float, trans: float) -> Transform:
    """A board pose turned about the board's centre and its centre moved: the camera's errors."""
    from scipy.spatial.transform import Rotation

    rotation = Rotation.from_rotvec(rot * rng.standard_normal(3)).as_matrix() @ np.asarray(pose.rotation)
    centre = pose.apply(CENTRE) + trans * rng.standard_normal(3)
    return Transform(rotation, centre - rotation @ CENTRE)


def synthetic(angles=TRUE_ANGLES, rng=None, rot=0.0, trans=0.0, line_noise=(0.0, 0.0), swing=True, stick=True):
    """Epochs (measured angles, relative poses) and references from the true mounts and offset."""
    epochs = []
    for theta in angles:
        relative = TRUE_CABIN.inverse() @ BoomFrames.joint(theta) @ TRUE_BOOM
        epochs.append(BoomEpoch(float(theta + OFFSET), relative if rng is None else noisy(relative, rng, rot, trans)))
    boom_at_capture = BoomFrames.joint(angles[0]) @ TRUE_BOOM

    def seen(line: AxisLine, pose: Transform) -> AxisLine:
        local = line.transformed(pose.inverse())
        if rng is None:
            return local
        direction = local.direction + line_noise[0] * rng.standard_normal(3)
        return AxisLine(direction / np.linalg.norm(direction), local.point + line_noise[1] * rng.standard_normal(3))

    sigmas = (max(line_noise[0], 1e-5), max(line_noise[1], 1e-5))
    references = BoomReferences.of_lines(seen(FRAMES.swing_axis_in_b0(), boom_at_capture) if swing else None,
                                         float(angles[0] + OFFSET),
                                         seen(FRAMES.stick_axis_in_boom(), TRUE_BOOM) if stick else None, *sigmas)
    return epochs, references


def exact_errors(estimate: Transform, truth: Transform) -> tuple[float, float]:
    """Translation [m] and rotation [deg] error, the rotation's from its rotation vector (acos loses ~1e-6 deg)."""
    from scipy.spatial.transform import Rotation

    delta = np.asarray(estimate.rotation) @ np.asarray(truth.rotation).T
    return (float(np.linalg.norm(np.asarray(estimate.translation) - np.asarray(truth.translation))),
            math.degrees(float(Rotation.from_matrix(delta).magnitude())))


def solve(epochs, references, **kwargs):
    return calibrate_lidar_lidar(epochs, references, FRAMES, NOMINAL_CABIN, NOMINAL_BOOM, **kwargs)


# ----------------------------------------------------------------------------- the joint axis from motions

def joint_poses(axis: AxisLine, angles, mount: Transform) -> list[Transform]:
    """A frame carried by a revolute joint about ``axis`` (in a fixed frame) at ``angles``: frame -> fixed."""
    from scipy.spatial.transform import Rotation

    out = []
    for a in angles:
        r = Rotation.from_rotvec(a * axis.direction).as_matrix()
        out.append(Transform(r, axis.point - r @ axis.point) @ mount)
    return out


AXIS = AxisLine(np.array([0.05, -0.02, 1.0]) / np.linalg.norm([0.05, -0.02, 1.0]), np.array([-3.1, 0.4, 0.0]))
CAMERA_MOUNT = Transform(rot_x(math.radians(150.0)), np.array([3.5, 0.2, 4.5]))
BOARD = Transform(rot_y(math.radians(20.0)), np.array([6.0, -0.5, 1.0]))  # board -> fixed frame


def test_a_joint_axis_is_found_from_a_cameras_views_of_a_board_standing_still():
    angles = np.radians([0.0, -15.0, -7.5, 7.5, 15.0])
    cameras = joint_poses(AXIS, angles, CAMERA_MOUNT)
    board_poses = [camera.inverse() @ BOARD for camera in cameras]
    fit = fit_revolute(board_poses, "the swing", carried="camera")
    truth = AXIS.transformed(CAMERA_MOUNT.inverse())  # the axis in the first camera's frame
    assert abs(abs(fit.axis.direction @ truth.direction) - 1.0) < 1e-12
    assert truth.distance_to(fit.axis.point) < 1e-9 and fit.rms_mm < 1e-6
    sign = math.copysign(1.0, fit.axis.direction @ truth.direction)
    assert np.allclose(sign * fit.angles, angles[1:], atol=1e-10)
    assert fit.spread_deg == pytest.approx(30.0, abs=1e-6)


def test_a_joint_axis_is_found_from_a_board_carried_by_the_joint_with_noise():
    """Board poses 0.02 deg and (at its centre) 0.3 mm off, 1 sigma, as the camera gives them; the board 3.4 m
    from the axis over 24 deg: the axis within 3.5 of its predicted sigma in each of the four ways across it, and
    within 0.1 deg and 15 mm (its place along the radius to the board is the loose one: radius = arc / angle)."""
    angles = np.radians([0.0, -12.0, -6.0, 6.0, 12.0])
    mount = Transform(rot_x(math.radians(-30.0)), np.array([0.3, 0.1, -2.8]))  # the board on the bucket
    boards = joint_poses(AXIS, angles, mount)  # board -> the camera's frame (the camera still)
    for seed in range(6):
        rng = np.random.default_rng(seed)
        fit = fit_revolute([noisy_at_centre(b, rng, 3.5e-4, 0.3e-3) for b in boards], "the stick", anchor=CENTRE)
        assert np.all(np.abs(fit.estimate.residual(AXIS)) < 3.5), fit.estimate.residual(AXIS)
        tilt = math.degrees(math.acos(min(abs(fit.axis.direction @ AXIS.direction), 1.0)))
        assert tilt < 0.1 and 1000 * AXIS.distance_to(fit.axis.point) < 15.0
        assert 0.1 < fit.rms_mm < 1.0
        assert np.allclose(np.abs(fit.angles), np.abs(angles[1:]), atol=math.radians(0.05))


def test_a_sweep_that_turns_too_little_or_not_about_one_axis_is_refused():
    cameras = joint_poses(AXIS, np.radians([0.0, 2.0, 4.0]), CAMERA_MOUNT)
    with pytest.raises(CalibrationError, match="turned by only 4.0 deg") as err:
        fit_revolute([c.inverse() @ BOARD for c in cameras], "the swing", carried="camera")
    assert err.value.problem == "poor_conditioning"
    with pytest.raises(CalibrationError, match="at least 3 are needed") as err:
        fit_revolute([c.inverse() @ BOARD for c in cameras[:2]], "the swing", carried="camera")
    assert err.value.problem == "too_few_angles"
    cameras = joint_poses(AXIS, np.radians([0.0, -10.0, 10.0, 15.0]), CAMERA_MOUNT)
    boards = [c.inverse() @ BOARD for c in cameras]
    boards[2] = boards[2] @ Transform(np.eye(3), np.array([0.05, 0.0, 0.0]))  # knocked 5 cm on its stand
    with pytest.raises(CalibrationError, match="not one rotation about one axis") as err:
        fit_revolute(boards, "the swing", carried="camera")
    assert err.value.problem == "board_moved"


# ----------------------------------------------------------------------------- LiDAR-to-LiDAR

def test_the_offset_and_the_mounts_are_recovered_exactly_from_exact_epochs():
    result = solve(*synthetic())
    assert abs(math.degrees(result.offset - OFFSET)) < 1e-8
    for estimate, truth in ((result.cabin_in_b0, TRUE_CABIN), (result.boom_in_link, TRUE_BOOM)):
        translation, rotation = exact_errors(estimate, truth)
        assert translation < 1e-9 and rotation < 1e-8, (translation, rotation)
    t = TRUE_BOOM.translation
    assert result.radius == pytest.approx(math.hypot(t[0], t[2]), abs=1e-9)
    assert result.rms_mm < 1e-6 and max(np.abs(list(result.reference_residuals.values()))) < 1e-5
    assert transform_errors(NOMINAL_BOOM, TRUE_BOOM)["rotation_error_deg"] > 0.5  # it did move


def test_with_noise_the_offset_and_the_mounts_are_within_their_bounds():
    """Pose noise of the camera chain (0.01 deg, 1 mm per epoch) and reference lines 0.02 deg and 1.5 mm off
    (pessimistic: the simulated capture's are smaller): the offset within 0.06 deg and 4 predicted sigma, the
    mounts within 6 mm and 0.06 deg, over four noise seeds."""
    worst = {"offset": 0.0, "t": 0.0, "r": 0.0}
    for seed in range(4):
        rng = np.random.default_rng(seed)
        result = solve(*synthetic(rng=rng, rot=2e-4, trans=1e-3, line_noise=(3e-4, 1.5e-3)))
        error = abs(math.degrees(result.offset - OFFSET))
        assert error < 4 * result.sigma_offset_deg, (error, result.sigma_offset_deg)
        worst["offset"] = max(worst["offset"], error)
        for estimate, truth in ((result.cabin_in_b0, TRUE_CABIN), (result.boom_in_link, TRUE_BOOM)):
            e = transform_errors(estimate, truth)
            worst["t"] = max(worst["t"], e["translation_error_m"])
            worst["r"] = max(worst["r"], e["rotation_error_deg"])
            assert e["translation_error_m"] < 4 * math.sqrt(3) * 1e-3 * result.sigma_translation_mm
        assert 0.3 < result.rms_mm < 3.0
    assert worst["offset"] < 0.06 and worst["t"] < 0.006 and worst["r"] < 0.06, worst


def test_relative_poses_alone_cannot_tell_the_offset_from_the_boom_lidars_pitch():
    """The reason for the references: a wrong offset and a boom LiDAR turned by the same angle give the same
    relative poses at every boom angle."""
    wrong = math.radians(0.3)
    turned = BoomFrames.joint(wrong) @ TRUE_BOOM  # the boom LiDAR pitched on its bracket
    for theta in TRUE_ANGLES:
        measured = theta + OFFSET
        a = TRUE_CABIN.inverse() @ BoomFrames.joint(measured - OFFSET) @ TRUE_BOOM
        b = TRUE_CABIN.inverse() @ BoomFrames.joint(measured - OFFSET - wrong) @ turned
        assert transform_errors(a, b)["translation_error_m"] < 1e-12
    epochs, references = synthetic(stick=False)
    with pytest.raises(CalibrationError, match="the stick sweep is missing") as err:
        solve(epochs, references)
    assert err.value.problem == "missing_reference" and "pitch on its bracket" in err.value.message


def test_too_few_or_too_close_boom_angles_are_refused():
    with pytest.raises(CalibrationError, match="only 2 boom angles") as err:
        solve(*synthetic(angles=TRUE_ANGLES[:2]))
    assert err.value.problem == "too_few_angles"
    with pytest.raises(CalibrationError, match="spread over only 6.0 deg") as err:
        solve(*synthetic(angles=np.radians([30.0, 27.0, 33.0, 31.0])))
    assert err.value.problem == "poor_conditioning"


def test_an_epoch_off_the_boom_rotation_is_refused():
    epochs, references = synthetic()
    bad = epochs[3].relative @ Transform(np.eye(3), np.array([0.0, 0.06, 0.0]))
    epochs[3] = BoomEpoch(epochs[3].angle, bad)
    with pytest.raises(CalibrationError, match="do not follow one rotation") as err:
        solve(epochs, references)
    assert err.value.problem == "board_moved"


def test_the_camera_chain_gives_the_relative_poses():
    """A board still, seen by the boom camera at each boom angle: the chain through the capture pose's
    LiDAR-to-camera extrinsics gives each epoch's relative pose."""
    board_in_b0 = Transform(rot_y(math.radians(160.0)), np.array([5.5, -0.3, -2.5]))
    camera_mount = TRUE_BOOM @ CAMERA_FROM_BOOM.inverse()  # camera -> boom link
    cameras = [BoomFrames.joint(theta) @ camera_mount for theta in TRUE_ANGLES]  # camera -> b0
    poses = [camera.inverse() @ board_in_b0 for camera in cameras]
    camera_from_cabin = cameras[0].inverse() @ TRUE_CABIN
    relatives = camera_chain_relatives(poses, camera_from_cabin, CAMERA_FROM_BOOM, CENTRE)
    for theta, pose, epoch in zip(TRUE_ANGLES, poses, relatives):
        relative, anchor = epoch.relative, epoch.anchor
        truth = TRUE_CABIN.inverse() @ BoomFrames.joint(theta) @ TRUE_BOOM
        assert transform_errors(relative, truth)["translation_error_m"] < 1e-12
        centre = (BoomFrames.joint(theta) @ TRUE_BOOM).inverse().apply(board_in_b0.apply(CENTRE))
        assert np.allclose(anchor, centre, atol=1e-12)  # the board's centre in the boom LiDAR


def test_sensors_to_vehicle_follow_the_measured_boom_angle():
    result = solve(*synthetic())
    vehicle = sensors_to_vehicle(result, CAMERA_FROM_BOOM, FRAMES)
    for theta in (math.radians(5.0), math.radians(45.0)):
        truth = BoomFrames.joint(theta) @ TRUE_BOOM
        assert transform_errors(vehicle.in_b0("boom_lidar", theta + OFFSET), truth)["translation_error_m"] < 1e-9
        camera = BoomFrames.joint(theta) @ TRUE_BOOM @ CAMERA_FROM_BOOM.inverse()
        assert max(exact_errors(vehicle.in_b0("stereo_camera", theta + OFFSET), camera)) < 1e-7
    cabin = vehicle.in_cabin("cabin_lidar", 0.3)
    assert transform_errors(cabin, FRAMES.b0_in_cabin() @ TRUE_CABIN)["translation_error_m"] < 1e-9


# ----------------------------------------------------------------------------- how well a view fixes the board

def test_a_board_poses_predicted_covariance_matches_its_scatter_and_square_on_views_are_looser():
    """The reprojection covariance (:mod:`.pose_covariance`) against solvePnP's scatter over corner noise, for a
    board 3.5 m away tilted 20 and 40 deg: within 25 %, and the square-on view's tilt twice as loose or more."""
    import cv2
    from scipy.spatial.transform import Rotation

    from earthcut.model.calibration.board import BoardSpec
    from earthcut.model.calibration.lens import pinhole
    from earthcut.model.calibration.pose_covariance import pose_covariance

    board, lens, sigma = BoardSpec(), pinhole(1280, 720, 900.0), 0.1
    rng = np.random.default_rng(0)
    tilt_sigma = {}
    for tilt in (20.0, 40.0):
        rotation = rot_x(math.radians(180.0 + tilt))
        pose = Transform(rotation, np.array([0.0, 0.0, 3.5]) - rotation @ board.centre())
        predicted = np.sqrt(np.diag(pose_covariance(pose, board, lens, sigma)))
        clean = lens.project(pose.apply(board.object_points()))
        samples = []
        for _ in range(300):
            uv = (clean + sigma * rng.standard_normal(clean.shape)).reshape(-1, 1, 2)
            _, rvec, tvec = cv2.solvePnP(board.object_points(), uv, lens.matrix(), None)
            found = cv2.Rodrigues(rvec)[0]
            turn = Rotation.from_matrix(found @ np.asarray(pose.rotation).T).as_rotvec()
            shift = found @ board.centre() + tvec.ravel() - pose.apply(board.centre())
            samples.append(np.concatenate([turn, shift]))
        measured = np.std(samples, axis=0)
        assert np.all(np.abs(measured / predicted - 1.0) < 0.25), (tilt, measured / predicted)
        tilt_sigma[tilt] = predicted[0]
    assert tilt_sigma[20.0] > 1.5 * tilt_sigma[40.0]


def test_the_sweep_plan_keeps_the_board_in_view_and_says_what_to_do(quick_mission_file):
    """On the quick mission's machine: the stand's board in both images over the boom and swing sweeps, the
    bucket's over the stick sweep, the ranges the offset needs, and instructions for the worker and operator."""
    from earthcut.executive.calibrate_sim import calibration_pose, sim_terrain
    from earthcut.executive.mission import load_mission
    from earthcut.model.calibration.board import BoardSpec
    from earthcut.model.calibration.lens import nominal_rig
    from earthcut.model.calibration.plan import fits, plan_captures
    from earthcut.model.calibration.sweep_plan import plan_sweeps, sweep_instructions
    from earthcut.model.inspection_pose import camera_pose

    mission = load_mission(quick_mission_file)
    machine, base = mission.machine, mission.base_poses()[0]
    q, camera, cabin = calibration_pose(mission)
    ground = sim_terrain(mission, False).height_at
    rig, board = nominal_rig(1280, 720, 900.0, 0.3), BoardSpec()
    plan = plan_sweeps(machine, base, machine.kinematics.joint_angles(q), plan_captures(camera, rig, board, ground, 15),
                       rig, board, ground)
    for name, thetas in plan.sweeps().items():
        for theta in thetas:
            qq = machine.kinematics.cylinder_lengths(theta)
            pose = (machine.link_transforms(qq, base)["bucket"] @ plan.bucket_board if name == "stick"
                    else plan.stand.pose)
            assert fits(board, pose, camera_pose(machine, qq, base), rig, ground), (name, np.degrees(theta))
    spread = {name: math.degrees(float(np.ptp([t[index] for t in thetas])))
              for (name, thetas), index in zip(plan.sweeps().items(), (1, 0, 2))}
    assert spread["boom"] >= 20.0 and spread["swing"] >= 20.0 and spread["stick"] >= 16.0, spread
    assert np.allclose(plan.boom[0], plan.swing[0])  # both sweeps start at the capture pose
    text = "\n".join(sweep_instructions(plan, board, cabin, ground))
    assert "stand the board on its stand" in text and "strap the board to the back of the bucket" in text
    assert "nobody touches it" in text
