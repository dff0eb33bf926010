"""FAST corners for the inspection tracker: strongest first, spread over the image, clear of the edges."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from earthcut.backends.sim import texture
from earthcut.plugins.inspection.features import FeatureConfig, bucket, detect


@pytest.fixture(scope="module")
def soil() -> np.ndarray:
    """720 x 1280 of the sim's soil texture."""
    tile = texture.soil_tile()
    return np.ascontiguousarray(np.tile(tile, (1, 2))[:720, :1280])


def test_strongest_corners_spread_over_the_image(soil):
    config = FeatureConfig()
    found = detect(soil, config)
    assert len(found) == config.count
    assert np.all(np.diff(found.score) <= 0)  # best first
    cells = (found.xy[:, 1] // config.cell) * 100 + found.xy[:, 0] // config.cell
    assert np.unique(cells).size == len(found)  # one per cell
    # the kept corners cover the image: every 160 x 160 block has some
    blocks = np.unique((found.xy[:, 1] // 160) * 10 + found.xy[:, 0] // 160)
    assert blocks.size == (720 // 160 + 1) * (1280 // 160)
    b = config.border
    assert found.xy.min() >= b and found.xy[:, 0].max() < 1280 - b and found.xy[:, 1].max() < 720 - b
    # they are the best of their cells: FAST's own responses, strongest first
    fast = cv2.FastFeatureDetector_create(threshold=config.threshold)
    corners = fast.detect(soil)
    pts = cv2.KeyPoint_convert(corners)
    inner = (pts.min(axis=1) >= b) & (pts[:, 0] < 1280 - b) & (pts[:, 1] < 720 - b)
    assert found.score[0] == np.array([k.response for k in corners])[inner].max()


def test_void_pixels_are_avoided(soil):
    image = soil.copy()
    image[:, 900:] = 0  # off the ground (the renderer's holes)
    config = FeatureConfig()
    found = detect(image, config)
    assert len(found) > 200
    assert found.xy[:, 0].max() < 900 - config.void_margin


def test_low_contrast_lowers_the_threshold(soil):
    dull = (soil.astype(np.float32) * 0.25 + 90).astype(np.uint8)
    found = detect(dull, FeatureConfig(count=300))
    assert len(found) == 300
    assert found.score.min() < FeatureConfig().threshold


def test_bucket_keeps_the_best_per_cell():
    xy = np.array([[5, 5], [6, 6], [15, 5], [16, 6], [25, 25]], float)
    score = np.array([1.0, 3.0, 2.0, 0.5, 9.0])
    keep = bucket(xy, score, (40, 40), cell=10, per_cell=1, count=10)
    assert list(keep) == [4, 1, 2]  # best first; one per cell
    keep2 = bucket(xy, score, (40, 40), cell=10, per_cell=2, count=3)
    assert list(keep2) == [4, 1, 2]
    assert bucket(np.zeros((0, 2)), np.zeros(0), (40, 40), 10, 1, 5).size == 0
