"""Dense-stereo benchmark: one pair's dense points beside plain SGBM, gridding, and the accuracy they buy.

Scene: the crater sweep of the paper's Fig. 9 (:func:`render_sweep`, 12 pairs of
1280 x 720), TRUE poses, the prior a 20 cm map 5 cm off; OpenCV on one thread.
Figures:

* ``dense.sgbm_ms`` / ``_p99_ms``: plain ``cv2.StereoSGBM`` over the same narrowed
  disparity range, its own sub-pixel only — the reference;
* ``dense.pair_ms`` / ``_p99_ms``: :func:`dense_points` whole (range from the prior,
  SGBM, sub-pixel refinement, masks, triangulation); ``dense.refine_ms`` the refinement
  alone; ``dense.points_per_pair`` what one pair gives (every 2nd pixel);
* ``dense.grid_ms`` / ``_p99_ms``: gridding four pairs' points (``dense.grid_points``
  of them) into the ROI's 3 cm grid;
* ``dense.median_abs_mm`` / ``dense.raw_median_abs_mm``: median |height - truth| over
  the ROI of the four pairs' grid, refined and with SGBM's own sub-pixel;
  ``dense.coverage`` the refined grid's share of the ROI.
"""

from __future__ import annotations

import cv2
import numpy as np

from earthcut.backends.sim.inspection_scene import render_sweep
from earthcut.bench import timed
from earthcut.model.grid import GridSpec, HeightMap
from earthcut.plugins.inspection.base import roi_grid
from earthcut.plugins.inspection.dense import (DenseSettings, dense_points, disparity_range, refine_disparity,
                                               sgbm_disparity)
from earthcut.plugins.inspection.evaluation import truth_stats
from earthcut.plugins.inspection.gridding import cell_stats, grid_points

PAIRS = (0, 4, 7, 11)


def run(quick: bool = False) -> dict[str, float]:
    repeats = 3 if quick else 15
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        return _figures(repeats)
    finally:
        cv2.setNumThreads(threads)


def _figures(repeats: int) -> dict[str, float]:
    scene = render_sweep("crater", pairs=12)
    coarse = GridSpec.covering((1.0, 11.0), (-6.0, 6.0), 0.2)
    prior = HeightMap(coarse, scene.true_grid(coarse) + 0.05)
    pair, pose = scene.pairs[PAIRS[1]], scene.true_poses[PAIRS[1]]
    figures: dict[str, float] = {}
    search = disparity_range(pair, pose, prior)
    figures["dense.sgbm_ms"], figures["dense.sgbm_p99_ms"], _ = timed(
        lambda: sgbm_disparity(pair.left, pair.right, search), repeats)
    figures["dense.pair_ms"], figures["dense.pair_p99_ms"], _ = timed(lambda: dense_points(pair, pose, prior),
                                                                      repeats)
    raw = sgbm_disparity(pair.left, pair.right, search)
    figures["dense.refine_ms"] = timed(lambda: refine_disparity(pair.left, pair.right, raw), repeats)[0]

    clouds = {refine: [dense_points(scene.pairs[i], scene.true_poses[i], prior, DenseSettings(refine=refine))
                       for i in PAIRS] for refine in (True, False)}
    figures["dense.points_per_pair"] = float(np.mean([len(c.points) for c in clouds[True]]))
    points = np.concatenate([c.points for c in clouds[True]])
    grid = roi_grid(scene.roi, 0.03, 0.2)
    figures["dense.grid_points"] = float(len(points))
    figures["dense.grid_ms"], figures["dense.grid_p99_ms"], _ = timed(lambda: cell_stats(points, grid), repeats)

    for refine, key in ((True, "dense.median_abs_mm"), (False, "dense.raw_median_abs_mm")):
        cloud = np.concatenate([c.points for c in clouds[refine]])
        stats = truth_stats(grid_points(cloud, grid), scene.true_heights, scene.roi)
        figures[key] = 1e3 * stats.median_abs
        if refine:
            figures["dense.coverage"] = stats.coverage
    return figures
