"""From the three sweeps' images and scans to LiDAR-to-LiDAR over the boom angle and sensors-to-vehicle.

Per epoch the left image's corners give the board's pose in the camera (the calibrated lens,
``cv2.solvePnP``), read consistently through each sweep (a corner detector may start the grid from
either end: a reading 180 deg off the first epoch's is turned back). The boom sweep's poses chain
to the LiDARs' relative poses through the LiDAR-to-camera extrinsics (its first epoch must be the
capture pose they were solved at); the swing and stick sweeps give the two reference axes in the
camera (:func:`.revolute.fit_revolute`), carried into the boom LiDAR's frame; then
:func:`.lidar_lidar.calibrate_lidar_lidar` and :func:`.vehicle.sensors_to_vehicle`. Where the boom sweep
has scans, the cabin LiDAR checks that the board stood still (its board points at every boom angle on
the first epoch's plane, within :data:`MAX_BOARD_SHIFT_MM`) and the boom LiDAR's board points are compared
with the camera's plane at each angle (its extrinsic holds over the sweep).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from earthcut.model.frames import Transform, rot_z

from .board import BoardSpec
from .board_plane import TIGHT_MARGIN, camera_board_pose, pose_plane, segment_board
from .boom_frames import BoomFrames
from .capture import Epoch
from .compare import rotation_angle_deg
from .detect import canonical_order, find_corners
from .errors import CalibrationError
from .lens import Lens
from .lidar_lidar import BoomReferences, LidarLidarCalibration, calibrate_lidar_lidar, camera_chain_relatives
from .pose_covariance import pose_covariance
from .revolute import AxisEstimate, RevoluteFit, fit_revolute
from .vehicle import VehicleCalibration, sensors_to_vehicle

MAX_BOARD_SHIFT_MM = 10.0  # the cabin LiDAR's board points off the first epoch's plane: the board moved
SAME_POSE_RAD = 1e-4  # the boom sweep's first epoch and the capture pose: the arm not moved between
MIN_SIGMA_DIRECTION = 1e-4  # rad, a reference axis's direction at best
MIN_SIGMA_POINT = 0.5e-3  # m, its place


@dataclass(frozen=True)
class BoomSolution:
    """LiDAR-to-LiDAR, sensors-to-vehicle, the reference axes (camera frame) and the sweep's LiDAR checks."""

    lidar_lidar: LidarLidarCalibration
    vehicle: VehicleCalibration
    swing: RevoluteFit
    stick: RevoluteFit
    board_shift_mm: tuple[float, ...]  # per boom epoch, the cabin LiDAR's board points off the first plane
    boom_lidar_offset_mm: tuple[float, ...]  # per boom epoch, the boom LiDAR's points off the camera's plane


def _flip(board: BoardSpec) -> Transform:
    """The board frame of the grid read from its other end."""
    return Transform(rot_z(math.pi), np.array([(board.cols - 1) * board.square, (board.rows - 1) * board.square,
                                               0.0]))


def board_poses(epochs: Sequence[Epoch], board: BoardSpec, lens: Lens, label: str) -> list[Transform]:
    """The board's pose (board -> left optical frame) at each epoch, read the same way as at the first."""
    flip = _flip(board)
    poses: list[Transform] = []
    for i, epoch in enumerate(epochs):
        corners = find_corners(epoch.left, board)
        if corners is None:
            raise CalibrationError("board_out_of_view",
                                   f"the camera did not find the whole board in epoch {i + 1} of {label}: keep it "
                                   f"wholly in view of the boom camera over the sweep (the plan's angles do)")
        pose = camera_board_pose(canonical_order(corners), board, lens)
        if poses:
            turned = pose @ flip
            ref = np.asarray(poses[0].rotation)
            if rotation_angle_deg(np.asarray(turned.rotation) @ ref.T) < rotation_angle_deg(
                    np.asarray(pose.rotation) @ ref.T):
                pose = turned
        poses.append(pose)
    return poses


def _lidar_checks(epochs: Sequence[Epoch], poses: Sequence[Transform], board: BoardSpec,
                  camera_from: dict[str, Transform], noise: dict[str, float]
                  ) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The cabin LiDAR's board shift and the boom LiDAR's offset from the camera's plane per epoch [mm]."""
    if not all("cabin_lidar" in e.scans and "boom_lidar" in e.scans for e in epochs):
        return (), ()
    still = camera_from["cabin_lidar"].inverse() @ poses[0]  # the board in the cabin LiDAR, if it stood still
    plane = pose_plane(still)
    shifts, offsets = [], []
    for i, (epoch, pose) in enumerate(zip(epochs, poses)):
        label = f"the cabin_lidar's scan of boom epoch {i + 1}"
        try:
            found = segment_board(np.asarray(epoch.scans["cabin_lidar"], dtype=float), still, board,
                                  noise["cabin_lidar"], np.random.default_rng(100 + i), label, margin=TIGHT_MARGIN)
        except CalibrationError as exc:
            raise CalibrationError("board_moved", f"{exc.message}; the board should have stood still where the "
                                                  f"cabin LiDAR saw it at the first epoch") from exc
        shifts.append(1000.0 * float(np.mean(plane.distances(found.points))))
        seen = camera_from["boom_lidar"].inverse() @ pose
        try:
            mine = segment_board(np.asarray(epoch.scans["boom_lidar"], dtype=float), seen, board, noise["boom_lidar"],
                                 np.random.default_rng(200 + i), f"the boom_lidar's scan of boom epoch {i + 1}",
                                 margin=TIGHT_MARGIN)
            offsets.append(1000.0 * float(np.mean(pose_plane(seen).distances(mine.points))))
        except CalibrationError:
            offsets.append(float("nan"))
    shift = np.asarray(shifts) - shifts[0]
    worst = int(np.argmax(np.abs(shift)))
    if abs(shift[worst]) > MAX_BOARD_SHIFT_MM:
        raise CalibrationError("board_moved",
                               f"the board moved during the boom sweep: at epoch {worst + 1} the cabin LiDAR sees it "
                               f"{abs(shift[worst]):.0f} mm off where it stood at the first (at most "
                               f"{MAX_BOARD_SHIFT_MM:.0f} mm) - fix the stand and repeat the boom sweep")
    return tuple(float(s) for s in shift), tuple(offsets)


def _in_lidar(fit: RevoluteFit | None, to_lidar: Transform) -> AxisEstimate | None:
    """A reference axis carried into the boom LiDAR's frame, its covariance floored (the fit's own misses what
    the LiDAR-to-camera extrinsic adds)."""
    if fit is None:
        return None
    return fit.estimate.transformed(to_lidar).floored(MIN_SIGMA_DIRECTION, MIN_SIGMA_POINT)


def _covariances(poses: Sequence[Transform], board: BoardSpec, lens: Lens, sigma_px: float) -> list[np.ndarray]:
    return [pose_covariance(p, board, lens, sigma_px) for p in poses]


def solve_sweeps(sweeps: dict[str, list[Epoch]], capture_joints: np.ndarray, board: BoardSpec, lens: Lens,
                 camera_from: dict[str, Transform], noise: dict[str, float], frames: BoomFrames,
                 nominal: dict[str, Transform], sigma_px: float = 0.06) -> BoomSolution:
    """LiDAR-to-LiDAR and sensors-to-vehicle from the sweeps; ``camera_from`` holds each LiDAR's LiDAR-to-camera
    extrinsic (LiDAR -> left optical frame at the capture pose, joint angles ``capture_joints``), ``nominal`` the
    machine file's cabin LiDAR -> {b0} (``cabin_lidar``) and boom LiDAR -> boom link (``boom_lidar``),
    ``sigma_px`` the corners' noise (the left camera's reprojection RMS): every view weighs by its pose's
    covariance (:mod:`.pose_covariance`)."""
    missing = [name for name in ("boom", "swing", "stick") if not sweeps.get(name)]
    if "boom" in missing:
        raise CalibrationError("too_few_angles", "the capture has no boom sweep: LiDAR-to-LiDAR needs the boom "
                                                 "at several angles with the board still")
    boom = sweeps["boom"]
    if np.max(np.abs(np.asarray(boom[0].joints) - np.asarray(capture_joints))) > SAME_POSE_RAD:
        raise CalibrationError("mismatched_capture",
                               "the boom sweep's first epoch is not at the capture pose: the LiDAR-to-camera "
                               "extrinsics hold there only - start the sweep without moving the arm")
    poses = board_poses(boom, board, lens, "the boom sweep")
    relatives = camera_chain_relatives(poses, camera_from["cabin_lidar"], camera_from["boom_lidar"], board.centre(),
                                       _covariances(poses, board, lens, sigma_px))
    epochs = [dataclasses.replace(r, angle=float(e.joints[1])) for e, r in zip(boom, relatives)]
    shifts, offsets = _lidar_checks(boom, poses, board, camera_from, noise)
    to_boom_lidar = camera_from["boom_lidar"].inverse()
    centre = board.centre()
    swing = stick = None
    swing_angle = float(capture_joints[1])
    if sweeps.get("swing"):
        views = board_poses(sweeps["swing"], board, lens, "the swing sweep")
        swing = fit_revolute(views, "the swing", carried="camera", anchor=centre,
                             covariances=_covariances(views, board, lens, sigma_px))
        swing_angle = float(sweeps["swing"][0].joints[1])
    if sweeps.get("stick"):
        views = board_poses(sweeps["stick"], board, lens, "the stick sweep")
        stick = fit_revolute(views, "the stick", carried="board", anchor=centre,
                             covariances=_covariances(views, board, lens, sigma_px))
    references = BoomReferences(_in_lidar(swing, to_boom_lidar), swing_angle, _in_lidar(stick, to_boom_lidar))
    lidars = calibrate_lidar_lidar(epochs, references, frames, nominal["cabin_lidar"], nominal["boom_lidar"])
    assert swing is not None and stick is not None  # calibrate_lidar_lidar refuses a capture without them
    vehicle = sensors_to_vehicle(lidars, camera_from["boom_lidar"], frames)
    return BoomSolution(lidars, vehicle, swing, stick, shifts, offsets)


__all__ = ["BoomSolution", "MAX_BOARD_SHIFT_MM", "board_poses", "solve_sweeps"]
