"""The truth of feature tracks on a rendered sweep, for the tracking tests and benchmark.

The truth of a track: the ray through the detection pixel with the keyframe's TRUE
pose meets the TRUE terrain (bisection, independent of the tracker's own ray
marching), and that point is projected with the TRUE pose of the other view.
"""

from __future__ import annotations

import numpy as np

from earthcut.model.frames import Transform
from earthcut.plugins.inspection import tracking as T
from earthcut.plugins.inspection.observations import LEFT


def true_points(scene, pose: Transform, uv: np.ndarray) -> np.ndarray:
    """Where the rays through ``uv`` of a camera at ``pose`` meet the true terrain (bisection)."""
    k = scene.pairs[0].intrinsics
    dirs = T.pixel_rays(k, pose.rotation, uv)
    lo, hi = np.zeros(len(uv)), np.full(len(uv), 30.0)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        p = pose.translation + mid[:, None] * dirs
        above = p[:, 2] > scene.true_heights(p[:, :2])
        lo, hi = np.where(above, mid, lo), np.where(above, hi, mid)
    return pose.translation + (0.5 * (lo + hi))[:, None] * dirs


def true_view(scene, frame: int, side: int) -> Transform:
    pose = scene.true_poses[frame]
    return pose if side == LEFT else T.right_pose(pose, scene.pairs[0].baseline)


def project_true(scene, points: np.ndarray, frame: np.ndarray, side: np.ndarray) -> np.ndarray:
    k = scene.pairs[0].intrinsics
    out = np.full((len(points), 2), np.nan)
    for j, s in set(zip(frame.tolist(), side.tolist())):
        m = (frame == j) & (side == s)
        pose = true_view(scene, j, s)
        out[m] = T.project(k, pose.rotation, pose.translation, points[m])[0]
    return out


def feature_truth(scene, feats: T.FeatureSet) -> np.ndarray:
    """True 3D point of every keyframe feature."""
    out = np.empty((len(feats), 3))
    for j in np.unique(feats.frame):
        m = feats.frame == j
        out[m] = true_points(scene, scene.true_poses[j], feats.xy[m])
    return out


def detections(result: T.TrackResult) -> np.ndarray:
    """Which observations are the detections themselves (left image of the point's keyframe)."""
    obs = result.observations
    return (obs.side == LEFT) & (obs.frame == result.keyframe[obs.point])


def true_track_points(scene, result: T.TrackResult) -> np.ndarray:
    """The true 3D point ``(P, 3)`` of every track: its detection pixel's ray on the true terrain."""
    obs = result.observations
    detection = detections(result)
    det_uv = np.empty((obs.n_points, 2))
    det_uv[obs.point[detection]] = obs.uv[detection]
    points = np.empty((obs.n_points, 3))
    for j in np.unique(result.keyframe):  # one bisection per keyframe, all its points at once
        m = result.keyframe == j
        points[m] = true_points(scene, scene.true_poses[j], det_uv[m])
    return points


def observation_errors(scene, result: T.TrackResult) -> tuple[np.ndarray, np.ndarray]:
    """Distance of every observation from its true position, and which are the detections themselves."""
    obs = result.observations
    truth = project_true(scene, true_track_points(scene, result)[obs.point], obs.frame, obs.side)
    return np.linalg.norm(obs.uv - truth, axis=1), detections(result)
