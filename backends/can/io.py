"""The CAN backend's I/O cycle: receive and check, monitor, send — every 10 ms, apart from planning.

:meth:`CanIo.cycle` is one cycle at a time given by the injected clock:

1. **receive** every frame waiting: logged; the machine's frames checked (id, length,
   CRC over data and id, alive counter, ranges, the sensor's own status) and decoded
   into the :class:`~.state_decoder.StateDecoder`; an invalid frame is rejected, counted
   and is a fault;
2. **monitor**: every input's deadline (``deadline_periods`` of its period), the valve
   controller still ARMED once armed, the rate of error frames;
3. **send** both valve-command frames (every cycle), the heartbeat (20 Hz) and the
   travel command (10 Hz). Pilot pressures come from the executive's velocity
   reference through the calibration table (:class:`~.valve_table.PilotMap`) only while
   armed, not e-stopped, the reference within its ``hold`` and the control loop *fresh*
   (inside ``advance`` or back from it within ``freshness``): a frozen planner cannot
   keep an old command alive. Otherwise the frames say neutral. A failed send is a fault.

A fault calls ``on_fault``, which latches the e-stop: from the same cycle on the valve
frames are neutral and the heartbeat asks the controller to cut the pilot supply.
The cycle runs on the backend's I/O thread (:class:`IoThread`) or, in lockstep, on the
emulator's clock.
"""

from __future__ import annotations

import collections
import csv
import math
import sys
import threading
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import can
import numpy as np
from numpy.typing import NDArray

from earthcut.model.frames import BasePose
from earthcut.model.kinematics import ArmKinematics
from earthcut.model.messages import ActuatorCommand

from .clock import Clock
from .codec import AliveCounter, Codec, FrameError
from .faults import (FAULT_CAN_BUS_ERROR, FAULT_CAN_CONTROLLER, FAULT_CAN_DEADLINE, FAULT_CAN_IO_STALL,
                     FAULT_CAN_SEND, FAULT_CAN_SENSOR, FAULT_CAN_TRAVEL, REJECTION_FAULTS)
from .frame_log import FrameLog
from .monitor import DeadlineMonitor
from .protocol import SENSOR_FRAMES, ExecState, TravelState, VcFault, VcState, pilot_signals
from .state_decoder import StateDecoder
from .valve_table import PilotMap, ValveTable

FloatArray = NDArray[np.float64]
FaultSink = Callable[[int, str, str, float, bool], None]  # code, source, message, time, stops

_SENSORS = frozenset(SENSOR_FRAMES)
HEARTBEAT_PERIOD = 0.05
#: the interpreter's thread switch interval while an I/O thread runs [s] (Python's default is 0.005). A cycle
#: gives the interpreter up at every send and receive and waits for it again each time; while the tree is busy in
#: Python (a checkpoint's pickling) each wait lasts a whole interval, and a cycle of some 20 of them stretched to
#: 82 ms with the default on the emulator runs (docs/can-protocol.md)
IO_SWITCH_INTERVAL = 0.001
TRAVEL_PERIOD = 0.1


@dataclass(frozen=True)
class IoSettings:
    period: float = 0.01  # s, valve commands
    freshness: float = 0.05  # s the control loop may be away from advance() before commands go neutral
    deadline_periods: float = 3.0
    error_frames_per_s: float = 5.0
    mission_id: int = 0
    dry_run: bool = False


class Setpoint:
    """What the control thread hands the I/O thread: the reference, the travel request, its own progress."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.command: ActuatorCommand | None = None
        self.pilot: FloatArray | None = None  # (4, 2) bar, held until changed: commissioning (valve calibration)
        self.progress = -math.inf  # last time the control loop was seen
        self.in_advance = False
        self.travel: BasePose | None = None
        self.travel_serial = 0


class CanIo:
    """One bus user's receive/monitor/send cycle; see the module docstring."""

    def __init__(self, bus: can.BusABC, codec: Codec, kin: ArmKinematics, table: ValveTable, settings: IoSettings,
                 on_fault: FaultSink, log: FrameLog | None = None, dry_run_log: Path | None = None):
        self.bus, self.codec, self.settings, self.on_fault, self.log = bus, codec, settings, on_fault, log
        self.decoder = StateDecoder(kin)
        self.alive = AliveCounter()
        self.monitor = DeadlineMonitor({n: codec.specs[n].period for n in SENSOR_FRAMES}, settings.deadline_periods)
        self.pilot_map = PilotMap(table)
        self.setpoint = Setpoint()
        self.lock = threading.Lock()  # the decoder's state, read by the control thread
        self.exec_state = ExecState.STANDBY
        self.estop = False
        self.expect_armed = False
        self.armed_once = False
        self.monitoring = False
        self.received = self.accepted = self.ignored = self.stale_cycles = self.cycles = 0
        self.rejected: collections.Counter[str] = collections.Counter()
        self.last_cycle = -math.inf
        self.sent_pilot = np.zeros((4, 2))  # what the valve frames last said (zero unless mode active)
        self.neutral_confirmed: float | None = None  # first controller status after the e-stop with the supply cut
        self.travel_active = False
        self._travel_serial = -1
        self._travel_seen_driving = False
        self._counters = {name: 0 for name in ("VALVE_CMD_1", "VALVE_CMD_2", "HEARTBEAT", "TRAVEL_CMD")}
        self._next_heartbeat = -math.inf
        self._estop_sent = False
        self._next_travel = -math.inf
        self._error_frames: collections.deque[float] = collections.deque()
        self._dry = None
        if settings.dry_run and dry_run_log is not None:
            dry_run_log.parent.mkdir(parents=True, exist_ok=True)
            self._dry_file = dry_run_log.open("w", newline="")
            self._dry = csv.writer(self._dry_file)
            self._dry.writerow(["time", *(f"{a}_{p}" for a in ("swing", "boom", "stick", "bucket") for p in "AB")])

    # ------------------------------------------------------------------ the cycle

    def cycle(self, now: float) -> None:
        self.cycles += 1
        self._receive(now)
        if self.monitoring:
            self._monitor(now)
        self._transmit(now)
        self.last_cycle = now

    # ------------------------------------------------------------------ receive

    def _receive(self, now: float) -> None:
        while True:
            try:
                msg = self.bus.recv(timeout=0.0)
            except (can.CanError, OSError) as exc:
                self.on_fault(FAULT_CAN_BUS_ERROR, "can", f"receive failed: {exc}", now, True)
                return
            if msg is None:
                return
            self.received += 1
            if self.log is not None:
                self.log.write(msg, now, rx=True)
            self.take(msg, now)

    def take(self, msg: can.Message, now: float) -> bool:
        """Check and use one received frame; whether it was accepted."""
        if msg.is_error_frame:
            self._error_frame(now)
            return False
        name = self.codec.name_of(msg.arbitration_id)
        if name not in _SENSORS:
            self.ignored += 1  # another node's frame (or our own ids from someone else): never used
            return False
        try:
            _, values, counter = self.codec.decode(msg)
            if not self.alive.accept(msg.arbitration_id, counter):
                raise FrameError("bad_counter", str(name), f"counter {counter}")
        except FrameError as exc:
            self.rejected[exc.reason] += 1
            self.on_fault(REJECTION_FAULTS[exc.reason], str(name), f"rejected frame: {exc}", now, True)
            return False
        self.accepted += 1
        if values.get("Status") == 2:
            self.on_fault(FAULT_CAN_SENSOR, str(name), f"{name} reports a sensor error", now, True)
        with self.lock:
            self.decoder.update(str(name), values, now)
        self.monitor.seen(str(name), now)
        if name == "VC_STATUS" and self.estop and self.neutral_confirmed is None and not values["PilotSupply"]:
            self.neutral_confirmed = now
        return True

    def _error_frame(self, now: float) -> None:
        self._error_frames.append(now)
        while self._error_frames and self._error_frames[0] < now - 1.0:
            self._error_frames.popleft()
        if len(self._error_frames) > self.settings.error_frames_per_s:
            self.on_fault(FAULT_CAN_BUS_ERROR, "can", f"{len(self._error_frames)} error frames in 1 s", now, True)

    # ------------------------------------------------------------------ monitor

    def _monitor(self, now: float) -> None:
        for name, age in self.monitor.late(now):
            deadline = self.monitor.deadlines[name]
            self.on_fault(FAULT_CAN_DEADLINE, name,
                          f"{name} not received for {age * 1e3:.0f} ms (deadline {deadline * 1e3:.0f} ms)", now, True)
        status = self.decoder.values.get("VC_STATUS")
        if self.expect_armed and status is not None and int(status["State"]) != VcState.ARMED:
            state, code = VcState(int(status["State"])), int(status["FaultCode"])
            reason = VcFault(code).name.lower() if code in VcFault._value2member_map_ else str(code)
            self.on_fault(FAULT_CAN_CONTROLLER, "valve_controller",
                          f"valve controller left ARMED: {state.name.lower()} ({reason})", now, True)
            self.expect_armed = False

    # ------------------------------------------------------------------ send

    def _transmit(self, now: float) -> None:
        pilot, mode = self._pilot(now)
        self.sent_pilot = pilot if mode else np.zeros((4, 2))
        for frame, signals in pilot_signals(pilot).items():
            self._send(frame, {**signals, "Mode": mode}, now)
        if now >= self._next_heartbeat - 1e-9 or (self.estop and not self._estop_sent):  # an e-stop goes at once
            self._estop_sent = self.estop
            self._next_heartbeat = max(self._next_heartbeat + HEARTBEAT_PERIOD, now)
            state = ExecState.ESTOP if self.estop else self.exec_state
            self._send("HEARTBEAT", {"State": int(state), "EstopRequest": int(self.estop),
                                     "DryRun": int(self.settings.dry_run), "MissionId": self.settings.mission_id}, now)
        self._travel(now)

    def _pilot(self, now: float) -> tuple[FloatArray, int]:
        sp = self.setpoint
        with sp.lock:
            cmd, direct = sp.command, sp.pilot
            fresh = sp.in_advance or now - sp.progress <= self.settings.freshness + 1e-9
        if not (self.expect_armed and self.exec_state == ExecState.ACTIVE) or self.estop:
            self.pilot_map.reset()
            return np.zeros((4, 2)), 0
        if direct is not None:
            return (direct, 1) if fresh else (np.zeros((4, 2)), 1)
        if cmd is None or now > cmd.time + cmd.hold + 1e-9 or not fresh:
            self.stale_cycles += cmd is not None
            self.pilot_map.reset()
            return np.zeros((4, 2)), 1
        pilot = self.pilot_map.pilot(cmd.velocities)
        if self.settings.dry_run:
            if self._dry is not None:
                self._dry.writerow([f"{now:.3f}", *(f"{p:.2f}" for p in pilot.ravel())])
            return np.zeros((4, 2)), 0
        return pilot, 1

    def _travel(self, now: float) -> None:
        sp = self.setpoint
        with sp.lock:
            target, serial = sp.travel, sp.travel_serial
        if serial != self._travel_serial:  # a new request: send it now, watch for driving then arrived
            self._travel_serial, self._travel_seen_driving = serial, False
            self.travel_active = target is not None
            self._next_travel = now
        state = self.decoder.travel_state()
        if self.travel_active:
            if state == TravelState.DRIVING:
                self._travel_seen_driving = True
            elif state == TravelState.ARRIVED and self._travel_seen_driving:
                self.travel_active = False
            elif state == TravelState.REFUSED:
                self.travel_active = False
                self.on_fault(FAULT_CAN_TRAVEL, "travel", "the travel controller refused the drive", now, False)
        if now < self._next_travel - 1e-9:
            return
        self._next_travel = max(self._next_travel + TRAVEL_PERIOD, now)
        go = self.travel_active and not self.estop and target is not None
        t = target or BasePose()
        yaw = (math.degrees(t.yaw) + 180.0) % 360.0 - 180.0
        self._send("TRAVEL_CMD", {"TargetX": round(t.x, 2), "TargetY": round(t.y, 2), "TargetYaw": yaw, "Go": int(go)},
                   now)

    def _send(self, name: str, signals: dict[str, float], now: float) -> None:
        msg = self.codec.encode(name, signals, self._counters[name], timestamp=now)
        self._counters[name] = (self._counters[name] + 1) & 0xF
        try:
            self.bus.send(msg, timeout=0.005)
        except (can.CanError, OSError, ValueError) as exc:
            self.on_fault(FAULT_CAN_SEND, "can", f"sending {name} failed: {exc}", now, True)
            return
        if self.log is not None:
            self.log.write(msg, now, rx=False)

    def close(self) -> None:
        if self._dry is not None:
            self._dry_file.close()
            self._dry = None


class IoThread:
    """Runs :meth:`CanIo.cycle` every period on the wall clock, on its own thread (isolated from planning).

    Late cycles are not caught up in a burst: after a stall the schedule restarts from
    now. A cycle that raises is a fault (the thread keeps its loop; the liveness check
    of the backend sees a thread that died anyway).
    """

    def __init__(self, io: CanIo, clock: Clock, on_fault: FaultSink):
        self.io, self.clock, self.on_fault = io, clock, on_fault
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, name="earthcut-can-io", daemon=True)
        self._switch_interval: float | None = None  # the process's own, given back at stop()

    def start(self) -> None:
        """Start the cycle, with the interpreter's switch interval at most :data:`IO_SWITCH_INTERVAL`."""
        self._switch_interval = sys.getswitchinterval()
        sys.setswitchinterval(min(self._switch_interval, IO_SWITCH_INTERVAL))
        self.thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self.thread.is_alive() and threading.current_thread() is not self.thread:
            self.thread.join(timeout=1.0)
        if self._switch_interval is not None:
            sys.setswitchinterval(self._switch_interval)
            self._switch_interval = None

    def alive(self) -> bool:
        return self.thread.is_alive() and not self._stop.is_set()

    def _run(self) -> None:
        period = self.io.settings.period
        next_t = self.clock.now()
        while not self._stop.is_set():
            now = self.clock.now()
            try:
                self.io.cycle(now)
            except Exception as exc:  # noqa: BLE001 - a bug in a cycle must stop the machine, not the thread
                self.on_fault(FAULT_CAN_IO_STALL, "can", f"I/O cycle raised {type(exc).__name__}: {exc}\n"
                              f"{traceback.format_exc(limit=3)}", now, True)
            next_t += period
            if next_t < self.clock.now() - period:
                next_t = self.clock.now()
            self._stop.wait(max(self.clock.wall(next_t - self.clock.now()), 0.0))
