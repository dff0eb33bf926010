"""Rigid transforms and the frames every part of earthcut shares.

Frames (all right-handed, z up):

* **site** — the world: x forward from the first base location, z up.
* **base** — the crawler: origin on the swing axis at track-bottom level.
* **cabin** — the upper structure after the swing rotation about the base z axis;
  the arm moves in the cabin x-z plane (the *excavation plane*, coordinates
  ``(r, z)`` = radial distance from the swing axis and height above track bottom).
* link frames **boom**, **stick**, **bucket** — origin at the link's proximal pin,
  x toward the distal pin (or the cutting edge for the bucket), z in the arm plane
  perpendicular to x, y along the cabin y axis.

Everything here broadcasts over leading axes so that many poses are handled at once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def rot_x(angle: ArrayLike) -> FloatArray:
    """Rotation matrices about x, shape ``angle.shape + (3, 3)``."""
    a = np.asarray(angle, dtype=float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def rot_y(angle: ArrayLike) -> FloatArray:
    """Rotation matrices about y, shape ``angle.shape + (3, 3)``."""
    a = np.asarray(angle, dtype=float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def rot_z(angle: ArrayLike) -> FloatArray:
    """Rotation matrices about z, shape ``angle.shape + (3, 3)``."""
    a = np.asarray(angle, dtype=float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def rpy_matrix(roll: ArrayLike, pitch: ArrayLike, yaw: ArrayLike) -> FloatArray:
    """URDF convention: R = Rz(yaw) Ry(pitch) Rx(roll) (fixed-axis x, y, z)."""
    return rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)


def matrix_rpy(rotation: ArrayLike) -> FloatArray:
    """Inverse of :func:`rpy_matrix` (roll, pitch, yaw), away from pitch = +-90 deg."""
    r = np.asarray(rotation, dtype=float)
    pitch = np.arcsin(np.clip(-r[..., 2, 0], -1.0, 1.0))
    roll = np.arctan2(r[..., 2, 1], r[..., 2, 2])
    yaw = np.arctan2(r[..., 1, 0], r[..., 0, 0])
    return np.stack([roll, pitch, yaw], -1)


def wrap_angle(angle: ArrayLike) -> FloatArray:
    """Angles wrapped into [-pi, pi)."""
    return (np.asarray(angle, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


@dataclass(frozen=True)
class Transform:
    """A rigid transform (possibly a batch): ``p_parent = rotation @ p_child + translation``."""

    rotation: FloatArray  # (..., 3, 3)
    translation: FloatArray  # (..., 3)

    @staticmethod
    def from_xyz_rpy(xyz: ArrayLike, rpy: ArrayLike = (0.0, 0.0, 0.0)) -> "Transform":
        roll, pitch, yaw = np.asarray(rpy, dtype=float)
        return Transform(rpy_matrix(roll, pitch, yaw), np.asarray(xyz, dtype=float))

    def __matmul__(self, other: "Transform") -> "Transform":
        """Composition: ``(a @ b).apply(p) == a.apply(b.apply(p))``."""
        rotation = self.rotation @ other.rotation
        translation = np.einsum("...ij,...j->...i", self.rotation, other.translation) + self.translation
        return Transform(rotation, translation)

    def apply(self, points: ArrayLike) -> FloatArray:
        """Transform points ``(..., 3)``; a single transform broadcasts over any batch of points."""
        p = np.asarray(points, dtype=float)
        if self.rotation.ndim == 2:
            return p @ self.rotation.T + self.translation
        return np.einsum("...ij,...j->...i", self.rotation, p) + self.translation

    def inverse(self) -> "Transform":
        rt = np.swapaxes(self.rotation, -1, -2)
        return Transform(rt, -np.einsum("...ij,...j->...i", rt, self.translation))

    def matrix(self) -> FloatArray:
        """Homogeneous 4x4 matrix (or a batch of them)."""
        shape = self.translation.shape[:-1]
        m = np.zeros(shape + (4, 4))
        m[..., :3, :3] = self.rotation
        m[..., :3, 3] = self.translation
        m[..., 3, 3] = 1.0
        return m

    def __getitem__(self, index: object) -> "Transform":
        return Transform(self.rotation[index], self.translation[index])


@dataclass(frozen=True)
class BasePose:
    """Pose of the crawler on the site: position of the swing axis at track bottom, heading, and tilt.

    ``roll`` and ``pitch`` are the crawler's tilt on the ground it stands on (URDF order:
    ``R = Rz(yaw) Ry(pitch) Rx(roll)``), as the cabin IMU measures it; 2 deg of tilt moves the
    bucket 24 cm at 7 m reach, so every pose carries it.
    """

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    yaw: float = 0.0  # radians, about site z
    roll: float = 0.0  # radians, about the crawler's x (forward) axis
    pitch: float = 0.0  # radians, about its y axis (positive: nose down)

    @property
    def level(self) -> bool:
        return self.roll == 0.0 and self.pitch == 0.0

    def rotation(self) -> FloatArray:
        """Base frame -> site frame rotation (3, 3)."""
        return rot_z(self.yaw) if self.level else rpy_matrix(self.roll, self.pitch, self.yaw)

    def tilt(self) -> FloatArray:
        """The tilt alone, ``Ry(pitch) Rx(roll)`` (identity on level ground)."""
        return np.eye(3) if self.level else rot_y(self.pitch) @ rot_x(self.roll)

    def transform(self) -> Transform:
        return Transform(self.rotation(), np.array([self.x, self.y, self.z]))
