"""Feature-tracking benchmark: :func:`track_sweep` on a rendered sweep, and its KLT beside OpenCV's.

Scene: the paper's Fig. 9 smooth slope, 12 pairs over a 60 deg swing (``render_sweep``),
pose priors ~0.5 deg off; the prior map is the true ground on a 10 cm grid, 4 cm
high with 2 cm of noise. Truth of a track: the detection pixel's ray with the true
pose meets the true terrain, projected with the true pose of the other view.
Figures:

* ``tracking.sweep12_ms`` / ``_p99_ms``: one whole :func:`track_sweep` (with the map);
  ``tracking.sweep12_no_prior_ms`` without it; ``tracking.stage_<stage>_ms`` the stages
  of one run;
* ``tracking.median_px`` / ``p95_px`` / ``max_px``: error of the kept observations
  (detections excluded); ``tracking.points``, ``observations``, ``mean_track_length``
  (pairs per point), ``kept_share`` (of the track attempts);
* ``tracking.klt_ms``: the affine KLT alone on every predicted (pilot-corrected)
  track, one pyramid level; ``tracking.cv2_lk_ms``: ``cv2.calcOpticalFlowPyrLK`` on the
  same tracks from the same starting points (21 x 21, one level, one call per image
  pair), ``tracking.cv2_lk3_ms`` with three levels; ``tracking.klt_tracks`` their number;
* ``tracking.klt_median_px`` / ``_p95_px`` / ``_within_05px`` and the same for
  ``cv2_lk``: accuracy of all tracks each reports as found — the oblique views rotate
  and shear the patches, which a translation-only LK cannot follow.
"""

from __future__ import annotations

import cv2
import numpy as np

from earthcut.backends.sim.inspection_scene import render_sweep
from earthcut.bench import timed
from earthcut.bench._tracking_truth import feature_truth, observation_errors, project_true
from earthcut.model.grid import GridSpec, HeightMap
from earthcut.plugins.inspection import tracking as T

PAIRS = 12


def _cv2_lk(sweep: T.Sweep, feats: T.FeatureSet, tracks: T.Tracks, levels: int) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV's pyramidal LK on the same tracks and starting points, one call per (keyframe, image)."""
    uv = np.full((len(tracks), 2), np.nan)
    ok = np.zeros(len(tracks), bool)
    key = feats.frame[tracks.feature] * (2 * sweep.n_frames) + tracks.image
    for g in np.unique(key):
        rows = np.flatnonzero(key == g)
        kf, image = divmod(int(g), 2 * sweep.n_frames)
        pts, status, _ = cv2.calcOpticalFlowPyrLK(
            sweep.pairs[kf].left, sweep.pairs[image // 2].right if image % 2 else sweep.pairs[image // 2].left,
            feats.xy[tracks.feature[rows]].astype(np.float32), tracks.init[rows, :, 2].astype(np.float32).copy(),
            winSize=(21, 21), maxLevel=levels - 1, flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
            criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 10, 0.03))
        uv[rows] = pts
        ok[rows] = status.ravel() == 1
    return uv, ok


def run(quick: bool = False) -> dict[str, float]:
    scene = render_sweep("smooth_slope", pairs=PAIRS)
    grid = GridSpec.covering((1.0, 11.0), (-6.0, 6.0), 0.1)
    prior = HeightMap(grid, scene.true_grid(grid) + 0.04 + np.random.default_rng(0).normal(0.0, 0.02, grid.shape))
    repeats = 3 if quick else 10
    med, p99, _ = timed(lambda: T.track_sweep(scene.pairs, prior), repeats, warmup=1)
    med_none, _, _ = timed(lambda: T.track_sweep(scene.pairs, None), max(repeats // 2, 2), warmup=0)
    result = T.track_sweep(scene.pairs, prior)
    err, detection = observation_errors(scene, result)
    err = err[~detection]  # the detections themselves are exact by construction
    stats = result.stats
    figures = {
        "tracking.sweep12_ms": med,
        "tracking.sweep12_p99_ms": p99,
        "tracking.sweep12_no_prior_ms": med_none,
        **{f"tracking.stage_{k[5:-2]}_ms": v * 1e3 for k, v in stats.items()
           if k.startswith("time_") and k != "time_s"},
        "tracking.median_px": float(np.median(err)),
        "tracking.p95_px": float(np.percentile(err, 95)),
        "tracking.max_px": float(err.max()),
        "tracking.points": stats["points"],
        "tracking.observations": stats["observations"],
        "tracking.mean_track_length": stats["mean_track_length"],
        "tracking.kept_share": stats["kept"] / stats["tracks"],
    }
    # the KLT alone beside OpenCV's LK, on the same predicted tracks
    config = T.TrackingConfig()
    sweep = T.Sweep.build(scene.pairs, config)
    feats = T.detect_keyframes(sweep, config)
    stereo = T.refine(sweep, feats, T.stereo_tracks(sweep, feats, prior, config), config)
    kept = T.judge(sweep, feats, stereo, config, ("klt", "residual", "forward_backward", "row")).kept
    T.attach_points(sweep, feats, stereo, kept, config, prior)
    tracks, _ = T.correct_predictions(sweep, feats, T.predict_tracks(sweep, feats, config), config)
    truth = project_true(scene, feature_truth(scene, feats)[tracks.feature], tracks.frame, tracks.side)
    klt_ms, _, _ = timed(lambda: T.run_klt(sweep, feats, tracks, config.klt), repeats, warmup=1)
    cv_ms, _, _ = timed(lambda: _cv2_lk(sweep, feats, tracks, 1), repeats, warmup=1)
    cv3_ms, _, _ = timed(lambda: _cv2_lk(sweep, feats, tracks, 3), repeats, warmup=1)
    ours = T.run_klt(sweep, feats, tracks, config.klt)
    ours_ok = ours.valid & (ours.residual <= config.max_residual)
    cv_uv, cv_ok = _cv2_lk(sweep, feats, tracks, 1)
    for name, uv, ok in (("klt", ours.uv, ours_ok), ("cv2_lk", cv_uv, cv_ok)):
        e = np.linalg.norm(uv - truth, axis=1)[ok]
        figures[f"tracking.{name}_found_share"] = float(ok.mean())
        figures[f"tracking.{name}_median_px"] = float(np.median(e))
        figures[f"tracking.{name}_p95_px"] = float(np.percentile(e, 95))
        figures[f"tracking.{name}_within_05px"] = float(np.mean(e < 0.5))
    figures.update({"tracking.klt_ms": klt_ms, "tracking.cv2_lk_ms": cv_ms, "tracking.cv2_lk3_ms": cv3_ms,
                    "tracking.klt_tracks": float(len(tracks))})
    return figures
