"""A raw stereo pair made rectified with its calibrated lenses and right camera's pose (OpenCV's ``stereoRectify``).

The inspection works on rectified pairs (:class:`~earthcut.model.messages.StereoPair`: one pinhole camera model,
the right camera ``baseline`` along the left one's x axis). A calibration file gives each lens's intrinsics and
distortion and the right camera's true pose (:class:`.lens.StereoRig`); :class:`Rectification` turns a raw pair of
that rig into such a pair:

- both images are undistorted and turned onto a common image plane (``cv2.stereoRectify`` with zero disparity at
  infinity, ``alpha`` 0: every rectified pixel sees the scene; ``cv2.initUndistortRectifyMap``, ``cv2.remap``
  bilinear; the maps are made once per image size);
- the pair's intrinsics become the rectified camera's (``P1``) and its baseline the right camera's distance
  (``-P2[0, 3] / P2[0, 0]``);
- its pose prior turns by the left camera's rectifying rotation: ``site <- rectified = site <- left @ R1^T``.

Lenses calibrated at another image size are scaled to the pair's (pixel centres kept: ``c' = (c + 0.5) s - 0.5``).
OpenCV is imported on first use.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from earthcut.model.frames import Transform
from earthcut.model.lazy import lazy_module
from earthcut.model.messages import CameraIntrinsics, StereoPair

from .lens import Lens, StereoRig

cv2 = lazy_module("cv2")


def scaled_lens(lens: Lens, width: int, height: int) -> Lens:
    """``lens`` for images of ``width`` x ``height`` (the same field of view; distortion is in normalised units)."""
    if (lens.width, lens.height) == (width, height):
        return lens
    sx, sy = width / lens.width, height / lens.height
    if abs(sx / sy - 1.0) > 0.01:
        raise ValueError(f"a lens calibrated at {lens.width} x {lens.height} does not describe {width} x {height} "
                         f"images (another aspect ratio: another crop of the sensor)")
    return Lens(width, height, lens.fx * sx, lens.fy * sy, (lens.cx + 0.5) * sx - 0.5, (lens.cy + 0.5) * sy - 0.5,
                lens.distortion)


@dataclass(frozen=True)
class Rectification:
    """The rectifying maps of one rig at one image size, and what they make of a pair's camera model."""

    intrinsics: CameraIntrinsics  # the rectified camera (both sides)
    baseline: float  # m, the right rectified camera along the left one's x axis
    left_from_rectified: Transform  # rotation only: rectified left optical frame -> raw left optical frame
    maps: tuple[tuple[NDArray[np.float32], NDArray[np.float32]], tuple[NDArray[np.float32], NDArray[np.float32]]]

    @classmethod
    def of(cls, rig: StereoRig, width: int, height: int) -> "Rectification":
        left, right = scaled_lens(rig.left, width, height), scaled_lens(rig.right, width, height)
        k1, k2 = left.matrix(), right.matrix()
        d1, d2 = left.coefficients(), right.coefficients()
        rotation = np.asarray(rig.right_from_left.rotation, dtype=float)
        translation = np.asarray(rig.right_from_left.translation, dtype=float).reshape(3, 1)
        r1, r2, p1, p2, *_ = cv2.stereoRectify(k1, d1, k2, d2, (width, height), rotation, translation,
                                               flags=cv2.CALIB_ZERO_DISPARITY, alpha=0.0)
        maps = tuple(cv2.initUndistortRectifyMap(k, d, r, p, (width, height), cv2.CV_32FC1)
                     for k, d, r, p in ((k1, d1, r1, p1), (k2, d2, r2, p2)))
        intrinsics = CameraIntrinsics(width, height, float(p1[0, 0]), float(p1[1, 1]), float(p1[0, 2]),
                                      float(p1[1, 2]))
        baseline = float(-p2[0, 3] / p2[0, 0])
        return cls(intrinsics, baseline, Transform(np.asarray(r1, dtype=float).T, np.zeros(3)), maps)  # type: ignore[arg-type]

    def images(self, left: NDArray[np.uint8], right: NDArray[np.uint8]) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
        """The rectified images of a raw pair."""
        return tuple(cv2.remap(image, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
                     for image, (mx, my) in zip((left, right), self.maps))  # type: ignore[return-value]

    def pair(self, pair: StereoPair) -> StereoPair:
        """``pair`` (raw images, its pose prior the raw left camera's) rectified: images, intrinsics, baseline and
        the prior of the rectified left camera."""
        left, right = self.images(pair.left, pair.right)
        return dataclasses.replace(pair, left=left, right=right, intrinsics=self.intrinsics, baseline=self.baseline,
                                   pose_prior=pair.pose_prior @ self.left_from_rectified)


class Rectifiers:
    """One :class:`Rectification` per rig and image size, made when first asked for."""

    def __init__(self) -> None:
        self._made: dict[tuple[int, int, int], tuple[StereoRig, Rectification]] = {}

    def get(self, rig: StereoRig, width: int, height: int) -> Rectification:
        key = (id(rig), int(width), int(height))
        found = self._made.get(key)
        if found is None or found[0] is not rig:
            found = (rig, Rectification.of(rig, int(width), int(height)))
            self._made[key] = found
        return found[1]


__all__ = ["Rectification", "Rectifiers", "scaled_lens"]
