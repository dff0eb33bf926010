"""Dense stereo of one rectified pair: every textured pixel to a site point.

1. **Disparity range** from a prior (:func:`disparity_range`): rays through a coarse
   pixel lattice are cast onto the prior height map — or, without one, a quarter-scale
   SGBM over a wide range gives the pair's disparities — so SGBM searches only the
   few dozen disparities the ground can have.
2. **SGBM** (:func:`sgbm_disparity`) with OpenCV's left-right check
   (``disp12MaxDiff``) and uniqueness test: whole pixels plus a parabola fit, which
   leaves the well-known *pixel-locking* bias (disparities pulled towards integers,
   ±0.2 px: ±1.3 cm of depth at 4.2 m).
3. **Sub-pixel refinement** (:func:`refine_disparity`): Lucas-Kanade along the rows
   on window sums (``cv2.boxFilter``), ``d <- d - sum(g e) / sum(g^2)`` with
   ``e = IL - IR(x - d)`` and ``g`` the mean of the two images' x gradients, on
   images smoothed by a Gaussian of 1 px (bilinear warping biases unsmoothed
   texture by the shift's fraction). Before each step the field is averaged over
   the window — the sums assume one disparity per window; without it the pixel
   noise SGBM leaves is never corrected and grows with the iterations. On the
   simulator's images: per-pixel median error 0.16 px -> 0.03 px, locking pattern
   0.4 px -> 0.013 px peak to peak.
4. **Masks** (:func:`valid_mask`): low texture (window grey-level spread: the flat
   grey of the machine's body, the black outside the terrain), failed SGBM checks,
   refinement that ran away, low correlation after warping (occlusion).
5. **Triangulation** ``Z = f b / d`` on every ``stride``-th pixel, then the left pose.

A 1280 x 720 pair takes ~0.25 s on one core (SGBM ~0.1 s, refinement ~0.1 s).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from earthcut.model.frames import Transform
from earthcut.model.grid import HeightMap
from earthcut.model.lazy import lazy_module
from earthcut.model.messages import CameraIntrinsics, StereoPair

from .config import DenseSettings  # re-exported: the settings live apart (config.py)

cv2 = lazy_module("cv2")  # imported on first use: a mission check never loads it (model/lazy.py)

FloatArray = NDArray[np.float64]
Float32Array = NDArray[np.float32]
BoolArray = NDArray[np.bool_]

COARSE_STEP = 40  # px between the rays cast onto the prior
COARSE_SCALE = 4  # downscale of the range-finding SGBM without a prior
WIDE_RANGE = (8.0, 256.0)  # px, searched without a prior


@dataclass(frozen=True)
class DenseCloud:
    """The points of one pair: site coordinates, the left pixels and disparities they came from."""

    points: FloatArray  # (N, 3) site frame [m]
    uv: FloatArray  # (N, 2) left pixel
    disparity: FloatArray  # (N,) [px]
    disparity_range: tuple[int, int]  # searched by SGBM [px]
    valid_fraction: float  # share of the pixels kept
    timings: dict[str, float] = field(default_factory=dict)  # wall seconds per stage


# ----------------------------------------------------------------------------- geometry


def pixel_rays(intrinsics: CameraIntrinsics, u: FloatArray, v: FloatArray) -> FloatArray:
    """Directions (..., 3) in the optical frame with z = 1 through pixels ``(u, v)``."""
    k = intrinsics
    return np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], axis=-1)


def triangulate(intrinsics: CameraIntrinsics, baseline: float, u: FloatArray, v: FloatArray,
                disparity: FloatArray) -> FloatArray:
    """Points (N, 3) in the left optical frame of a rectified pair: depth ``f b / d`` along each pixel's ray."""
    depth = intrinsics.fx * baseline / disparity
    return pixel_rays(intrinsics, u, v) * depth[..., None]


def cast_depths(surface: HeightMap, pose: Transform, rays: FloatArray, near: float = 0.5,
                far: float = 30.0, samples: int = 96, polish: int = 6) -> FloatArray:
    """Optical-frame depth where each ray (z = 1, optical frame) first meets a height map (NaN: never).

    Samples along the ray (geometric spacing) bracket the first crossing below the
    surface — robust on steep faces where fixed-point iteration diverges — and
    ``polish`` regula-falsi steps (Illinois variant: 1e-12 m after six) close in on it.
    """
    t = np.geomspace(near, far, samples)
    dirs = rays @ np.asarray(pose.rotation).T  # site frame, still scaled so that optical z = 1

    def height_above(depth: FloatArray, d: FloatArray) -> FloatArray:
        xyz = pose.translation + depth[..., None] * d
        return xyz[..., 2] - surface.at(xyz[..., :2])  # NaN where the map is unknown

    above = height_above(t[None, :], dirs[:, None, :])
    below = np.nan_to_num(above, nan=np.inf) < 0.0
    first = np.argmax(below, axis=1)
    rows = np.flatnonzero(below[np.arange(len(rays)), first] & (first > 0))
    first = first[rows]
    t0, t1, a0, a1 = t[first - 1], t[first], above[rows, first - 1], above[rows, first]
    side = np.zeros(rows.size)  # which end the last step replaced (Illinois: halve the other if again)
    with np.errstate(invalid="ignore", divide="ignore"):
        for _ in range(polish):
            tm = t0 - a0 * (t1 - t0) / (a1 - a0)
            am = np.nan_to_num(height_above(tm, dirs[rows]))
            up = am > 0.0  # still above the surface: the crossing is beyond tm
            t0, a0 = np.where(up, tm, t0), np.where(up, am, np.where(side < 0, 0.5 * a0, a0))
            t1, a1 = np.where(up, t1, tm), np.where(up, np.where(side > 0, 0.5 * a1, a1), am)
            side = np.where(up, 1.0, -1.0)
        depth = np.full(len(rays), np.nan)
        depth[rows] = t0 - a0 * (t1 - t0) / (a1 - a0)
    return np.where(np.isfinite(depth), depth, np.nan)


# ----------------------------------------------------------------------------- matching


def _sgbm(settings: DenseSettings, low: int, count: int) -> cv2.StereoSGBM:
    area = settings.block * settings.block
    return cv2.StereoSGBM_create(minDisparity=low, numDisparities=count, blockSize=settings.block,
                                 P1=8 * area, P2=32 * area, disp12MaxDiff=settings.lr_max_diff,
                                 uniquenessRatio=settings.uniqueness, speckleWindowSize=0,
                                 mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)  # as accurate, 0.7x the time


def _search(low: float, high: float, margin: float) -> tuple[int, int]:
    """The SGBM search ``[low, high)`` around predicted disparities: a multiple of 16 wide."""
    lo = max(int(np.floor(low - margin)), 1)
    hi = int(np.ceil(high + margin))
    count = max(16, int(np.ceil((hi - lo) / 16.0)) * 16)
    return lo, lo + count


def disparity_range(pair: StereoPair, pose: Transform | None = None, prior: HeightMap | None = None,
                    settings: DenseSettings = DenseSettings()) -> tuple[int, int]:
    """Disparities ``[low, high)`` the pair's ground can have, from the prior map or a coarse match."""
    k = pair.intrinsics
    fb = k.fx * pair.baseline
    if prior is not None:
        vs, us = np.mgrid[0:k.height:COARSE_STEP, 0:k.width:COARSE_STEP].astype(float)
        depth = cast_depths(prior, pose or pair.pose_prior, pixel_rays(k, us.ravel(), vs.ravel()))
        depth = depth[np.isfinite(depth)]
        if depth.size >= 0.25 * us.size:
            return _search(fb / depth.max(), fb / depth.min(), settings.margin)
    scale = COARSE_SCALE
    small = [cv2.resize(image, None, fx=1.0 / scale, fy=1.0 / scale, interpolation=cv2.INTER_AREA)
             for image in (pair.left, pair.right)]
    lo, hi = _search(WIDE_RANGE[0] / scale, WIDE_RANGE[1] / scale, 0.0)
    coarse = _sgbm(settings, lo, hi - lo).compute(small[0], small[1]).astype(np.float32) / 16.0
    found = coarse[coarse >= lo] * scale
    if found.size < 100:
        return _search(*WIDE_RANGE, 0.0)
    low, high = np.percentile(found, [1.0, 99.0])
    return _search(float(low), float(high), settings.margin + scale)


def sgbm_disparity(left: NDArray[np.uint8], right: NDArray[np.uint8], search: tuple[int, int],
                   settings: DenseSettings = DenseSettings()) -> Float32Array:
    """SGBM disparity of the left image [px] (NaN where SGBM found none or its checks failed)."""
    low, high = search
    raw = _sgbm(settings, low, high - low).compute(left, right)
    disparity = raw.astype(np.float32) / 16.0
    disparity[raw < low * 16] = np.nan
    return disparity


def _grid(shape: tuple[int, int]) -> tuple[Float32Array, Float32Array]:
    v, u = np.mgrid[0:shape[0], 0:shape[1]].astype(np.float32)
    return u, v


def _box(image: Float32Array, window: int) -> Float32Array:
    return cv2.boxFilter(image, -1, (window, window), normalize=False, borderType=cv2.BORDER_REFLECT)


def _prepare(image: NDArray[np.uint8], smooth: float) -> Float32Array:
    out = image.astype(np.float32)
    return cv2.GaussianBlur(out, (0, 0), smooth) if smooth > 0 else out


def _x_gradient(image: Float32Array) -> Float32Array:
    return cv2.Scharr(image, cv2.CV_32F, 1, 0) / 32.0  # Scharr's weights sum to 32 per pixel of shift


def _warp(image: Float32Array, u: Float32Array, v: Float32Array, disparity: Float32Array) -> Float32Array:
    """``image(u - d, v)``: the right image seen from the left pixels."""
    return cv2.remap(image, u - disparity, v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def refine_disparity(left: NDArray[np.uint8], right: NDArray[np.uint8], disparity: Float32Array,
                     settings: DenseSettings = DenseSettings()) -> tuple[Float32Array, Float32Array]:
    """Iterated 1D Lucas-Kanade along the rows on window sums: disparity without pixel locking.

    Returns the refined disparity (NaN where the input was) and the ZNCC of each
    pixel's window between the left image and the right image warped by the result.
    """
    il, ir = _prepare(left, settings.smooth), _prepare(right, settings.smooth)
    gl, gr = _x_gradient(il), _x_gradient(ir)
    u, v = _grid(il.shape)
    known = np.isfinite(disparity)
    d = np.where(known, disparity, np.nanmedian(disparity) if known.any() else 0.0).astype(np.float32)
    weight = known.astype(np.float32)  # pixels SGBM gave up on do not pull their neighbours
    w = settings.window
    count = np.maximum(_box(weight, w), 1.0)
    for _ in range(settings.iterations):
        d = _box(d * weight, w) / count  # one disparity per window, as the window sums assume
        warped = _warp(ir, u, v, d)
        g = 0.5 * (gl + _warp(gr, u, v, d)) * weight
        num = _box(g * (il - warped), w)
        den = _box(g * g, w)
        d -= np.clip(num / np.maximum(den, 1e-3), -0.5, 0.5)
    correlation = _zncc(il, _warp(ir, u, v, d), w)
    d[~known] = np.nan
    return d, correlation


def _zncc(a: Float32Array, b: Float32Array, window: int) -> Float32Array:
    """Zero-mean normalised cross-correlation of each pixel's window."""
    n = float(window * window)
    sa, sb = _box(a, window), _box(b, window)
    cov = _box(a * b, window) - sa * sb / n
    va = _box(a * a, window) - sa * sa / n
    vb = _box(b * b, window) - sb * sb / n
    return cov / np.sqrt(np.maximum(va * vb, 1e-6))


def texture_std(image: NDArray[np.uint8], window: int) -> Float32Array:
    """Grey-level standard deviation in each pixel's window."""
    f = image.astype(np.float32)
    mean = cv2.boxFilter(f, -1, (window, window), borderType=cv2.BORDER_REFLECT)
    mean_sq = cv2.boxFilter(f * f, -1, (window, window), borderType=cv2.BORDER_REFLECT)
    return np.sqrt(np.maximum(mean_sq - mean * mean, 0.0))


def valid_mask(left: NDArray[np.uint8], sgbm: Float32Array, disparity: Float32Array,
               correlation: Float32Array | None, settings: DenseSettings = DenseSettings()) -> BoolArray:
    """Pixels whose disparity to trust: found by SGBM, textured, converged, correlated, inside both images."""
    u, _ = _grid(left.shape)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(disparity) & (u - disparity >= settings.window) & (u < left.shape[1] - settings.window)
        ok &= texture_std(left, settings.window) >= settings.min_texture
        ok &= np.abs(disparity - sgbm) <= settings.max_shift
        if correlation is not None:
            ok &= correlation >= settings.min_correlation
    return ok


# ----------------------------------------------------------------------------- the pair


def dense_points(pair: StereoPair, pose: Transform | None = None, prior: HeightMap | None = None,
                 settings: DenseSettings = DenseSettings()) -> DenseCloud:
    """Site points of one rectified pair seen from ``pose`` (default: the pair's kinematic prior)."""
    pose = pose or pair.pose_prior
    clock = time.perf_counter()
    search = disparity_range(pair, pose, prior, settings)
    t_range = time.perf_counter()
    sgbm = sgbm_disparity(pair.left, pair.right, search, settings)
    t_sgbm = time.perf_counter()
    if settings.refine:
        disparity, correlation = refine_disparity(pair.left, pair.right, sgbm, settings)
    else:
        disparity, correlation = sgbm, None
    t_refine = time.perf_counter()
    ok = valid_mask(pair.left, sgbm, disparity, correlation, settings)
    s = settings.stride
    vs, us = np.nonzero(ok[::s, ::s])
    us, vs = (us * s).astype(float), (vs * s).astype(float)
    d = disparity[vs.astype(np.intp), us.astype(np.intp)].astype(float)
    points = pose.apply(triangulate(pair.intrinsics, pair.baseline, us, vs, d))
    timings = {"range_s": t_range - clock, "sgbm_s": t_sgbm - t_range, "refine_s": t_refine - t_sgbm,
               "points_s": time.perf_counter() - t_refine}
    return DenseCloud(points, np.column_stack([us, vs]), d, search, float(ok.mean()), timings)


__all__ = ["DenseCloud", "DenseSettings", "cast_depths", "dense_points", "disparity_range", "pixel_rays",
           "refine_disparity", "sgbm_disparity", "texture_std", "triangulate", "valid_mask"]
