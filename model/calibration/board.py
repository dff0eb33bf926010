"""The calibration target: one planar checkerboard, its geometry in its own frame.

Board frame: origin at the first inner corner, x along a row of ``cols`` inner corners,
y along a column of ``rows``, z into the board (out of its back), so a camera facing the
printed side sees it with z pointing away — OpenCV's convention for object points. The
squares run one beyond the inner corners on every side; a white ``border`` (the quiet
zone corner detectors need) surrounds them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class BoardSpec:
    """A checkerboard of ``rows`` x ``cols`` inner corners, squares of ``square`` m, a white ``border`` [m]."""

    rows: int = 7
    cols: int = 10
    square: float = 0.10
    border: float = 0.05

    def __post_init__(self) -> None:
        if self.rows < 2 or self.cols < 2:
            raise ValueError("a checkerboard needs at least 2 x 2 inner corners")
        if self.rows == self.cols:
            raise ValueError("use a board with different numbers of rows and columns: a square one's orientation "
                             "is ambiguous to the corner detector")
        if self.square <= 0 or self.border < 0:
            raise ValueError("square size must be positive and the border not negative")

    @property
    def pattern_size(self) -> tuple[int, int]:
        """OpenCV's ``patternSize``: (corners per row, corners per column)."""
        return (self.cols, self.rows)

    @property
    def corner_count(self) -> int:
        return self.rows * self.cols

    def object_points(self) -> FloatArray:
        """Inner corners ``(rows * cols, 3)`` in the board frame, row by row (OpenCV's order)."""
        j, i = np.meshgrid(np.arange(self.cols), np.arange(self.rows))
        return np.stack([j.ravel() * self.square, i.ravel() * self.square, np.zeros(j.size)], axis=-1)

    def extent(self) -> tuple[float, float, float, float]:
        """The board's outline (x0, x1, y0, y1) in its frame, border included [m]."""
        pad = self.square + self.border
        return (-pad, (self.cols - 1) * self.square + pad, -pad, (self.rows - 1) * self.square + pad)

    def centre(self) -> FloatArray:
        """The middle of the pattern in the board frame."""
        return np.array([(self.cols - 1) * self.square / 2.0, (self.rows - 1) * self.square / 2.0, 0.0])

    def outline(self) -> FloatArray:
        """The board's four outer corners ``(4, 3)`` in its frame."""
        x0, x1, y0, y1 = self.extent()
        return np.array([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]])

    @property
    def size(self) -> tuple[float, float]:
        """Width and height of the board [m] (border included)."""
        x0, x1, y0, y1 = self.extent()
        return (x1 - x0, y1 - y0)

    def describe(self) -> str:
        w, h = self.size
        return (f"{self.rows} x {self.cols} inner corners, {100 * self.square:.0f} cm squares, "
                f"{w:.2f} m x {h:.2f} m with its border")


__all__ = ["BoardSpec"]
