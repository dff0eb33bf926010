"""LiDAR-to-camera calibration: the extrinsic that puts the LiDAR's board points on the camera's board planes.

Per capture epoch the camera gives the board's plane (:func:`.board_plane.camera_board_pose`
from its corners and the calibrated lens) and the LiDAR the board's points
(:func:`.board_plane.segment_board`, searched where the nominal mount puts the camera's
board). The transform ``camera_from_lidar`` minimises the distances of all board points to
their epoch's camera plane (least squares over the 6-DoF pose, from the nominal mount,
``scipy.optimize.least_squares``; each residual is a range: see :func:`_solve`); the points are then segmented again with the
solution and the pose solved once more. The planes must face at least three independent ways,
or the translation along some direction is not seen at all (:func:`normal_spread`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from earthcut.model.frames import Transform
from earthcut.model.lazy import lazy_module

from .board import BoardSpec
from .board_plane import MARGIN, TIGHT_MARGIN, BoardPoints, Plane, pose_plane, segment_board
from .errors import CalibrationError

optimize = lazy_module("scipy.optimize")
spatial = lazy_module("scipy.spatial.transform")

FloatArray = NDArray[np.float64]

MIN_VIEWS = 3  # planes: three independent normals fix the translation
MIN_NORMAL_SPREAD = 0.10  # smallest singular value of the normals / sqrt(views): about 8 deg of spread (1 sigma)
REFINEMENTS = 2  # segment with the nominal mount, solve; segment with the solution, solve again


@dataclass(frozen=True)
class LidarCameraView:
    """One epoch: the board's pose in the camera (board -> optical frame; None: corners not found) and the LiDAR's
    points of the same moment (sensor frame; several revolutions may be stacked)."""

    board_in_camera: Transform | None
    points: FloatArray


@dataclass(frozen=True)
class LidarCameraCalibration:
    """The LiDAR's pose in the camera's optical frame and how well the board points fit the camera's planes."""

    sensor: str
    camera_from_lidar: Transform  # p_camera = camera_from_lidar.apply(p_lidar)
    rms_mm: float  # point-to-plane, all used epochs
    view_rms_mm: tuple[float, ...]  # per used epoch
    view_offset_mm: tuple[float, ...]  # mean signed distance per used epoch (a plane's own error shows here)
    view_points: tuple[int, ...]
    used_views: tuple[int, ...]
    skipped: tuple[str, ...]
    normal_spread: float
    sigma_translation_mm: float  # 1-sigma, largest axis, from the fit's Jacobian and residuals
    sigma_rotation_deg: float


def normal_spread(normals: FloatArray) -> float:
    """How independently the planes face: the smallest singular value of the unit normals (K, 3) over sqrt(K)."""
    return float(np.linalg.svd(normals, compute_uv=False)[-1] / math.sqrt(len(normals)))


def _pose(x: FloatArray, nominal: Transform) -> Transform:
    """The correction ``x`` (rotation vector, translation; in the LiDAR's own frame, about its origin) applied to
    ``nominal``: its translation part moves the LiDAR's origin, so its covariance is the position's."""
    return nominal @ Transform(spatial.Rotation.from_rotvec(x[:3]).as_matrix(), x[3:])


def _solve(boards: Sequence[BoardPoints], planes: Sequence[Plane], nominal: Transform
           ) -> tuple[Transform, FloatArray, FloatArray]:
    """Least squares over the ranges: the pose, the points' distances to their planes [m] and the 6 x 6
    covariance of the correction.

    A LiDAR measures a range along a known direction, so the residual is the range measured minus
    the range at which the ray meets the camera's plane: the points' own positions are not treated as
    exact. (Point-to-plane distances of noisy points are not: the noise along the rays then pulls the
    rotation toward making them graze the planes, by ~0.05 deg at 3 cm range noise.)
    """
    points = np.concatenate([b.points for b in boards])
    ranges = np.linalg.norm(points, axis=1)
    rays = points / ranges[:, None]
    normals = np.concatenate([np.broadcast_to(p.normal, b.points.shape) for b, p in zip(boards, planes)])
    offsets = np.concatenate([np.full(len(b.points), p.offset) for b, p in zip(boards, planes)])

    def predicted(x: FloatArray) -> FloatArray:
        pose = _pose(x, nominal)
        along = np.einsum("ij,ij->i", rays @ np.asarray(pose.rotation).T, normals)
        return (offsets - normals @ np.asarray(pose.translation)) / along

    fit = optimize.least_squares(lambda x: ranges - predicted(x), np.zeros(6), method="lm",
                                 x_scale=np.array([0.01] * 3 + [0.05] * 3), xtol=1e-12, ftol=1e-12)
    jac = np.asarray(fit.jac)
    variance = float(fit.fun @ fit.fun) / max(len(fit.fun) - 6, 1)
    cov = np.linalg.pinv(jac.T @ jac) * variance
    pose = _pose(fit.x, nominal)
    distances = np.einsum("ij,ij->i", pose.apply(points), normals) - offsets
    return pose, distances, cov


def calibrate_lidar_camera(views: Sequence[LidarCameraView], board: BoardSpec, nominal: Transform, noise: float,
                           sensor: str = "lidar", min_views: int = MIN_VIEWS,
                           min_spread: float = MIN_NORMAL_SPREAD) -> LidarCameraCalibration:
    """``camera_from_lidar`` from the epochs of a capture; ``nominal`` is the mount's drawing value (the start and
    the segmentation's guess), ``noise`` the LiDAR's 1-sigma range noise [m].

    Raises :class:`CalibrationError` for a capture that cannot fix it: ``too_few_views``,
    ``board_not_found``/``board_not_planar`` (when too few epochs are left without them) or
    ``poor_conditioning`` (the planes do not face three independent ways).
    """
    estimate = nominal
    for refinement in range(REFINEMENTS):
        margin = MARGIN if refinement == 0 else TIGHT_MARGIN
        used, boards, planes, skipped, problems = [], [], [], [], []
        for i, view in enumerate(views):
            if view.board_in_camera is None:
                skipped.append(f"view {i + 1}: the camera did not find the board")
                problems.append("board_out_of_view")
                continue
            expected = estimate.inverse() @ view.board_in_camera
            try:
                found = segment_board(view.points, expected, board, noise, np.random.default_rng(i),
                                      label=f"the {sensor}'s scan of view {i + 1}", margin=margin)
            except CalibrationError as exc:
                skipped.append(f"view {i + 1}: {exc.message}")
                problems.append(exc.problem)
                continue
            used.append(i)
            boards.append(found)
            planes.append(pose_plane(view.board_in_camera))
        if len(used) < min_views:
            problem = max(set(problems), key=problems.count) if problems else "too_few_views"
            problem = "too_few_views" if problem == "board_out_of_view" else problem
            raise CalibrationError(problem, f"the {sensor} and the camera both saw the board in only {len(used)} of "
                                            f"{len(views)} views; at least {min_views} are needed"
                                   + (": " + "; ".join(skipped) if skipped else ": capture more board poses"))
        spread = normal_spread(np.array([p.normal for p in planes]))
        if spread < min_spread:
            raise CalibrationError(
                "poor_conditioning",
                f"the board faced nearly the same way in every view (spread {spread:.3f}, at least {min_spread} is "
                f"needed): the {sensor}'s offset along some direction cannot be seen - tilt the board 20-40 deg "
                f"left, right, toward and away from the sensors between views")
        estimate, residual, cov = _solve(boards, planes, nominal)
    counts = [len(b.points) for b in boards]
    splits = np.split(residual, np.cumsum(counts)[:-1])
    return LidarCameraCalibration(
        sensor, estimate, 1000.0 * float(np.sqrt(np.mean(residual ** 2))),
        tuple(1000.0 * float(np.sqrt(np.mean(r ** 2))) for r in splits),
        tuple(1000.0 * float(r.mean()) for r in splits), tuple(counts), tuple(used), tuple(skipped), spread,
        1000.0 * float(np.sqrt(np.max(np.diag(cov)[3:]))), math.degrees(float(np.sqrt(np.max(np.diag(cov)[:3])))))


__all__ = ["LidarCameraCalibration", "LidarCameraView", "MIN_VIEWS", "calibrate_lidar_camera", "normal_spread"]
