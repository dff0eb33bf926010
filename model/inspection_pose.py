"""The arm's pose while inspecting, and where the boom camera looks from it.

During an inspection sweep only the swing moves: the boom is held at the mission's
angle and the stick and bucket are held where neither enters the downward boom
camera's view nor reaches the ground in front — the stick stretched out near its
outer stop (folding it in hangs stick and bucket under the camera: a quarter of the
image) and the bucket curled in.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .frames import BasePose, Transform
from .machine import Machine

FloatArray = NDArray[np.float64]

#: stick and bucket joint angles held while inspecting [rad]
STICK_ANGLE = math.radians(-50.0)
BUCKET_ANGLE = math.radians(-120.0)


def inspection_configuration(machine: Machine, swing: float, boom_angle: float,
                             stick_angle: float = STICK_ANGLE, bucket_angle: float = BUCKET_ANGLE) -> FloatArray:
    """``q`` (swing, boom, stick and bucket cylinder lengths) of the inspection pose at ``swing``."""
    theta = np.array([swing, boom_angle, stick_angle, bucket_angle], dtype=float)
    lengths = np.asarray(machine.kinematics.cylinder_lengths(theta), dtype=float)
    return lengths if lengths.shape[-1] == 4 else np.concatenate([[swing], lengths])


def camera_pose(machine: Machine, q: FloatArray, base: BasePose | None = None) -> Transform:
    """The left boom camera's optical frame (z forward, x right, y down) in the site frame at ``q``."""
    mount = machine.mount("stereo_camera")
    frames = machine.link_transforms(q, base)
    return frames[mount.link] @ Transform.from_xyz_rpy(mount.xyz, mount.rpy)


__all__ = ["BUCKET_ANGLE", "STICK_ANGLE", "camera_pose", "inspection_configuration"]
