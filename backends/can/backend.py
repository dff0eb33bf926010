"""``CanBackend``: the real excavator over CAN, behind the backend protocol (entry point ``can``).

It speaks earthcut's protocol (docs/can-protocol.md) with the machine's valve controller
and sensors through any python-can interface (``socketcan`` on a machine, ``virtual``
and ``socketcand`` against the emulator). The executive's velocity references become
pilot pressures through the valve calibration table; an I/O cycle every 10 ms — on its
own thread, or driven by a lockstep clock — checks what arrives and sends what is due
(:mod:`.io`). Safety, in order of precedence:

* any fault (a late, corrupt, frozen or out-of-range input, a failed send, a stalled
  I/O thread, the controller leaving ARMED by itself) latches the e-stop: from that
  cycle on the valve frames say neutral and the heartbeat asks the controller to cut
  the pilot supply (a stuck spool does not centre by command); the Fault says why;
* :meth:`CanBackend.start` arms only through the explicit sequence (heartbeat STANDBY,
  neutral commands, then ARM_REQUEST, until the controller reports ARMED);
* :meth:`stop` is always possible: neutral, disarm, close; it never raises;
* ``dry_run`` computes every command and logs it (``dry_run_commands.csv``) with the
  valves held neutral, for commissioning.

LiDARs and camera come through a :class:`~.sensor_link.SensorSource`; the emulator's
truth through a :class:`~.sensor_link.TruthSource` (evaluation only).
"""

from __future__ import annotations

import dataclasses
import logging
import threading
from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar

import can
import numpy as np

from earthcut.backends.base import Backend, BackendConfig, GroundTruth, SiteSetup
from earthcut.model.frames import BasePose
from earthcut.model.machine import Machine
from earthcut.model.messages import ActuatorCommand, Fault, FaultSeverity, LidarScan, MachineState, StereoPair

from .clock import Clock, MonotonicClock
from .codec import Codec
from .config import CanConfig  # re-exported: the settings live apart (config.py)
from .faults import FAULT_BAD_COMMAND, FAULT_CAN_ARMING, FAULT_CAN_IO_STALL, FAULT_ESTOP
from .frame_log import FrameLog
from .io import CanIo, IoSettings, IoThread
from .protocol import ExecState, VcState
from .sensor_link import NoSensors, SensorSource, TruthSource
from .sensor_stream import StreamSensors
from .valve_table import DEFAULT_TABLE, ValveTable


class CanBackend(Backend):
    """The machine over CAN; see the module docstring and docs/can-protocol.md."""

    name: ClassVar[str] = "can"
    Config: ClassVar[type[BackendConfig]] = CanConfig
    realtime: ClassVar[bool] = True

    def __init__(self, machine: Machine, site: SiteSetup, config: CanConfig | Mapping[str, Any] | None = None,
                 seed: int = 0, *, bus: can.BusABC | None = None, clock: Clock | None = None,
                 sensors: SensorSource | None = None, truth: TruthSource | None = None):
        config = self.validated_config(config)
        super().__init__(machine, site, config, seed)
        self.cfg: CanConfig = config
        self.clock: Clock = clock or MonotonicClock(config.time_scale)
        self.codec = Codec()
        self.table = ValveTable.load(config.valve_table or DEFAULT_TABLE)
        self.sensors: SensorSource = sensors or NoSensors()
        self.truth = truth
        self._bus = bus
        self._own_bus = bus is None
        self._stream: StreamSensors | None = None
        self._log_path: Path | None = None
        self._lock = threading.Lock()
        self._faults: list[Fault] = []
        self._fault_keys: set[tuple[int, str]] = set()
        self._estopped = False
        self._started = False
        self._io: CanIo | None = None
        self._thread: IoThread | None = None
        self._advance_target = 0.0
        self._state = MachineState(time=0.0, q=machine.mid_stroke(), q_rate=np.zeros(4),
                                   pressures=np.zeros((4, 2)), base=site.start)

    # ================================================================ setup

    def log_frames_to(self, folder: str | Path) -> Path:
        """Log every frame of the next start into ``folder`` (the run folder)."""
        self._log_path = Path(folder) / f"can.{self.cfg.log_format}"
        return self._log_path

    @property
    def io(self) -> CanIo:
        assert self._io is not None, "CanBackend.start() first"
        return self._io

    def _open_bus(self) -> can.BusABC:
        if self._bus is None:
            # python-can's socketcand client warns on every TCP read that splits a frame: not news
            logging.getLogger("can.interfaces.socketcand.socketcand").setLevel(logging.ERROR)
            try:
                self._bus = can.Bus(interface=self.cfg.interface, channel=self.cfg.channel, bitrate=self.cfg.bitrate,
                                    **self.cfg.bus_options)
            except (can.CanError, OSError, ValueError, ImportError) as exc:  # socketcan raises a plain OSError
                raise RuntimeError(f"cannot open CAN interface {self.cfg.interface!r} channel {self.cfg.channel!r}: "
                                   f"{exc}") from exc
        return self._bus

    def _connect_sensors(self) -> None:
        """The emulator's sensor stream (and truth) when configured and no source was given in code."""
        if not isinstance(self.sensors, NoSensors) or not self.cfg.sensor_stream:
            return
        host, _, port = self.cfg.sensor_stream.rpartition(":")
        try:
            stream = StreamSensors(host or "127.0.0.1", int(port), clock=self.clock.now)
        except (OSError, ValueError) as exc:
            raise RuntimeError(f"cannot connect the sensor stream {self.cfg.sensor_stream!r}: {exc}") from exc
        self.sensors = stream
        self._stream = stream
        if self.truth is None:
            self.truth = stream

    # ================================================================ lifecycle

    def start(self) -> None:
        """Open the bus, start the I/O cycle, wait for every sensor, then arm (see the module docstring)."""
        if self._started:
            return
        bus = self._open_bus()
        self._connect_sensors()
        log = FrameLog(self._log_path) if self._log_path is not None else None
        dry = self._log_path.with_name("dry_run_commands.csv") if self._log_path is not None else None
        settings = IoSettings(freshness=self.cfg.freshness_s, deadline_periods=self.cfg.deadline_periods,
                              error_frames_per_s=self.cfg.error_frames_per_s, mission_id=self.cfg.mission_id,
                              dry_run=self.cfg.dry_run)
        self._io = CanIo(bus, self.codec, self.machine.kinematics, self.table, settings, self._on_fault, log, dry)
        self._estopped = False
        if self.clock.drives_io:
            self.clock.attach(self._io.cycle)
        else:
            self._thread = IoThread(self._io, self.clock, self._on_fault)
            self._thread.start()
        self._started = True
        self._arm()
        self._advance_target = self.clock.now()

    def _arm(self) -> None:
        io, t0 = self.io, self.clock.now()
        deadline = t0 + self.cfg.arming_timeout_s
        io.exec_state = ExecState.STANDBY
        while not io.decoder.ready() and self.clock.now() < deadline:  # sensors streaming
            self.clock.wait_until(self.clock.now() + 0.01)
        io.monitor.start(self.clock.now())
        io.monitoring = True
        self.clock.wait_until(self.clock.now() + 0.12)  # STANDBY heartbeats and neutral commands are seen
        io.exec_state = ExecState.ARM_REQUEST
        while self.clock.now() < deadline and not self._estopped:
            status = io.decoder.values.get("VC_STATUS")
            if status is not None and int(status["State"]) == VcState.ARMED:
                io.expect_armed = io.armed_once = True
                io.exec_state = ExecState.ACTIVE
                self._refresh_state()
                return
            self.clock.wait_until(self.clock.now() + 0.01)
        status = io.decoder.values.get("VC_STATUS")
        seen = "no status from the valve controller" if status is None else \
            f"controller state {VcState(int(status['State'])).name.lower()}, fault code {int(status['FaultCode'])}"
        missing = [n for n in io.monitor.deadlines if n not in io.decoder.values]
        detail = f"; never received {', '.join(missing)}" if missing else ""
        self._on_fault(FAULT_CAN_ARMING, "valve_controller",
                       f"not armed within {self.cfg.arming_timeout_s:.1f} s ({seen}{detail})", self.clock.now(), True)
        self._refresh_state()

    def stop(self) -> None:
        try:
            io = self._io
            if io is None:
                return
            with io.setpoint.lock:
                io.setpoint.command, io.setpoint.travel = None, None
                io.setpoint.travel_serial += 1
            io.expect_armed = False
            io.exec_state = ExecState.STANDBY
            if self._started:
                self.clock.wait_until(self.clock.now() + 0.06)  # neutral frames and a STANDBY heartbeat go out
            self._shutdown_io()
        except Exception:  # noqa: BLE001 - stop must never raise
            pass

    def _shutdown_io(self) -> None:
        io = self._io
        if self._thread is not None:
            self._thread.stop()
            self._thread = None
        elif io is not None:
            self.clock.detach(io.cycle)
        if io is not None:
            io.monitoring = False
            io.close()
            if io.log is not None:
                io.log.close()
        self._started = False

    def close(self) -> None:
        """Stop and release the bus (if the backend opened it)."""
        self.stop()
        if self._stream is not None:
            self._stream.close()
            self._stream = None
        if self._own_bus and self._bus is not None:
            try:
                self._bus.shutdown()
            except Exception:  # noqa: BLE001
                pass
            self._bus = None

    # ================================================================ time

    def now(self) -> float:
        return self.clock.now()

    def advance(self, dt: float) -> None:
        if not self._started:
            raise RuntimeError("CanBackend.advance() before start()")
        # machine time in steps of dt; a tick that overran starts the next at once (no catching up in a burst)
        self._advance_target = max(self._advance_target + dt, self.clock.now())
        sp = self.io.setpoint
        with sp.lock:
            sp.in_advance, sp.progress = True, self.clock.now()
        try:
            self.clock.wait_until(self._advance_target)
        finally:
            with sp.lock:
                sp.in_advance, sp.progress = False, self.clock.now()
        self._check_liveness()
        self._refresh_state()

    def _check_liveness(self) -> None:
        if self._thread is None:
            return
        now = self.clock.now()
        late = now - self.io.last_cycle
        if not self._thread.alive() or late > self.cfg.io_stall_s:
            self._on_fault(FAULT_CAN_IO_STALL, "can", f"I/O thread {'dead' if not self._thread.alive() else 'late'}: "
                           f"last cycle {late * 1e3:.0f} ms ago", now, True)

    # ================================================================ sensing

    def _refresh_state(self) -> None:
        io = self._io
        if io is None:
            return
        with io.lock:
            state = io.decoder.state()
        if state is not None:
            self._state = dataclasses.replace(state, moving_base=io.travel_active)

    def state(self) -> MachineState:
        self._refresh_state()
        return self._state

    def lidar_scans(self) -> list[LidarScan]:
        out = []
        state = self.state()
        for raw in self.sensors.scans():
            pose = self.machine.sensor_transform(raw.sensor, state.q, state.base)
            out.append(LidarScan(sensor=raw.sensor, time=raw.time, points=raw.points, pose=pose, q=state.q.copy(),
                                 base=state.base))
        return out

    def capture_stereo(self) -> StereoPair | None:
        if not self._started:
            return None
        raw = self.sensors.capture_stereo()
        if raw is None:
            return None
        state = self.state()
        prior = self.machine.sensor_transform("stereo_camera", state.q, state.base)
        return StereoPair(time=raw.time, left=raw.left, right=raw.right, intrinsics=raw.intrinsics,
                          baseline=raw.baseline, pose_prior=prior, q=state.q.copy())

    # ================================================================ acting

    def command(self, command: ActuatorCommand) -> None:
        velocities = np.asarray(command.velocities, dtype=float)
        now = self.clock.now()
        if velocities.shape != (4,) or not np.all(np.isfinite(velocities)) or not command.hold > 0:
            self._on_fault(FAULT_BAD_COMMAND, "executive", f"rejected malformed command {command!r}", now, False)
            return
        if self._io is None or self._estopped:
            return
        sp = self._io.setpoint
        with sp.lock:
            sp.command = ActuatorCommand(command.time, velocities.copy(), command.hold)
            sp.progress = now

    def command_pilot(self, pressures: np.ndarray | None) -> None:
        """Pilot pressures (4, 2) [bar] sent as they are, held until changed (``None``: back to velocity
        references) — for commissioning (the valve calibration over the bus); freshness and e-stop still apply."""
        now = self.clock.now()
        if pressures is not None:
            p = np.asarray(pressures, dtype=float)
            if p.shape != (4, 2) or not np.all(np.isfinite(p)) or p.min() < 0.0 or p.max() > 40.0 \
                    or np.any(p.min(axis=1) >= 1.0):
                self._on_fault(FAULT_BAD_COMMAND, "executive", f"rejected pilot pressures {pressures!r}", now, False)
                return
            pressures = p.copy()
        if self._io is None or self._estopped:
            return
        sp = self._io.setpoint
        with sp.lock:
            sp.pilot, sp.progress = pressures, now

    def drive_base(self, target: BasePose) -> None:
        if self._estopped or self._io is None:
            self._on_fault(FAULT_BAD_COMMAND, "executive", "drive_base refused: emergency stop latched or not started",
                           self.clock.now(), False)
            return
        sp = self._io.setpoint
        with sp.lock:
            sp.travel, sp.travel_serial = target, sp.travel_serial + 1
        self._io.travel_active = True  # moving from the command on, not from the next status frame
        self._state = dataclasses.replace(self._state, moving_base=True)

    def estop(self, reason: str) -> None:
        self._on_fault(FAULT_ESTOP, "estop", f"emergency stop: {reason}", self.clock.now(), True)

    def faults(self) -> list[Fault]:
        with self._lock:
            return list(self._faults)

    def _on_fault(self, code: int, source: str, message: str, time: float, stops: bool) -> None:
        """Record a fault (once per code and source); a stopping one latches the e-stop in the same cycle."""
        if stops:
            self._estopped = True
            io = self._io
            if io is not None:
                io.estop = True
                io.expect_armed = False  # the controller leaving ARMED now is our doing, not a second fault
                with io.setpoint.lock:
                    io.setpoint.command = None
        with self._lock:
            key = (code, source)
            if key in self._fault_keys:
                return
            self._fault_keys.add(key)
            severity = FaultSeverity.STOP if stops else FaultSeverity.WARNING
            self._faults.append(Fault(code=code, source=source, message=message, time=time, severity=severity))

    # ================================================================ evaluation (the emulator's side channel)

    def ground_truth(self) -> GroundTruth | None:
        return self.truth.ground_truth() if self.truth is not None else None

    def true_state(self) -> MachineState | None:
        return self.truth.true_state() if self.truth is not None else None

    def neutral_after_ms(self) -> list[float | None]:
        """Per fault (as :meth:`faults`): machine time from it to the controller confirming the pilot supply cut [ms].

        0 for a fault raised after that (or while the controller was never armed); None for a
        warning, or while no confirmation has arrived.
        """
        io = self._io
        confirmed = io.neutral_confirmed if io is not None else None
        armed_ever = io is not None and io.armed_once
        out: list[float | None] = []
        for f in self.faults():
            if f.severity < FaultSeverity.STOP:
                out.append(None)
            elif not armed_ever:
                out.append(0.0)
            elif confirmed is None:
                out.append(None)
            else:
                out.append(max(confirmed - f.time, 0.0) * 1e3)
        return out

    @property
    def estopped(self) -> bool:
        return self._estopped

    @property
    def sent_pilot(self) -> np.ndarray:
        return self.io.sent_pilot.copy()


