"""How far a calibrated rig is from a known one (the simulator's truth): the figures the goals are set on."""

from __future__ import annotations

import math

import numpy as np

from earthcut.model.frames import Transform

from .lens import StereoRig


def rotation_angle_deg(rotation: np.ndarray) -> float:
    """The angle of a rotation matrix [deg]."""
    return math.degrees(math.acos(float(np.clip((np.trace(rotation) - 1.0) / 2.0, -1.0, 1.0))))


def transform_errors(estimate: Transform, truth: Transform) -> dict[str, float]:
    """Translation [m] and rotation [deg] error of an estimated transform (e.g. a LiDAR's pose in the camera)."""
    delta = np.asarray(estimate.rotation) @ np.asarray(truth.rotation).T
    return {"translation_error_m": float(np.linalg.norm(np.asarray(estimate.translation)
                                                        - np.asarray(truth.translation))),
            "rotation_error_deg": rotation_angle_deg(delta)}


def rig_errors(estimate: StereoRig, truth: StereoRig) -> dict[str, float]:
    """Translation [m] and rotation [deg] error of the right-from-left transform; the largest focal length and
    principal point error [px] over both cameras."""
    a, b = estimate.right_from_left, truth.right_from_left
    angle = rotation_angle_deg(np.asarray(a.rotation) @ np.asarray(b.rotation).T)
    focal = max(abs(e.fx - t.fx) for e, t in ((estimate.left, truth.left), (estimate.right, truth.right)))
    focal = max(focal, *(abs(e.fy - t.fy) for e, t in ((estimate.left, truth.left), (estimate.right, truth.right))))
    centre = max(math.hypot(e.cx - t.cx, e.cy - t.cy) for e, t in ((estimate.left, truth.left),
                                                                   (estimate.right, truth.right)))
    return {"translation_error_m": float(np.linalg.norm(np.asarray(a.translation) - np.asarray(b.translation))),
            "rotation_error_deg": angle, "focal_error_px": float(focal), "principal_point_error_px": float(centre)}


__all__ = ["rig_errors", "rotation_angle_deg", "transform_errors"]
