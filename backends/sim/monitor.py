"""The simulator's checks of its own measurement outputs: faults found from the data, as a machine would.

:class:`MeasurementMonitor` is handed only what :class:`~.backend.SimBackend` publishes
— each :class:`~earthcut.model.messages.MachineState`, when each LiDAR revolution was
delivered, the velocity references in force — and the machine model, never what a
rehearsed fault (:mod:`.fault_injection`) did. Codes 110-130 and 310-320, as
docs/reliability.md lists them.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from earthcut.model.frames import wrap_angle
from earthcut.model.machine import Machine
from earthcut.model.messages import SIGNAL_GROUPS, MachineState
from earthcut.model.units import BAR

from .config import MonitorSettings
from .valves import ACTUATORS

FloatArray = NDArray[np.float64]

# Fault codes of the backend's monitor (stable, for reports; docs/reliability.md).
FAULT_LIDAR_STALE = 110  # a LiDAR delivered no revolution for lidar_periods of its period
FAULT_SIGNAL_STALE = 111  # a signal group's stamp stopped advancing
FAULT_ANGLE_FROZEN = 120  # a joint angle bit for bit the same while commanded to move
FAULT_ANGLE_INVALID = 121  # an angle sensor flags its value invalid
FAULT_PRESSURE_LOST = 130  # a pressure sensor flags invalid, or reads below the tank pressure, for too long
FAULT_VALVE_RUNAWAY = 310  # a joint moves faster than its valve was asked to, or the other way (stuck open)
FAULT_VALVE_NO_RESPONSE = 311  # a joint commanded to move barely does (stuck shut)
FAULT_CRAWLER_STUCK = 320  # a drive whose odometry makes no progress

#: a stroke end this near counts as reached for the motion checks (the end cushions start at 1 cm) [m]
END_MARGIN = 0.02
#: a side at this share of the relief pressure is stalled or overrun: no motion check holds there
RELIEF_SHARE = 0.9
#: a joint moving at less than this share of its expected velocity (or the other way) does not respond (pump
#: saturation at twice what the pump gives still leaves 0.3 of it)
RESPONSE_SHARE = 0.15
#: commanded travel [rad, m, m, m] beyond which an unchanged angle is not the encoder's step or noise
#: (the swing: three encoder steps; the cylinders: 5 mm, where the IMUs' noise alone moves every sample)
MIN_TRAVEL_CYLINDER = 0.005
#: a joint expected to move slower than this share of its rated speed is asked to stand still
STILL_SHARE = 0.01
#: a crawler pose change this large is progress [m, rad]
PROGRESS_DISTANCE, PROGRESS_TURN = 0.01, math.radians(0.2)


Finding = tuple[int, str, str]  # code, source, message


def _sign(x: float) -> int:
    return (x > 0.0) - (x < 0.0)


class MeasurementMonitor:
    """The backend's checks of its own measurement outputs, as they are produced (codes 110-130, 310-320).

    It is handed only what the backend publishes — each :class:`MachineState` (values, per-group
    stamps, validity), when each LiDAR revolution was delivered, the velocity references the low-level
    controller is tracking — and the machine model, never what a rehearsed fault did
    (:mod:`.fault_injection`). Checks, every control step (settings: ``SimConfig.monitor``):

    * **stale**: a LiDAR silent for ``lidar_periods`` revolutions; a signal group whose stamp is more
      than ``stale_periods`` control periods old;
    * **invalid / out of range**: a sensor flagging its value invalid ``invalid_samples`` times in a row;
      a pressure reading below ``min_pressure_bar`` (every live sensor sees at least the 2-bar tank
      pressure) for ``dead_time``;
    * **frozen**: a joint's angle bit for bit unchanged for ``frozen_time`` while the references asked it
      to travel more than the encoder's step or the IMUs' noise explain, and its rate either repeating
      too (the whole data path frozen) or integrating to a motion the angle does not show. At rest
      nothing is asked; a joint that truly stands still (a valve stuck shut) has a live rate near zero;
      a stalled joint (a side at relief) or one at its stroke end is excused;
    * **valve**: the measured rates against the references passed through the valves' lag and the
      swing's acceleration limit: a joint moving more than ``valve_tolerance`` of its rated speed faster
      than asked, or the other way, for ``runaway_time`` (a valve stuck open); one asked to move that
      moves at less than 15 % of it for ``no_response_time`` (stuck shut). A side at relief
      excuses both (stall, overrunning load), a stroke end ahead the second, a frozen angle both (the
      frozen check's);
    * **crawler**: a drive whose odometry moves less than 1 cm and 0.2 deg in ``drive_progress_time``.

    Plain data (pickled with the backend into a checkpoint); :meth:`reset` re-arms it on start.
    """

    def __init__(self, machine: Machine, dt: float, settings: MonitorSettings, lidar_periods: dict[str, float]):
        hyd = machine.hydraulics
        self.settings = settings
        self.dt = dt
        self.lidar_periods = dict(lidar_periods)
        # per-joint figures as plain floats: four joints are cheaper in Python than in numpy, every step
        self.vmax = [float(v) for v in hyd.velocity_max]
        self.tolerance = [settings.valve_tolerance * v for v in self.vmax]
        self.still = [STILL_SHARE * v for v in self.vmax]
        self.alpha = 1.0 - math.exp(-dt / hyd.time_constant)
        self.swing_step = math.radians(machine.spec.swing.max_acceleration) * dt
        self.relief = RELIEF_SHARE * hyd.relief_pressure
        self.floor = settings.min_pressure_bar * BAR
        # stroke ends as q bounds (the swing has none)
        self.q_top = [math.inf, *(float(v) - END_MARGIN for v in machine.length_max)]
        self.q_bottom = [-math.inf, *(float(v) + END_MARGIN for v in machine.length_min)]
        resolution = float(machine.spec.sensors.swing_encoder.resolution)
        self.min_travel = [max(3.0 * resolution, 1e-3), *(3 * [MIN_TRAVEL_CYLINDER])]
        # deadlines in control steps
        steps = lambda seconds: max(int(math.ceil(seconds / dt - 1e-9)), 1)  # noqa: E731 - local, not stored
        self.dead_steps = steps(settings.dead_time)
        self.frozen_steps = steps(settings.frozen_time)
        self.runaway_steps = steps(settings.runaway_time)
        self.no_response_steps = steps(settings.no_response_time)
        self.reset(0.0)

    def reset(self, now: float) -> None:
        """Start watching afresh at ``now`` (deadlines from now, no history)."""
        self.last_scan = dict.fromkeys(self.lidar_periods, now)
        self.spool = [0.0] * 4  # the reference model: lagged spools ...
        self.expected = [0.0] * 4  # ... and the joint velocities they give
        self.prev_q = [math.nan] * 4  # the last sample (NaN equals nothing)
        self.prev_rate = [math.nan] * 4
        # per joint, over the window its angle has not changed while it was asked to move:
        self.window = [0] * 4  # its length [steps]
        self.travel = [0.0] * 4  # the motion the references asked for
        self.rate_travel = [0.0] * 4  # the measured rate's integral
        self.rate_frozen = [True] * 4  # whether the rate repeated all along
        self.q_invalid = np.zeros(4, dtype=int)  # consecutive samples flagged invalid
        self.p_invalid = np.zeros((4, 2), dtype=int)
        self.low = np.zeros((4, 2), dtype=int)  # consecutive samples below the floor
        self.runaway = [0] * 4  # consecutive samples moving beyond what was asked
        self.no_response = [0] * 4  # ... barely moving although asked
        self.drive_pose: tuple[float, float, float] | None = None
        self.drive_since = now

    def scan(self, sensor: str, time: float) -> None:
        """A revolution of ``sensor`` was delivered at ``time``."""
        self.last_scan[sensor] = time

    def check(self, now: float, state: MachineState, command: FloatArray) -> Finding | None:
        """The first finding in the state just published (``command``: the references of the step), or None."""
        self._reference(command)
        return (self._stale(now, state) or self._validity(state) or self._motion(state)
                or self._crawler(now, state))

    # ------------------------------------------------------------------ checks

    def _reference(self, command: FloatArray) -> None:
        """The joint velocities the references should give: scaled to the rated speeds as the valve driver does,
        through the spools' lag and the swing's acceleration limit (the machine file's figures)."""
        cmd = [float(c) for c in command]
        over = max(abs(c) / v for c, v in zip(cmd, self.vmax))
        if over > 1.0:
            cmd = [c / over for c in cmd]
        self.spool = [s + (c - s) * self.alpha for s, c in zip(self.spool, cmd)]
        swing = self.expected[0]
        self.expected = [swing + min(max(self.spool[0] - swing, -self.swing_step), self.swing_step), *self.spool[1:]]

    def _stale(self, now: float, state: MachineState) -> Finding | None:
        s = self.settings
        for name, period in self.lidar_periods.items():
            silent = now - self.last_scan[name]
            if silent > s.lidar_periods * period + 1e-9:
                return (FAULT_LIDAR_STALE, name, f"no revolution delivered for {silent:.2f} s "
                                                 f"({s.lidar_periods:g} periods of {period:.2f} s)")
        for group in SIGNAL_GROUPS:
            age = now - state.stamp(group)
            if age > s.stale_periods * self.dt + 1e-9:
                return (FAULT_SIGNAL_STALE, group, f"{group} signals not updated for {age:.2f} s")
        return None

    def _validity(self, state: MachineState) -> Finding | None:
        s = self.settings
        if state.q_valid is not None and not state.q_valid.all():
            self.q_invalid = np.where(state.q_valid, 0, self.q_invalid + 1)
            i = int(np.argmax(self.q_invalid))
            if self.q_invalid[i] >= s.invalid_samples:
                return (FAULT_ANGLE_INVALID, f"{ACTUATORS[i]}_angle",
                        f"{ACTUATORS[i]} angle sensor flags its value invalid ({self.q_invalid[i]} samples)")
        elif self.q_invalid.any():
            self.q_invalid[:] = 0
        pressures = state.pressures
        if state.pressures_valid is not None and not state.pressures_valid.all():
            self.p_invalid = np.where(state.pressures_valid, 0, self.p_invalid + 1)
            i, side = np.unravel_index(int(np.argmax(self.p_invalid)), self.p_invalid.shape)
            if self.p_invalid[i, side] >= s.invalid_samples:
                return (FAULT_PRESSURE_LOST, f"{ACTUATORS[i]}_pressure",
                        f"{ACTUATORS[i]} {('extend', 'retract')[side]}-side pressure sensor flags its reading "
                        f"invalid ({self.p_invalid[i, side]} samples; reads {pressures[i, side] / BAR:.1f} bar)")
        elif self.p_invalid.any():
            self.p_invalid[:] = 0
        low = pressures < self.floor
        if low.any():
            self.low = np.where(low, self.low + 1, 0)
            i, side = np.unravel_index(int(np.argmax(self.low)), self.low.shape)
            if self.low[i, side] >= self.dead_steps:
                return (FAULT_PRESSURE_LOST, f"{ACTUATORS[i]}_pressure",
                        f"{ACTUATORS[i]} {('extend', 'retract')[side]}-side pressure reads {pressures[i, side] / BAR:.1f}"
                        f" bar, below the {s.min_pressure_bar:g} bar any live sensor over the tank pressure gives, "
                        f"for {self.low[i, side] * self.dt:.2f} s")
        elif self.low.any():
            self.low[:] = 0
        return None

    def _motion(self, state: MachineState) -> Finding | None:
        """Frozen angles (120) and valves that do not follow their references (310, 311), joint by joint."""
        q, rate = state.q.tolist(), state.q_rate.tolist()
        relief = (state.pressures.max(axis=1) >= self.relief).tolist()  # stalled, or an overrunning load
        dt = self.dt
        frozen: int | None = None
        for i in range(4):
            qi, ri, e = q[i], rate[i], self.expected[i]
            same_q, same_rate = qi == self.prev_q[i], ri == self.prev_rate[i]
            self.prev_q[i], self.prev_rate[i] = qi, ri
            # frozen: the angle unchanged while the joint is asked to move (at rest nothing is asked) ...
            if same_q and abs(e) >= self.still[i]:
                self.window[i] += 1
                self.travel[i] += e * dt
                self.rate_travel[i] += ri * dt
                self.rate_frozen[i] = self.rate_frozen[i] and same_rate
            else:
                self.window[i], self.travel[i], self.rate_travel[i], self.rate_frozen[i] = 0, 0.0, 0.0, True
            travel = self.travel[i]
            # ... with the rate repeating too (the whole data path frozen) or saying the joint moved
            if (frozen is None and self.window[i] >= self.frozen_steps and abs(travel) >= self.min_travel[i]
                    and (self.rate_frozen[i] or abs(self.rate_travel[i]) >= 0.5 * self.min_travel[i])
                    and not (relief[i] or self._end_ahead(i, qi, travel))):
                frozen = i
            # valves: the measured rate against the reference (a repeated sample is the frozen check's)
            checked = not (same_q and same_rate)
            magnitude, speed = abs(e), abs(ri)
            excess = speed - magnitude if _sign(ri) == _sign(e) else speed  # beyond what was asked, or the other way
            runaway = checked and not relief[i] and excess > self.tolerance[i]
            along = ri * _sign(e)
            no_response = (checked and magnitude >= self.tolerance[i] and along < RESPONSE_SHARE * magnitude
                           and not (relief[i] or self._end_ahead(i, qi, e)))
            self.runaway[i] = self.runaway[i] + 1 if runaway else 0
            self.no_response[i] = self.no_response[i] + 1 if no_response else 0
        if frozen is not None:
            i = frozen
            what, unit = ("angle", "rad") if i == 0 else ("cylinder length", "m")
            return (FAULT_ANGLE_FROZEN, f"{ACTUATORS[i]}_angle",
                    f"{ACTUATORS[i]} {what} bit for bit {q[i]:.4f} {unit} for {self.window[i] * dt:.2f} s while "
                    f"asked to move {self.travel[i]:+.3f} {unit}")
        i = max(range(4), key=self.runaway.__getitem__)
        unit = "rad/s" if i == 0 else "m/s"
        if self.runaway[i] >= self.runaway_steps:
            return (FAULT_VALVE_RUNAWAY, f"{ACTUATORS[i]}_valve",
                    f"{ACTUATORS[i]} moves at {rate[i]:+.3f} {unit} where its valve was asked for "
                    f"{self.expected[i]:+.3f} {unit}, for {self.runaway[i] * dt:.2f} s (a valve stuck open?)")
        i = max(range(4), key=self.no_response.__getitem__)
        unit = "rad/s" if i == 0 else "m/s"
        if self.no_response[i] >= self.no_response_steps:
            return (FAULT_VALVE_NO_RESPONSE, f"{ACTUATORS[i]}_valve",
                    f"{ACTUATORS[i]} asked for {self.expected[i]:+.3f} {unit} moves at {rate[i]:+.3f} {unit}, "
                    f"for {self.no_response[i] * dt:.2f} s (a valve that does not respond?)")
        return None

    def _end_ahead(self, i: int, q: float, direction: float) -> bool:
        """Whether joint ``i`` at ``q`` is at its stroke end in ``direction`` (the end stop holds it)."""
        return (direction > 0.0 and q >= self.q_top[i]) or (direction < 0.0 and q <= self.q_bottom[i])

    def _crawler(self, now: float, state: MachineState) -> Finding | None:
        base = state.base
        pose = (float(base.x), float(base.y), float(base.yaw))
        if not state.moving_base or self.drive_pose is None:
            self.drive_pose, self.drive_since = pose, now
            return None
        moved = math.hypot(pose[0] - self.drive_pose[0], pose[1] - self.drive_pose[1])
        turned = abs(float(wrap_angle(pose[2] - self.drive_pose[2])))
        if moved >= PROGRESS_DISTANCE or turned >= PROGRESS_TURN:
            self.drive_pose, self.drive_since = pose, now
            return None
        if now - self.drive_since >= self.settings.drive_progress_time - 1e-9:
            return (FAULT_CRAWLER_STUCK, "crawler",
                    f"driving, but the track odometry has not moved for {now - self.drive_since:.1f} s "
                    f"(at x {pose[0]:.2f} m, y {pose[1]:.2f} m)")
        return None
