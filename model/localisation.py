"""Where the machine stands: odometry and the correction relocalisation makes to it.

A backend reports the crawler pose the way a machine knows it — dead-reckoned by the
track odometry, drifting with slip on every move — and poses its LiDAR scans from it.
Relocalisation (scan registration after a move) measures how far odometry is off and
expresses it as a :class:`BaseCorrection`: a rigid motion of the site frame, about z
only (roll and pitch come from the cabin IMU, which does not drift), such that

    where the machine is  ~=  correction  o  where odometry says it is.

The executive keeps one correction and applies it to everything that carries a pose
from the backend — the machine state's base, the scans' sensor poses — so every leaf
and plugin sees one consistent estimate. The identity is the correction before any
relocalisation.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .frames import BasePose, Transform, rot_z, wrap_angle
from .messages import LidarScan, MachineState


@dataclass(frozen=True)
class BaseCorrection:
    """Site-frame correction of odometry: rotate by ``dyaw`` about site z, then shift by (dx, dy, dz)."""

    dx: float = 0.0
    dy: float = 0.0
    dz: float = 0.0
    dyaw: float = 0.0  # rad

    @staticmethod
    def between(odometry: BasePose, actual: BasePose) -> "BaseCorrection":
        """The correction that takes the odometry pose ``odometry`` onto ``actual``."""
        dyaw = float(wrap_angle(actual.yaw - odometry.yaw))
        c, s = math.cos(dyaw), math.sin(dyaw)
        x, y = c * odometry.x - s * odometry.y, s * odometry.x + c * odometry.y
        return BaseCorrection(actual.x - x, actual.y - y, actual.z - odometry.z, dyaw)

    def is_identity(self) -> bool:
        return self.dx == 0.0 and self.dy == 0.0 and self.dz == 0.0 and self.dyaw == 0.0

    def transform(self) -> Transform:
        return Transform(rot_z(self.dyaw), np.array([self.dx, self.dy, self.dz]))

    def pose(self, base: BasePose) -> BasePose:
        """The corrected crawler pose (roll and pitch, measured by the IMU, are kept)."""
        if self.is_identity():
            return base
        c, s = math.cos(self.dyaw), math.sin(self.dyaw)
        return dataclasses.replace(base, x=c * base.x - s * base.y + self.dx, y=s * base.x + c * base.y + self.dy,
                                   z=base.z + self.dz, yaw=float(wrap_angle(base.yaw + self.dyaw)))

    def state(self, state: MachineState) -> MachineState:
        """A machine state with its base corrected."""
        return state if self.is_identity() else dataclasses.replace(state, base=self.pose(state.base))

    def scan(self, scan: LidarScan) -> LidarScan:
        """A scan posed from the corrected base (its points, in the sensor frame, are unchanged)."""
        if self.is_identity():
            return scan
        return dataclasses.replace(scan, pose=self.transform() @ scan.pose, base=self.pose(scan.base))

    def inverse(self) -> "BaseCorrection":
        """The correction that undoes this one (site target -> where odometry must be sent)."""
        c, s = math.cos(-self.dyaw), math.sin(-self.dyaw)
        return BaseCorrection(-(c * self.dx - s * self.dy), -(s * self.dx + c * self.dy), -self.dz,
                              float(wrap_angle(-self.dyaw)))

    def then(self, other: "BaseCorrection") -> "BaseCorrection":
        """This correction followed by ``other`` (``other`` measured on poses already corrected by this one)."""
        c, s = math.cos(other.dyaw), math.sin(other.dyaw)
        return BaseCorrection(c * self.dx - s * self.dy + other.dx, s * self.dx + c * self.dy + other.dy,
                              self.dz + other.dz, float(wrap_angle(self.dyaw + other.dyaw)))


def pose_error(estimate: BasePose, truth: BasePose) -> tuple[float, float]:
    """Horizontal distance [m] and absolute heading difference [rad] between two crawler poses."""
    return (math.hypot(estimate.x - truth.x, estimate.y - truth.y),
            abs(float(wrap_angle(estimate.yaw - truth.yaw))))
