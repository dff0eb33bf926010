"""The whole calibration from a capture alone: stereo, LiDAR-to-camera, LiDAR-to-LiDAR and sensors-to-vehicle.

:func:`solve_capture` is what ``earthcut calibrate solve CAPTURE_DIR`` runs on a real machine's files
and what ``earthcut calibrate sim`` runs on the simulator's capture in memory: it needs the capture
(:mod:`.capture`) and the machine model (nominal mounts and data-sheet intrinsics as starting
guesses, the LiDARs' range noise, the boom's drawing dimensions), nothing of the simulator. Each
step runs when its data are there: the stereo pair always (from the views, and the boom and swing
sweeps' pairs where there are sweeps: :data:`INTRINSIC_SWEEPS`), LiDAR-to-camera when the views have
scans, the boom steps when the sweeps were captured too. Its figures and file sections carry no truth;
:mod:`.truth` compares them with the simulator's when the capture has it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from earthcut.model.frames import Transform
from earthcut.model.inspection_pose import camera_pose
from earthcut.model.machine import Machine

from .boom_frames import BoomFrames
from .boom_sweeps import BoomSolution, solve_sweeps
from .capture import Capture
from .errors import CalibrationError
from .file import calibration_document, lidar_camera_section, lidar_lidar_section, vehicle_section
from .lens import StereoRig, nominal_rig
from .lidar_camera import LidarCameraCalibration, LidarCameraView, calibrate_lidar_camera
from .stereo import StereoCalibration, ViewCorners, calibrate_stereo, detect_views
from .board_plane import camera_board_pose

LIDARS = ("cabin_lidar", "boom_lidar")
#: the sweeps whose pairs join the views in Zhang's method: the board still on its stand, seen from 16 more camera
#: poses spread over the image (the principal point 0.7 -> 0.1-0.3 px, the focal length 0.4 -> 0.15 px, on quick);
#: the stick sweep's are not: nine nearly alike square-on views at 2-3.5 m, which pulled the focal length 0.2 px
INTRINSIC_SWEEPS = ("boom", "swing")


@dataclass
class Solution:
    """What a capture gave: each step's result (None where its data were not captured), the figures and the
    calibration file's contents."""

    stereo: StereoCalibration
    corners: list[ViewCorners]
    nominal: StereoRig
    lidars: list[LidarCameraCalibration]
    boom: BoomSolution | None
    figures: dict[str, float]
    document: dict[str, Any]
    capture_joints: np.ndarray


def mount(machine: Machine, name: str) -> Transform:
    """The machine file's mount of sensor ``name`` (sensor -> its link)."""
    m = machine.mount(name)
    return Transform.from_xyz_rpy(m.xyz, m.rpy)


def nominal_camera_rig(machine: Machine, width: int, height: int) -> StereoRig:
    """The data sheet's pair at an image size (the focal length scales with the width)."""
    spec = machine.spec.sensors.stereo_camera
    return nominal_rig(width, height, spec.focal_px * width / spec.width, spec.baseline)


def nominal_camera_from_lidar(machine: Machine, joints: np.ndarray, name: str) -> Transform:
    """LiDAR -> left optical frame from the machine file's mounts at measured joint angles."""
    q = machine.kinematics.cylinder_lengths(np.asarray(joints, dtype=float))
    frames = machine.link_transforms(q)
    return camera_pose(machine, q).inverse() @ frames[machine.mount(name).link] @ mount(machine, name)


def lidar_noise(machine: Machine, name: str, noise_scale: float = 1.0) -> float:
    """The 1-sigma range noise [m] the board segmentation allows for."""
    return float(getattr(machine.spec.sensors, name).range_noise) * max(noise_scale, 0.1)


def _lidar_camera(capture: Capture, machine: Machine, corners: list[ViewCorners], result: StereoCalibration,
                  joints: np.ndarray) -> list[LidarCameraCalibration]:
    names = [n for n in LIDARS if capture.views and all(n in v.scans for v in capture.views)]
    scale = float(capture.source.get("noise_scale", 1.0))
    lens = result.rig.left
    board = capture.board
    in_camera = [None if c.left is None else camera_board_pose(c.left, board, lens) for c in corners]
    out = []
    for name in names:
        views = [LidarCameraView(pose, np.asarray(v.scans[name], dtype=float))
                 for v, pose in zip(capture.views, in_camera)]
        out.append(calibrate_lidar_camera(views, board, nominal_camera_from_lidar(machine, joints, name),
                                          lidar_noise(machine, name, scale), name))
    return out


def _boom(capture: Capture, machine: Machine, result: StereoCalibration, lidars: list[LidarCameraCalibration],
          joints: np.ndarray) -> BoomSolution | None:
    if not capture.sweeps.get("boom"):
        return None
    camera_from = {r.sensor: r.camera_from_lidar for r in lidars}
    if set(camera_from) != set(LIDARS):
        raise CalibrationError("mismatched_capture", "the sweeps need both LiDARs calibrated to the camera: the "
                                                     "capture's views have no scans of "
                                                     + " and ".join(n for n in LIDARS if n not in camera_from))
    for name, link in (("cabin_lidar", "cabin"), ("boom_lidar", "boom"), ("stereo_camera", "boom")):
        if machine.mount(name).link != link:
            raise CalibrationError("mismatched_capture", f"LiDAR-to-LiDAR over the boom angle needs the {name} on "
                                                         f"the {link}; the machine file mounts it on the "
                                                         f"{machine.mount(name).link}")
    frames = BoomFrames.from_machine(machine)
    nominal = {"cabin_lidar": frames.b0_in_cabin().inverse() @ mount(machine, "cabin_lidar"),
               "boom_lidar": mount(machine, "boom_lidar")}
    scale = float(capture.source.get("noise_scale", 1.0))
    noise = {n: lidar_noise(machine, n, scale) for n in LIDARS}
    return solve_sweeps(capture.sweeps, joints, capture.board, result.rig.left, camera_from, noise, frames, nominal,
                        max(result.left_rms_px, 0.03))


def solution_figures(stereo: StereoCalibration, lidars: list[LidarCameraCalibration],
                     boom: BoomSolution | None) -> dict[str, float]:
    """The figures a capture gives without any truth: residuals, the solved offset and r_l, predicted sigmas."""
    figures = {"calibration.stereo_rms_px": stereo.rms_px, "calibration.views_used": float(len(stereo.used_views))}
    if lidars:
        figures["calibration.lidar_camera_rms_mm"] = max(r.rms_mm for r in lidars)
        figures["calibration.lidar_board_points_min"] = float(min(min(r.view_points) for r in lidars))
    if boom is not None:
        ll = boom.lidar_lidar
        figures.update({
            "calibration.boom_angle_offset_deg": math.degrees(ll.offset),
            "calibration.boom_angle_offset_sigma_deg": ll.sigma_offset_deg,
            "calibration.boom_lidar_radius_m": ll.radius,
            "calibration.lidar_lidar_rms_mm": ll.rms_mm, "calibration.lidar_lidar_rms_deg": ll.rms_deg,
            "calibration.boom_sweep_spread_deg": ll.spread_deg,
            "calibration.swing_axis_rms_mm": boom.swing.rms_mm, "calibration.stick_axis_rms_mm": boom.stick.rms_mm})
        if boom.board_shift_mm:
            figures["calibration.board_still_max_mm"] = float(np.max(np.abs(boom.board_shift_mm)))
    return figures


def solve_capture(capture: Capture, machine: Machine) -> Solution:
    """Every step the capture has data for; raises :class:`CalibrationError` for a capture that cannot be used."""
    if not capture.views:
        raise CalibrationError("too_few_views", "the capture has no board views")
    joints = np.asarray(capture.views[0].joints, dtype=float)
    if any(np.max(np.abs(np.asarray(v.joints) - joints)) > 1e-4 for v in capture.views):
        raise CalibrationError("mismatched_capture", "the arm moved between the board views: hold it still while "
                                                     "the board is moved (the LiDAR-to-camera step needs one pose)")
    height, width = capture.views[0].left.shape[:2]
    nominal = nominal_camera_rig(machine, width, height)
    pairs = capture.views + [e for name in INTRINSIC_SWEEPS for e in capture.sweeps.get(name, [])]
    every = detect_views([v.left for v in pairs], [v.right for v in pairs], capture.board)
    corners = every[:len(capture.views)]
    stereo = calibrate_stereo(every, capture.board, (width, height), nominal.left)
    lidars = _lidar_camera(capture, machine, corners, stereo, joints)
    boom = _boom(capture, machine, stereo, lidars, joints)
    source = dict(capture.source)
    source["stereo_views"] = {"views": len(capture.views),
                              **{name: len(capture.sweeps.get(name, [])) for name in INTRINSIC_SWEEPS
                                 if capture.sweeps.get(name)}}
    document = calibration_document(stereo, source)
    # the machine it was calibrated on: CalibrationLoaded? and the mission validator check it
    owner = {"name": machine.spec.name, "file": str(capture.machine)}
    document = {k: v for key, value in document.items()
                for k, v in ((key, value), ("machine", owner))[:2 if key == "source" else 1]}
    if lidars:
        document["lidar_camera"] = lidar_camera_section(lidars)
    if boom is not None:
        document["lidar_lidar"] = lidar_lidar_section(boom)
        document["sensors_to_vehicle"] = vehicle_section(boom.vehicle, float(joints[1]))
    return Solution(stereo, corners, nominal, lidars, boom, solution_figures(stereo, lidars, boom), document,
                    joints)


__all__ = ["LIDARS", "Solution", "lidar_noise", "mount", "nominal_camera_from_lidar", "nominal_camera_rig",
           "solution_figures", "solve_capture"]
