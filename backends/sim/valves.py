"""The main control valves as a machine has them: pilot pressure moves a spool, the spool meters flow.

Each of the four actuators (swing, boom, stick, bucket) has one spool with two pilot
ports, driven by electro-proportional pressure-reducing (EPPR) valves: port A extends
the actuator (boom up, stick in, bucket curl, swing left), port B retracts it. Pilot
pressures are in bar, 0 to :data:`PILOT_MAX_BAR`. One control step, in the order the
oil acts:

1. **net pilot** ``p = p_A - p_B``: the two ports push the spool against each other;
2. **hysteresis** — spool friction and the EPPR valve's own hysteresis as a play
   (backlash) operator of total width ``hysteresis_bar``: the effective pressure follows
   ``p`` only once it has moved half the width the other way;
3. **deadband and metering** — the centring spring holds the spool shut until the
   effective pressure exceeds the crack pressure (``deadband_bar``, per direction); from
   there to ``full_bar`` the opening rises as ``s ** metering_exponent`` (a progressive
   metering notch for fine control), ``s`` the share of that span;
4. **lag** — the spool moves to that opening with the first-order lag of the machine
   file's ``valve_time_constant``;
5. **flow** — the opening times the actuator's rated speed is the velocity demand the
   pump (:class:`~earthcut.model.hydraulics.HydraulicModel`) then saturates.

The default figures (:class:`ValveParameters`) are typical of the EPPR-piloted main
valves of 20-40 t excavators (spool crack at 5-8 bar of a 40 bar pilot supply, full
stroke at 30-35 bar, 0.5-2 bar of hysteresis, 50-100 ms from command to steady spool)
as published in EPPR valve data sheets and valve-calibration procedures; the two
directions of one spool differ by a bar or so, as on real machines. They are a model's
figures, not a given machine's: the valve calibration (:mod:`earthcut.backends.can.calibration`)
identifies whatever the valves really do.

:meth:`ValveBank.pilot_for` is the sim's own velocity-reference mode: the nominal
inverse of the metering curve plus a backlash inverse for the hysteresis, so that the
velocity-reference interface behaves as before the valves existed (a first-order lag).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

#: pilot supply pressure: the most a pilot port can get [bar]
PILOT_MAX_BAR = 40.0
#: actuator order of every (4,) array here
ACTUATORS = ("swing", "boom", "stick", "bucket")


@dataclass(frozen=True)
class ValveParameters:
    """Static and dynamic figures of the four spools, per actuator (and per direction where they differ)."""

    #: crack pressure of port A (extend) and port B (retract) per actuator [bar]
    deadband_extend: tuple[float, float, float, float] = (6.0, 6.5, 6.0, 5.5)
    deadband_retract: tuple[float, float, float, float] = (6.0, 7.0, 6.5, 6.0)
    #: pilot pressure at which the spool is fully open [bar]
    full_bar: tuple[float, float, float, float] = (34.0, 34.0, 34.0, 34.0)
    #: total width of the hysteresis band [bar]
    hysteresis_bar: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    #: opening = share ** exponent between crack and full pressure (1: linear metering)
    metering_exponent: tuple[float, float, float, float] = (1.3, 1.3, 1.3, 1.3)

    def arrays(self) -> dict[str, FloatArray]:
        return {name: np.asarray(getattr(self, name), dtype=float) for name in (
            "deadband_extend", "deadband_retract", "full_bar", "hysteresis_bar", "metering_exponent")}


def static_opening(p_eff: FloatArray, db_extend: FloatArray, db_retract: FloatArray, full: FloatArray,
                   exponent: FloatArray) -> FloatArray:
    """Steady spool opening in [-1, 1] for effective net pilot pressures ``p_eff`` [bar] (vectorised)."""
    magnitude = np.abs(p_eff)
    crack = np.where(p_eff >= 0.0, db_extend, db_retract)
    share = np.clip((magnitude - crack) / (full - crack), 0.0, 1.0)
    return np.sign(p_eff) * share ** exponent


@dataclass
class ValveBank:
    """The four spools: pilot pressures in, velocity demands out (see the module docstring)."""

    velocity_max: FloatArray  # (4,) rated speed at full opening [rad/s, m/s]
    dt: float
    time_constant: float
    params: ValveParameters = field(default_factory=ValveParameters)

    def __post_init__(self) -> None:
        a = self.params.arrays()
        self._db_ext, self._db_ret = a["deadband_extend"], a["deadband_retract"]
        self._full, self._half_h, self._exp = a["full_bar"], 0.5 * a["hysteresis_bar"], a["metering_exponent"]
        self.alpha = 1.0 - math.exp(-self.dt / self.time_constant)
        self.p_eff = np.zeros(4)  # net pilot pressure after the play operator [bar]
        self.opening = np.zeros(4)  # lagged spool position, -1 (B full) .. 1 (A full)
        self.pilot = np.zeros((4, 2))  # the pilot pressures last applied [bar]
        self._nominal = np.zeros(4)  # last nominal net pressure of the velocity mode
        self._direction = np.zeros(4)  # its last direction of change (backlash inverse)

    def reset(self) -> None:
        self.p_eff[:] = 0.0
        self.opening[:] = 0.0
        self.pilot[:] = 0.0
        self._nominal[:] = 0.0
        self._direction[:] = 0.0

    # ------------------------------------------------------------------ pilot pressure -> flow

    def step(self, pilot: ArrayLike) -> FloatArray:
        """Velocity demands for this step from pilot pressures ``(4, 2)`` [bar] (port A, port B)."""
        pilot = np.clip(np.asarray(pilot, dtype=float), 0.0, PILOT_MAX_BAR)
        self.pilot = pilot
        net = pilot[:, 0] - pilot[:, 1]
        self.p_eff = np.clip(self.p_eff, net - self._half_h, net + self._half_h)
        target = static_opening(self.p_eff, self._db_ext, self._db_ret, self._full, self._exp)
        self.opening += (target - self.opening) * self.alpha
        return self.opening * self.velocity_max

    def centred(self) -> bool:
        """Whether every spool is held shut by its centring spring: no effective pilot pressure above its crack
        pressure, so each spool is closed or closing with its lag (the valves are neutral)."""
        crack = np.where(self.p_eff >= 0.0, self._db_ext, self._db_ret)
        return bool(np.all(np.abs(self.p_eff) <= crack))

    @property
    def demand(self) -> FloatArray:
        """The spools' present velocity demand [rad/s, m/s]."""
        return self.opening * self.velocity_max

    # ------------------------------------------------------------------ the velocity-reference mode

    def nominal_pressure(self, velocity: ArrayLike) -> FloatArray:
        """Net pilot pressure whose steady opening gives ``velocity`` (the metering curve's inverse) [bar]."""
        v = np.asarray(velocity, dtype=float)
        share = np.clip(np.abs(v) / self.velocity_max, 0.0, 1.0) ** (1.0 / self._exp)
        crack = np.where(v >= 0.0, self._db_ext, self._db_ret)
        p = crack + share * (self._full - crack)
        return np.where(np.abs(v) > 0.0, np.sign(v) * p, 0.0)

    def pilot_for(self, velocity: ArrayLike) -> FloatArray:
        """Pilot pressures ``(4, 2)`` [bar] that make the spools settle at ``velocity``.

        The nominal inverse plus half the hysteresis width in the direction the pressure
        moves (a backlash inverse), so the effective pressure lands on the nominal one.
        """
        nominal = self.nominal_pressure(velocity)
        change = np.sign(nominal - self._nominal)
        self._direction = np.where(change != 0.0, change, self._direction)
        self._nominal = nominal
        net = nominal + self._half_h * self._direction
        net = np.where(nominal == 0.0, np.clip(net, -self._half_h, self._half_h), net)
        return np.stack([np.maximum(net, 0.0), np.maximum(-net, 0.0)], axis=-1)
