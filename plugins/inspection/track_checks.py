"""The rejection checks of refined tracks: each track is dropped by the first check it fails.

In :data:`CHECKS` order: KLT validity, residual, forward-backward, a RANSAC
fundamental matrix per keyframe and pair (:func:`epipolar_inliers`; the poses are too
rough for an epipolar check of their own), and for the two images of one rectified
pair the row and the disparity (:func:`pair_checks`). :func:`judge` runs them and
returns a :class:`Verdict`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from .observations import LEFT, RIGHT
from .track_geometry import project
from .track_stages import FeatureSet, Sweep, Tracks

from earthcut.model.lazy import lazy_module

cv2 = lazy_module("cv2")  # imported on first use: a mission check never loads it (model/lazy.py)

if TYPE_CHECKING:
    from .tracking import TrackingConfig

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


CHECKS = ("klt", "residual", "forward_backward", "epipolar", "row", "disparity")


def epipolar_inliers(src: FloatArray, dst: FloatArray, group: IntArray, threshold: float, min_tracks: int) -> BoolArray:
    """RANSAC fundamental-matrix inliers of correspondences ``src -> dst``, one model per ``group``."""
    keep = np.ones(src.shape[0], bool)
    for g in np.unique(group):
        rows = np.flatnonzero(group == g)
        if rows.size < min_tracks:
            continue
        f, mask = cv2.findFundamentalMat(src[rows].astype(np.float32), dst[rows].astype(np.float32),
                                         cv2.FM_RANSAC, threshold, 0.999, 2000)
        if f is None or mask is None:
            continue
        keep[rows] = mask.ravel().astype(bool)
    return keep


def pair_checks(feature: IntArray, frame: IntArray, side: IntArray, uv: FloatArray, alive: BoolArray,
                predicted_disparity: FloatArray, row_threshold: float,
                disparity_threshold: float) -> tuple[BoolArray, BoolArray]:
    """Row and disparity checks of the left/right observation pairs; rows that fail each (both sides drop).

    Observations without their partner in the same pair pass (nothing to compare).
    ``predicted_disparity`` is per row (NaN: no prediction, the check passes).
    """
    key = feature * (frame.max(initial=0) + 1) + frame
    rows = np.flatnonzero(alive)
    order = rows[np.lexsort((side[rows], key[rows]))]
    k = key[order]
    pair = np.flatnonzero((k[1:] == k[:-1]) & (side[order[:-1]] == LEFT) & (side[order[1:]] == RIGHT))
    li, ri = order[pair], order[pair + 1]
    bad_row = np.zeros(feature.size, bool)
    bad_disp = np.zeros(feature.size, bool)
    row_err = np.abs(uv[li, 1] - uv[ri, 1])
    disp = uv[li, 0] - uv[ri, 0]
    disp_err = np.abs(disp - predicted_disparity[li])
    r = row_err > row_threshold
    d = ~r & (disp_err > disparity_threshold)  # NaN predictions compare False: pass
    bad_row[li[r]] = bad_row[ri[r]] = True
    bad_disp[li[d]] = bad_disp[ri[d]] = True
    return bad_row, bad_disp


@dataclass
class Verdict:
    """Per track, the first check it failed (``""`` = kept)."""

    reason: NDArray[np.str_]

    @property
    def kept(self) -> BoolArray:
        return self.reason == ""

    def fail(self, rows: BoolArray, name: str) -> None:
        self.reason[rows & self.kept] = name

    def counts(self) -> dict[str, float]:
        return {f"rejected_{c}": float(np.sum(self.reason == c)) for c in CHECKS}


def judge(sweep: Sweep, feats: FeatureSet, tracks: Tracks, config: TrackingConfig,
          checks: Sequence[str] = CHECKS) -> Verdict:
    """Run the rejection ``checks`` (in :data:`CHECKS` order) on refined tracks."""
    assert tracks.result is not None and tracks.fb_error is not None
    r = tracks.result
    verdict = Verdict(np.full(len(tracks), "", dtype="<U16"))
    if "klt" in checks:
        verdict.fail(~r.valid, "klt")
    if "residual" in checks:
        verdict.fail(~(r.residual <= config.max_residual), "residual")
    if "forward_backward" in checks:
        verdict.fail(~(tracks.fb_error <= config.fb_threshold), "forward_backward")
    kf = feats.frame[tracks.feature]
    if "epipolar" in checks:
        alive = verdict.kept & (tracks.frame != kf)
        rows = np.flatnonzero(alive)
        group = (kf[rows] * sweep.n_frames + tracks.frame[rows]) * 2 + tracks.side[rows]
        inl = epipolar_inliers(feats.xy[tracks.feature[rows]], r.uv[rows], group, config.epipolar_threshold,
                               config.epipolar_min_tracks)
        bad = np.zeros(len(tracks), bool)
        bad[rows[~inl]] = True
        verdict.fail(bad, "epipolar")
    if "row" in checks or "disparity" in checks:
        # the keyframe's own left observation is the detection pixel: add it as a pseudo-track
        feature = np.concatenate([tracks.feature, np.arange(len(feats))])
        frame = np.concatenate([tracks.frame, feats.frame])
        side = np.concatenate([tracks.side, np.full(len(feats), LEFT)])
        uv = np.concatenate([r.uv, feats.xy])
        alive = np.concatenate([verdict.kept, np.ones(len(feats), bool)])
        predicted = _predicted_disparity(sweep, feats, feature, frame)
        bad_row, bad_disp = pair_checks(feature, frame, side, uv, alive, predicted, config.row_threshold,
                                        config.disparity_threshold)
        n = len(tracks)
        if "row" in checks:
            verdict.fail(bad_row[:n], "row")
        if "disparity" in checks:
            verdict.fail(bad_disp[:n], "disparity")
    return verdict


def _predicted_disparity(sweep: Sweep, feats: FeatureSet, feature: IntArray, frame: IntArray) -> FloatArray:
    """The disparity the feature's 3D point predicts in pair ``frame`` (NaN without a point)."""
    k = sweep.intrinsics
    if feats.point is None:
        return np.full(feature.size, np.nan)
    pose = sweep.pose_batch(2 * frame)
    _, z = project(k, pose.rotation, pose.translation, feats.point[feature])
    with np.errstate(divide="ignore", invalid="ignore"):
        return k.fx * sweep.baseline / z


__all__ = ["CHECKS", "Verdict", "epipolar_inliers", "judge", "pair_checks"]
