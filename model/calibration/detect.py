"""Finding the checkerboard's inner corners in an image, to sub-pixel accuracy (OpenCV).

``cv2.findChessboardCorners`` finds the grid, ``cv2.cornerSubPix`` refines each corner to
the saddle point of the grey levels; on the simulator's images this is 0.05-0.07 px from
the true projection (``findChessboardCornersSB`` is as close but biased by ~0.02 px and
eight times slower). The detector may return the grid starting from either end (a 180 deg
turn of the board maps the grid onto itself), so :func:`match_order` puts a right image's
corners in the order of the left one's before the pair is used together.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from earthcut.model.lazy import lazy_module

from .board import BoardSpec

cv2 = lazy_module("cv2")

FloatArray = NDArray[np.float64]

SUBPIX_CRITERIA = (3, 60, 1e-4)  # cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, iterations, px
MAX_WINDOW = 11  # px, half size of cornerSubPix's window at most
MIN_WINDOW = 3


def find_corners(image: NDArray[np.uint8], board: BoardSpec) -> FloatArray | None:
    """The board's inner corners ``(rows * cols, 2)`` [px] in a grey image, or None where the whole board is not
    seen (partly out of view, hidden, too small or blurred)."""
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    found, corners = cv2.findChessboardCorners(image, board.pattern_size, flags=flags)
    if not found or corners is None or len(corners) != board.corner_count:
        return None
    grid = corners.reshape(board.rows, board.cols, 2)
    spacing = min(np.linalg.norm(np.diff(grid, axis=0), axis=-1).min(),
                  np.linalg.norm(np.diff(grid, axis=1), axis=-1).min())
    half = int(np.clip(0.4 * spacing, MIN_WINDOW, MAX_WINDOW))  # the window stays inside the corner's squares
    refined = cv2.cornerSubPix(image, corners.astype(np.float32), (half, half), (-1, -1), SUBPIX_CRITERIA)
    return refined.reshape(-1, 2).astype(float)


def canonical_order(corners: FloatArray) -> FloatArray:
    """The corners starting at the end nearer the image's top left (the grid's two readings, one kept)."""
    return corners if corners[0].sum() <= corners[-1].sum() else corners[::-1].copy()


def match_order(reference: FloatArray, corners: FloatArray) -> FloatArray:
    """``corners`` in the order of ``reference`` (the same board in the other camera of a pair): the reading whose
    offsets from the reference are the most uniform (a stereo pair's disparity varies slowly over the board)."""
    same = corners - reference
    turned = corners[::-1] - reference
    spread = lambda d: float(np.linalg.norm(d - np.median(d, axis=0), axis=1).mean())  # noqa: E731
    return corners if spread(same) <= spread(turned) else corners[::-1].copy()


__all__ = ["canonical_order", "find_corners", "match_order"]
