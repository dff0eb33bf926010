"""The three sweeps after the board capture: boom and swing with the board on its stand, stick with it on the bucket.

LiDAR-to-LiDAR needs the boom at several angles, and its offset and the cabin LiDAR's place need
the swing and the stick axes (:mod:`.lidar_lidar`). What a worker does on site: stand the board
on its stand (or lean it on something firm) where the boom camera sees it from the capture pose,
step away, and the operator moves the boom through a range of angles and back, then swings the
cabin through a range and back - the board untouched throughout; then the board is strapped to
the back of the bucket, facing the boom camera, and the operator curls the stick through a range
with the bucket cylinder held. :func:`plan_sweeps` picks the stand's pose among the capture plan's
board poses (the one that stays wholly in both images over the widest boom and swing ranges, tilted
for a well-conditioned pose), the ranges, and the stick pose and board mount that keep the board
in view, in front of the arm and the bucket off the ground; :func:`sweep_instructions` says it to
the people doing it. Nominal sensor mounts are enough for planning.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from earthcut.model.bodies import BoxSet
from earthcut.model.frames import BasePose, Transform, rot_x
from earthcut.model.inspection_pose import camera_pose
from earthcut.model.machine import Machine

from .board import BoardSpec
from .errors import CalibrationError
from .lens import StereoRig
from .plan import PlannedView, fits, instructions

FloatArray = NDArray[np.float64]
Ground = Callable[[float, float], float]

BOOM_RANGES_DEG = (14.0, 12.0, 10.0)  # either side of the capture pose's boom angle, widest tried first
SWING_RANGES_DEG = (20.0, 18.0, 15.0, 12.0, 10.0)
STICK_RANGES_DEG = (16.0, 14.0, 12.0, 10.0, 8.0)
BOOM_EPOCHS, SWING_EPOCHS, STICK_EPOCHS = 7, 9, 9  # the boom's with scans (the LiDAR check), the others images only
STICK_ANGLES_DEG = (-125.0, -135.0, -115.0, -145.0)  # folded: the bucket under the boom camera
BUCKET_ANGLES_DEG = (-60.0, -45.0, -75.0, -30.0)  # opened enough not to hide a board strapped to its back
BUCKET_BOARD_DISTANCE = (2.7, 3.0, 2.4)  # m from the camera along its axis, at the stick sweep's middle
BUCKET_BOARD_TILT_DEG = 20.0
MIN_TILT_DEG = 20.0  # the stand's board is tilted at least this much from facing the camera
BUCKET_CLEARANCE = 0.3  # m, the cutting edge above the ground


@dataclass(frozen=True)
class SweepPlan:
    """The joint angles [rad] of each sweep's epochs (the first of the boom and swing sweeps at the capture
    pose), the stand's board pose (board -> site) and the bucket board's mount (board -> bucket link)."""

    stand: PlannedView
    boom: tuple[FloatArray, ...]
    swing: tuple[FloatArray, ...]
    stick: tuple[FloatArray, ...]
    bucket_board: Transform

    def sweeps(self) -> dict[str, tuple[FloatArray, ...]]:
        return {"boom": self.boom, "swing": self.swing, "stick": self.stick}


def _offsets(span: float, count: int, first_zero: bool) -> FloatArray:
    """``count`` angles over +-span [deg -> rad], the middle one first when ``first_zero``."""
    values = np.linspace(-span, span, count)
    if first_zero:
        values = np.concatenate([[0.0], values[np.abs(values) > 1e-9]])
    return np.radians(values)


def _cameras(machine: Machine, base: BasePose, thetas: Sequence[FloatArray]) -> list[Transform] | None:
    """The nominal left camera's pose at each joint-angle vector; None when one is out of the joints' range."""
    k = machine.kinematics
    out = []
    for theta in thetas:
        if np.any(theta[1:] < k.angle_min - 1e-9) or np.any(theta[1:] > k.angle_max + 1e-9):
            return None
        out.append(camera_pose(machine, k.cylinder_lengths(theta), base))
    return out


def _occluded(points: FloatArray, origin: FloatArray, boxes: BoxSet) -> bool:
    """Whether any ray from ``origin`` to ``points`` (N, 3) passes through a box first (slab test, all at once)."""
    d = points - origin
    length = np.linalg.norm(d, axis=1)
    d = d / length[:, None]
    local_d = np.einsum("nj,bjk->nbk", d, boxes.rotations)
    local_o = np.einsum("bj,bjk->bk", origin - boxes.centres, boxes.rotations)
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-boxes.half_extents - local_o) / local_d
        t2 = (boxes.half_extents - local_o) / local_d
    near = np.nanmax(np.minimum(t1, t2), axis=-1)
    far = np.nanmin(np.maximum(t1, t2), axis=-1)
    return bool(np.any((near <= far) & (far > 0.0) & (near < length[:, None] - 0.02)))


def _board_points(board: BoardSpec, pose: Transform) -> FloatArray:
    """The board's outline corners and a 4 x 4 grid over it, in the site frame."""
    x0, x1, y0, y1 = board.extent()
    gx, gy = np.meshgrid(np.linspace(x0, x1, 4), np.linspace(y0, y1, 4))
    return pose.apply(np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], axis=-1))


def _stand(machine: Machine, base: BasePose, theta: FloatArray, views: Sequence[PlannedView], rig: StereoRig,
           board: BoardSpec, ground: Ground) -> tuple[PlannedView, float, float]:
    """The stand's board pose and the boom and swing ranges [deg] it stays in view over."""
    candidates = [v for v in views if math.hypot(*v.tilt_deg) >= MIN_TILT_DEG] or list(views)
    best: tuple[float, PlannedView, float, float] | None = None
    for view in candidates:
        for boom in BOOM_RANGES_DEG:
            cams = _cameras(machine, base, [theta + np.array([0.0, a, 0.0, 0.0])
                                            for a in _offsets(boom, BOOM_EPOCHS, True)])
            if cams is not None and all(fits(board, view.pose, c, rig, ground) for c in cams):
                break
        else:
            continue
        for swing in SWING_RANGES_DEG:
            cams = _cameras(machine, base, [theta + np.array([a, 0.0, 0.0, 0.0])
                                            for a in _offsets(swing, SWING_EPOCHS, True)])
            if cams is not None and all(fits(board, view.pose, c, rig, ground) for c in cams):
                break
        else:
            continue
        score = boom * swing
        if best is None or score > best[0]:
            best = (score, view, boom, swing)
    if best is None:
        raise CalibrationError("board_out_of_view",
                               "no board pose of the capture plan stays in both images while the boom moves by "
                               f"+-{BOOM_RANGES_DEG[-1]:.0f} deg and the cabin swings by +-{SWING_RANGES_DEG[-1]:.0f} "
                               "deg: the sweeps cannot be planned from this capture pose")
    return best[1], best[2], best[3]


def _stick(machine: Machine, base: BasePose, theta: FloatArray, rig: StereoRig, board: BoardSpec,
           ground: Ground) -> tuple[tuple[FloatArray, ...], Transform]:
    """The stick sweep's joint angles and the bucket board's mount (board -> bucket link)."""
    k = machine.kinematics
    for span, middle, bucket in itertools.product(STICK_RANGES_DEG, STICK_ANGLES_DEG, BUCKET_ANGLES_DEG):
        centre_theta = np.array([theta[0], theta[1], math.radians(middle), math.radians(bucket)])
        thetas = [centre_theta + np.array([0.0, 0.0, a, 0.0]) for a in _offsets(span, STICK_EPOCHS, False)]
        cams = _cameras(machine, base, thetas)
        if cams is None:
            continue
        camera = cams[STICK_EPOCHS // 2]
        frames = machine.link_transforms(k.cylinder_lengths(centre_theta), base)
        for distance in BUCKET_BOARD_DISTANCE:
            centre = camera.apply(np.array([0.0, 0.0, distance]))
            rotation = np.asarray(camera.rotation) @ rot_x(math.radians(BUCKET_BOARD_TILT_DEG))
            pose = Transform(rotation, centre - rotation @ board.centre())
            mount = frames["bucket"].inverse() @ pose
            if all(_stick_epoch_ok(machine, base, t, c, mount, rig, board, ground) for t, c in zip(thetas, cams)):
                return tuple(thetas), mount
    raise CalibrationError("board_out_of_view", "no stick pose keeps a board strapped to the bucket in both images "
                                                "over the stick sweep: the stick sweep cannot be planned")


def _stick_epoch_ok(machine: Machine, base: BasePose, theta: FloatArray, camera: Transform, mount: Transform,
                    rig: StereoRig, board: BoardSpec, ground: Ground) -> bool:
    q = machine.kinematics.cylinder_lengths(theta)
    pose = machine.link_transforms(q, base)["bucket"] @ mount
    tip = machine.kinematics.tip_position(q, base)
    if tip[2] - ground(float(tip[0]), float(tip[1])) < BUCKET_CLEARANCE or not fits(board, pose, camera, rig, ground):
        return False
    return not _occluded(_board_points(board, pose), np.asarray(camera.translation), machine.body_boxes(q, base))


def plan_sweeps(machine: Machine, base: BasePose, theta: FloatArray, views: Sequence[PlannedView], rig: StereoRig,
                board: BoardSpec, ground: Ground) -> SweepPlan:
    """The sweeps from the capture pose (joint angles ``theta``: swing, boom, stick, bucket [rad]); ``views`` are
    the capture plan's board poses (the stand's is one of them)."""
    theta = np.asarray(theta, dtype=float)
    stand, boom, swing = _stand(machine, base, theta, views, rig, board, ground)
    stick, mount = _stick(machine, base, theta, rig, board, ground)
    return SweepPlan(stand, tuple(theta + np.array([0.0, a, 0.0, 0.0]) for a in _offsets(boom, BOOM_EPOCHS, True)),
                     tuple(theta + np.array([a, 0.0, 0.0, 0.0]) for a in _offsets(swing, SWING_EPOCHS, True)),
                     stick, mount)


def _degrees(values: Sequence[float]) -> str:
    return ", ".join(f"{math.degrees(v):.1f}" for v in values)


def sweep_instructions(plan: SweepPlan, board: BoardSpec, machine: Transform, ground: Ground | None = None
                       ) -> list[str]:
    """What the worker and the operator do for the sweeps, in the machine's frame ``machine`` (cabin -> site at
    the capture pose)."""
    place = instructions([plan.stand], board, machine, ground)[1].split(". ", 1)[1]
    boom, swing, stick = plan.boom, plan.swing, plan.stick
    return [
        "Then the sweeps (LiDAR-to-LiDAR and sensors-to-vehicle), each pose held still for 2 s while the LiDARs "
        "scan and the camera takes a pair:",
        f"B. Boom sweep: leave the arm at the capture pose; stand the board on its stand, {place}, and step away - "
        f"nobody touches it until the swing sweep is done. Capture at the capture pose, then move the boom alone "
        f"to these boom angles as the machine reads them (deg): {_degrees([t[1] for t in boom[1:]])}.",
        f"S. Swing sweep: boom back to the capture pose ({math.degrees(boom[0][1]):.1f} deg); capture, then swing "
        f"the cabin alone to these swing angles (deg): {_degrees([t[0] for t in swing[1:]])}.",
        f"K. Stick sweep: strap the board to the back of the bucket, printed side toward the boom camera; swing back "
        f"to {math.degrees(swing[0][0]):.1f} deg, boom at {math.degrees(stick[0][1]):.1f} deg, bucket at "
        f"{math.degrees(stick[0][3]):.1f} deg and held; move the stick alone through these stick angles (deg): "
        f"{_degrees([t[2] for t in stick])}.",
    ]


__all__ = ["SweepPlan", "plan_sweeps", "sweep_instructions"]
