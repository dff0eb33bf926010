"""A revolute joint's axis, found from a camera's views of the checkerboard as the joint turns.

When one joint of the machine turns and nothing else moves, the board's pose in the camera at
epoch ``j`` is ``P_j = Rot(L, b_j) @ G``: a rotation about one line ``L`` (the joint's axis, in the
camera's frame) by that epoch's angle, applied to the board's pose ``G`` at the first epoch - both
when the board is carried by the joint and the camera still (the stick sweep, the board on the
bucket: ``b_j`` is the joint's angle) and when the camera is carried and the board still (the swing
sweep: ``L`` is then in the first epoch's camera frame and ``b_j`` minus the joint's angle).
:func:`fit_revolute` solves for the line (four parameters: two tilts of its direction, two shifts across
it), every angle and ``G`` by least squares over all epochs' poses (``scipy.optimize.least_squares``),
from a closed-form start (the direction along the motions' rotation vectors, the point the
least-squares solution of the stacked ``(I - R_j) p = t_j``). ``G`` is solved, not taken from the first
view: that view's own error would otherwise move the line by its error over the angle (a 0.7 mm
error, 5 mm at 8 deg). The joint's own angle readings are not used: a swing encoder's once-per-turn
error or a stick IMU's zero error cannot enter.

A sweep that turns the joint too little says nothing about where the line is (the error of the
point grows as the inverse of the angle): it is refused with :data:`MIN_SPREAD_DEG`; poses that are
not one rotation about one line (the board moved, or another joint did) are refused by their
residual (:data:`MAX_RMS_MM`, :data:`MAX_RMS_DEG`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from earthcut.model.frames import Transform
from earthcut.model.lazy import lazy_module

from .errors import CalibrationError

optimize = lazy_module("scipy.optimize")
spatial = lazy_module("scipy.spatial.transform")

FloatArray = NDArray[np.float64]

MIN_EPOCHS = 3  # the reference epoch and two motions
MIN_SPREAD_DEG = 8.0  # from the smallest to the largest angle
#: a board pose from ~70 sub-pixel corners at 2-5 m: its centre within ~0.5 mm (mostly in depth), its rotation
#: 0.01-0.03 deg (weights only; the covariance is scaled by the fit's residuals)
SIGMA_ROTATION = 5e-4  # rad
SIGMA_TRANSLATION = 0.5e-3  # m, the board centre's position
MAX_RMS_MM = 10.0  # residuals beyond these: the motions are not one joint's
MAX_RMS_DEG = 0.15


@dataclass(frozen=True)
class AxisLine:
    """A line: unit ``direction`` through ``point`` (in some frame)."""

    direction: FloatArray
    point: FloatArray

    def transformed(self, pose: Transform) -> "AxisLine":
        """The line in the frame ``pose`` maps into."""
        rotation = np.asarray(pose.rotation)
        return AxisLine(rotation @ self.direction, pose.apply(self.point))

    def crossing(self, axis: int, value: float = 0.0) -> FloatArray:
        """Where the line crosses the plane ``x[axis] = value`` (the line must not lie along that plane)."""
        step = (value - self.point[axis]) / self.direction[axis]
        return self.point + step * self.direction

    def distance_to(self, points: FloatArray) -> FloatArray:
        """Distances [m] of ``points`` (..., 3) from the line."""
        d = np.asarray(points, dtype=float) - self.point
        return np.linalg.norm(d - (d @ self.direction)[..., None] * self.direction, axis=-1)


@dataclass(frozen=True)
class AxisEstimate:
    """A line found by a fit and how well: ``basis`` (3, 2) two unit vectors across it, ``covariance`` (4, 4) of
    the direction's tilts along them [rad] and the point's shifts along them [m]."""

    line: AxisLine
    basis: FloatArray
    covariance: FloatArray

    @classmethod
    def isotropic(cls, line: AxisLine, sigma_direction: float, sigma_place: float) -> "AxisEstimate":
        """A line known to ``sigma_direction`` [rad] and ``sigma_place`` [m] every way across it."""
        e1, e2 = _basis(line.direction)
        return cls(line, np.stack([e1, e2], axis=-1),
                   np.diag([sigma_direction ** 2] * 2 + [sigma_place ** 2] * 2))

    def transformed(self, pose: Transform) -> "AxisEstimate":
        """The same estimate in the frame ``pose`` maps into (a rigid change of frame: the covariance stays)."""
        return AxisEstimate(self.line.transformed(pose), np.asarray(pose.rotation) @ self.basis, self.covariance)

    def floored(self, sigma_direction: float, sigma_place: float) -> "AxisEstimate":
        """The covariance with an isotropic floor added (what the fit cannot know of, e.g. a frame's error)."""
        return AxisEstimate(self.line, self.basis,
                            self.covariance + np.diag([sigma_direction ** 2] * 2 + [sigma_place ** 2] * 2))

    def residual(self, line: AxisLine) -> FloatArray:
        """How far ``line`` is from this estimate: its direction's tilt along the basis [rad] and where it crosses
        the plane across this line through its point [m], whitened by the covariance (4 values, unitless)."""
        sign = 1.0 if float(line.direction @ self.line.direction) >= 0.0 else -1.0
        d = sign * line.direction
        step = float((self.line.point - line.point) @ self.line.direction) / float(d @ self.line.direction)
        q = line.point + step * d
        raw = np.concatenate([self.basis.T @ d, self.basis.T @ (q - self.line.point)])
        return np.linalg.solve(np.linalg.cholesky(self.covariance), raw)


@dataclass(frozen=True)
class RevoluteFit:
    """The joint's axis in the camera's frame, its angle at each epoch after the first, and how well they fit."""

    axis: AxisLine
    angles: FloatArray  # rad, per epoch after the first (the first's is 0), signed about ``axis.direction``
    rms_mm: float  # the board centre's position residual per epoch
    rms_deg: float  # the board's rotation residual per epoch
    sigma_direction_deg: float  # 1-sigma, the larger of the two tilts
    sigma_point_mm: float  # 1-sigma across the line, the larger of the two
    estimate: AxisEstimate  # the line with its covariance

    @property
    def spread_deg(self) -> float:
        return math.degrees(float(np.ptp(np.concatenate([[0.0], self.angles]))))


def _basis(direction: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Two unit vectors across ``direction``."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(direction[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(direction, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(direction, e1)


def _start(rotations: FloatArray, translations: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Closed-form direction, point (nearest the origin) and angles of motions ``R_j, t_j`` about one line."""
    vectors = spatial.Rotation.from_matrix(rotations).as_rotvec()
    signs = np.where(vectors @ vectors[int(np.argmax(np.linalg.norm(vectors, axis=1)))] < 0.0, -1.0, 1.0)
    direction = (vectors * signs[:, None]).sum(axis=0)
    direction /= np.linalg.norm(direction)
    stacked = (np.eye(3)[None] - rotations).reshape(-1, 3)
    point = np.linalg.lstsq(stacked, translations.reshape(-1), rcond=None)[0]
    point -= (point @ direction) * direction
    return direction, point, vectors @ direction


def _whiteners(covariances: Sequence[FloatArray] | None, count: int) -> FloatArray:
    """Per epoch the (6, 6) matrix that whitens its (rotation, position) residual."""
    if covariances is None:
        return np.broadcast_to(np.diag([1.0 / SIGMA_ROTATION] * 3 + [1.0 / SIGMA_TRANSLATION] * 3), (count, 6, 6))
    return np.stack([np.linalg.inv(np.linalg.cholesky(np.asarray(c, dtype=float))) for c in covariances])


def fit_revolute(board_poses: Sequence[Transform], label: str = "the joint", carried: str = "board",
                 anchor: FloatArray | None = None, min_spread_deg: float = MIN_SPREAD_DEG,
                 covariances: Sequence[FloatArray] | None = None) -> RevoluteFit:
    """The joint's axis from the board's poses (board -> camera), one per epoch; ``carried`` says what the
    joint moves (``"board"``: the axis in the camera's frame; ``"camera"``: in the first epoch's camera frame,
    the angles then the camera's turn); ``anchor`` is the point of the board (its frame) whose position the
    translation residuals compare (the board's centre: the best-seen point).

    Raises :class:`CalibrationError`: ``too_few_angles`` (fewer than three epochs), ``poor_conditioning``
    (the joint turned less than ``min_spread_deg``) or ``board_moved`` (the poses are not one rotation about
    one line), each naming ``label``.
    """
    if len(board_poses) < MIN_EPOCHS:
        raise CalibrationError("too_few_angles", f"{label} was seen at only {len(board_poses)} angles; at least "
                                                 f"{MIN_EPOCHS} are needed to find its axis")
    rotations = np.stack([np.asarray(p.rotation, dtype=float) for p in board_poses])
    translations = np.stack([np.asarray(p.translation, dtype=float) for p in board_poses])
    anchor = np.zeros(3) if anchor is None else np.asarray(anchor, dtype=float)
    observed = translations + rotations @ anchor  # the anchor in the camera, per epoch
    first = board_poses[0]
    motions = [p @ first.inverse() for p in board_poses[1:]]
    direction0, point0, angles0 = _start(np.stack([np.asarray(m.rotation) for m in motions]),
                                         np.stack([np.asarray(m.translation) for m in motions]))
    spread = math.degrees(float(np.ptp(np.concatenate([[0.0], angles0]))))
    if spread < min_spread_deg:
        raise CalibrationError("poor_conditioning",
                               f"{label} turned by only {spread:.1f} deg over the sweep: its axis cannot be located "
                               f"(at least {min_spread_deg:.0f} deg are needed, the plan turns it by 20-30 deg)")
    e1, e2 = _basis(direction0)
    k = len(board_poses)

    def model(x: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Direction, point, and each epoch's predicted rotation and anchor position."""
        u = direction0 + x[0] * e1 + x[1] * e2
        u = u / np.linalg.norm(u)
        p = point0 + x[2] * e1 + x[3] * e2
        g_rot = spatial.Rotation.from_rotvec(x[4:7]).as_matrix() @ np.asarray(first.rotation)
        g_anchor = spatial.Rotation.from_rotvec(x[4:7]).as_matrix() @ (observed[0] - p) + p + x[7:10]
        turn = spatial.Rotation.from_rotvec(np.concatenate([[0.0], x[10:]])[:, None] * u).as_matrix()
        return u, p, turn @ g_rot, np.einsum("kij,j->ki", turn, g_anchor - p) + p

    whiten = _whiteners(covariances, k)

    def raw(x: FloatArray) -> FloatArray:
        """Per epoch the turn [rad] and the shift [m] from the observed pose to the predicted one, (k, 6)."""
        _, _, rot, pos = model(x)
        angle = spatial.Rotation.from_matrix(rot @ np.swapaxes(rotations, 1, 2)).as_rotvec()
        return np.concatenate([angle, pos - observed], axis=1)

    def residuals(x: FloatArray) -> FloatArray:
        return np.einsum("kij,kj->ki", whiten, raw(x)).ravel()

    fit = optimize.least_squares(residuals, np.concatenate([np.zeros(10), angles0]), method="lm",
                                 xtol=1e-15, ftol=1e-15)
    direction, point, _, _ = model(fit.x)
    unwhitened = raw(fit.x)
    rot, trans = unwhitened[:, :3], unwhitened[:, 3:]
    rms_mm = 1000.0 * float(np.sqrt(np.mean(np.sum(trans ** 2, axis=1))))
    rms_deg = math.degrees(float(np.sqrt(np.mean(np.sum(rot ** 2, axis=1)))))
    if rms_mm > MAX_RMS_MM or rms_deg > MAX_RMS_DEG:
        raise CalibrationError("board_moved",
                               f"the board's poses as {label} turns are not one rotation about one axis "
                               f"({rms_mm:.1f} mm and {rms_deg:.3f} deg RMS off it; at most {MAX_RMS_MM:.0f} mm and "
                               f"{MAX_RMS_DEG} deg): the board moved on its stand or on the arm, or another joint "
                               f"moved too - fix the board and repeat the sweep moving that joint alone")
    dof = max(fit.fun.size - fit.x.size, 1)
    jac = np.asarray(fit.jac)
    scale = float(fit.fun @ fit.fun) / dof
    cov = np.linalg.pinv(jac.T @ jac) * (scale if covariances is None else max(scale, 1.0))
    sigma = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    angles = np.asarray(fit.x[10:], dtype=float) * (-1.0 if carried == "camera" else 1.0)
    line = AxisLine(direction, point)
    f1 = e1 - (e1 @ direction) * direction  # the start's basis made square to the solution (a tilt of ~1e-3 rad)
    f1 /= np.linalg.norm(f1)
    basis = np.stack([f1, np.cross(direction, f1)], axis=-1)
    return RevoluteFit(line, angles, rms_mm, rms_deg, math.degrees(float(max(sigma[0], sigma[1]))),
                       1000.0 * float(max(sigma[2], sigma[3])), AxisEstimate(line, basis, cov[:4, :4]))


__all__ = ["AxisEstimate", "AxisLine", "MIN_SPREAD_DEG", "RevoluteFit", "fit_revolute"]
