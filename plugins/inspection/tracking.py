"""Feature tracks through an inspection sweep: the observations the bundle adjustment starts from.

Stages of :func:`track_sweep` (each a function of its own, so tests can step in between; all
re-exported here): the stages 1-5 and the assembly are in :mod:`.track_stages`, the checks of
6 in :mod:`.track_checks`, the camera geometry they share in :mod:`.track_geometry`:

1. **keyframes** — FAST corners (:mod:`.features`) in the left images of pairs
   about ``keyframe_step`` apart, the first and the last among them;
2. **stereo** — each corner's right-image match in its own pair: the disparity is
   predicted from the prior height map (the ray through the pixel meets the map)
   or, where there is no map, searched along the row by ZNCC at a coarse level; the
   affine KLT refines it and the checks below judge it; the accepted disparity gives
   the feature's 3D point (millimetres, far better than the prior map; where the
   match failed, the map's point if there is a map) and the stereo points of all
   keyframes give each feature a ground normal (plane through its nearest ones);
3. **prediction** — the point projected with the kinematic poses into the left and
   right image of every pair within ``max_span``; the initial affine of the patch
   is the Jacobian of the homography the local ground plane induces between the
   two views (a ground patch seen from two swing angles rotates and shears);
4. **pilot** — the poses are ~0.5 deg off, up to ~25 px of prediction error: a few
   of each keyframe's features are tracked into each pair with a deeper pyramid,
   and a RANSAC similarity from predicted to tracked positions corrects all of that
   pair's predictions (left and right: the rig is rigid), leaving a pixel or two;
5. **tracking** — the affine KLT (:mod:`.klt`) of every predicted track against the
   template from the feature's detection image (anchored, so tracks do not drift);
6. **checks** — KLT validity, residual, forward-backward (track back from the
   corrected back-prediction), a RANSAC fundamental matrix per keyframe and pair
   (the poses are too rough for an epipolar check of their own), and for the two
   images of one rectified pair the row (same image row) and the disparity
   (against the one the 3D point predicts).

Points are numbered per kept feature; their initial site coordinates are triangulated
from all kept observations with the kinematic poses (least-squares ray intersection).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from earthcut.model.grid import HeightMap
from earthcut.model.messages import StereoPair

from .config import TrackingConfig  # re-exported: the settings live apart (config.py)
from .klt import KltResult
from .observations import Observations
from .track_checks import CHECKS, Verdict, epipolar_inliers, judge, pair_checks
from .track_geometry import (intersect_heightmap, map_normals, pixel_rays, plane_jacobian, point_normals, project,
                             right_pose, triangulate_rays)
from .track_stages import (_RESULT_FIELDS, FeatureSet, Sweep, Tracks, assemble, attach_points, correct_predictions,
                           detect_keyframes, forward_backward, keyframes, predict_tracks, refine, run_klt,
                           stereo_tracks, track_levels)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class TrackResult:
    """The observations for the bundle adjustment, the points' initial positions and the counts.

    ``points[p]`` is point ``p`` in site coordinates triangulated with the kinematic
    pose priors; ``keyframe[p]`` the pair it was detected in. ``stats`` holds counts
    (``features``, ``tracks``, ``kept``, ``rejected_<check>``, ``points``,
    ``observations``), ``mean_track_length`` (pairs per point) and ``time_<stage>_s``.
    """

    observations: Observations
    points: FloatArray  # (P, 3)
    keyframe: IntArray  # (P,)
    stats: dict[str, float] = field(default_factory=dict)


def track_sweep(pairs: Sequence[StereoPair], prior: HeightMap | None,
                config: TrackingConfig | None = None) -> TrackResult:
    """Tracks of keyframe features through the sweep's pairs, checked, as bundle-adjustment observations."""
    config = config or TrackingConfig()
    stats: dict[str, float] = {}
    clock = time.perf_counter()
    start = clock

    def lap(name: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        stats[f"time_{name}_s"] = now - clock
        clock = now

    sweep = Sweep.build(pairs, config)
    lap("pyramids")
    feats = detect_keyframes(sweep, config)
    lap("detect")
    stereo = refine(sweep, feats, stereo_tracks(sweep, feats, prior, config), config)
    stereo_verdict = judge(sweep, feats, stereo, config, ("klt", "residual", "forward_backward", "row"))
    attach_points(sweep, feats, stereo, stereo_verdict.kept, config, prior)
    lap("stereo")
    tracks = predict_tracks(sweep, feats, config)
    lap("predict")
    tracks, corrected = correct_predictions(sweep, feats, tracks, config)
    lap("pilot")
    tracks = refine(sweep, feats, tracks, config)
    lap("track")
    verdict = judge(sweep, feats, tracks, config)
    lap("checks")
    # the stereo matches of the keyframes are observations too
    all_tracks = _concat(stereo, tracks)
    kept = np.concatenate([stereo_verdict.kept, verdict.kept])
    obs, points, kf = assemble(sweep, feats, all_tracks, kept, config.min_frames)
    lap("assemble")
    counts = verdict.counts()
    for name, value in stereo_verdict.counts().items():
        counts[name] += value
    key = np.unique(obs.point * obs.n_frames + obs.frame)
    stats.update({
        "features": float(len(feats)),
        "keyframes": float(len(np.unique(feats.frame))),
        "stereo_kept": float(stereo_verdict.kept.sum()),
        "tracks": float(len(all_tracks)),
        "kept": float(kept.sum()),
        **counts,
        "pilot_groups_corrected": float(corrected),
        "points": float(obs.n_points),
        "observations": float(len(obs)),
        "mean_track_length": float(key.size / max(obs.n_points, 1)),
        "mean_observations_per_point": float(len(obs) / max(obs.n_points, 1)),
    })
    stats["time_s"] = time.perf_counter() - start
    return TrackResult(obs, points, kf, stats)


def _concat(a: Tracks, b: Tracks) -> Tracks:
    assert a.result is not None and b.result is not None and a.fb_error is not None and b.fb_error is not None
    ra, rb = a.result, b.result
    result = KltResult(*(np.concatenate([getattr(ra, f), getattr(rb, f)]) for f in _RESULT_FIELDS))
    return Tracks(np.concatenate([a.feature, b.feature]), np.concatenate([a.frame, b.frame]),
                  np.concatenate([a.side, b.side]), np.concatenate([a.init, b.init]), None, result,
                  np.concatenate([a.fb_error, b.fb_error]))


__all__ = ["CHECKS", "FeatureSet", "Sweep", "TrackResult", "TrackingConfig", "Tracks", "Verdict", "assemble",
           "attach_points", "correct_predictions", "detect_keyframes", "epipolar_inliers", "forward_backward",
           "intersect_heightmap", "judge", "keyframes", "map_normals", "pair_checks", "pixel_rays", "plane_jacobian",
           "point_normals", "predict_tracks", "project", "refine", "right_pose", "run_klt", "stereo_tracks",
           "track_levels", "track_sweep", "triangulate_rays"]
