"""LiDAR-to-LiDAR over the boom angle: the boom-angle offset and the boom LiDAR's mount about the boom axis.

The cabin LiDAR is fixed to the cabin, the boom LiDAR turns with the boom; at measured boom angle
``theta_i`` their relative pose is::

    T_i = cabin_lidar <- boom_lidar = A^-1 @ joint(theta_i - offset) @ B

with ``A`` the cabin LiDAR's pose in {b0}, ``B`` the boom LiDAR's mount in the boom link frame,
``joint`` the rotation about the boom axis (:class:`.boom_frames.BoomFrames`) and ``offset`` the boom
angle the machine measures minus the true one. Least squares over the 13 unknowns
(``scipy.optimize.least_squares``, from the machine file's mounts and no offset) makes every
epoch's ``T_i`` fit; the paper's ``r_l`` is then the distance of ``B``'s origin from the boom axis.

**Where each epoch's relative pose comes from.** The board stands still on its stand while the boom
moves, and the boom camera sees it at every angle: its board poses give the camera's motion from the
capture pose with the precision of ~70 sub-pixel corners (the board's centre to 0.1-0.5 mm, its
rotation to 0.01-0.05 deg), and the LiDAR-to-camera extrinsics already solved at the capture pose
close the chain (:func:`camera_chain_relatives`). Each epoch is compared where its pose is best known,
at the board's centre seen from the boom LiDAR, and weighed by that view's pose covariance
(:mod:`.pose_covariance`): at the LiDAR's origin, 4-5 m from the board, the rotation's error would
enter the translation over that lever. Plane-to-plane between the two LiDARs was not chosen: a board held
still gives one plane, three of the six degrees of freedom of a relative pose, per epoch (three
boards in different orientations per boom angle would be needed), and a LiDAR's board plane from
3 cm range noise is ~10 times looser than the camera's; the LiDARs' views of the still board are
used as a check instead (the cabin LiDAR sees whether the board moved).

**What the relative poses cannot tell.** They are unchanged when (1) ``A`` and ``B`` both turn about
the boom axis by the same angle, (2) ``B`` turns about the boom axis by some angle and the offset
grows by it (a boom angle read 0.3 deg high and a boom LiDAR pitched 0.3 deg down on its bracket
are the same relative poses, however many boom angles are captured, however far apart), or
(3) ``A`` and ``B`` both slide along the axis. Each needs a reference to the machine itself,
fixed here by two more sweeps the boom camera watches (:mod:`.revolute`):

* the **swing axis** (the board still, the cabin swung): the cabin's vertical, in {b0} the line
  through ``(-r_foot, -arm_offset)`` - fixes (1) and (3);
* the **stick axis** (the board strapped to the bucket, the stick moved): the boom's distal pin, in
  the boom link frame the line along y through ``(boom_length, 0, 0)`` - fixes (2), and with it the
  offset.

Both lines are carried into the boom LiDAR's frame by its LiDAR-to-camera extrinsic and enter the
least squares as their four components across them (direction and place), whitened by their fits'
covariances (a sweep sees its axis's place loosely along the radius to the board); the components
the gauges do not need (the swing axis's distance from the boom foot, the boom's length) are checks of
the machine file.
A capture without them, with fewer than :data:`MIN_ANGLES` boom angles or spread over less than
:data:`MIN_SPREAD_DEG` (the boom axis's place, hence ``r_l``, is the chord over the angle) gets a
:class:`CalibrationError`, not a guess.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from earthcut.model.frames import Transform
from earthcut.model.lazy import lazy_module

from .boom_frames import BoomFrames
from .errors import CalibrationError
from .pose_covariance import frame_covariance
from .revolute import AxisEstimate, AxisLine

optimize = lazy_module("scipy.optimize")
spatial = lazy_module("scipy.spatial.transform")

FloatArray = NDArray[np.float64]

MIN_ANGLES = 3
MIN_SPREAD_DEG = 10.0  # from the lowest boom angle to the highest
#: an epoch's relative pose, as the camera chain gives it: the board's rotation in the camera is known to
#: 0.01-0.03 deg, its centre to ~0.5 mm, so the pose is compared where it is best known, at the board's centre
#: (its translation at the LiDAR's origin, 4-5 m away, carries the rotation's error over that lever)
SIGMA_ROTATION = 5e-4  # rad (weights; the covariance is scaled by the fit's residuals)
SIGMA_TRANSLATION = 0.5e-3  # m, at the epoch's anchor
SIGMA_DIRECTION = 3e-4  # rad, a reference axis's direction, unless its fit says
SIGMA_POINT = 1.5e-3  # m, a reference axis's place, unless its fit says
MAX_RMS_MM = 10.0  # an epoch residual beyond these: not one rotation about one axis
MAX_RMS_DEG = 0.15


@dataclass(frozen=True)
class BoomEpoch:
    """One boom angle: the angle the machine measures [rad], the LiDARs' relative pose (cabin <- boom LiDAR), the
    point (boom LiDAR frame) where that pose is best known (the board's centre; None: the LiDAR's origin) and the
    (6, 6) covariance of its error there: a turn [rad] and a shift [m] of the boom LiDAR's frame about the anchor
    (None: :data:`SIGMA_ROTATION`, :data:`SIGMA_TRANSLATION`)."""

    angle: float
    relative: Transform
    anchor: FloatArray | None = None
    covariance: FloatArray | None = None


@dataclass(frozen=True)
class BoomReferences:
    """The machine's own lines as seen in the boom LiDAR's frame, with their fits' covariances: the swing axis
    (observed with the boom at measured angle ``swing_angle`` [rad]) and the stick's pin axis; None where that
    sweep was not captured. Each enters the solve as the four components across it, whitened by its covariance:
    a sweep locates its axis loosely along the radius to the board (radius = arc / angle, and the board's
    rotation is the camera's weak part) and tightly across it, and each component counts as much as it is known."""

    swing_axis: AxisEstimate | None
    swing_angle: float
    stick_axis: AxisEstimate | None

    @classmethod
    def of_lines(cls, swing: AxisLine | None, swing_angle: float, stick: AxisLine | None,
                 sigma_direction: float = SIGMA_DIRECTION, sigma_place: float = SIGMA_POINT) -> "BoomReferences":
        """References from bare lines known to the same sigma every way across them."""
        wrap = lambda line: None if line is None else AxisEstimate.isotropic(line, sigma_direction,  # noqa: E731
                                                                              sigma_place)
        return cls(wrap(swing), swing_angle, wrap(stick))


@dataclass(frozen=True)
class LidarLidarCalibration:
    """The boom-angle offset, both LiDARs' poses about the boom axis and how well the epochs fit."""

    offset: float  # rad, measured boom angle minus the true one
    cabin_in_b0: Transform  # the cabin LiDAR -> {b0}
    boom_in_link: Transform  # the boom LiDAR -> the boom link frame
    angles: tuple[float, ...]  # the measured boom angles used [rad]
    epoch_rms_mm: tuple[float, ...]  # per epoch, translation residual
    epoch_rms_deg: tuple[float, ...]
    reference_residuals: dict[str, float]  # swing/stick axis: direction [deg] and place [mm]
    sigma_offset_deg: float
    sigma_radius_mm: float
    sigma_translation_mm: float  # the larger of A's and B's, largest axis
    sigma_rotation_deg: float

    @property
    def radius(self) -> float:
        """The paper's r_l: the boom LiDAR's distance from the boom axis [m]."""
        t = np.asarray(self.boom_in_link.translation)
        return float(math.hypot(t[0], t[2]))

    @property
    def rms_mm(self) -> float:
        return float(np.sqrt(np.mean(np.square(self.epoch_rms_mm))))

    @property
    def rms_deg(self) -> float:
        return float(np.sqrt(np.mean(np.square(self.epoch_rms_deg))))

    @property
    def spread_deg(self) -> float:
        return math.degrees(float(np.ptp(self.angles)))

    def boom_in_b0(self, measured_angle: float) -> Transform:
        """The boom LiDAR -> {b0} at a measured boom angle [rad]."""
        return BoomFrames.joint(measured_angle - self.offset) @ self.boom_in_link

    def relative(self, measured_angle: float) -> Transform:
        """cabin LiDAR <- boom LiDAR at a measured boom angle."""
        return self.cabin_in_b0.inverse() @ self.boom_in_b0(measured_angle)


def camera_chain_relatives(board_poses: Sequence[Transform], camera_from_cabin: Transform,
                           camera_from_boom: Transform, centre: FloatArray | None = None,
                           covariances: Sequence[FloatArray] | None = None) -> list[BoomEpoch]:
    """Each epoch's cabin LiDAR <- boom LiDAR from the boom camera's views of a board standing still (board ->
    camera, epoch 0 at the pose where ``camera_from_cabin`` was calibrated) and the two LiDAR-to-camera
    extrinsics (LiDAR -> camera), anchored at the board's ``centre`` (board frame) seen from the boom LiDAR,
    with each view's pose covariance (camera frame, about the centre) carried into the boom LiDAR's frame. The
    first view's own error is common to every epoch after it; the cabin LiDAR's pose in {b0} takes it up. The
    epochs' boom angles are 0 here: the caller sets the measured ones (:func:`dataclasses.replace`)."""
    first = board_poses[0]
    cabin_from_camera0 = camera_from_cabin.inverse()
    boom_from_camera = camera_from_boom.inverse()
    centre = np.zeros(3) if centre is None else np.asarray(centre, dtype=float)
    turn = np.asarray(boom_from_camera.rotation)
    out = []
    for i, pose in enumerate(board_poses):
        covariance = None if covariances is None else frame_covariance(covariances[i], turn)
        out.append(BoomEpoch(0.0, cabin_from_camera0 @ first @ pose.inverse() @ camera_from_boom,
                             (boom_from_camera @ pose).apply(centre), covariance))
    return out


def _correct(nominal: Transform, x: FloatArray) -> Transform:
    """``nominal`` moved by a rotation vector and a translation in its own frame (about its origin)."""
    return nominal @ Transform(spatial.Rotation.from_rotvec(x[:3]).as_matrix(), x[3:6])


def _rotvec(rotation: FloatArray) -> FloatArray:
    return spatial.Rotation.from_matrix(rotation).as_rotvec()


def _check_capture(epochs: Sequence[BoomEpoch], references: BoomReferences, min_angles: int,
                   min_spread_deg: float) -> None:
    """The clear messages for captures that cannot fix the offset and the mounts."""
    angles = np.array([e.angle for e in epochs], dtype=float)
    distinct = np.unique(np.round(np.degrees(angles), 2)).size
    if distinct < min_angles:
        raise CalibrationError("too_few_angles",
                               f"the two LiDARs' relative pose was found at only {distinct} boom angles; at least "
                               f"{min_angles} are needed - move the boom to more angles with the board still")
    spread = math.degrees(float(np.ptp(angles)))
    if spread < min_spread_deg:
        raise CalibrationError("poor_conditioning",
                               f"the boom angles spread over only {spread:.1f} deg: the boom axis, and the boom "
                               f"LiDAR's distance r_l from it, cannot be located (at least {min_spread_deg:.0f} deg "
                               f"are needed; raise and lower the boom further, keeping the board in view)")
    missing = [name for name, line in (("the swing sweep", references.swing_axis),
                                       ("the stick sweep", references.stick_axis)) if line is None]
    if missing:
        raise CalibrationError(
            "missing_reference",
            f"{' and '.join(missing)} {'is' if len(missing) == 1 else 'are'} missing: from the LiDARs' relative "
            f"poses alone a boom-angle offset cannot be told from the boom LiDAR's pitch on its bracket, nor the "
            f"cabin LiDAR's pitch about the boom axis and place along it from the boom LiDAR's (both change every "
            f"relative pose the same way at every boom angle) - capture the swing sweep (board still, cabin "
            f"swung) and the stick sweep (board strapped to the bucket, stick moved)")


def reference_residuals(references: BoomReferences, frames: BoomFrames, boom: Transform, offset: float
                        ) -> dict[str, float]:
    """How far the observed swing and stick axes are from the drawing's, in the machine's terms: each direction's
    tilt [deg], the swing axis's distance off the boom foot's forward offset and off the arm plane, and the stick
    axis's off the boom's length and off the boom's x axis [mm] (the latter is what fixes the offset)."""
    out: dict[str, float] = {}
    if references.swing_axis is not None:
        s = references.swing_axis.line.transformed(BoomFrames.joint(references.swing_angle - offset) @ boom)
        cross = s.crossing(2)
        expected = frames.swing_axis_in_b0().point
        out.update({"swing_axis_direction_deg": math.degrees(math.acos(min(abs(float(s.direction[2])), 1.0))),
                    "swing_axis_from_boom_foot_mm": 1000.0 * float(cross[0] - expected[0]),
                    "swing_axis_off_arm_plane_mm": 1000.0 * float(cross[1] - expected[1])})
    if references.stick_axis is not None:
        k = references.stick_axis.line.transformed(boom)
        cross = k.crossing(1)
        expected = frames.stick_axis_in_boom().point
        out.update({"stick_axis_direction_deg": math.degrees(math.acos(min(abs(float(k.direction[1])), 1.0))),
                    "stick_axis_along_boom_mm": 1000.0 * float(cross[0] - expected[0]),
                    "stick_axis_across_boom_mm": 1000.0 * float(cross[2] - expected[2])})
    return out


def calibrate_lidar_lidar(epochs: Sequence[BoomEpoch], references: BoomReferences, frames: BoomFrames,
                          nominal_cabin_in_b0: Transform, nominal_boom_in_link: Transform,
                          min_angles: int = MIN_ANGLES, min_spread_deg: float = MIN_SPREAD_DEG
                          ) -> LidarLidarCalibration:
    """The offset and both LiDARs' poses about the boom axis from the epochs' relative poses and the references.

    Raises :class:`CalibrationError`: ``too_few_angles``, ``poor_conditioning`` (angles spread too little, or
    data that leave the solution undetermined), ``missing_reference`` or ``board_moved`` (epochs that are not
    one rotation about one axis).
    """
    _check_capture(epochs, references, min_angles, min_spread_deg)
    angles = np.array([e.angle for e in epochs], dtype=float)
    inverse_relatives = [e.relative.inverse() for e in epochs]
    inv_rotations = np.stack([np.asarray(t.rotation) for t in inverse_relatives])
    inv_translations = np.stack([np.asarray(t.translation) for t in inverse_relatives])
    anchors = np.stack([np.zeros(3) if e.anchor is None else np.asarray(e.anchor, dtype=float) for e in epochs])
    default = np.diag([SIGMA_ROTATION ** 2] * 3 + [SIGMA_TRANSLATION ** 2] * 3)
    whiten = np.stack([np.linalg.inv(np.linalg.cholesky(default if e.covariance is None else e.covariance))
                       for e in epochs])
    swing, stick = references.swing_axis, references.stick_axis
    assert swing is not None and stick is not None  # _check_capture refuses a capture without them
    swing_b0, stick_boom = frames.swing_axis_in_b0(), frames.stick_axis_in_boom()

    def unpack(x: FloatArray) -> tuple[Transform, Transform, float]:
        return _correct(nominal_cabin_in_b0, x[0:6]), _correct(nominal_boom_in_link, x[6:12]), float(x[12])

    def model(x: FloatArray) -> tuple[FloatArray, FloatArray, AxisLine, AxisLine]:
        """The epochs' rotation and anchor residuals, and the drawing's swing and stick lines in the boom LiDAR's
        frame, at parameters ``x``."""
        cabin, boom, offset = unpack(x)
        pose = cabin.inverse() @ BoomFrames.joint(angles - offset) @ boom  # batched over the epochs
        rotation = inv_rotations @ np.asarray(pose.rotation)  # observed^-1 @ model: identity when they agree
        trans = (np.einsum("kij,kj->ki", rotation, anchors) - anchors
                 + np.einsum("kij,kj->ki", inv_rotations, np.asarray(pose.translation)) + inv_translations)
        swing_lidar = swing_b0.transformed((BoomFrames.joint(references.swing_angle - offset) @ boom).inverse())
        return _rotvec(rotation), trans, swing_lidar, stick_boom.transformed(boom.inverse())

    def residuals(x: FloatArray) -> FloatArray:
        rot, trans, swing_lidar, stick_lidar = model(x)
        epochs_white = np.einsum("kij,kj->ki", whiten, np.concatenate([rot, trans], axis=1))
        return np.concatenate([epochs_white.ravel(), swing.residual(swing_lidar), stick.residual(stick_lidar)])

    scale = np.array([0.01] * 3 + [0.05] * 3 + [0.01] * 3 + [0.05] * 3 + [0.01])
    fit = optimize.least_squares(residuals, np.zeros(13), method="lm", x_scale=scale, xtol=1e-14, ftol=1e-14)
    jac = np.asarray(fit.jac)
    singular = np.linalg.svd(jac * scale, compute_uv=False)
    if singular[-1] < 1e-9 * singular[0]:
        raise CalibrationError("poor_conditioning",
                               "the boom sweep and the references leave the offset or a mount undetermined: "
                               "capture more boom angles spread further, and both the swing and the stick sweeps")
    cabin, boom, offset = unpack(fit.x)
    rot, trans, _, _ = model(fit.x)
    epoch_mm = 1000.0 * np.linalg.norm(trans, axis=1)
    epoch_deg = np.degrees(np.linalg.norm(rot, axis=1))
    rms_mm, rms_deg = float(np.sqrt(np.mean(epoch_mm ** 2))), float(np.sqrt(np.mean(epoch_deg ** 2)))
    if rms_mm > MAX_RMS_MM or rms_deg > MAX_RMS_DEG:
        worst = int(np.argmax(epoch_mm / MAX_RMS_MM + epoch_deg / MAX_RMS_DEG))
        raise CalibrationError("board_moved",
                               f"the LiDARs' relative poses do not follow one rotation about the boom axis "
                               f"({rms_mm:.1f} mm and {rms_deg:.3f} deg RMS, at most {MAX_RMS_MM:.0f} mm and "
                               f"{MAX_RMS_DEG} deg; worst at boom angle {math.degrees(angles[worst]):.1f} deg): the "
                               f"board moved on its stand, or the machine did - repeat the boom sweep")
    dof = max(fit.fun.size - fit.x.size, 1)
    # the references come whitened by their fits' own covariances: the fit's scatter may widen them, not shrink
    cov = np.linalg.pinv(jac.T @ jac) * max(float(fit.fun @ fit.fun) / dof, 1.0)
    t = np.asarray(boom.translation)
    radius = math.hypot(t[0], t[2])
    grad = (np.array([t[0], 0.0, t[2]]) / radius) @ np.asarray(nominal_boom_in_link.rotation)
    sigma = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    refs = reference_residuals(references, frames, boom, offset)
    return LidarLidarCalibration(
        offset, cabin, boom, tuple(float(a) for a in angles), tuple(float(v) for v in epoch_mm),
        tuple(float(v) for v in epoch_deg), refs, math.degrees(float(sigma[12])),
        1000.0 * float(np.sqrt(max(grad @ cov[9:12, 9:12] @ grad, 0.0))),
        1000.0 * float(max(sigma[3:6].max(), sigma[9:12].max())),
        math.degrees(float(max(sigma[0:3].max(), sigma[6:9].max()))))


__all__ = ["BoomEpoch", "BoomReferences", "LidarLidarCalibration", "MIN_ANGLES", "MIN_SPREAD_DEG", "reference_residuals",
           "calibrate_lidar_lidar", "camera_chain_relatives"]
