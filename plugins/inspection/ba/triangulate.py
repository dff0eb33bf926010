"""Initial 3D points for bundle adjustment, in closed form.

A rectified pair gives depth directly from disparity, ``Z = fx b / (u_left - u_right)``,
so each point is placed from its left and right observations in the first pair that
has both. Points with no such pair (or no positive disparity) fall back to the
least-squares intersection of all their viewing rays (the midpoint method); a point
that still has no well-conditioned solution is NaN.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from earthcut.model.frames import Transform
from earthcut.model.messages import CameraIntrinsics

from ..observations import LEFT, RIGHT, Observations
from .camera import stack_poses
from .schur import summing_matrix

FloatArray = NDArray[np.float64]

MIN_DISPARITY = 0.1  # px
MIN_PARALLAX = 1e-6  # smallest eigenvalue of the rays' normal matrix accepted by the fallback


def _stereo(intrinsics: CameraIntrinsics, baseline: float, rot: FloatArray, centre: FloatArray,
            o: Observations) -> FloatArray:
    """Points from the first pair with both observations and positive disparity (NaN where none)."""
    out = np.full((o.n_points, 3), np.nan)
    n_frames = max(o.n_frames, 1)
    left, right = np.flatnonzero(o.side == LEFT), np.flatnonzero(o.side == RIGHT)
    key_l = o.point[left] * n_frames + o.frame[left]
    key_r = o.point[right] * n_frames + o.frame[right]
    keys, il, ir = np.intersect1d(key_l, key_r, assume_unique=False, return_indices=True)
    il, ir = left[il], right[ir]
    disparity = o.uv[il, 0] - o.uv[ir, 0]
    good = disparity > MIN_DISPARITY
    keys, il, ir, disparity = keys[good], il[good], ir[good], disparity[good]
    # keys are sorted by point then frame: the first of each point is its first pair
    _, first = np.unique(keys // n_frames, return_index=True)
    il, ir, disparity = il[first], ir[first], disparity[first]
    z = intrinsics.fx * baseline / disparity
    v = 0.5 * (o.uv[il, 1] + o.uv[ir, 1])
    cam = np.stack([(o.uv[il, 0] - intrinsics.cx) * z / intrinsics.fx, (v - intrinsics.cy) * z / intrinsics.fy, z], -1)
    f = o.frame[il]
    out[o.point[il]] = np.einsum("nij,nj->ni", rot[f], cam) + centre[f]
    return out


def _rays(intrinsics: CameraIntrinsics, baseline: float, rot: FloatArray, centre: FloatArray,
          o: Observations) -> FloatArray:
    """Least-squares intersection of each point's viewing rays (NaN where they do not meet well)."""
    d_cam = np.stack([(o.uv[:, 0] - intrinsics.cx) / intrinsics.fx, (o.uv[:, 1] - intrinsics.cy) / intrinsics.fy,
                      np.ones(len(o))], -1)
    d = np.einsum("mij,mj->mi", rot[o.frame], d_cam)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    origin = centre[o.frame] + baseline * o.side[:, None] * rot[o.frame][:, :, 0]
    proj = np.eye(3) - d[:, :, None] * d[:, None, :]  # (I - d d^T): distance to the ray
    to_point = summing_matrix(o.point, o.n_points)
    a = (to_point @ proj.reshape(-1, 9)).reshape(-1, 3, 3)
    b = to_point @ np.einsum("mij,mj->mi", proj, origin)
    out = np.full((o.n_points, 3), np.nan)
    ok = np.linalg.eigvalsh(a)[:, 0] > MIN_PARALLAX
    out[ok] = np.linalg.solve(a[ok], b[ok][:, :, None])[:, :, 0]
    return out


def triangulate_stereo(intrinsics: CameraIntrinsics, baseline: float, poses: Sequence[Transform] | Transform,
                       observations: Observations) -> FloatArray:
    """Initial site points ``(P, 3)``: stereo depth in each point's first pair, else ray intersection, else NaN."""
    rot, centre = stack_poses(poses)
    points = _stereo(intrinsics, baseline, rot, centre, observations)
    missing = ~np.all(np.isfinite(points), axis=1)
    if np.any(missing):
        sub, _ = observations.of_points(np.flatnonzero(missing))
        points[missing] = _rays(intrinsics, baseline, rot, centre, sub)
    return points


__all__ = ["triangulate_stereo"]
