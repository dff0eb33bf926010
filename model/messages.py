"""Data that flows between a backend and the rest of earthcut.

Plain frozen dataclasses of numpy arrays, in SI units and the frames of
:mod:`earthcut.model.frames`. They live in ``model`` because both sides use them:
backends produce them, behaviours and plugins consume them.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .frames import BasePose, Transform

FloatArray = NDArray[np.float64]


#: the signal groups of a :class:`MachineState` that carry their own time stamp: the swing encoder
#: (``q[0]``, ``q_rate[0]``), the link IMUs behind the joint angles (``q[1:]``, ``q_rate[1:]``), the
#: pressure sensors and the crawler's pose (odometry, ``moving_base``)
SIGNAL_GROUPS = ("swing", "joints", "pressures", "base")


@dataclass(frozen=True)
class MachineState:
    """What the machine's proprioceptive sensors say, at one instant.

    ``time`` is the state's own time; ``stamps`` say when each signal group (:data:`SIGNAL_GROUPS`)
    was last sampled, so a consumer can tell a sensor that stopped delivering from one that
    delivers the same value. ``q_valid`` and ``pressures_valid`` are the sensors' own word on
    each value (a status bit, the input's range check: a 4-20 mA loop below its live zero is a
    wire break). Backends that know neither leave the defaults: every group sampled at ``time``,
    every value valid.
    """

    time: float  # s, backend clock
    q: FloatArray  # (4,) swing [rad] and boom, stick, bucket cylinder lengths [m]
    q_rate: FloatArray  # (4,) their rates
    pressures: FloatArray  # (4, 2) extend/retract side pressure per actuator [Pa]
    base: BasePose = field(default_factory=BasePose)
    moving_base: bool = False  # the crawler is driving
    #: machine time of the newest sample per signal group [s]; a group left out was sampled at ``time``
    stamps: Mapping[str, float] = field(default_factory=dict)
    #: (4,) whether the sensor behind each of ``q``/``q_rate`` vouches for it; None: all valid
    q_valid: NDArray[np.bool_] | None = None
    #: (4, 2) whether each pressure sensor vouches for its reading; None: all valid
    pressures_valid: NDArray[np.bool_] | None = None

    def stamp(self, group: str) -> float:
        """When signal group ``group`` (one of :data:`SIGNAL_GROUPS`) was last sampled [s]."""
        return float(self.stamps.get(group, self.time))

    def q_validity(self) -> NDArray[np.bool_]:
        """(4,) validity of ``q`` and ``q_rate`` (all True when the backend gives none)."""
        return np.ones(4, dtype=bool) if self.q_valid is None else np.asarray(self.q_valid, dtype=bool)

    def pressure_validity(self) -> NDArray[np.bool_]:
        """(4, 2) validity of ``pressures`` (all True when the backend gives none)."""
        return (np.ones((4, 2), dtype=bool) if self.pressures_valid is None
                else np.asarray(self.pressures_valid, dtype=bool))


@dataclass(frozen=True)
class LidarScan:
    """One revolution of a LiDAR: points in the sensor frame and where the sensor was."""

    sensor: str  # mount name, e.g. "cabin_lidar"
    time: float  # s, end of the revolution
    points: FloatArray  # (N, 3) in the sensor frame [m]
    pose: Transform  # sensor frame -> site frame (from the kinematics at scan time; the backend's from the nominal
    # mount, re-composed by the consumers from q, base and the calibration: model/calibration/extrinsics.py)
    q: FloatArray  # (4,) configuration during the scan (for body-box rejection)
    base: BasePose = field(default_factory=BasePose)

    def points_site(self) -> FloatArray:
        return self.pose.apply(self.points)


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of a rectified camera."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def matrix(self) -> FloatArray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class StereoPair:
    """A rectified stereo pair with the pose prior the kinematics give for the left camera."""

    time: float
    left: NDArray[np.uint8]  # (H, W) grey
    right: NDArray[np.uint8]
    intrinsics: CameraIntrinsics
    baseline: float  # m, right camera at +baseline along the left camera's x axis
    pose_prior: Transform  # left optical frame (z forward, x right, y down) -> site frame (re-composed by the
    # consumers from the calibration's extrinsics, as LidarScan.pose)
    q: FloatArray


@dataclass(frozen=True)
class ActuatorCommand:
    """Velocity references for the low-level controller, valid for a short time.

    ``velocities`` are swing rate [rad/s] and cylinder velocities [m/s]. If no new
    command arrives within ``hold`` seconds the backend must go to neutral: a stale
    command never keeps the machine moving.
    """

    time: float
    velocities: FloatArray  # (4,)
    hold: float = 0.2


class FaultSeverity(enum.IntEnum):
    WARNING = 1  #: degraded but safe to continue
    STOP = 2  #: the machine was brought to a safe stop (valves neutral)


@dataclass(frozen=True)
class Fault:
    """Something went wrong in the machine or its sensors; ``code`` is stable for reports."""

    code: int
    source: str  # e.g. "boom_lidar", "can", "hydraulics"
    message: str
    time: float
    severity: FaultSeverity = FaultSeverity.STOP
