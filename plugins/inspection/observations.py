"""Image observations of 3D points by a sequence of rectified stereo pairs.

The currency between feature tracking (which produces them) and bundle adjustment
(which consumes them): one row per observation — which pair (``frame``), which
camera of the pair (``side``: 0 left, 1 right, the right camera ``baseline`` metres
along the left one's x axis), which point (``point``) and where (``uv``, pixels).
Stored as flat arrays so the solvers index and accumulate without Python loops.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

LEFT, RIGHT = 0, 1


@dataclass(frozen=True)
class Observations:
    """``M`` observations of ``n_points`` points in ``n_frames`` stereo pairs."""

    frame: IntArray  # (M,) index of the stereo pair
    side: IntArray  # (M,) LEFT or RIGHT camera of the pair
    point: IntArray  # (M,) index of the observed point
    uv: FloatArray  # (M, 2) pixel coordinates (rectified image)
    n_frames: int
    n_points: int

    def __post_init__(self) -> None:
        m = self.frame.shape[0]
        if not (self.side.shape == (m,) and self.point.shape == (m,) and self.uv.shape == (m, 2)):
            raise ValueError("frame, side, point and uv must describe the same observations")

    def __len__(self) -> int:
        return int(self.frame.shape[0])

    def subset(self, keep: NDArray[np.bool_]) -> "Observations":
        """The observations where ``keep`` is true (point indices unchanged)."""
        return Observations(self.frame[keep], self.side[keep], self.point[keep], self.uv[keep],
                            self.n_frames, self.n_points)

    def of_points(self, points: NDArray[np.int64]) -> tuple["Observations", IntArray]:
        """Observations of the chosen points only, renumbered ``0..len(points)-1``; also the old-to-new map."""
        remap = np.full(self.n_points, -1, dtype=np.int64)
        remap[points] = np.arange(points.size)
        keep = remap[self.point] >= 0
        sub = Observations(self.frame[keep], self.side[keep], remap[self.point[keep]], self.uv[keep],
                           self.n_frames, int(points.size))
        return sub, remap

    def counts(self) -> IntArray:
        """Observations per point."""
        return np.bincount(self.point, minlength=self.n_points)


__all__ = ["LEFT", "RIGHT", "Observations"]
