"""Feature tracks through an inspection sweep: the observations the bundle adjustment starts from.

Stages of :func:`track_sweep` (each a function here, so tests can step in between):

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
from dataclasses import dataclass, field, replace
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from earthcut.model.frames import Transform
from earthcut.model.grid import HeightMap
from earthcut.model.messages import CameraIntrinsics, StereoPair

from .features import FeatureConfig, detect
from .klt import KltConfig, KltResult, Pyramid, pyramid, track, translation_warp
from .observations import LEFT, RIGHT, Observations

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class TrackingConfig:
    """Settings of :func:`track_sweep`; the defaults suit 12-60 pairs of a 60 deg sweep at ~4 m.

    The bulk KLT runs on one pyramid level (21 px window): the pilot's 5-level tracks
    have already taken out the pose priors' error (median ~13 px -> ~0.6 px); the
    predictions of a (keyframe, pair) it could not correct are tracked, forward and
    back, with the pilot's depth instead.
    """

    features: FeatureConfig = FeatureConfig()
    klt: KltConfig = KltConfig(levels=1, iterations=10, epsilon=0.03)  # after the pilot's correction one level does
    keyframe_step: int = 4  # detect in pairs about this many apart (the first and the last among them)
    max_span: int = 4  # track into pairs at most this many away from the keyframe
    margin: float = 4.0  # px: predicted windows must lie this far inside the target image
    stereo_levels: int = 1  # pyramid levels of the left-right tracks in the keyframes (predicted to ~1 px)
    pilot: int = 16  # pilot features per keyframe and pair; 0 disables the correction
    pilot_levels: int = 5  # pyramid levels of the pilot tracks (catch ~50 px: two poses 2 sigma off)
    pilot_threshold: float = 2.0  # px, RANSAC inlier distance of the correction
    fb_threshold: float = 0.5  # px, forward-backward error
    fb_model: Literal["affine", "translation"] = "translation"  # backward tracks (the template is already unwarped)
    fb_window: int = 15  # px, window of the backward tracks (a consistency check: a smaller window will do)
    max_residual: float = 0.5  # KLT RMS residual / template standard deviation (good: ~0.3, unrelated: ~1)
    epipolar_threshold: float = 1.0  # px, RANSAC fundamental matrix inlier distance
    epipolar_min_tracks: int = 15  # fewer tracks between a keyframe and a pair: no epipolar check
    row_threshold: float = 0.5  # px, |v_left - v_right| within a rectified pair
    disparity_threshold: float = 2.0  # px, |disparity - the one the 3D point predicts|
    depth_range: tuple[float, float] = (1.5, 15.0)  # m, searched without a map
    search_level: int = 2  # pyramid level of the disparity search without a map
    search_half: int = 4  # half side of the search patch at that level
    normal_neighbours: int = 12  # stereo points per ground-plane fit
    min_frames: int = 2  # a point must be seen in this many pairs
    image_dtype: Literal["uint16", "float32"] = "uint16"  # of the pyramids: uint16 (grey x 64) halves the memory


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


# ----------------------------------------------------------------------------- geometry


def right_pose(pose: Transform, baseline: float) -> Transform:
    """The right camera of a rectified pair: ``baseline`` along the left camera's x axis."""
    return pose @ Transform(np.eye(3), np.array([baseline, 0.0, 0.0]))


def pixel_rays(k: CameraIntrinsics, rotation: FloatArray, uv: FloatArray) -> FloatArray:
    """Site-frame directions ``(N, 3)`` (optical z = 1) through pixels ``uv`` of a camera with ``rotation``."""
    d = np.stack([(uv[..., 0] - k.cx) / k.fx, (uv[..., 1] - k.cy) / k.fy, np.ones(uv.shape[:-1])], axis=-1)
    return np.einsum("...ij,...j->...i", rotation, d)


def project(k: CameraIntrinsics, rotation: FloatArray, centre: FloatArray,
            points: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Pixels ``(N, 2)`` and depths ``(N,)`` of site points in cameras (rotation optical -> site, centre)."""
    local = np.einsum("...ji,...j->...i", rotation, points - centre)
    z = local[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.stack([k.fx * local[..., 0] / z + k.cx, k.fy * local[..., 1] / z + k.cy], axis=-1)
    return uv, z


def intersect_heightmap(heights: HeightMap, origin: FloatArray, dirs: FloatArray, steps: int = 48,
                        refine: int = 20) -> FloatArray:
    """First points ``(N, 3)`` where rays meet the map's bilinear surface (NaN where they do not).

    March every ray in ``steps`` equal steps between the map's highest and lowest
    heights, take the first step that goes below the surface and bisect it.
    """
    origin = np.broadcast_to(np.asarray(origin, dtype=float), dirs.shape)
    known = heights.heights[np.isfinite(heights.heights)]
    out = np.full(dirs.shape, np.nan)
    down = np.flatnonzero(dirs[:, 2] < -1e-9)
    if known.size == 0 or down.size == 0:
        return out
    o, d = origin[down], dirs[down]
    top, bottom = float(known.max()) + 0.05, float(known.min()) - 0.05
    t0 = np.maximum((o[:, 2] - top) / -d[:, 2], 0.0)
    t1 = (o[:, 2] - bottom) / -d[:, 2]
    ts = t0[:, None] + (t1 - t0)[:, None] * np.linspace(0.0, 1.0, steps + 1)[None, :]  # (N, S)
    pts = o[:, None, :] + ts[..., None] * d[:, None, :]
    gap = pts[..., 2] - heights.at(pts[..., :2])  # > 0 above the ground, NaN off the map
    below = gap <= 0.0
    first = np.argmax(below, axis=1)
    hit = np.flatnonzero(below[np.arange(down.size), first] & (first > 0))
    lo, hi = ts[hit, first[hit] - 1], ts[hit, first[hit]]
    o, d = o[hit], d[hit]
    for _ in range(refine):
        mid = 0.5 * (lo + hi)
        p = o + mid[:, None] * d
        above = p[:, 2] - heights.at(p[:, :2]) > 0.0  # NaN (off the map) counts as below: stays conservative
        lo, hi = np.where(above, mid, lo), np.where(above, hi, mid)
    out[down[hit]] = o + (0.5 * (lo + hi))[:, None] * d
    return out


def map_normals(heights: HeightMap, xy: FloatArray, step: float | None = None) -> FloatArray:
    """Unit upward normals ``(N, 3)`` of the map at points, from central differences ``step`` apart (NaN-safe: up)."""
    h = step or 2.0 * heights.grid.cell
    ex, ey = np.array([h, 0.0]), np.array([0.0, h])
    gx = (heights.at(xy + ex) - heights.at(xy - ex)) / (2 * h)
    gy = (heights.at(xy + ey) - heights.at(xy - ey)) / (2 * h)
    n = np.stack([-np.nan_to_num(gx), -np.nan_to_num(gy), np.ones(xy.shape[0])], axis=-1)
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def point_normals(cloud: FloatArray, neighbours: int, at: FloatArray | None = None) -> FloatArray:
    """Unit upward normals ``(N, 3)`` at points ``at`` (default: the cloud's own) of the plane through their
    nearest cloud points (PCA)."""
    at = cloud if at is None else at
    if cloud.shape[0] < 3:
        return np.tile([0.0, 0.0, 1.0], (at.shape[0], 1))
    _, idx = cKDTree(cloud).query(at, k=min(neighbours, cloud.shape[0]))
    near = cloud[idx]  # (N, k, 3)
    centred = near - near.mean(axis=1, keepdims=True)
    _, vectors = np.linalg.eigh(np.einsum("nki,nkj->nij", centred, centred))
    normal = vectors[:, :, 0]
    return normal * np.where(normal[:, 2] < 0.0, -1.0, 1.0)[:, None]


def plane_jacobian(k: CameraIntrinsics, source: Transform, target: Transform, uv: FloatArray, point: FloatArray,
                   normal: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Target pixels ``(N, 2)`` of ``point`` and the Jacobians ``(N, 2, 2)`` d(target pixel)/d(source pixel).

    The source pixel's ray meets the plane through ``point`` with ``normal``; moving
    the pixel moves the plane point ``dP = lambda (I - r n^T / n.r) dr``; the target
    camera projects it. ``source`` and ``target`` may be batches of poses.
    """
    rs, cs = source.rotation, source.translation
    rt, ct = target.rotation, target.translation
    ray = pixel_rays(k, rs, uv)
    n_dot_r = np.einsum("...i,...i->...", normal, ray)
    lam = np.einsum("...i,...i->...", normal, point - cs) / n_dot_r
    dr = np.stack([rs[..., :, 0] / k.fx, rs[..., :, 1] / k.fy], axis=-1)  # (N, 3, 2) d ray / d pixel
    proj = np.eye(3) - ray[..., :, None] * normal[..., None, :] / n_dot_r[..., None, None]
    d_point = lam[..., None, None] * np.einsum("...ij,...jk->...ik", proj, dr)
    uv_t, z = project(k, rt, ct, point)
    kr = np.einsum("ij,...kj->...ik", k.matrix(), rt)  # K R_t^T
    dq = np.einsum("...ij,...jk->...ik", kr, d_point)  # (N, 3, 2)
    jac = (dq[..., :2, :] - uv_t[..., :, None] * dq[..., 2:3, :]) / z[..., None, None]
    return uv_t, jac


def triangulate_rays(origins: FloatArray, dirs: FloatArray, point: IntArray, n_points: int) -> FloatArray:
    """Least-squares intersection ``(P, 3)`` of the rays of each point (NaN with fewer than two)."""
    d = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    m = np.eye(3)[None] - d[:, :, None] * d[:, None, :]
    a = np.zeros((n_points, 3, 3))
    b = np.zeros((n_points, 3))
    np.add.at(a, point, m)
    np.add.at(b, point, np.einsum("nij,nj->ni", m, origins))
    count = np.bincount(point, minlength=n_points)
    out = np.full((n_points, 3), np.nan)
    ok = (count >= 2) & (np.abs(np.linalg.det(a)) > 1e-12)
    out[ok] = np.linalg.solve(a[ok], b[ok][:, :, None])[:, :, 0]
    return out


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


# ----------------------------------------------------------------------------- checks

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
           "correct_predictions", "detect_keyframes", "epipolar_inliers", "forward_backward", "intersect_heightmap",
           "judge", "keyframes", "map_normals", "pair_checks", "plane_jacobian", "point_normals", "predict_tracks",
           "project", "refine", "right_pose", "run_klt", "stereo_tracks", "track_sweep", "triangulate_rays"]
