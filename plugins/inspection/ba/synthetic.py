"""Synthetic stereo-sweep BA problems with known answers, shaped like the mission's.

A downward-looking rectified pair (f = 900 px, 1280 x 720, baseline 0.3 m) about
4 m above gently undulating ground, swung along an arc (default 60 deg, radius
4.5 m) about a vertical axis; its image x axis points radially. Ground points are
tracked over a few consecutive pairs each (a random run of the pairs that see
them), both cameras observe them with Gaussian pixel noise, a share of the
observations can be made gross outliers (drawn from their own random stream, so
the same sweep can be had with and without them), and the pose priors are the true poses
perturbed by the kinematic error. Initial points come from
:func:`.triangulate.triangulate_stereo` with the priors, as in the mission.
Used by the tests and the benchmark.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from earthcut.model.frames import Transform
from earthcut.model.messages import CameraIntrinsics

from ..base import PoseSigma
from ..observations import Observations
from .camera import pixels, stack_poses, to_camera
from .rig import RigProblem
from .rotation import exp_so3, log_so3
from .triangulate import triangulate_stereo

FloatArray = NDArray[np.float64]

INTRINSICS = CameraIntrinsics(width=1280, height=720, fx=900.0, fy=900.0, cx=639.5, cy=359.5)


@dataclass
class SyntheticSweep:
    """A problem and the truth it was made from."""

    problem: RigProblem
    true_poses: list[Transform]
    true_points: FloatArray  # (P, 3)
    outlier: NDArray[np.bool_]  # (M,) observations that were displaced

    def pose_errors(self, poses: list[Transform]) -> tuple[FloatArray, FloatArray]:
        """Rotation error [deg] and centre error [m] of each pose against the truth."""
        rot, centre = stack_poses(poses)
        true_rot, true_centre = stack_poses(self.true_poses)
        angle = np.linalg.norm(log_so3(np.swapaxes(true_rot, 1, 2) @ rot), axis=1)
        return np.degrees(angle), np.linalg.norm(centre - true_centre, axis=1)

    def point_errors(self, points: FloatArray) -> FloatArray:
        """Distance of each point from the truth [m] (NaN where not finite)."""
        return np.linalg.norm(np.asarray(points) - self.true_points, axis=1)


def ground_height(x: FloatArray, y: FloatArray) -> FloatArray:
    """Gently undulating ground, +-15 cm."""
    return 0.1 * np.sin(0.9 * x) * np.cos(0.7 * y) + 0.05 * np.sin(2.3 * y + 0.4)


def arc_poses(pairs: int, arc_deg: float = 60.0, radius: float = 4.5, height: float = 4.0) -> list[Transform]:
    """Downward left-camera poses along the arc, image x radial (optical z = -site z)."""
    poses = []
    for theta in np.radians(np.linspace(-arc_deg / 2.0, arc_deg / 2.0, pairs)):
        c, s = math.cos(theta), math.sin(theta)
        rotation = np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])  # columns: x radial, y, z down
        poses.append(Transform(rotation, np.array([radius * c, radius * s, height])))
    return poses


def synthetic_sweep(pairs: int = 24, *, seed: int = 0, points_per_image: int = 350, arc_deg: float = 60.0,
                    radius: float = 4.5, height: float = 4.0, baseline: float = 0.3, pixel_noise: float = 0.5,
                    pose_sigma: PoseSigma = PoseSigma(), track_length: tuple[int, int] = (2, 8),
                    outlier_share: float = 0.0, outlier_px: float = 20.0,
                    intrinsics: CameraIntrinsics = INTRINSICS) -> SyntheticSweep:
    """A sweep of ``pairs`` stereo pairs seeing about ``points_per_image`` tracked points each."""
    rng = np.random.default_rng(seed)
    true_poses = arc_poses(pairs, arc_deg, radius, height)
    rot, centre = stack_poses(true_poses)
    # candidate ground points over the swept footprint, uniform by area
    half_x = (intrinsics.width / 2.0) / intrinsics.fx * height + 0.2
    half_y = (intrinsics.height / 2.0) / intrinsics.fy * height + 0.2
    r_lo, r_hi = radius - half_x, radius + half_x
    span = math.radians(arc_deg) / 2.0 + math.atan2(half_y, max(r_lo, 0.5))
    area = span * (r_hi**2 - r_lo**2)
    # density that leaves enough tracked points per image after tracks keep only a run of the pairs
    spacing = radius * math.radians(arc_deg) / max(pairs - 1, 1)
    run = min(float(pairs), 2.0 * half_y / max(spacing, 1e-9))
    mean_track = min(0.5 * (track_length[0] + track_length[1]), run)
    density = 1.5 * points_per_image / (4.0 * half_x * half_y) * run / mean_track
    pool = int(area * density) + 100
    r = np.sqrt(rng.uniform(r_lo**2, r_hi**2, pool))
    phi = rng.uniform(-span, span, pool)
    xy = np.stack([r * np.cos(phi), r * np.sin(phi)], -1)
    ground = np.column_stack([xy, ground_height(xy[:, 0], xy[:, 1])])
    # visibility in both cameras of every pair
    n = ground.shape[0]
    frame = np.repeat(np.arange(pairs), n)
    point = np.tile(np.arange(n), pairs)
    visible = np.ones(pairs * n, dtype=bool)
    for side in (0, 1):
        xs = to_camera(rot, centre, frame, np.full(frame.shape, side), baseline, ground[point])
        uv = pixels(intrinsics, xs)
        visible &= (xs[:, 2] > 0.5) & (uv[:, 0] >= 0) & (uv[:, 0] < intrinsics.width) & (uv[:, 1] >= 0) & \
            (uv[:, 1] < intrinsics.height)
    vis = visible.reshape(pairs, n)
    # each point tracked over a random run of consecutive pairs among those that see it
    first_seen = np.where(vis.any(0), vis.argmax(0), pairs)
    last_seen = np.where(vis.any(0), pairs - 1 - vis[::-1].argmax(0), -1)
    length = rng.integers(track_length[0], track_length[1] + 1, n)
    room = last_seen - first_seen + 1
    length = np.minimum(length, room)
    start = first_seen + np.floor(rng.random(n) * np.maximum(room - length + 1, 1)).astype(int)
    frames = np.arange(pairs)[:, None]
    tracked = vis & (frames >= start) & (frames < start + length) & (length >= 2)
    # thin to the wanted density
    per_image = tracked.sum() / max(pairs, 1)
    keep_point = rng.random(n) < min(1.0, points_per_image / max(per_image, 1e-9))
    tracked &= keep_point
    keep_point &= tracked.sum(0) >= 2
    ground, tracked = ground[keep_point], tracked[:, keep_point]
    f_idx, p_idx = np.nonzero(tracked)
    m = f_idx.shape[0]
    frame = np.concatenate([f_idx, f_idx])
    point = np.concatenate([p_idx, p_idx])
    side = np.concatenate([np.zeros(m, np.int64), np.ones(m, np.int64)])
    order = np.lexsort((side, frame, point))
    frame, point, side = frame[order].astype(np.int64), point[order].astype(np.int64), side[order]
    uv = pixels(intrinsics, to_camera(rot, centre, frame, side, baseline, ground[point]))
    uv += pixel_noise * rng.standard_normal(uv.shape)
    spoil = np.random.default_rng([seed, 1])  # its own stream: the same sweep with and without outliers
    outlier = spoil.random(uv.shape[0]) < outlier_share
    angle = spoil.uniform(0.0, 2.0 * np.pi, int(outlier.sum()))
    uv[outlier] += outlier_px * np.stack([np.cos(angle), np.sin(angle)], -1)
    obs = Observations(frame, side, point, uv, pairs, int(ground.shape[0]))
    # kinematic priors: the truth perturbed in rotation (optical frame) and position (site frame)
    omega = pose_sigma.rotation * rng.standard_normal((pairs, 3))
    shift = pose_sigma.translation * rng.standard_normal((pairs, 3))
    priors = [Transform(p.rotation @ exp_so3(w), p.translation + t) for p, w, t in zip(true_poses, omega, shift)]
    initial = triangulate_stereo(intrinsics, baseline, priors, obs)
    problem = RigProblem(intrinsics, baseline, priors, obs, initial, pose_sigma, pixel_sigma=max(pixel_noise, 1e-3))
    return SyntheticSweep(problem, true_poses, ground, outlier)


__all__ = ["INTRINSICS", "SyntheticSweep", "arc_poses", "ground_height", "synthetic_sweep"]
