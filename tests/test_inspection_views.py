"""Choosing the stereo pairs the dense surface is matched in."""

from __future__ import annotations

import numpy as np

from earthcut.backends.sim.inspection_scene import render_sweep
from earthcut.plugins.inspection.views import choose_views, roi_samples, visibility


def test_coverage_comes_before_depth():
    # 5 pairs over 10 samples: pairs 1 and 2 see the same middle six, 0 and 4 the flanks
    visible = np.zeros((5, 10), dtype=bool)
    visible[0, :3] = True
    visible[1, 2:8] = visible[2, 2:8] = True
    visible[3, 3:6] = True
    visible[4, 7:] = True
    chosen = choose_views(visible, 3, depth=2)
    assert 0 in chosen and 4 in chosen  # the flanks, before a second look at the middle
    assert np.all(visible[chosen].any(axis=0))


def test_depth_fills_up_once_all_is_covered_and_stops_when_nothing_is_needed():
    visible = np.zeros((4, 6), dtype=bool)
    visible[0] = True  # sees everything
    visible[1, :3] = True
    visible[2, 3:] = True
    assert choose_views(visible, 3, depth=2) == [0, 1, 2]
    assert choose_views(visible, 3, depth=1) == [0]  # one view is all it needs


def test_the_chosen_pairs_of_a_sweep_see_its_roi():
    scene = render_sweep("flat", pairs=6)
    samples = roi_samples(scene.roi)
    visible = visibility(scene.pairs, scene.true_poses, samples)
    chosen = choose_views(visible, 3, depth=2)
    assert visible[chosen].any(axis=0).mean() > 0.99
    # an independent check of the visibility: project a sample seen by the first chosen pair by hand
    pair, pose = scene.pairs[chosen[0]], scene.true_poses[chosen[0]]
    seen = samples[visible[chosen[0]]][0]
    local = pose.rotation.T @ (seen - pose.translation)
    k = pair.intrinsics
    u, v = k.fx * local[0] / local[2] + k.cx, k.fy * local[1] / local[2] + k.cy
    assert local[2] > 0 and 0 <= u <= k.width - 1 and 0 <= v <= k.height - 1
