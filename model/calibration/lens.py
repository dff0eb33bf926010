"""A camera's lens: pinhole intrinsics and OpenCV's radial-tangential distortion, in numpy.

The model is OpenCV's (``k1, k2, p1, p2, k3``): a point ``(x, y)`` on the normalised image
plane moves to ``x' = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)`` (and
likewise for ``y'``), then ``u = fx x' + cx``. Projecting is closed-form; the simulator's
ray caster needs the inverse (pixel -> ray), solved here by Newton's method to 1e-12 so the
rendered images follow exactly the distortion the calibration has to recover.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from earthcut.model.frames import Transform
from earthcut.model.messages import CameraIntrinsics

FloatArray = NDArray[np.float64]

NEWTON_STEPS = 20
TOLERANCE = 1e-12  # on the normalised image plane: 1e-9 px at a 1000 px focal length


@dataclass(frozen=True)
class Lens(CameraIntrinsics):
    """A camera's pinhole intrinsics (:class:`~earthcut.model.messages.CameraIntrinsics`: focal lengths and principal
    point [px]) with its distortion ``(k1, k2, p1, p2, k3)``: a raw camera, not a rectified one."""

    distortion: tuple[float, float, float, float, float] = field(default=(0.0, 0.0, 0.0, 0.0, 0.0))

    def coefficients(self) -> FloatArray:
        return np.asarray(self.distortion, dtype=float)

    def distort(self, xy: ArrayLike) -> FloatArray:
        """Normalised image points ``(..., 2)`` -> distorted normalised points."""
        p = np.asarray(xy, dtype=float)
        k1, k2, p1, p2, k3 = self.distortion
        x, y = p[..., 0], p[..., 1]
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        return np.stack([x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
                         y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y], axis=-1)

    def undistort(self, xy_distorted: ArrayLike) -> FloatArray:
        """Inverse of :meth:`distort` (Newton's method with the analytic Jacobian, vectorised)."""
        target = np.asarray(xy_distorted, dtype=float)
        if not any(self.distortion):
            return target.copy()
        k1, k2, p1, p2, k3 = self.distortion
        x, y = target[..., 0].copy(), target[..., 1].copy()
        for _ in range(NEWTON_STEPS):
            r2 = x * x + y * y
            radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)  # d radial / d r2
            fx_ = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) - target[..., 0]
            fy_ = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y - target[..., 1]
            a = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x  # d fx / dx
            b = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y  # d fx / dy == d fy / dx
            d = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x  # d fy / dy
            det = a * d - b * b
            step_x = (d * fx_ - b * fy_) / det
            step_y = (a * fy_ - b * fx_) / det
            x -= step_x
            y -= step_y
            if max(float(np.max(np.abs(step_x), initial=0.0)), float(np.max(np.abs(step_y), initial=0.0))) < TOLERANCE:
                break
        return np.stack([x, y], axis=-1)

    def project(self, points: ArrayLike) -> FloatArray:
        """Points ``(..., 3)`` in the optical frame (z forward) -> pixels ``(..., 2)``."""
        p = np.asarray(points, dtype=float)
        distorted = self.distort(p[..., :2] / p[..., 2:3])
        return np.stack([self.fx * distorted[..., 0] + self.cx, self.fy * distorted[..., 1] + self.cy], axis=-1)

    def rays(self, u: ArrayLike, v: ArrayLike) -> FloatArray:
        """Ray directions ``(..., 3)`` (z = 1, optical frame) through pixels ``(u, v)``."""
        u, v = np.asarray(u, dtype=float), np.asarray(v, dtype=float)
        xy = self.undistort(np.stack([(u - self.cx) / self.fx, (v - self.cy) / self.fy], axis=-1))
        return np.concatenate([xy, np.ones(xy.shape[:-1] + (1,))], axis=-1)


def pinhole(width: int, height: int, focal: float) -> Lens:
    """The ideal camera: one focal length, the principal point in the middle, no distortion."""
    return Lens(width, height, focal, focal, (width - 1) / 2.0, (height - 1) / 2.0)


@dataclass(frozen=True)
class StereoRig:
    """Two lenses and the transform between them: ``p_right = right_from_left.apply(p_left)`` (OpenCV's R, T)."""

    left: Lens
    right: Lens
    right_from_left: Transform

    def right_pose(self, left_pose: Transform) -> Transform:
        """The right optical frame's pose (-> site) from the left one's."""
        return left_pose @ self.right_from_left.inverse()

    @property
    def baseline(self) -> float:
        return float(np.linalg.norm(self.right_from_left.translation))


def nominal_rig(width: int, height: int, focal: float, baseline: float) -> StereoRig:
    """The data sheet's pair: two ideal lenses, the right camera ``baseline`` along the left one's x."""
    lens = pinhole(width, height, focal)
    return StereoRig(lens, lens, Transform(np.eye(3), np.array([-baseline, 0.0, 0.0])))


__all__ = ["Lens", "StereoRig", "nominal_rig", "pinhole"]
