"""The arm's geometry at one instant, computed once per control step from the joint angles.

The model's kinematics is vectorised for planners that evaluate 100k configurations
at once; for the one configuration a control step needs, its numpy overhead (tens of
microseconds per call, many calls) was most of the step. This evaluates the same
planar chain with scalar math, once, and everything a step needs — tip, edge
direction, tip velocity, bucket angle and opening, the load's centroid — is read
from it. Cylinder lengths and moment arms still come from the model's
``cylinder_lengths`` (the arms as central differences of it, in the same batched
call: :func:`lengths_and_arms`), and tests check every figure here against the
model's own functions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from earthcut.model.frames import BasePose
from earthcut.model.kinematics import ArmKinematics

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ArmFrame:
    """Geometry of one configuration in the arm plane and the site frame."""

    theta: FloatArray  # (4,) joint angles
    q: FloatArray  # (4,) swing and cylinder lengths
    arms: FloatArray  # (3,) moment arms dl/dtheta
    base: BasePose  # the crawler the arm sits on
    offset: float  # lateral offset of the arm plane from the swing axis [m]
    e_r: FloatArray  # (3,) radial unit vector of the arm plane (site)
    e_l: FloatArray  # (3,) lateral unit vector (site), along the cutting edge
    e_z: FloatArray  # (3,) the arm plane's up (site z on level ground; the crawler's up when it is tilted)
    pivots: tuple[tuple[float, float], ...]  # (r, z) of boom foot, stick pin, bucket pin
    tip_plane: tuple[float, float]  # (r, z)
    tip: FloatArray  # (3,) site
    bucket_angle: float  # absolute angle of the bucket's x axis

    def to_site(self, r: float, z: float) -> FloatArray:
        """Site position of an arm-plane point ``(r, z)`` (the model's ``plane_to_site``)."""
        base = self.base
        return np.array([base.x, base.y, base.z]) + r * self.e_r + self.offset * self.e_l + z * self.e_z

    def bucket_point(self, local: FloatArray) -> FloatArray:
        """Site position of a point given in the bucket's 2D frame."""
        c, s = math.cos(self.bucket_angle), math.sin(self.bucket_angle)
        r0, z0 = self.pivots[2]
        return self.to_site(r0 + c * local[0] - s * local[1], z0 + s * local[0] + c * local[1])

    def rotate_bucket(self, local: FloatArray) -> FloatArray:
        """A direction in the bucket's 2D frame, in the arm plane (r, z)."""
        c, s = math.cos(self.bucket_angle), math.sin(self.bucket_angle)
        return np.array([c * local[0] - s * local[1], s * local[0] + c * local[1]])

    @property
    def opening_up(self) -> float:
        """Vertical component of the bucket opening's direction (1: straight up)."""
        return -math.cos(self.bucket_angle)

    def joint_torques(self, force: FloatArray) -> FloatArray:
        """Torques about the four joint axes (swing, boom, stick, bucket) of a site-frame force at the tip."""
        r, z = self.tip_plane
        f_r, f_l, f_z = float(force @ self.e_r), float(force @ self.e_l), float(force @ self.e_z)
        torques = np.empty(4)
        torques[0] = r * f_l - self.offset * f_r  # about the swing axis
        for j, (pr, pz) in enumerate(self.pivots):
            torques[j + 1] = (r - pr) * f_z - (z - pz) * f_r  # positive lifts / opens, like the joint angles
        return torques

    def tip_velocity(self, theta_rate: FloatArray) -> FloatArray:
        """Site-frame velocity of the tip for joint rates (swing first)."""
        r, z = self.tip_plane
        v_r = v_z = 0.0
        for rate, (pr, pz) in zip(theta_rate[1:], self.pivots):
            v_r -= rate * (z - pz)
            v_z += rate * (r - pr)
        w = float(theta_rate[0])
        return v_r * self.e_r + v_z * self.e_z + w * (r * self.e_l - self.offset * self.e_r)


_UP = np.array([0.0, 0.0, 1.0])
_UP.setflags(write=False)

#: joint-angle step of the central differences that give the moment arms [rad]
ARM_STEP = 1e-5
_STEPS = np.zeros((6, 4))
for _j in range(3):
    _STEPS[2 * _j, _j + 1] = ARM_STEP
    _STEPS[2 * _j + 1, _j + 1] = -ARM_STEP


def lengths_and_arms(kin: ArmKinematics, theta: FloatArray, extra: FloatArray | None = None
                     ) -> tuple[FloatArray, FloatArray, FloatArray | None]:
    """Configuration and moment arms at ``theta`` (and configurations of ``extra`` angles), in one model call.

    The arms are central differences of the model's ``cylinder_lengths`` (error ~1e-10
    relative): one batched call costs what a single one does, three did.
    """
    rows = [theta[None, :], theta[None, :] + _STEPS]
    if extra is not None:
        rows.append(np.atleast_2d(extra))
    q = kin.cylinder_lengths(np.concatenate(rows))
    arms = (q[1:7:2, 1:] - q[2:8:2, 1:]).diagonal() / (2.0 * ARM_STEP)
    return q[0], arms, (q[7:] if extra is not None else None)


def arm_frame(kin: ArmKinematics, theta: FloatArray, base: BasePose,
              lengths: tuple[FloatArray, FloatArray] | None = None) -> ArmFrame:
    """The frame of joint angles ``theta`` on a crawler at ``base`` (``lengths``: q and arms if known)."""
    theta = np.asarray(theta, dtype=float)
    foot_r, foot_z = float(kin.geometry.boom_foot[0]), float(kin.geometry.boom_foot[1])
    l1, l2, l3 = (float(v) for v in kin.link_lengths)
    p1 = float(theta[1])
    p2 = p1 + float(theta[2])
    p3 = p2 + float(theta[3])
    stick = (foot_r + l1 * math.cos(p1), foot_z + l1 * math.sin(p1))
    pin = (stick[0] + l2 * math.cos(p2), stick[1] + l2 * math.sin(p2))
    tip_plane = (pin[0] + l3 * math.cos(p3), pin[1] + l3 * math.sin(p3))
    y0 = kin.arm_offset
    if base.level:
        heading = float(theta[0]) + base.yaw
        c, s = math.cos(heading), math.sin(heading)
        e_r, e_l, e_z = np.array([c, s, 0.0]), np.array([-s, c, 0.0]), _UP
    else:
        c, s = math.cos(float(theta[0])), math.sin(float(theta[0]))
        rotation = base.rotation()
        e_r, e_l, e_z = rotation @ np.array([c, s, 0.0]), rotation @ np.array([-s, c, 0.0]), rotation[:, 2].copy()
    tip = np.array([base.x, base.y, base.z]) + tip_plane[0] * e_r + y0 * e_l + tip_plane[1] * e_z
    if lengths is None:
        q, arms, _ = lengths_and_arms(kin, theta)
    else:
        q, arms = lengths
    return ArmFrame(theta, q, arms, base, y0, e_r, e_l, e_z, ((foot_r, foot_z), stick, pin), tip_plane, tip, p3)
