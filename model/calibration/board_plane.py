"""The checkerboard's plane as each sensor sees it: from the camera's corners, and among a LiDAR scan's points.

In the camera, the board's pose follows from its detected corners and the calibrated lens
(``cv2.solvePnP``); its plane is the board frame's z = 0. In a LiDAR scan the board is a
flat patch among the ground's points: the points near where the board is expected (the
camera's board pose carried over by the nominal LiDAR-to-camera mount, with a margin for the
mount's error) are searched for a plane by RANSAC (vectorised: all hypotheses at once), then
the plane is refitted by least squares on its inliers. A patch with too few points is "not
found"; one whose points scatter about their plane by more than the LiDAR's noise allows,
or that leaves many of them off it, is "not planar" (a warped board, or a person's arm in
front of it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from earthcut.model.frames import Transform
from earthcut.model.lazy import lazy_module

from .board import BoardSpec
from .errors import CalibrationError
from .lens import Lens

cv2 = lazy_module("cv2")

FloatArray = NDArray[np.float64]

MIN_POINTS = 30  # board points a scan must have
MARGIN = 0.25  # m around the expected outline (from the nominal mount), and either side of the expected plane
TIGHT_MARGIN = 0.03  # m around the outline once the mount is calibrated
RANSAC_HYPOTHESES = 256
INLIER_SIGMAS = 3.0  # a point within this many noise sigmas of the plane is on it
MAX_RMS_FACTOR = 1.6  # RMS distance to the plane allowed, as a multiple of the range noise
MIN_INLIER_SHARE = 0.8  # of the points found well inside the expected outline
INTERIOR = 0.10  # m inside the outline: the mount's error cannot carry the board that far


@dataclass(frozen=True)
class Plane:
    """A plane ``normal . x = offset`` (unit normal) in some sensor's frame."""

    normal: FloatArray
    offset: float

    def distances(self, points: FloatArray) -> FloatArray:
        return points @ self.normal - self.offset


@dataclass(frozen=True)
class BoardPoints:
    """The board's points in one LiDAR capture (sensor frame), their least-squares plane and its fit."""

    points: FloatArray
    plane: Plane
    rms: float  # m, distance of the points to their plane


def camera_board_pose(corners: FloatArray, board: BoardSpec, lens: Lens) -> Transform:
    """The board's pose (board frame -> camera optical frame) from its inner corners [px] in one image."""
    ok, rvec, tvec = cv2.solvePnP(board.object_points(), np.asarray(corners, dtype=float).reshape(-1, 1, 2),
                                  lens.matrix(), lens.coefficients(), flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        raise CalibrationError("board_not_found", "the board's pose could not be solved from its corners")
    return Transform(cv2.Rodrigues(rvec)[0], np.asarray(tvec, dtype=float).reshape(3))


def pose_plane(pose: Transform) -> Plane:
    """The board's plane (its z = 0) in the frame its ``pose`` maps into."""
    normal = np.asarray(pose.rotation)[:, 2]
    return Plane(normal, float(normal @ np.asarray(pose.translation)))


def fit_plane(points: FloatArray) -> Plane:
    """Least-squares plane through ``points`` (N, 3): through their mean, normal along their least spread."""
    centre = points.mean(axis=0)
    normal = np.linalg.svd(points - centre, full_matrices=False)[2][-1]
    return Plane(normal, float(normal @ centre))


def _ransac(points: FloatArray, threshold: float, rng: np.random.Generator) -> NDArray[np.bool_]:
    """Inliers of the plane through three points that most points lie near (all hypotheses at once)."""
    picks = rng.integers(0, len(points), size=(RANSAC_HYPOTHESES, 3))
    a, b, c = points[picks[:, 0]], points[picks[:, 1]], points[picks[:, 2]]
    normals = np.cross(b - a, c - a)
    length = np.linalg.norm(normals, axis=1)
    good = length > 1e-9
    normals = normals[good] / length[good, None]
    offsets = np.einsum("ij,ij->i", normals, a[good])
    inliers = np.abs(points @ normals.T - offsets) < threshold  # (N, hypotheses)
    return inliers[:, int(np.argmax(inliers.sum(axis=0)))]


def segment_board(points: FloatArray, expected: Transform, board: BoardSpec, noise: float,
                  rng: np.random.Generator | None = None, label: str = "the scan",
                  margin: float = MARGIN) -> BoardPoints:
    """The board's points among a scan's ``points`` (sensor frame), ``expected`` the board's approximate pose
    (board frame -> sensor frame) and ``noise`` the LiDAR's 1-sigma range noise [m]; ``margin`` [m] around its
    outline is searched too (as far as the expected pose may be off; beyond the outline only the ground can
    come near the board's plane, so the margin is kept small once the pose is known well).

    Raises :class:`CalibrationError` (``board_not_found``, ``board_not_planar``) naming ``label``.
    """
    rng = rng or np.random.default_rng(0)
    local = expected.inverse().apply(points)
    x0, x1, y0, y1 = board.extent()
    near = ((local[:, 0] >= x0 - margin) & (local[:, 0] <= x1 + margin) & (local[:, 1] >= y0 - margin)
            & (local[:, 1] <= y1 + margin) & (np.abs(local[:, 2]) <= MARGIN))
    candidates = points[near]
    if len(candidates) < MIN_POINTS:
        raise CalibrationError("board_not_found",
                               f"the board was not found in {label}: {len(candidates)} points where it should be, "
                               f"{MIN_POINTS} are needed - hold it where the LiDAR sees it (within its vertical "
                               f"field of view, nearer) and not edge-on to it")
    threshold = INLIER_SIGMAS * max(noise, 1e-3)
    inliers = _ransac(candidates, threshold, rng)
    for _ in range(3):  # refit on the inliers, take the inliers of the refitted plane
        plane = fit_plane(candidates[inliers])
        inliers = np.abs(plane.distances(candidates)) < threshold
        if inliers.sum() < 3:
            break
    on = candidates[inliers]
    rms = float(np.sqrt(np.mean(plane.distances(on) ** 2))) if len(on) else float("inf")
    c = local[near]  # the share is counted well inside the outline, where nothing but the board can be
    interior = ((c[:, 0] >= x0 + INTERIOR) & (c[:, 0] <= x1 - INTERIOR) & (c[:, 1] >= y0 + INTERIOR)
                & (c[:, 1] <= y1 - INTERIOR))
    share = float(inliers[interior].mean()) if interior.any() else 0.0
    if len(on) < MIN_POINTS:
        raise CalibrationError("board_not_found",
                               f"the board was not found in {label}: only {len(on)} of the {len(candidates)} points "
                               f"where it should be lie on one plane, {MIN_POINTS} are needed")
    if rms > MAX_RMS_FACTOR * noise or share < MIN_INLIER_SHARE:
        raise CalibrationError("board_not_planar",
                               f"the board is not planar in {label}: its points lie {1000 * rms:.0f} mm (RMS) from "
                               f"their plane (the LiDAR's noise is {1000 * noise:.0f} mm) and {100 * (1 - share):.0f} % "
                               f"of those inside its outline are off it - use a flat, rigid board and keep hands, "
                               f"arms and the stand out from in front of it")
    return BoardPoints(on, plane, rms)


__all__ = ["BoardPoints", "MARGIN", "MIN_POINTS", "Plane", "TIGHT_MARGIN", "camera_board_pose", "fit_plane", "pose_plane", "segment_board"]
