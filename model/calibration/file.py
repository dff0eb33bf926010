"""The calibration file: what was estimated, from which data, when, and how well it fits (YAML).

One mapping: ``kind``, ``date``, ``source`` (where the images came from), ``machine`` (its name and file, added by
:func:`.pipeline.solve_capture`), ``board``,
``residuals`` (RMS reprojection errors, per view too, and the views left out) and
``stereo_camera`` (each lens's intrinsics and distortion, and the right camera's pose in the
left one's optical frame both as OpenCV's right-from-left ``R, T`` and as ``xyz``/``rpy``).
A LiDAR-to-camera calibration adds ``lidar_camera``: per LiDAR its pose in the left optical frame
(``camera_from_lidar`` as ``R, t`` and as ``xyz``/``rpy``) and its residuals (:func:`lidar_camera_section`).
With the sweeps, ``lidar_lidar`` holds the boom-angle offset (measured minus true), the boom LiDAR's
distance r_l from the boom axis, both LiDARs' poses about the axis, the residuals of every boom angle
and of the two reference axes, and the sweeps' checks (:func:`lidar_lidar_section`);
``sensors_to_vehicle`` every sensor's mount in its link frame and its pose in {b0} at the capture pose,
with the rule that turns a measured boom angle into each pose (:func:`vehicle_section`).
A simulated calibration adds ``comparison``: its errors against the simulator's truth.
"""

from __future__ import annotations

import math
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from earthcut.model.frames import Transform, matrix_rpy

from .boom_sweeps import BoomSolution
from .lens import Lens
from .lidar_camera import LidarCameraCalibration
from .revolute import RevoluteFit
from .stereo import StereoCalibration
from .vehicle import LINKS, VehicleCalibration

KIND = "earthcut.calibration.stereo"
VERSION = 1


def _lens(lens: Lens) -> dict[str, Any]:
    return {"width": lens.width, "height": lens.height, "fx": round(lens.fx, 4), "fy": round(lens.fy, 4),
            "cx": round(lens.cx, 4), "cy": round(lens.cy, 4),
            "distortion": [float(f"{d:.6g}") for d in lens.distortion]}


def calibration_document(result: StereoCalibration, source: dict[str, Any],
                         comparison: dict[str, float] | None = None, date: datetime | None = None) -> dict[str, Any]:
    """The file's contents as plain data."""
    rig = result.rig
    right_in_left = rig.right_from_left.inverse()
    board = result.board
    doc: dict[str, Any] = {
        "kind": KIND, "version": VERSION,
        "date": (date or datetime.now(timezone.utc)).isoformat(timespec="seconds"),
        "source": source,
        "board": {"rows": board.rows, "cols": board.cols, "square_m": board.square, "border_m": board.border},
        "residuals": {
            "stereo_rms_px": round(result.rms_px, 4), "left_rms_px": round(result.left_rms_px, 4),
            "right_rms_px": round(result.right_rms_px, 4),
            "views_used": [i + 1 for i in result.used_views],
            "per_view_rms_px": [[round(a, 4), round(b, 4)] for a, b in result.view_rms_px],
            "views_skipped": list(result.skipped),
            "orientation_spread_deg": [round(s, 2) for s in result.spread_deg]},
        "stereo_camera": {
            "left": _lens(rig.left), "right": _lens(rig.right),
            "right_from_left": {"R": np.round(np.asarray(rig.right_from_left.rotation), 9).tolist(),
                                "T": np.round(np.asarray(rig.right_from_left.translation), 7).tolist()},
            "right_in_left": {"xyz": np.round(np.asarray(right_in_left.translation), 6).tolist(),
                              "rpy": [round(math.degrees(a), 5) for a in matrix_rpy(right_in_left.rotation)]}},
    }
    if comparison is not None:
        doc["comparison"] = {k: float(f"{v:.6g}") for k, v in comparison.items()}
    return doc


def lidar_camera_section(results: list[LidarCameraCalibration]) -> dict[str, Any]:
    """Each LiDAR's pose in the left camera's optical frame and how well its board points fit, as plain data."""
    out: dict[str, Any] = {}
    for r in results:
        pose = r.camera_from_lidar
        out[r.sensor] = {
            "camera_from_lidar": {"R": np.round(np.asarray(pose.rotation), 9).tolist(),
                                  "t": np.round(np.asarray(pose.translation), 6).tolist()},
            "xyz": np.round(np.asarray(pose.translation), 5).tolist(),
            "rpy": [round(math.degrees(a), 4) for a in matrix_rpy(pose.rotation)],
            "residuals": {"rms_mm": round(r.rms_mm, 2), "views_used": [i + 1 for i in r.used_views],
                          "per_view_rms_mm": [round(v, 2) for v in r.view_rms_mm],
                          "per_view_offset_mm": [round(v, 2) for v in r.view_offset_mm],
                          "per_view_points": list(r.view_points), "views_skipped": list(r.skipped),
                          "normal_spread": round(r.normal_spread, 4),
                          "sigma_translation_mm": round(r.sigma_translation_mm, 3),
                          "sigma_rotation_deg": round(r.sigma_rotation_deg, 4)}}
    return out


def _pose(pose: Transform) -> dict[str, Any]:
    """A transform as ``R``, ``t`` (exact enough to use) and ``xyz`` [m] / ``rpy`` [deg] (to read)."""
    return {"R": np.round(np.asarray(pose.rotation), 9).tolist(),
            "t": np.round(np.asarray(pose.translation), 6).tolist(),
            "xyz": np.round(np.asarray(pose.translation), 5).tolist(),
            "rpy": [round(math.degrees(a), 4) for a in matrix_rpy(pose.rotation)]}


def _axis(fit: RevoluteFit) -> dict[str, Any]:
    return {"angles_deg": [round(math.degrees(a), 4) for a in fit.angles], "rms_mm": round(fit.rms_mm, 3),
            "rms_deg": round(fit.rms_deg, 5), "sigma_direction_deg": round(fit.sigma_direction_deg, 5),
            "sigma_place_mm": round(fit.sigma_point_mm, 3)}


def lidar_lidar_section(boom: BoomSolution) -> dict[str, Any]:
    """The boom-angle offset, r_l, both LiDARs about the boom axis, residuals and the sweeps' checks."""
    ll = boom.lidar_lidar
    return {
        "boom_angle_offset_deg": round(math.degrees(ll.offset), 5),
        "boom_lidar_radius_m": round(ll.radius, 5),
        "cabin_lidar_in_b0": _pose(ll.cabin_in_b0), "boom_lidar_in_boom": _pose(ll.boom_in_link),
        "residuals": {
            "rms_mm": round(ll.rms_mm, 3), "rms_deg": round(ll.rms_deg, 5),
            "boom_angles_deg": [round(math.degrees(a), 4) for a in ll.angles],
            "per_angle_mm": [round(v, 3) for v in ll.epoch_rms_mm],
            "per_angle_deg": [round(v, 5) for v in ll.epoch_rms_deg],
            "references": {k: round(v, 4) for k, v in ll.reference_residuals.items()},
            "sigma_offset_deg": round(ll.sigma_offset_deg, 5), "sigma_radius_mm": round(ll.sigma_radius_mm, 3),
            "sigma_translation_mm": round(ll.sigma_translation_mm, 3),
            "sigma_rotation_deg": round(ll.sigma_rotation_deg, 5)},
        "sweeps": {"swing_axis": _axis(boom.swing), "stick_axis": _axis(boom.stick),
                   "board_still_mm": [round(v, 2) for v in boom.board_shift_mm],
                   "boom_lidar_board_offset_mm": [None if v != v else round(v, 2) for v in boom.boom_lidar_offset_mm]}}


def vehicle_section(vehicle: VehicleCalibration, measured_angle: float) -> dict[str, Any]:
    """Each sensor's mount in its link and its pose in {b0} at the capture pose's measured boom angle [rad]."""
    return {
        "frame": "b0: the boom link frame at zero boom angle (origin on the boom foot pin's axis in the arm plane, "
                 "axes the cabin's); b0 <- sensor = rot_y(-(measured boom angle - offset)) @ mount on the boom, "
                 "b0 <- cabin @ mount on the cabin",
        "b0_in_cabin": np.round(np.asarray(vehicle.frames.b0_in_cabin().translation), 5).tolist(),
        "boom_angle_offset_deg": round(math.degrees(vehicle.offset), 5),
        "capture_boom_angle_deg": round(math.degrees(measured_angle), 5),
        "sensors": {name: {"link": LINKS[name], "mount": _pose(pose),
                           "in_b0_at_capture": _pose(vehicle.in_b0(name, measured_angle))}
                    for name, pose in vehicle.mounts.items()}}


def write_calibration(path: str | Path, document: dict[str, Any]) -> Path:
    """Write the document as YAML (the parent folder is made if needed)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    steps = [name for key, name in (("lidar_camera", "LiDAR-to-camera"), ("lidar_lidar", "LiDAR-to-LiDAR"),
                                    ("sensors_to_vehicle", "sensors-to-vehicle")) if key in document]
    joined = "".join(f", {name}" for name in steps[:-1]) + (f" and {steps[-1]}" if steps else "")
    header = f"# earthcut calibration: stereo (camera-to-camera, Zhang's method){joined}; see docs/calibration.md\n"
    path.write_text(header + yaml.safe_dump(document, sort_keys=False, default_flow_style=None, width=110))
    return path


__all__ = ["KIND", "calibration_document", "lidar_camera_section", "lidar_lidar_section", "vehicle_section",
           "write_calibration"]
