"""The valve controller's logic: what the machine's ECU does with the frames the executive sends.

Pure logic on frames and times (no bus, no clock of its own), so its timing is tested
with injected times. Each received frame is checked — CRC over data and id, length,
alive counter, ranges, never both ports of one spool — and an invalid one is discarded
and counted. Each control cycle (:meth:`ValveController.update`):

* **watchdog**: armed, and a valve-command frame has had no valid successor for
  ``command_timeout`` (100 ms), or the heartbeat for ``heartbeat_timeout``: neutral,
  state TIMEOUT, latched;
* **e-stop**: a heartbeat asking for it cuts the pilot supply at once (state ESTOP,
  latched); a command with both ports of one spool pressurised latches FAULT;
* **arming** (from STANDBY or any latched state): the heartbeat must go STANDBY and then
  ARM_REQUEST (an explicit edge: a latched controller never re-arms on a heartbeat that
  merely goes on saying ACTIVE), both valve frames fresh and neutral for
  ``arm_neutral_frames`` frames each, the operator's auto-enable switch on;
* **operator**: a joystick off centre (manual override) or the auto-enable switch turned
  off while armed latches FAULT: the operator has the machine;
* **output**: the last valid pilot pressures while ARMED and the frame's mode is ACTIVE,
  else neutral (all zero); with the pilot supply cut, zero whatever is commanded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import can
import numpy as np
from numpy.typing import NDArray

from .codec import AliveCounter, Codec, FrameError
from .protocol import (PILOT_SIGNALS, PORT_ACTIVE_BAR, REJECTION_CODES, VALVE_FRAMES, ExecState, VcFault, VcState)

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ControllerSettings:
    command_timeout: float = 0.100  # s without a valid valve command -> neutral, latched
    heartbeat_timeout: float = 0.150  # s without a valid heartbeat (3 periods) -> neutral, latched
    arm_neutral_frames: int = 5  # neutral frames of each valve frame before arming


@dataclass
class TravelRequest:
    x: float
    y: float
    yaw: float  # rad
    go: bool
    time: float


@dataclass
class ValveController:
    """State machine of the valve controller; see the module docstring."""

    codec: Codec
    settings: ControllerSettings = field(default_factory=ControllerSettings)

    def __post_init__(self) -> None:
        self.state = VcState.STANDBY
        self.fault = VcFault.NONE
        self.pilot_supply = False
        self.auto_enable = True  # the operator's switch in the cab
        self.manual_override = False
        self.rejected = 0
        self.last_rejection = ""
        self.travel: TravelRequest | None = None
        self._alive = AliveCounter()
        self._valid_at = {name: -math.inf for name in VALVE_FRAMES}
        self._values: dict[str, dict[str, float]] = {name: {} for name in VALVE_FRAMES}
        self._neutral_run = {name: 0 for name in VALVE_FRAMES}
        self._heartbeat_at = -math.inf
        self._heartbeat = ExecState.INIT
        self._armable = False  # heartbeat went STANDBY since the last latch or arming
        self._ids = {self.codec.frame_id(n): n for n in (*VALVE_FRAMES, "HEARTBEAT", "TRAVEL_CMD")}

    # ------------------------------------------------------------------ frames in

    def on_frame(self, msg: can.Message, now: float) -> None:
        """Check and take one received frame (frames not for the controller are ignored)."""
        name = self._ids.get(msg.arbitration_id)
        if name is None or msg.is_error_frame:
            return
        try:
            _, values, counter = self.codec.decode(msg)
            if not self._alive.accept(msg.arbitration_id, counter):
                raise FrameError("bad_counter", name)
            if name in VALVE_FRAMES:
                self._check_ports(name, values)
        except FrameError as exc:
            self.rejected += 1
            self.last_rejection = exc.reason
            if exc.reason == "both_ports":
                self._latch(VcState.FAULT, VcFault.BOTH_PORTS)
            return
        if name in VALVE_FRAMES:
            self._values[name] = values
            self._valid_at[name] = now
            neutral = values["Mode"] == 0 or all(values[s] < PORT_ACTIVE_BAR for f, a, b in PILOT_SIGNALS
                                                 if f == name for s in (a, b))
            self._neutral_run[name] = self._neutral_run[name] + 1 if neutral else 0
        elif name == "HEARTBEAT":
            self._on_heartbeat(values, now)
        else:
            self.travel = TravelRequest(values["TargetX"], values["TargetY"], math.radians(values["TargetYaw"]),
                                        bool(values["Go"]), now)

    def _check_ports(self, name: str, values: dict[str, float]) -> None:
        for frame, a, b in PILOT_SIGNALS:
            if frame == name and values[a] >= PORT_ACTIVE_BAR and values[b] >= PORT_ACTIVE_BAR:
                raise FrameError("both_ports", name, f"{a} and {b}")

    def _on_heartbeat(self, values: dict[str, float], now: float) -> None:
        self._heartbeat_at = now
        self._heartbeat = ExecState(int(values["State"]))
        if values["EstopRequest"] or self._heartbeat == ExecState.ESTOP:
            self._latch(VcState.ESTOP, VcFault.ESTOP_REQUEST)
        elif self._heartbeat == ExecState.STANDBY:
            self._armable = True
            if self.state == VcState.ARMED:
                self.state, self.pilot_supply = VcState.STANDBY, False

    # ------------------------------------------------------------------ one cycle

    def update(self, now: float) -> FloatArray:
        """Watchdog and arming at ``now``; the pilot pressures (4, 2) [bar] the EPPR valves get."""
        if self.state == VcState.ARMED:
            if self.manual_override or not self.auto_enable:  # the operator takes over, or switches automation off
                self._latch(VcState.FAULT, VcFault.MANUAL_OVERRIDE if self.manual_override else VcFault.AUTO_ENABLE_OFF)
            elif now - self._heartbeat_at >= self.settings.heartbeat_timeout - 1e-9:
                self._latch(VcState.TIMEOUT, VcFault.HEARTBEAT_TIMEOUT)
            elif any(now - self._valid_at[n] >= self.settings.command_timeout - 1e-9 for n in VALVE_FRAMES):
                code = REJECTION_CODES.get(self.last_rejection, VcFault.COMMAND_TIMEOUT)
                self._latch(VcState.TIMEOUT, code if self.rejected else VcFault.COMMAND_TIMEOUT)
        elif self._heartbeat == ExecState.ARM_REQUEST and self._armable:
            self._try_arm(now)
        return self.output()

    def _try_arm(self, now: float) -> None:
        fresh = now - self._heartbeat_at < self.settings.heartbeat_timeout and all(
            now - self._valid_at[n] < self.settings.command_timeout for n in VALVE_FRAMES)
        if not fresh:
            return
        if not self.auto_enable:
            self.fault = VcFault.AUTO_ENABLE_OFF
            return
        if min(self._neutral_run.values()) < self.settings.arm_neutral_frames:
            self.fault = VcFault.NOT_NEUTRAL_AT_ARMING
            return
        self.state, self.fault, self.pilot_supply, self._armable = VcState.ARMED, VcFault.NONE, True, False
        self.rejected, self.last_rejection = 0, ""

    def _latch(self, state: VcState, fault: VcFault) -> None:
        if self.state == VcState.ESTOP and state != VcState.ESTOP:
            return  # e-stop outranks everything until re-armed
        self.state, self.fault, self.pilot_supply, self._armable = state, fault, False, False

    def output(self) -> FloatArray:
        pilot = np.zeros((4, 2))
        if self.state != VcState.ARMED or not self.pilot_supply:
            return pilot
        for i, (frame, a, b) in enumerate(PILOT_SIGNALS):
            values = self._values[frame]
            if values.get("Mode") == 1:
                pilot[i] = values[a], values[b]
        return pilot

    def status_signals(self, engine_rpm: float) -> dict[str, float]:
        return {"State": int(self.state), "PilotSupply": int(self.pilot_supply), "AutoEnable": int(self.auto_enable),
                "ManualOverride": int(self.manual_override), "FaultCode": int(self.fault),
                "EngineSpeed": engine_rpm, "Rejected": self.rejected % 256}
