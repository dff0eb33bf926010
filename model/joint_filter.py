"""A Kalman filter of the joint states: swing angle and cylinder lengths with their rates.

The machine's proprioception is noisy (swing encoder 2 deg, 1 sigma; IMU pitches
0.1 deg, differenced into joint angles) and a controller fed the raw measurement
passes that noise on to its commands. This filter estimates ``q`` and ``q_rate``
from the measured :class:`MachineState` s, one independent two-state filter
``x = (position, rate)`` per actuator, the four run together as arrays ``(4, 2)``
(no loop over actuators).

Prediction over the time ``h`` since the last update:

* with the command in force (the velocities last sent), the actuator's own model:
  the rate follows the command with the valve's first-order lag
  (``machine.hydraulics.time_constant``), the swing's change of rate limited by the
  machine file's ``swing.max_acceleration``; position integrates the rate;
* without one, a constant-velocity model.

Either way white acceleration noise (``accel_noise``) covers what the model misses
(pump saturation, loads). Measured are the positions — noise from the machine
file's sensor specs: the encoder for the swing, the two IMUs of each joint for a
cylinder, through the joint's moment arm ``dl/dtheta`` — and the rates
(``rate_noise``: the file gives none; the default is an estimate of gyro-derived
rates). The accurate rates carry the position between samples, the noisy position
measurements only correct its slow drift, so the estimate has no lag to speak of.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .machine import Machine
from .messages import MachineState

FloatArray = NDArray[np.float64]

#: default 1-sigma noise of the measured rates: swing [rad/s], cylinders [m/s] (an estimate; not in the file)
DEFAULT_RATE_NOISE = (math.radians(0.2), 0.002, 0.002, 0.002)
#: default 1-sigma unmodelled acceleration, cylinders [m/s^2] (the swing's default is its acceleration limit)
DEFAULT_CYLINDER_ACCEL_NOISE = 0.5


@dataclass(frozen=True)
class JointFilterConfig:
    """Noise model of the joint filter (SI units, actuator order swing, boom, stick, bucket)."""

    swing_noise: float  # rad, 1 sigma of the measured swing angle
    joint_angle_noise: FloatArray  # (3,) rad, 1 sigma of the measured boom, stick, bucket joint angles
    rate_noise: FloatArray | None  # (4,) 1 sigma of the measured rates; None: rates are not used
    accel_noise: FloatArray  # (4,) 1 sigma of the unmodelled acceleration [rad/s^2, m/s^2]
    time_constant: float  # s, the valves' first-order lag
    swing_accel: float  # rad/s^2, the swing's acceleration limit

    @staticmethod
    def from_machine(machine: Machine, rate_noise: ArrayLike | None = DEFAULT_RATE_NOISE,
                     accel_noise: ArrayLike | None = None) -> "JointFilterConfig":
        """Noise from the machine file's sensor specs; ``rate_noise=None`` ignores the measured rates."""
        sensors = machine.spec.sensors
        pitch = np.array([sensors.imus[link].noise if link in sensors.imus else 0.0
                          for link in ("cabin", "boom", "stick", "bucket")])
        swing_accel = math.radians(machine.spec.swing.max_acceleration)  # deg/s^2 in the file
        if accel_noise is None:
            accel_noise = (swing_accel,) + (DEFAULT_CYLINDER_ACCEL_NOISE,) * 3
        return JointFilterConfig(
            swing_noise=sensors.swing_encoder.sigma,
            joint_angle_noise=np.hypot(pitch[1:], pitch[:-1]),  # a joint angle is a difference of two pitches
            rate_noise=None if rate_noise is None else np.asarray(rate_noise, dtype=float),
            accel_noise=np.asarray(accel_noise, dtype=float),
            time_constant=machine.hydraulics.time_constant,
            swing_accel=swing_accel,
        )


class JointFilter:
    """Filtered ``q`` and ``q_rate`` from measured machine states; see the module docstring."""

    def __init__(self, machine: Machine, config: JointFilterConfig | None = None):
        self.machine = machine
        self.config = config or JointFilterConfig.from_machine(machine)
        self.x: FloatArray | None = None  # (4, 2) position and rate per actuator
        self.P: FloatArray | None = None  # (4, 2, 2) their covariances
        self.time = -math.inf

    def reset(self) -> None:
        """Forget the estimate: the next update starts from its measurement."""
        self.x = None
        self.P = None
        self.time = -math.inf

    # ------------------------------------------------------------------ noise

    def measurement_noise(self, q: FloatArray) -> FloatArray:
        """Variances ``(4, 2)`` of the measured positions and rates at configuration ``q``."""
        cfg = self.config
        arms = np.abs(self.machine.kinematics.moment_arms_of(q))  # dl/dtheta of each cylinder
        position = np.concatenate([[cfg.swing_noise], arms * cfg.joint_angle_noise])
        rate = cfg.rate_noise if cfg.rate_noise is not None else np.full(4, np.inf)
        return np.stack([position, rate], axis=-1) ** 2

    # ------------------------------------------------------------------ the filter

    def _predict(self, h: float, command: FloatArray | None) -> None:
        """Propagate mean and covariance by ``h`` seconds under ``command`` (None: constant velocity)."""
        cfg = self.config
        x, P = self.x, self.P
        assert x is not None and P is not None
        rate = x[:, 1]
        if command is None:
            change = np.zeros(4)
            gain, lead = np.zeros(4), np.zeros(4)
        else:
            alpha = 1.0 - math.exp(-h / cfg.time_constant)
            beta_over_alpha = h / alpha - cfg.time_constant  # exact ZOH position lead of the lag
            change = alpha * (np.asarray(command, dtype=float) - rate)
            gain = np.full(4, alpha)
            lead = np.full(4, beta_over_alpha)
            limit = cfg.swing_accel * h
            if abs(change[0]) > limit:  # the swing ramps at its limit: the chord, rate-independent
                change[0] = math.copysign(limit, change[0])
                gain[0], lead[0] = 0.0, 0.5 * h
        x[:, 0] += h * rate + lead * change
        x[:, 1] += change
        F = np.zeros((4, 2, 2))
        F[:, 0, 0] = 1.0
        F[:, 0, 1] = h - lead * gain
        F[:, 1, 1] = 1.0 - gain
        g = np.stack([np.full(4, 0.5 * h * h), np.full(4, h)], axis=-1)  # white acceleration held over h
        Q = (cfg.accel_noise**2)[:, None, None] * (g[:, :, None] * g[:, None, :])
        self.P = F @ P @ F.transpose(0, 2, 1) + Q

    def _correct(self, z: FloatArray, variance: FloatArray) -> None:
        """Measurement update with ``z (4, 2)`` of noise ``variance (4, 2)`` (inf: not measured)."""
        x, P = self.x, self.P
        assert x is not None and P is not None
        used = np.isfinite(variance)
        R = np.where(used, variance, 0.0)
        # an unmeasured component gets H = 0: drop its row and column from the innovation
        S = P + np.eye(2) * R[:, None, :]
        S = np.where(used[:, :, None] & used[:, None, :], S, np.eye(2))
        PH = np.where(used[:, None, :], P, 0.0)  # P H^T
        K = PH @ np.linalg.inv(S)
        innovation = np.where(used, z - x, 0.0)
        self.x = x + (K @ innovation[:, :, None])[:, :, 0]
        I_KH = np.eye(2) - np.where(used[:, None, :], K, 0.0)
        self.P = I_KH @ P @ I_KH.transpose(0, 2, 1) + (K * R[:, None, :]) @ K.transpose(0, 2, 1)  # Joseph form

    def update(self, state: MachineState, command: ArrayLike | None = None) -> MachineState:
        """Fold in a measured state; the same state with filtered ``q`` and ``q_rate`` (other fields as given).

        ``command`` is the velocity reference in force since the previous update (None:
        unknown, constant-velocity prediction). A state no newer than the last one is
        not folded in again; one older than it starts the filter afresh.
        """
        q = np.asarray(state.q, dtype=float)
        rate = np.asarray(state.q_rate, dtype=float)
        if q.shape != (4,) or not (np.all(np.isfinite(q)) and np.isfinite(state.time)):
            return state  # nothing to filter with; the MPC rejects such a state itself
        rate = np.where(np.isfinite(rate), rate, 0.0) if rate.shape == (4,) else np.zeros(4)
        variance = self.measurement_noise(q)
        if state.time < self.time:  # time went back: a new run
            self.reset()
        if self.x is None or self.P is None:
            self.x = np.stack([q, rate], axis=-1)
            self.P = np.zeros((4, 2, 2))
            self.P[:, 0, 0] = variance[:, 0]
            self.P[:, 1, 1] = np.where(np.isfinite(variance[:, 1]), variance[:, 1],
                                       self.machine.hydraulics.velocity_max**2)
            self.time = float(state.time)
        elif state.time > self.time:
            self._predict(float(state.time) - self.time, None if command is None else np.asarray(command, float))
            self._correct(np.stack([q, rate], axis=-1), variance)
            self.time = float(state.time)
        return dataclasses.replace(state, q=self.x[:, 0].copy(), q_rate=self.x[:, 1].copy())

    @property
    def std(self) -> FloatArray:
        """1-sigma of the estimate, ``(4, 2)`` (positions, rates); NaN before the first update."""
        if self.P is None:
            return np.full((4, 2), np.nan)
        return np.sqrt(np.stack([self.P[:, 0, 0], self.P[:, 1, 1]], axis=-1))
