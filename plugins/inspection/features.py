"""FAST corners for the inspection tracker: the strongest few hundred, spread over the image.

The bundle adjustment wants features everywhere in the view (poses are pinned by
the spread, not by the count), so the corners are bucketed on a grid and only the
best-scoring ``per_cell`` of each cell compete for the ``count`` kept. Corners
within ``border`` of the image edge (the tracker's window would leave the image)
or next to areas of value 0 (off the ground, or the renderer's holes) are skipped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from earthcut.model.lazy import lazy_module

from .config import FeatureConfig  # re-exported: the settings live apart (config.py)

cv2 = lazy_module("cv2")  # imported on first use: a mission check never loads it (model/lazy.py)

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Features:
    """Detected corners: pixel positions (integer-valued, x right, y down) and FAST scores, best first."""

    xy: FloatArray  # (N, 2)
    score: FloatArray  # (N,)

    def __len__(self) -> int:
        return int(self.score.shape[0])


def _mask(image: NDArray[np.uint8], config: FeatureConfig) -> NDArray[np.uint8]:
    """Where corners may be: inside the border and away from zero-valued (void) pixels."""
    h, w = image.shape
    mask = np.zeros((h, w), np.uint8)
    b = config.border
    mask[b:h - b, b:w - b] = 255
    zero = (image == 0).astype(np.uint8)
    if zero.any():
        void = cv2.erode(zero, np.ones((5, 5), np.uint8))  # areas, not the odd black pixel of a dark pebble
        if void.any():
            size = 2 * config.void_margin + 5
            mask[cv2.dilate(void, np.ones((size, size), np.uint8)) > 0] = 0
    return mask


def bucket(xy: FloatArray, score: FloatArray, shape: tuple[int, int], cell: int, per_cell: int,
           count: int) -> NDArray[np.intp]:
    """Indices of the corners kept: the best ``per_cell`` of each grid cell, then the best ``count`` of those."""
    if score.size == 0:
        return np.zeros(0, np.intp)
    cols = -(-shape[1] // cell)
    cell_id = (xy[:, 1] // cell).astype(np.intp) * cols + (xy[:, 0] // cell).astype(np.intp)
    order = np.lexsort((-score, cell_id))  # by cell, best first within a cell
    sorted_cells = cell_id[order]
    first = np.searchsorted(sorted_cells, sorted_cells, side="left")
    rank = np.arange(order.size) - first
    kept = order[rank < per_cell]
    return kept[np.argsort(-score[kept], kind="stable")[:count]]


def detect(image: NDArray[np.uint8], config: FeatureConfig | None = None) -> Features:
    """FAST corners of a grey image, bucketed over the image, best first."""
    config = config or FeatureConfig()
    mask = _mask(image, config)
    threshold = config.threshold
    while True:
        fast = cv2.FastFeatureDetector_create(threshold=threshold, nonmaxSuppression=True)
        keypoints = fast.detect(image, mask)
        if len(keypoints) >= 4 * config.count or threshold // 2 < config.min_threshold:
            break
        threshold //= 2
    if not keypoints:
        return Features(np.zeros((0, 2)), np.zeros(0))
    xy = cv2.KeyPoint_convert(keypoints).astype(float)
    score = np.fromiter((k.response for k in keypoints), float, len(keypoints))  # no vectorised accessor
    keep = bucket(xy, score, image.shape, config.cell, config.per_cell, config.count)
    return Features(xy[keep], score[keep])


__all__ = ["FeatureConfig", "Features", "bucket", "detect"]
