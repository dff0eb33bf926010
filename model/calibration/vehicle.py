"""Sensors-to-vehicle: every sensor's pose in the boom-axis frame {b0}, at any measured boom angle.

The cabin LiDAR is fixed in {b0} (:attr:`.lidar_lidar.LidarLidarCalibration.cabin_in_b0`); the boom
LiDAR and the stereo camera are fixed in the boom link frame, which turns about {b0}'s y axis by the
true boom angle, the measured one minus the solved offset::

    b0 <- sensor = joint(theta_measured - offset) @ link <- sensor

The camera's mount follows from the boom LiDAR's and the LiDAR-to-camera extrinsic (both on the boom).
With {b0}'s place in the cabin (a drawing dimension, :class:`.boom_frames.BoomFrames`) this gives each
sensor's pose in the cabin, then in the site through the machine's kinematics: what the mapping and
inspection plugins need in place of the machine file's nominal mounts.
"""

from __future__ import annotations

from dataclasses import dataclass

from earthcut.model.frames import Transform

from .boom_frames import BoomFrames
from .lidar_lidar import LidarLidarCalibration

SENSORS = ("cabin_lidar", "boom_lidar", "stereo_camera")
LINKS = {"cabin_lidar": "cabin", "boom_lidar": "boom", "stereo_camera": "boom"}


@dataclass(frozen=True)
class VehicleCalibration:
    """The boom-angle offset [rad] and each sensor's mount in its link frame (cabin LiDAR: the cabin; boom LiDAR
    and the left camera's optical frame: the boom)."""

    frames: BoomFrames
    offset: float
    mounts: dict[str, Transform]

    def in_b0(self, sensor: str, measured_angle: float) -> Transform:
        """``sensor`` -> {b0} at a measured boom angle [rad]."""
        mount = self.mounts[sensor]
        if LINKS[sensor] == "cabin":
            return self.frames.b0_in_cabin().inverse() @ mount
        return BoomFrames.joint(measured_angle - self.offset) @ mount

    def in_cabin(self, sensor: str, measured_angle: float) -> Transform:
        """``sensor`` -> cabin at a measured boom angle [rad]."""
        return self.frames.b0_in_cabin() @ self.in_b0(sensor, measured_angle)


def sensors_to_vehicle(lidars: LidarLidarCalibration, camera_from_boom_lidar: Transform,
                       frames: BoomFrames) -> VehicleCalibration:
    """Every sensor's mount from the LiDAR-to-LiDAR solution and the boom LiDAR's pose in the camera."""
    boom = lidars.boom_in_link
    return VehicleCalibration(frames, lidars.offset, {
        "cabin_lidar": frames.b0_in_cabin() @ lidars.cabin_in_b0,
        "boom_lidar": boom,
        "stereo_camera": boom @ camera_from_boom_lidar.inverse()})


__all__ = ["LINKS", "SENSORS", "VehicleCalibration", "sensors_to_vehicle"]
