"""The stages of :func:`~.tracking.track_sweep`, on the sweep's pyramids and flat per-track arrays.

:class:`Sweep` holds the pairs, their image pyramids and prior poses; :class:`FeatureSet`
the keyframe corners (and later their stereo points and normals); :class:`Tracks` the
track attempts, one row per (feature, pair, side). The stages in pipeline order:

* :func:`detect_keyframes` — FAST corners in the left images of the :func:`keyframes`;
* :func:`stereo_tracks` — each corner's right-image prediction in its own pair (from
  the map, or a ZNCC row search), and :func:`attach_points` — the feature's site
  point and ground normal from its accepted stereo match;
* :func:`predict_tracks` — the point into both images of the pairs within reach,
  the ground plane's homography Jacobian as the initial affine;
* :func:`correct_predictions` — the pilot tracks and their RANSAC similarity per
  (keyframe, pair);
* :func:`refine` — the affine KLT (:func:`run_klt`) and the :func:`forward_backward`
  errors;
* :func:`assemble` — the kept tracks as observations and triangulated points.

The rejection checks between :func:`refine` and :func:`assemble` are in :mod:`.track_checks`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from earthcut.model.frames import Transform
from earthcut.model.grid import HeightMap
from earthcut.model.lazy import lazy_module
from earthcut.model.messages import CameraIntrinsics, StereoPair

from .features import detect
from .klt import KltConfig, KltResult, Pyramid, pyramid, track, translation_warp
from .observations import LEFT, RIGHT, Observations
from .track_geometry import (intersect_heightmap, map_normals, pixel_rays, plane_jacobian, point_normals, project,
                             right_pose, triangulate_rays)

cv2 = lazy_module("cv2")  # imported on first use: a mission check never loads it (model/lazy.py)

if TYPE_CHECKING:
    from .tracking import TrackingConfig

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


# ----------------------------------------------------------------------------- stages


@dataclass
class Sweep:
    """The pairs, their image pyramids (image ``2 j + side``) and the camera model."""

    pairs: Sequence[StereoPair]
    pyramids: list[Pyramid]
    intrinsics: CameraIntrinsics
    baseline: float
    poses: list[Transform]  # per image: the left or right camera's prior pose

    @staticmethod
    def build(pairs: Sequence[StereoPair], config: TrackingConfig) -> "Sweep":
        levels = max(config.klt.levels, config.stereo_levels, config.pilot_levels, config.search_level + 1)
        pyramids: list[Pyramid] = []
        poses: list[Transform] = []
        for pair in pairs:
            dtype = np.dtype(config.image_dtype).type
            pyramids += [pyramid(pair.left, levels, dtype), pyramid(pair.right, levels, dtype)]
            poses += [pair.pose_prior, right_pose(pair.pose_prior, pair.baseline)]
        return Sweep(pairs, pyramids, pairs[0].intrinsics, float(pairs[0].baseline), poses)

    @property
    def n_frames(self) -> int:
        return len(self.pairs)

    def pose_batch(self, image: IntArray) -> Transform:
        """Prior poses of images ``image`` as one batched transform."""
        rot = np.stack([p.rotation for p in self.poses])
        trans = np.stack([p.translation for p in self.poses])
        return Transform(rot[image], trans[image])


@dataclass
class FeatureSet:
    """Keyframe corners, one row per feature: detection pair, pixel, score; later the stereo point and normal."""

    frame: IntArray  # (F,) keyframe pair
    xy: FloatArray  # (F, 2) detection pixel in its left image
    score: FloatArray
    point: FloatArray | None = None  # (F, 3) site point from the stereo match (NaN: none)
    normal: FloatArray | None = None  # (F, 3)

    def __len__(self) -> int:
        return int(self.frame.shape[0])


@dataclass
class Tracks:
    """Track attempts, one row per (feature, pair, side): the prediction and, once tracked, the result."""

    feature: IntArray  # (T,)
    frame: IntArray  # (T,) target pair
    side: IntArray  # (T,) LEFT or RIGHT
    init: FloatArray  # (T, 2, 3) initial warp: template offsets -> target pixels
    levels: IntArray | None = None  # (T,) pyramid levels to track with (None: the KLT config's)
    result: KltResult | None = None
    fb_error: FloatArray | None = None  # (T,) px

    def __len__(self) -> int:
        return int(self.feature.shape[0])

    @property
    def image(self) -> IntArray:
        return 2 * self.frame + self.side

    def subset(self, rows: IntArray) -> "Tracks":
        levels = None if self.levels is None else self.levels[rows]
        return Tracks(self.feature[rows], self.frame[rows], self.side[rows], self.init[rows], levels)


def keyframes(n_pairs: int, step: int) -> IntArray:
    """Pairs about ``step`` apart, evenly spread from the first to the last."""
    intervals = max(int(np.ceil((n_pairs - 1) / max(step, 1))), 1)
    return np.unique(np.round(np.linspace(0, n_pairs - 1, intervals + 1)).astype(np.int64))


def detect_keyframes(sweep: Sweep, config: TrackingConfig) -> FeatureSet:
    """FAST corners of the keyframes' left images."""
    frames, xys, scores = [], [], []
    for j in keyframes(sweep.n_frames, config.keyframe_step):
        found = detect(sweep.pairs[j].left, config.features)
        frames.append(np.full(len(found), j, np.int64))
        xys.append(found.xy)
        scores.append(found.score)
    return FeatureSet(np.concatenate(frames), np.concatenate(xys), np.concatenate(scores))


def _search_disparity(sweep: Sweep, feats: FeatureSet, rows: IntArray, config: TrackingConfig) -> FloatArray:
    """Disparity of features ``rows`` by ZNCC along the row at level ``search_level`` (no map to predict it)."""
    k = sweep.intrinsics
    level = config.search_level
    scale = 2.0 ** -level
    d_lo = k.fx * sweep.baseline / config.depth_range[1] * scale
    d_hi = k.fx * sweep.baseline / config.depth_range[0] * scale
    shifts = np.arange(np.floor(d_lo), np.ceil(d_hi) + 1.0)
    h = config.search_half
    o = np.arange(-h, h + 1, dtype=np.float32)
    oy, ox = (a.ravel() for a in np.meshgrid(o, o, indexing="ij"))
    out = np.full(rows.size, np.nan)
    for j in np.unique(feats.frame[rows]):
        sel = rows[feats.frame[rows] == j]
        pos = np.flatnonzero(feats.frame[rows] == j)
        c = (feats.xy[sel] * scale).astype(np.float32)
        lx = c[:, 0:1] + ox[None, :]
        ly = c[:, 1:2] + oy[None, :]
        left = cv2.remap(sweep.pyramids[2 * j][level], lx, ly, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        rx = (lx[:, None, :] - shifts.astype(np.float32)[None, :, None]).reshape(sel.size, -1)
        ry = np.repeat(ly[:, None, :], shifts.size, axis=1).reshape(sel.size, -1)
        right = cv2.remap(sweep.pyramids[2 * j + 1][level], rx, ry, cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REPLICATE).reshape(sel.size, shifts.size, -1)
        lz = left - left.mean(axis=1, keepdims=True)
        rz = right - right.mean(axis=2, keepdims=True)
        ncc = np.einsum("np,nsp->ns", lz, rz) / (
            np.linalg.norm(lz, axis=1)[:, None] * np.linalg.norm(rz, axis=2) + 1e-6)
        best = np.argmax(ncc, axis=1)
        inner = np.clip(best, 1, shifts.size - 2)
        ar = np.arange(sel.size)
        s0, s1, s2 = ncc[ar, inner - 1], ncc[ar, inner], ncc[ar, inner + 1]
        denom = s0 - 2 * s1 + s2
        sub = np.where(np.abs(denom) > 1e-9, 0.5 * (s0 - s2) / np.where(denom == 0, 1.0, denom), 0.0)
        sub = np.where(best == inner, np.clip(sub, -0.5, 0.5), 0.0)
        out[pos] = (shifts[best] + sub) / scale
    return out


def stereo_tracks(sweep: Sweep, feats: FeatureSet, prior: HeightMap | None, config: TrackingConfig) -> Tracks:
    """Left-to-right tracks of the features in their own pair: disparity from the map, else by search."""
    k = sweep.intrinsics
    source = sweep.pose_batch(2 * feats.frame)
    ray = pixel_rays(k, source.rotation, feats.xy)
    if prior is not None:
        hit = intersect_heightmap(prior, source.translation, ray)
        normal = map_normals(prior, np.nan_to_num(hit[:, :2]))
    else:
        hit = np.full((len(feats), 3), np.nan)
        normal = np.tile([0.0, 0.0, 1.0], (len(feats), 1))
    depth = np.einsum("ni,ni->n", hit - source.translation, source.rotation[:, :, 2])
    disparity = k.fx * sweep.baseline / depth
    missing = np.flatnonzero(~np.isfinite(disparity))
    if missing.size:
        disparity[missing] = _search_disparity(sweep, feats, missing, config)
    # the plane point on the ray at that depth, and the plane's Jacobian into the right camera
    point = source.translation + (k.fx * sweep.baseline / disparity)[:, None] * ray
    target = sweep.pose_batch(2 * feats.frame + 1)
    uv, jac = plane_jacobian(k, source, target, feats.xy, point, normal)
    uv[:, 1] = feats.xy[:, 1]  # rectified: the same row
    ok = np.isfinite(uv).all(axis=1) & np.isfinite(jac).all(axis=(1, 2)) & _inside(uv, k, config)
    rows = np.flatnonzero(ok)
    return Tracks(rows.astype(np.int64), feats.frame[rows], np.full(rows.size, RIGHT, np.int64),
                  translation_warp(uv[rows], jac[rows]), np.full(rows.size, config.stereo_levels))


def _inside(uv: FloatArray, k: CameraIntrinsics, config: TrackingConfig) -> BoolArray:
    """Pixels whose tracking window lies ``margin`` inside the image."""
    reach = config.klt.window // 2 + config.margin
    return ((uv[:, 0] >= reach) & (uv[:, 0] <= k.width - 1 - reach)
            & (uv[:, 1] >= reach) & (uv[:, 1] <= k.height - 1 - reach))


def attach_points(sweep: Sweep, feats: FeatureSet, stereo: Tracks, kept: BoolArray, config: TrackingConfig,
                  prior: HeightMap | None = None) -> None:
    """Each feature's site point from its accepted stereo match, and the ground normal there (from the stereo
    points around it). A feature whose match the checks rejected is dropped (its patch is suspect); one whose
    match would leave the right image takes the point where its ray meets the prior map, if there is one."""
    k = sweep.intrinsics
    source = sweep.pose_batch(2 * feats.frame)
    ray = pixel_rays(k, source.rotation, feats.xy)
    point = np.full((len(feats), 3), np.nan)
    if prior is not None:
        point = intersect_heightmap(prior, source.translation, ray)
        point[stereo.feature] = np.nan  # matched: by stereo or not at all
    rows = np.flatnonzero(kept)
    f = stereo.feature[rows]
    with np.errstate(divide="ignore", invalid="ignore"):
        z = k.fx * sweep.baseline / (feats.xy[f, 0] - stereo.result.uv[rows, 0])
    good = np.isfinite(z) & (z > 0)
    from_stereo = f[good]
    point[from_stereo] = source.translation[from_stereo] + z[good, None] * ray[from_stereo]
    normal = np.tile([0.0, 0.0, 1.0], (len(feats), 1))
    if from_stereo.size >= 3:
        cloud = point[from_stereo]
        have = np.flatnonzero(np.isfinite(point).all(axis=1))
        normal[have] = point_normals(cloud, config.normal_neighbours, point[have])
    feats.point, feats.normal = point, normal


def predict_tracks(sweep: Sweep, feats: FeatureSet, config: TrackingConfig) -> Tracks:
    """Every feature with a point into both images of every other pair within ``max_span`` that sees it."""
    assert feats.point is not None and feats.normal is not None
    k = sweep.intrinsics
    have = np.flatnonzero(np.isfinite(feats.point).all(axis=1))
    frames = np.arange(sweep.n_frames)
    fi, fj = np.meshgrid(have, frames, indexing="ij")
    fi, fj = fi.ravel(), fj.ravel()
    near = (fj != feats.frame[fi]) & (np.abs(fj - feats.frame[fi]) <= config.max_span)
    fi, fj = fi[near], fj[near]
    fi = np.concatenate([fi, fi])
    side = np.concatenate([np.full(fj.size, LEFT), np.full(fj.size, RIGHT)]).astype(np.int64)
    fj = np.concatenate([fj, fj])
    source = sweep.pose_batch(2 * feats.frame[fi])
    target = sweep.pose_batch(2 * fj + side)
    uv, jac = plane_jacobian(k, source, target, feats.xy[fi], feats.point[fi], feats.normal[fi])
    _, depth = project(k, target.rotation, target.translation, feats.point[fi])
    facing = -np.einsum("ni,ni->n", feats.normal[fi], feats.point[fi] - target.translation) > 0.0
    det = np.linalg.det(jac)
    ok = _inside(uv, k, config) & (depth > 0) & facing & (det > 0.4) & (det < 2.5)
    rows = np.flatnonzero(ok)
    order = np.lexsort((side[rows], fj[rows], fi[rows]))
    rows = rows[order]
    return Tracks(fi[rows].astype(np.int64), fj[rows].astype(np.int64), side[rows],
                  translation_warp(uv[rows], jac[rows]))


def _group_rank(key: IntArray) -> IntArray:
    """Rank of each row among the rows of equal ``key`` (in row order)."""
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    first = np.searchsorted(sorted_key, sorted_key, side="left")
    rank = np.empty(key.size, np.int64)
    rank[order] = np.arange(key.size) - first
    return rank


def run_klt(sweep: Sweep, feats: FeatureSet, tracks: Tracks, config: KltConfig) -> KltResult:
    """The affine KLT of ``tracks`` against their features' detection templates (per-track ``levels`` if set)."""
    return track_levels(sweep.pyramids, translation_warp(feats.xy[tracks.feature]), 2 * feats.frame[tracks.feature],
                        tracks.init, tracks.image, tracks.levels, config, tracks.feature)


def track_levels(pyramids: Sequence[Pyramid], template_warp: FloatArray, template_index: IntArray, init: FloatArray,
                 target_index: IntArray, levels: IntArray | None, config: KltConfig,
                 template_key: IntArray | None = None) -> KltResult:
    """:func:`~.klt.track` with a pyramid depth per track (one call per distinct depth)."""
    if levels is None or np.all(levels == config.levels):
        return track(pyramids, template_warp, template_index, pyramids, init, target_index, config, template_key)
    parts = [(np.flatnonzero(levels == lv), int(lv)) for lv in np.unique(levels)]
    return _merge_results([(rows, track(pyramids, template_warp[rows], template_index[rows], pyramids, init[rows],
                                        target_index[rows], replace(config, levels=lv),
                                        None if template_key is None else template_key[rows]))
                           for rows, lv in parts], init.shape[0])


_RESULT_FIELDS = ("warp", "residual", "rms", "converged", "inside", "det_ok", "textured", "iterations")


def _merge_results(parts: Sequence[tuple[IntArray, KltResult]], n: int) -> KltResult:
    """One result from results of disjoint row sets."""
    merged = {}
    for name in _RESULT_FIELDS:
        first = getattr(parts[0][1], name)
        out = np.empty((n,) + first.shape[1:], first.dtype)
        for rows, result in parts:
            out[rows] = getattr(result, name)
        merged[name] = out
    return KltResult(**merged)


def correct_predictions(sweep: Sweep, feats: FeatureSet, tracks: Tracks, config: TrackingConfig) -> tuple[Tracks, int]:
    """Pilot tracks per (keyframe, pair) with a deeper pyramid; a RANSAC similarity corrects that pair's predictions.

    Returns the corrected tracks and the number of (keyframe, pair) groups corrected.
    """
    if config.pilot <= 0 or len(tracks) == 0:  # nothing corrected: all go with the deep pyramid
        return Tracks(tracks.feature, tracks.frame, tracks.side, tracks.init,
                      np.full(len(tracks), config.pilot_levels)), 0
    key = feats.frame[tracks.feature] * sweep.n_frames + tracks.frame
    left = tracks.side == LEFT
    pilot = np.flatnonzero(left & (_group_rank(np.where(left, key, -1)) < config.pilot))
    result = run_klt(sweep, feats, tracks.subset(pilot),
                     replace(config.klt, levels=config.pilot_levels, affine_levels=1))
    good = result.valid & (result.residual <= config.max_residual)
    init = tracks.init.copy()
    levels = np.full(len(tracks), config.pilot_levels)  # uncorrected groups: the deep pyramid
    corrected = 0
    for group in np.unique(key[pilot]):
        sel = good & (key[pilot] == group)
        if sel.sum() < 4:
            continue
        src = tracks.init[pilot[sel], :, 2].astype(np.float32)
        dst = result.uv[sel].astype(np.float32)
        model, inliers = cv2.estimateAffinePartial2D(src, dst, method=cv2.RANSAC,
                                                     ransacReprojThreshold=config.pilot_threshold)
        if model is None or inliers is None or inliers.sum() < 4:
            continue
        rows = np.flatnonzero(key == group)  # both sides: the rig moves as one
        init[rows, :, :2] = np.einsum("ij,njk->nik", model[:, :2], init[rows, :, :2])
        init[rows, :, 2] = init[rows, :, 2] @ model[:, :2].T + model[:, 2]
        levels[rows] = config.klt.levels
        corrected += 1
    return Tracks(tracks.feature, tracks.frame, tracks.side, init, levels), corrected


def forward_backward(sweep: Sweep, feats: FeatureSet, tracks: Tracks, config: TrackingConfig) -> FloatArray:
    """Distance (px) between the detection pixel and where each tracked patch tracks back to.

    The backward track starts from the back-prediction: the tracked position mapped
    through the inverse of the (corrected) predicted warp, so it is as far from the
    answer as the forward track started (and gets the same pyramid depth), and a track
    that converged somewhere else than the true minimum generally does not come back.
    """
    assert tracks.result is not None
    found = tracks.result.warp
    inv_lin = np.linalg.inv(tracks.init[:, :, :2])
    back = np.empty_like(found)
    back[:, :, :2] = np.matmul(inv_lin, found[:, :, :2])
    back[:, :, 2] = feats.xy[tracks.feature] + np.einsum("nij,nj->ni", inv_lin, found[:, :, 2] - tracks.init[:, :, 2])
    # the backward template is the target patch already undone into the template's frame: what is left
    # to find is a shift (the linear part A_p^-1 A_f is the identity up to the correction)
    result = track_levels(sweep.pyramids, found, tracks.image, back, 2 * feats.frame[tracks.feature], tracks.levels,
                          replace(config.klt, model=config.fb_model, window=config.fb_window))
    error = np.linalg.norm(result.uv - feats.xy[tracks.feature], axis=1)
    return np.where(result.inside & result.det_ok, error, np.inf)


def refine(sweep: Sweep, feats: FeatureSet, tracks: Tracks, config: TrackingConfig) -> Tracks:
    """Forward KLT and the forward-backward errors of the tracks that passed it."""
    result = run_klt(sweep, feats, tracks, config.klt)
    tracks = Tracks(tracks.feature, tracks.frame, tracks.side, tracks.init, tracks.levels, result)
    fb = np.full(len(tracks), np.inf)
    usable = np.flatnonzero(result.valid & (result.residual <= config.max_residual))
    if usable.size:
        sub = tracks.subset(usable)
        sub.result = _take_result(result, usable)
        fb[usable] = forward_backward(sweep, feats, sub, config)
    tracks.fb_error = fb
    return tracks


def _take_result(result: KltResult, rows: IntArray) -> KltResult:
    return KltResult(*(getattr(result, f)[rows] for f in _RESULT_FIELDS))


# ----------------------------------------------------------------------------- assembly


def assemble(sweep: Sweep, feats: FeatureSet, tracks: Tracks, kept: BoolArray,
             min_frames: int) -> tuple[Observations, FloatArray, IntArray]:
    """Observations of the kept tracks plus each feature's detection, points seen in ``min_frames`` pairs."""
    assert tracks.result is not None
    nf = len(feats)
    rows = np.flatnonzero(kept)
    feature = np.concatenate([np.arange(nf), tracks.feature[rows]])
    frame = np.concatenate([feats.frame, tracks.frame[rows]])
    side = np.concatenate([np.full(nf, LEFT), tracks.side[rows]]).astype(np.int64)
    uv = np.concatenate([feats.xy, tracks.result.uv[rows]])
    # pairs per feature (distinct frames)
    key = np.unique(feature * sweep.n_frames + frame)
    frames_per = np.bincount(key // sweep.n_frames, minlength=nf)
    good = frames_per >= min_frames
    remap = np.full(nf, -1, np.int64)
    remap[good] = np.arange(int(good.sum()))
    sel = good[feature]
    order = np.lexsort((side[sel], frame[sel], remap[feature[sel]]))
    point = remap[feature[sel]][order]
    frame, side, uv = frame[sel][order], side[sel][order], uv[sel][order]
    obs = Observations(frame.astype(np.int64), side, point.astype(np.int64), uv, sweep.n_frames, int(good.sum()))
    pose = sweep.pose_batch(2 * frame + side)
    dirs = pixel_rays(sweep.intrinsics, pose.rotation, uv)
    points = triangulate_rays(pose.translation, dirs, obs.point, obs.n_points)
    return obs, points, feats.frame[good]


__all__ = ["FeatureSet", "Sweep", "Tracks", "assemble", "attach_points", "correct_predictions", "detect_keyframes",
           "forward_backward", "keyframes", "predict_tracks", "refine", "run_klt", "stereo_tracks", "track_levels"]
