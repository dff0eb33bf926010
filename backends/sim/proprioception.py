"""What the machine's own sensors report: IMU angles, swing encoder, cylinder pressures.

The arm's configuration is measured the way the paper's machine measures it: IMUs on
cabin, boom, stick and bucket give each link's absolute pitch (machine file:
0.1 deg, 1 sigma); joint angles are differences of neighbouring pitches, the swing
angle comes from the absolute encoder (:class:`SwingEncoderModel`: a repeatable error
over the turn, the encoder's step, a little noise); cylinder lengths follow from the joint angles
through the model's ``cylinder_lengths``. Pressure sensors add their noise
(2 bar). Rates get a small noise of their own. Noise is drawn once per control
step from the backend's seeded stream, so a run is reproducible whatever reads it.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from earthcut.model.frames import BasePose
from earthcut.model.machine import Machine
from earthcut.model.messages import SIGNAL_GROUPS, MachineState
from earthcut.model.units import BAR


FloatArray = NDArray[np.float64]

#: 1-sigma noise of the reported rates: swing [rad/s], cylinders [m/s] [E]
RATE_NOISE = np.array([math.radians(0.2), 0.002, 0.002, 0.002])


class SwingEncoderModel:
    """What an absolute swing encoder reports for a true angle (machine file ``sensors.swing_encoder``).

    ``nonlinearity * sin(theta + phase) + noise`` added, then quantised to the resolution. The
    phase (where on the turn the error peaks: how the encoder was mounted) is drawn once per
    machine from the seeded stream, so the error is the same every time the cabin comes back to
    an angle, as on a machine.
    """

    def __init__(self, spec, rng: np.random.Generator, noise_scale: float = 1.0):
        self.resolution = float(spec.resolution)
        self.nonlinearity = float(spec.nonlinearity) * noise_scale
        self.noise = float(spec.noise) * noise_scale
        self.phase = float(rng.uniform(0.0, 2.0 * math.pi))

    def read(self, theta: float, standard_normal: float) -> float:
        value = theta + self.nonlinearity * math.sin(theta + self.phase) + self.noise * standard_normal
        if self.resolution > 0.0:
            value = self.resolution * math.floor(value / self.resolution + 0.5)
        return value


class Proprioception:
    """Noisy measurement of a true arm state."""

    def __init__(self, machine: Machine, rng: np.random.Generator, noise_scale: float = 1.0):
        sensors = machine.spec.sensors
        self.rng = rng
        self.imu_sigma = np.array([sensors.imus[link].noise if link in sensors.imus else 0.0
                                   for link in ("cabin", "boom", "stick", "bucket")]) * noise_scale
        self.encoder = SwingEncoderModel(sensors.swing_encoder, rng, noise_scale)
        self.pressure_sigma = sensors.pressure_noise_bar * BAR * noise_scale
        self.rate_sigma = RATE_NOISE * noise_scale

    def draw(self, theta: FloatArray) -> FloatArray:
        """Noise for one measurement; returns the measured joint angles (the rest is kept for :meth:`state`)."""
        self._noise = noise = self.rng.standard_normal(4 + 1 + 4 + 8)
        pitch = np.concatenate([[0.0], np.cumsum(theta[1:])])  # cabin, boom, stick, bucket (base is level)
        pitch_measured = pitch + self.imu_sigma * noise[:4]
        theta_measured = np.empty(4)
        theta_measured[0] = self.encoder.read(float(theta[0]), float(noise[4]))
        theta_measured[1:] = np.diff(pitch_measured)
        return theta_measured

    def state(self, time: float, q_measured: FloatArray, q_rate: FloatArray, pressures: FloatArray,
              base: BasePose, moving: bool) -> MachineState:
        """The measured state for joint angles from :meth:`draw` (converted to ``q_measured``).

        Every sensor here delivers a sample each control step, valid: each signal group is stamped
        with ``time``. A rehearsed fault (:mod:`.fault_injection`) changes what is delivered afterwards.
        """
        noise = self._noise
        rate = q_rate + self.rate_sigma * noise[5:9]
        p = np.maximum(pressures + self.pressure_sigma * noise[9:].reshape(4, 2), 0.0)
        return MachineState(time=time, q=q_measured, q_rate=rate, pressures=p, base=base, moving_base=moving,
                            stamps=dict.fromkeys(SIGNAL_GROUPS, time), q_valid=np.ones(4, dtype=bool),
                            pressures_valid=np.ones((4, 2), dtype=bool))
