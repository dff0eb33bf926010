"""The simulated stereo camera as it truly is: intrinsics, distortion and mounting off the data sheet.

A real pair's lenses differ from the data sheet's by a few per cent in focal length and
several pixels in principal point, its wide-angle lenses barrel-distort (k1 ~ -0.1: 12 px
at the corners of a 1280 px image), and the right camera sits a few millimetres and a
few tenths of a degree off its nominal place [E]. :func:`true_rig` gives the simulator such a
pair for the raw camera mode (``StereoRenderer(spec, settings, rig)``); only the
calibration's comparison reads it, as the simulator's ground truth.
"""

from __future__ import annotations

import math

import numpy as np

from earthcut.model.calibration.lens import Lens, StereoRig
from earthcut.model.frames import Transform, rpy_matrix
from earthcut.model.machine_file import StereoCamera

#: per camera (left, right): focal lengths as factors of the nominal one, principal point offsets [px at the
#: machine file's resolution], distortion (k1, k2, p1, p2, k3)
FOCAL = ((1.008, 1.006), (0.995, 0.996))
CENTRE = ((6.5, -4.0), (-5.0, 3.5))
DISTORTION = ((-0.110, 0.045, 0.0006, -0.0004, -0.008), (-0.095, 0.030, -0.0005, 0.0003, -0.004))
#: the right camera's mounting error: rotation (roll, pitch, yaw) [deg] and offset [m] in the left optical frame
RIGHT_RPY_DEG = (0.25, -0.35, 0.15)
RIGHT_OFFSET = (0.0021, -0.0015, 0.0012)


def true_rig(spec: StereoCamera, width: int | None = None, height: int | None = None) -> StereoRig:
    """The pair the simulator renders in raw mode, at ``width`` x ``height`` (default: the machine file's)."""
    width, height = width or spec.width, height or spec.height
    scale = width / spec.width
    focal = spec.focal_px * scale
    lenses = []
    for (kx, ky), (ox, oy), distortion in zip(FOCAL, CENTRE, DISTORTION):
        lenses.append(Lens(width, height, focal * kx, focal * ky, (width - 1) / 2.0 + ox * scale,
                           (height - 1) / 2.0 + oy * scale, distortion))
    roll, pitch, yaw = (math.radians(a) for a in RIGHT_RPY_DEG)
    # the right camera's pose in the left optical frame, then OpenCV's right-from-left
    right_in_left = Transform(rpy_matrix(roll, pitch, yaw), np.array([spec.baseline, 0.0, 0.0]) + RIGHT_OFFSET)
    return StereoRig(lenses[0], lenses[1], right_in_left.inverse())


__all__ = ["true_rig"]
