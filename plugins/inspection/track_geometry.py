"""Camera geometry of the inspection tracker: rays, projections, the ground map and planes.

Cameras are pinhole (:class:`~earthcut.model.messages.CameraIntrinsics`, optical
z forward) with a pose whose rotation takes optical to site coordinates and whose
translation is the camera centre; the right camera of a rectified pair sits
``baseline`` along the left one's x axis. Every function takes batches: arrays of
pixels, points or poses, no Python loops per feature.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from earthcut.model.frames import Transform
from earthcut.model.grid import HeightMap
from earthcut.model.messages import CameraIntrinsics

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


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


__all__ = ["intersect_heightmap", "map_normals", "pixel_rays", "plane_jacobian", "point_normals", "project",
           "right_pose", "triangulate_rays"]
