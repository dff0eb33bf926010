"""The rectified stereo rig's camera model, batched over observations.

A pair's left camera has pose ``(R, c)`` (optical frame -> site, centre in site);
the right camera sits ``baseline`` metres along the left one's x axis with the same
orientation, so a site point ``X`` is ``R^T (X - c) - side * baseline * e_x`` in the
observing camera's frame and projects to ``(fx x / z + cx, fy y / z + cy)``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from earthcut.model.frames import Transform
from earthcut.model.messages import CameraIntrinsics

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

MIN_DEPTH = 1e-6  # m: depths are clamped here so a point behind a camera gives a large, finite residual


def stack_poses(poses: Sequence[Transform] | Transform) -> tuple[FloatArray, FloatArray]:
    """Rotations ``(N, 3, 3)`` and centres ``(N, 3)`` of a list of poses (or of one batched Transform)."""
    if isinstance(poses, Transform):
        rotation = np.asarray(poses.rotation, dtype=float)
        if rotation.ndim == 3:
            return rotation, np.asarray(poses.translation, dtype=float)
        poses = [poses]
    if len(poses) == 0:
        return np.zeros((0, 3, 3)), np.zeros((0, 3))
    return (np.stack([np.asarray(p.rotation, dtype=float) for p in poses]),
            np.stack([np.asarray(p.translation, dtype=float) for p in poses]))


def to_camera(rotation: FloatArray, centre: FloatArray, frame: IntArray, side: IntArray, baseline: float,
              points: FloatArray) -> FloatArray:
    """Each observed point ``(M, 3)`` in the frame of the camera (left or right) that observed it."""
    xs = np.einsum("mji,mj->mi", rotation[frame], points - centre[frame])
    xs[:, 0] -= baseline * side
    return xs


def pixels(intrinsics: CameraIntrinsics, xs: FloatArray) -> FloatArray:
    """Pixel coordinates ``(M, 2)`` of camera-frame points ``(M, 3)``."""
    inv_z = 1.0 / np.maximum(xs[:, 2], MIN_DEPTH)
    return np.stack([intrinsics.fx * xs[:, 0] * inv_z + intrinsics.cx,
                     intrinsics.fy * xs[:, 1] * inv_z + intrinsics.cy], axis=-1)


def pixel_jacobian(intrinsics: CameraIntrinsics, xs: FloatArray) -> FloatArray:
    """``d pixel / d xs``, ``(M, 2, 3)``."""
    inv_z = 1.0 / np.maximum(xs[:, 2], MIN_DEPTH)
    jac = np.zeros((xs.shape[0], 2, 3))
    jac[:, 0, 0] = intrinsics.fx * inv_z
    jac[:, 1, 1] = intrinsics.fy * inv_z
    jac[:, 0, 2] = -intrinsics.fx * xs[:, 0] * inv_z * inv_z
    jac[:, 1, 2] = -intrinsics.fy * xs[:, 1] * inv_z * inv_z
    return jac


__all__ = ["MIN_DEPTH", "pixel_jacobian", "pixels", "stack_poses", "to_camera"]
