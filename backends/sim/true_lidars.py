"""The simulated LiDARs as they are truly mounted: a few centimetres and tenths of a degree off the machine file.

A LiDAR bolted to a cabin or a boom sits within a few centimetres and a few tenths of a
degree of where the drawing puts it [E]; the calibration must find where. :func:`true_lidar_mounts`
gives the calibration run (``earthcut calibrate sim``) such mounts, in each LiDAR's link frame,
and :data:`BOOM_ANGLE_BIAS_DEG` the boom-angle sensor's zero error; only the comparison with
the truth reads them. The mission sim mounts its LiDARs so too, and gives its boom IMU that zero
error, with ``mount_errors: true`` in its config (``SimBackend.true_extrinsics`` is then the truth).
"""

from __future__ import annotations

import math

import numpy as np

from earthcut.model.frames import Transform, rpy_matrix
from earthcut.model.machine import Machine

#: per LiDAR: offset [m] and rotation (roll, pitch, yaw) [deg], both in the nominal mount's own frame
MOUNT_ERRORS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "cabin_lidar": ((0.031, -0.022, 0.018), (0.35, -0.25, 0.40)),
    "boom_lidar": ((-0.026, 0.017, 0.034), (-0.30, 0.45, -0.20)),
}
#: the boom angle the machine measures minus the true one [deg] (a zero error of its IMU or encoder)
BOOM_ANGLE_BIAS_DEG = 0.35


def nominal_mount(machine: Machine, name: str) -> Transform:
    """The machine file's mount of sensor ``name`` (sensor -> its link)."""
    mount = machine.mount(name)
    return Transform.from_xyz_rpy(mount.xyz, mount.rpy)


def true_lidar_mounts(machine: Machine) -> dict[str, Transform]:
    """Each LiDAR's true mount (sensor -> its link): the nominal one moved by :data:`MOUNT_ERRORS`."""
    out = {}
    for name, (offset, rpy_deg) in MOUNT_ERRORS.items():
        error = Transform(rpy_matrix(*(math.radians(a) for a in rpy_deg)), np.asarray(offset, dtype=float))
        out[name] = nominal_mount(machine, name) @ error
    return out


__all__ = ["BOOM_ANGLE_BIAS_DEG", "MOUNT_ERRORS", "nominal_mount", "true_lidar_mounts"]
