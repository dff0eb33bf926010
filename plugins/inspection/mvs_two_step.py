"""``mvs_two_step``: the paper's precise landscape inspection (section VII) as an inspection plugin.

A thin pipeline over its stages, each in its own module:

1. **Tracking** (:mod:`.tracking`): FAST corners, the strongest few hundred per image
   spread over it, tracked through the sweep with an affine KLT initialised from the
   real-time map and the kinematic poses; left-right matches; forward-backward,
   epipolar and residual checks.
2. **Two-step bundle adjustment** (:mod:`.ba`): step 1 corrects every pair's kinematic
   pose (with its prior) jointly with a sample of a few thousand well-seen points;
   step 2 fixes the poses and refines every tracked point, all at once. ``full_ba``
   runs the joint problem on every point instead, for comparison.
3. **Dense surface** (:mod:`.dense`, :mod:`.gridding`): disparity on the rectified
   pairs that together see every ROI cell ``dense_depth`` times (at most
   ``dense_pairs`` of them, :mod:`.views`), triangulated with the *refined* poses into
   the fine elevation grid, with per-cell statistics and a robust gate.
4. **Orthophoto** (:mod:`.plots`): the same pairs' grey levels, top-down.

The result carries the refined poses, the stage timings (``total_s`` is their sum: the
whole compute) and the BA's figures. On the simulator's Fig. 9 sweeps (12 pairs over
60 deg) the median |error| against the true terrain is 1.7-4 mm in about 2 s for
28 m^2 (``earthcut bench inspection``; docs/results.md).
"""

from __future__ import annotations

import time
from typing import ClassVar

import numpy as np

from . import gridding
from .ba import RigProblem, full_ba, two_step_ba
from .ba.rotation import log_so3
from .base import InspectionCapture, InspectionPlugin, Reconstruction, roi_grid
from .config import MultiViewStereoConfig  # re-exported: the settings live apart (config.py)
from .dense import dense_points
from .plots import orthophoto
from .tracking import track_sweep
from .views import choose_views, roi_samples, visibility


class MultiViewStereo(InspectionPlugin):
    """Multi-view stereo with two-step bundle adjustment over a swing sweep of stereo pairs."""

    name: ClassVar[str] = "mvs_two_step"
    Config: ClassVar[type[MultiViewStereoConfig]] = MultiViewStereoConfig
    config: MultiViewStereoConfig

    def reconstruct(self, capture: InspectionCapture) -> Reconstruction:
        c = self.config
        pairs = list(capture.pairs)
        if len(pairs) < 2:
            raise ValueError(f"multi-view stereo needs at least 2 stereo pairs, got {len(pairs)}")
        timings: dict[str, float] = {}
        clock = time.perf_counter()
        tracks = track_sweep(pairs, capture.prior, c.tracking)
        timings["tracking_s"] = time.perf_counter() - clock
        problem = RigProblem(pairs[0].intrinsics, pairs[0].baseline, [p.pose_prior for p in pairs],
                             tracks.observations, tracks.points, capture.pose_sigma)
        info: dict[str, float] = {"tracks": float(tracks.observations.n_points),
                                  "observations": float(len(tracks.observations))}
        if c.adjustment == "two_step":
            two = two_step_ba(problem, sample=c.sample_points, rng=np.random.default_rng(0), huber_px=c.huber_px)
            poses = two.poses
            timings["step1_s"], timings["step2_s"] = two.step1_s, two.step2_s
            info.update(ba_initial_cost=two.step1.initial_cost, ba_final_cost=two.step1.final_cost,
                        ba_iterations=float(two.step1.iterations))
        else:
            full = full_ba(problem, huber_px=c.huber_px)
            poses = full.poses
            timings["full_ba_s"] = full.time_s
            info.update(ba_initial_cost=full.initial_cost, ba_final_cost=full.final_cost,
                        ba_iterations=float(full.iterations))
        priors = np.stack([np.asarray(p.pose_prior.rotation) for p in pairs])
        refined = np.stack([np.asarray(q.rotation) for q in poses])
        correction = log_so3(np.einsum("nji,njk->nik", priors, refined))  # prior^T refined, per pair
        info["pose_correction_deg_max"] = float(np.degrees(np.linalg.norm(correction, axis=-1).max()))
        clock = time.perf_counter()
        grid = roi_grid(capture.roi, c.cell, c.margin)
        visible = visibility(pairs, poses, roi_samples(capture.roi, capture.prior))
        chosen = choose_views(visible, c.dense_pairs, depth=c.dense_depth)
        clouds = [dense_points(pairs[i], poses[i], capture.prior, c.dense) for i in chosen]
        points = np.concatenate([cloud.points for cloud in clouds]) if clouds else np.zeros((0, 3))
        timings["dense_s"] = time.perf_counter() - clock
        clock = time.perf_counter()
        result = gridding.grid_points(points, grid, poses, c.gridding, timings, info)
        timings["gridding_s"] = time.perf_counter() - clock
        clock = time.perf_counter()
        result.orthophoto = orthophoto(result, [pairs[i] for i in chosen], [poses[i] for i in chosen])
        timings["orthophoto_s"] = time.perf_counter() - clock
        timings["total_s"] = sum(v for k, v in timings.items() if k != "total_s")
        result.timings = timings
        result.info["dense_pairs"] = float(len(chosen))
        return result


__all__ = ["MultiViewStereo", "MultiViewStereoConfig"]
