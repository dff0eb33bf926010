"""The simulator's answer as plain data, and a solution's errors against it: the figures the goals are set on.

A simulated capture carries a ``truth`` section (:func:`truth_document`): the raw pair the images
were rendered through, each LiDAR's pose in the left camera at the capture pose, every sensor's
true mount in its link frame and the boom angle's zero error. Plain lists of exact floats, so that
a capture saved and loaded compares exactly as the one in memory. :func:`compare_with_truth` turns a
:class:`.pipeline.Solution` and that section into the figures (``calibration.*``) and the file's
``comparison``: per sensor the mount's error in its link, its pose's error in {b0} at the capture
pose (the mount's and the offset's errors together, as a consumer composes it), the LiDARs'
relative pose, the offset and r_l.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from earthcut.model.frames import Transform

from .boom_frames import BoomFrames
from .compare import rig_errors, transform_errors
from .lens import Lens, StereoRig
from .vehicle import LINKS, SENSORS


def transform_data(pose: Transform) -> dict[str, Any]:
    return {"R": np.asarray(pose.rotation, dtype=float).tolist(), "t": np.asarray(pose.translation, float).tolist()}


def transform_from(data: dict[str, Any]) -> Transform:
    return Transform(np.asarray(data["R"], dtype=float), np.asarray(data["t"], dtype=float))


def _lens_data(lens: Lens) -> dict[str, Any]:
    return {"width": lens.width, "height": lens.height, "fx": lens.fx, "fy": lens.fy, "cx": lens.cx, "cy": lens.cy,
            "distortion": [float(d) for d in lens.distortion]}


def _lens_from(data: dict[str, Any]) -> Lens:
    return Lens(int(data["width"]), int(data["height"]), float(data["fx"]), float(data["fy"]), float(data["cx"]),
                float(data["cy"]), tuple(float(d) for d in data["distortion"]))  # type: ignore[arg-type]


def truth_document(rig: StereoRig, camera_from_lidar: dict[str, Transform], mounts: dict[str, Transform],
                   boom_angle_bias_deg: float) -> dict[str, Any]:
    """The truth section: the raw ``rig``, each LiDAR -> left optical frame at the capture pose, each sensor's
    mount (sensor -> its link: cabin LiDAR on the cabin, boom LiDAR and left camera on the boom) and the boom
    angle's zero error (measured minus true) [deg]."""
    return {"rig": {"left": _lens_data(rig.left), "right": _lens_data(rig.right),
                    "right_from_left": transform_data(rig.right_from_left)},
            "camera_from_lidar": {name: transform_data(p) for name, p in camera_from_lidar.items()},
            "mounts": {name: transform_data(p) for name, p in mounts.items()},
            "boom_angle_bias_deg": float(boom_angle_bias_deg)}


def truth_rig(truth: dict[str, Any]) -> StereoRig:
    rig = truth["rig"]
    return StereoRig(_lens_from(rig["left"]), _lens_from(rig["right"]), transform_from(rig["right_from_left"]))


def _both(figures: dict[str, float], comparison: dict[str, float], name: str, errors: dict[str, float]) -> None:
    for key, value in errors.items():
        figures[f"calibration.{name}_{key}"] = value
        comparison[f"{name}_{key}"] = value


def compare_with_truth(solution: Any, truth: dict[str, Any]) -> tuple[dict[str, float], dict[str, float]]:
    """The figures and the file's ``comparison`` of a :class:`.pipeline.Solution` against ``truth``."""
    errors = rig_errors(solution.stereo.rig, truth_rig(truth))
    figures = {"calibration.stereo_translation_error_m": errors["translation_error_m"],
               "calibration.stereo_rotation_error_deg": errors["rotation_error_deg"],
               "calibration.focal_error_px": errors["focal_error_px"],
               "calibration.principal_point_error_px": errors["principal_point_error_px"]}
    comparison = dict(errors)
    lidar_truth = truth["camera_from_lidar"]
    lidar_errors = {r.sensor: transform_errors(r.camera_from_lidar, transform_from(lidar_truth[r.sensor]))
                    for r in solution.lidars}
    for name, e in lidar_errors.items():
        _both(figures, comparison, f"{name}_camera", e)
    if lidar_errors:
        figures["calibration.lidar_camera_translation_error_m"] = max(e["translation_error_m"]
                                                                      for e in lidar_errors.values())
        figures["calibration.lidar_camera_rotation_error_deg"] = max(e["rotation_error_deg"]
                                                                     for e in lidar_errors.values())
    if solution.boom is not None:
        _compare_boom(solution, truth, figures, comparison)
    return figures, comparison


def _compare_boom(solution: Any, truth: dict[str, Any], figures: dict[str, float],
                  comparison: dict[str, float]) -> None:
    vehicle = solution.boom.vehicle
    ll = solution.boom.lidar_lidar
    bias = math.radians(float(truth["boom_angle_bias_deg"]))
    measured = float(solution.capture_joints[1])
    mounts = {name: transform_from(truth["mounts"][name]) for name in SENSORS}
    frames = vehicle.frames

    def true_in_b0(name: str) -> Transform:
        if LINKS[name] == "cabin":
            return frames.b0_in_cabin().inverse() @ mounts[name]
        return BoomFrames.joint(measured - bias) @ mounts[name]

    offset_error = abs(math.degrees(ll.offset - bias))
    t = np.asarray(mounts["boom_lidar"].translation)
    radius_error = abs(ll.radius - math.hypot(t[0], t[2]))
    figures["calibration.boom_angle_offset_error_deg"] = offset_error
    figures["calibration.boom_lidar_radius_error_m"] = radius_error
    comparison.update({"boom_angle_offset_error_deg": offset_error, "boom_lidar_radius_error_m": radius_error})
    for name in SENSORS:
        _both(figures, comparison, f"{name}_mount", transform_errors(vehicle.mounts[name], mounts[name]))
        _both(figures, comparison, f"{name}_b0", transform_errors(vehicle.in_b0(name, measured), true_in_b0(name)))
    relative = true_in_b0("cabin_lidar").inverse() @ true_in_b0("boom_lidar")
    _both(figures, comparison, "lidar_lidar", transform_errors(ll.relative(measured), relative))


__all__ = ["compare_with_truth", "transform_data", "transform_from", "truth_document", "truth_rig"]
