"""The machine behind the bus: valve controller and sensors of the excavator, driving the simulator's physics.

One :meth:`Emulator.step` is one control step of machine time (the simulator's clock):

1. receive the executive's frames (through the ``rx`` fault injections) into the valve
   controller (:mod:`.controller`): checks, watchdog, arming, e-stop;
2. the controller's pilot pressures to the simulator's valves (``SimBackend.command_pilot``:
   spools with deadband, hysteresis and lag), and the travel request to its crawler;
3. one simulator step;
4. publish the sensor and status frames that are due at their DBC rates, from the
   simulator's *measured* state (through the ``tx`` injections), and hand completed
   LiDAR revolutions to the sensor stream.

It runs in lockstep with a backend in one process (:class:`~.lockstep.Lockstep`, over
python-can's ``virtual`` interface) or, as ``earthcut emulate``, on its own paced by the
wall clock (:meth:`Emulator.run_realtime`) over a loopback transport.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from typing import Any

import can
import numpy as np
from numpy.typing import NDArray

from earthcut.model.frames import BasePose
from earthcut.model.units import BAR

from .arm_sensors import ArmSensors, wrap_deg
from .codec import Codec
from .controller import ControllerSettings, ValveController
from .injection import Injection, Injector
from .protocol import IMU_FRAMES, PRESSURE_FRAMES, PRESSURE_SIGNALS, SENSOR_FRAMES, TravelState, VcState
from .sensor_link import LoopbackSensors, RawScan, RawStereo, TruthChannel

FloatArray = NDArray[np.float64]

#: a travel request older than this is not acted on [s]
TRAVEL_FRESH = 0.3
#: the wall-clock pacing gives up catching up after falling this far behind [s]
RESYNC_S = 0.5
#: load-sensing margin of the pump over the highest load pressure [bar]
PUMP_MARGIN_BAR = 20.0


class Emulator:
    """Valve controller + sensors of one simulated machine on one bus; see the module docstring."""

    def __init__(self, sim: Any, bus: can.BusABC, *, codec: Codec | None = None,
                 injections: Iterable[Injection] = (), settings: ControllerSettings | None = None,
                 engine_rpm: float = 1800.0, seed: int = 0):
        self.sim = sim
        self.bus = bus
        self.codec = codec or Codec()
        self.controller = ValveController(self.codec, settings or ControllerSettings())
        self.injector = Injector(self.codec, list(injections), seed)
        self.arm = ArmSensors(sim.kin)
        self.sensors = LoopbackSensors(stereo=self._stereo)
        self.truth = TruthChannel(sim)
        self.engine_rpm = engine_rpm
        self.applied = np.zeros((4, 2))  # pilot pressures the valves got in the last step [bar]
        self.sent = 0
        dt = sim.dt
        self._every = {name: max(int(round(self.codec.specs[name].period / dt)), 1) for name in SENSOR_FRAMES}
        self._counters = {name: 0 for name in SENSOR_FRAMES}
        self._travel = TravelState.IDLE
        self._travel_target: tuple[float, float, float] | None = None
        sim.command_pilot(np.zeros((4, 2)))  # the simulator (started by the caller) now takes pilot pressures

    def add(self, injection: Injection) -> None:
        """Inject a fault from now on (tests, bench)."""
        self.injector.injections.append(injection)

    def now(self) -> float:
        return float(self.sim.now())

    # ------------------------------------------------------------------ one step

    def step(self) -> None:
        now = self.now()
        self._receive(now)
        pilot = self.controller.update(now)
        self._drive(now)
        self.sim.command_pilot(pilot)
        self.applied = pilot
        self.sim.advance(self.sim.dt)
        self._publish(self.now())

    def run_until(self, t: float) -> None:
        while self.now() < t - 1e-9:
            self.step()

    def run_realtime(self, duration: float | None = None, stop: Any = None,
                     after_step: Callable[[], None] | None = None, time_scale: float = 1.0) -> None:
        """Step paced by the wall clock (its own process) until ``duration`` or ``stop`` (an Event) is set.

        ``time_scale`` machine seconds pass per wall second (1: real time). A step that
        falls behind is followed by the next at once; after a stall of more than
        :data:`RESYNC_S` the schedule restarts from now instead of bursting through it.
        """
        start_wall, start_sim = time.monotonic(), self.now()
        while (duration is None or self.now() - start_sim < duration) and not (stop is not None and stop.is_set()):
            self.step()
            if after_step is not None:
                after_step()
            ahead = (self.now() - start_sim) / time_scale - (time.monotonic() - start_wall)
            if ahead > 0:
                time.sleep(ahead)
            elif ahead < -RESYNC_S:
                start_wall = time.monotonic() - (self.now() - start_sim) / time_scale

    # ------------------------------------------------------------------ frames in

    def _receive(self, now: float) -> None:
        off = self.injector.bus_off(now)
        while True:
            msg = self.bus.recv(timeout=0.0)
            if msg is None:
                break
            if off or self.codec.name_of(msg.arbitration_id) in SENSOR_FRAMES:
                continue
            for m in self.injector.filter(msg, now, "rx"):
                self.controller.on_frame(m, now)
        for m in self.injector.released(now, "rx"):
            self.controller.on_frame(m, now)

    def _drive(self, now: float) -> None:
        """The travel controller: drive to a fresh request while armed; halt when it goes or the arm disarms."""
        req = self.controller.travel
        armed = self.controller.state == VcState.ARMED
        moving = bool(self.sim.state().moving_base)
        go = req is not None and req.go and now - req.time < TRAVEL_FRESH
        if not go or not armed:
            if moving:
                self.sim.halt_travel()
            self._travel = TravelState.REFUSED if go else TravelState.IDLE
            self._travel_target = None
            return
        assert req is not None
        target = (round(req.x, 2), round(req.y, 2), round(req.yaw, 4))
        if target != self._travel_target:
            self._travel_target = target
            z = float(self.sim.terrain.height_at(req.x, req.y))
            self.sim.drive_base(BasePose(req.x, req.y, z, req.yaw))
            self._travel = TravelState.DRIVING
        elif self._travel == TravelState.DRIVING and not moving:
            self._travel = TravelState.ARRIVED

    # ------------------------------------------------------------------ frames out

    def _publish(self, now: float) -> None:
        k = int(round(now / self.sim.dt))
        off = self.injector.bus_off(now)
        due = [name for name in SENSOR_FRAMES if k % self._every[name] == 0]
        if due:
            signals = self._signals(set(due))
            for name in due:
                msg = self.codec.encode(name, signals[name], self._counters[name], timestamp=now)
                self._counters[name] = (self._counters[name] + 1) & 0xF
                if not off:
                    for m in self.injector.filter(msg, now, "tx"):
                        self._send(m)
        for m in self.injector.released(now, "tx"):
            if not off:
                self._send(m)
        for scan in self.sim.lidar_scans():
            if not off:
                self.sensors.push_scan(RawScan(scan.sensor, scan.time, scan.points))

    def _send(self, msg: can.Message) -> None:
        try:
            self.bus.send(msg)
            self.sent += 1
        except can.CanError:
            pass  # a full queue on the machine's side: the frame is lost, as on a bus

    def _signals(self, due: set[str]) -> dict[str, dict[str, float]]:
        state = self.sim.state()
        out: dict[str, dict[str, float]] = {}
        if due & set(IMU_FRAMES) or "SWING" in due:
            pitch, rate = self.arm.readings(state.q, state.q_rate)
            for i, name in enumerate(IMU_FRAMES):
                out[name] = {"Pitch": float(pitch[i]), "Roll": 0.0, "PitchRate": float(rate[i]), "Status": 0}
            out["SWING"] = {"Angle": math.degrees(state.q[0]), "Rate": math.degrees(state.q_rate[0]), "Status": 0}
        if due & set(PRESSURE_FRAMES):
            bar = np.asarray(state.pressures) / BAR
            for name in PRESSURE_FRAMES:
                out[name] = {"Status": 0}
            for i, sides in enumerate(PRESSURE_SIGNALS):
                for j, (frame, signal) in enumerate(sides):
                    out[frame][signal] = float(bar[i, j])
            out["PRESSURE_3"]["Pump"] = float(bar.max() + PUMP_MARGIN_BAR)
        base = state.base
        out["VC_STATUS"] = self.controller.status_signals(self.engine_rpm)
        out["TRAVEL_STATUS"] = {"Yaw": float(wrap_deg(math.degrees(base.yaw))), "Z": base.z, "State": int(self._travel)}
        out["POSITION"] = {"X": base.x, "Y": base.y, "Status": 0}
        return {name: self._clipped(name, values) for name, values in out.items() if name in due}

    def _clipped(self, name: str, values: dict[str, float]) -> dict[str, float]:
        """A sensor saturates at its range: values clipped to the DBC limits."""
        for signal, lo, hi in self.codec.specs[name].limits:
            values[signal] = min(max(values[signal], lo), hi)
        return values

    # ------------------------------------------------------------------ the camera on request

    def _stereo(self) -> RawStereo | None:
        pair = self.sim.capture_stereo()
        if pair is None:
            return None
        return RawStereo(pair.time, pair.left, pair.right, pair.intrinsics, pair.baseline)
