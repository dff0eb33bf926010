"""The arm's configuration as its sensors see it, and back: IMU pitches and swing encoder <-> ``q``.

The IMUs on cabin, boom, stick and bucket report each link's pitch in the arm plane,
gravity-referenced, in [-180, 180) deg, and its pitch rate; joint angles are the
differences of neighbouring pitches (the way the machine's own state estimation reads
them, and the way the simulator draws its IMU noise). The swing encoder gives the
multi-turn swing angle and rate. Cylinder lengths and rates follow from the joint
angles through the model's cylinder kinematics.

A difference of two wrapped pitches is unwrapped into the 360 deg window centred on the
joint's range, which is narrower than a turn, so every pose decodes uniquely.
"""

from __future__ import annotations


import numpy as np
from numpy.typing import NDArray

from earthcut.model.kinematics import ArmKinematics

FloatArray = NDArray[np.float64]


def wrap_deg(angle: FloatArray) -> FloatArray:
    """Angles into [-180, 180) deg."""
    return (np.asarray(angle, dtype=float) + 180.0) % 360.0 - 180.0


class ArmSensors:
    """Conversions between a configuration (q, q_rate) and the readings of IMUs and swing encoder."""

    def __init__(self, kin: ArmKinematics):
        self.kin = kin
        centre = 0.5 * (np.asarray(kin.angle_min) + np.asarray(kin.angle_max))
        self._window_lo = np.degrees(centre) - 180.0  # (3,) boom, stick, bucket

    def readings(self, q: FloatArray, q_rate: FloatArray, cabin_pitch: float = 0.0) -> tuple[FloatArray, FloatArray]:
        """IMU pitches (cabin, boom, stick, bucket) [deg, wrapped] and pitch rates [deg/s]."""
        theta, arms = self.kin.joint_angles_and_arms(q)
        theta_rate = np.asarray(q_rate[1:], dtype=float) / arms
        pitch = np.concatenate([[cabin_pitch], cabin_pitch + np.cumsum(theta[1:])])
        rate = np.concatenate([[0.0], np.cumsum(theta_rate)])
        return wrap_deg(np.degrees(pitch)), np.degrees(rate)

    def configuration(self, pitch_deg: FloatArray, rate_deg: FloatArray, swing: float, swing_rate: float
                      ) -> tuple[FloatArray, FloatArray]:
        """``(q, q_rate)`` from IMU pitches and rates [deg, deg/s] and the swing encoder [rad, rad/s]."""
        pitch_deg = np.asarray(pitch_deg, dtype=float)
        joints = self._window_lo + (np.diff(pitch_deg) - self._window_lo) % 360.0
        theta = np.concatenate([[swing], np.radians(joints)])
        q = self.kin.cylinder_lengths(theta)
        _, arms = self.kin.joint_angles_and_arms(q)
        theta_rate = np.radians(np.diff(np.asarray(rate_deg, dtype=float)))
        return q, np.concatenate([[swing_rate], theta_rate * arms])


